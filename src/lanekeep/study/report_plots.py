"""The matplotlib figures of a sweep's report (``lanekeep report``), as PNG bytes.

Runs that left the lane (:data:`lanekeep.study.sweep_stats.LANE_HALF_WIDTH`) are shown
as a share; the peak errors are those of the runs that kept it, by median and 95th
percentile, on a log axis when they spread over more than a factor of 4. Every line
carries a ``gid`` ``"<controller>:<statistic>"`` so that tests can read the plotted
values back.
"""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from lanekeep.study import sweep_stats as S  # noqa: E402
from lanekeep.study.sweep import FACTORS  # noqa: E402

#: marker per controller (shares that coincide stay apart)
MARKERS = "osD^vP*X"
#: the bound's half width in e_y of the sweeps' controllers, m (Eq. 25)
E_YM = 0.3


def colour(ctrls: list[str], c: str) -> str:
    """The colour of controller ``c`` in every figure (matplotlib's tab10 cycle)."""
    return f"C{ctrls.index(c) % 10}"


def png(fig) -> bytes:
    """``fig`` as PNG bytes; the figure is closed."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _log_axis(ax) -> None:
    """A log y axis labelled in plain numbers (0.2, 0.3, ...), not powers of ten."""
    from matplotlib.ticker import FuncFormatter

    ax.set_yscale("log")
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    ax.yaxis.set_major_formatter(plain)
    ax.yaxis.set_minor_formatter(plain)
    ax.tick_params(axis="y", which="minor", labelsize=7)


def _grid(n: int):
    cols = min(max(n, 1), 4)
    rows = (max(n, 1) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows + 0.6), squeeze=False)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    return fig, list(axes.flat)[:n]


def _by_factor_figure(stats: pd.DataFrame, ctrls: list[str], runs: int, what: str):
    """One panel per factor: a share (``what`` = left_lane_pct / violated_pct) or the
    in-lane peak |e_y| (``what`` = peak)."""
    factors = list(dict.fromkeys(stats["factor"])) if len(stats) else []
    fig, axes = _grid(len(factors))
    log = what == "peak" and S.needs_log(stats[["median", "p95"]].to_numpy().ravel())
    for ax, f in zip(axes, factors):
        d = stats[stats["factor"] == f]
        for c in ctrls:
            dc = d[d["controller"] == c]
            if what == "peak":
                ax.plot(dc["mid"], dc["median"], "o-", color=colour(ctrls, c),
                        label=S.peak_label(c, int(dc["in_lane"].sum())), gid=f"{c}:median")
                ax.plot(dc["mid"], dc["p95"], "v--", color=colour(ctrls, c), alpha=0.7,
                        ms=4, gid=f"{c}:p95")
            else:             # shares often coincide (0 %): dodged, so each shows
                dx = S.dodge(ctrls, c, d["mid"].max() - d["mid"].min())
                ax.plot(dc["mid"] + dx, dc[what], MARKERS[ctrls.index(c) % len(MARKERS)]
                        + "-", color=colour(ctrls, c), label=c, gid=f"{c}:{what}", ms=5)
        if what == "peak":
            ax.axhline(E_YM, color="r", ls=":", lw=1)
            if log:
                _log_axis(ax)
            ax.set_ylabel("peak |e_y| of runs in lane [m]")
        else:
            ax.set_ylim(-3, 103)
            ax.set_ylabel("left the lane [%]" if what == "left_lane_pct"
                          else "bound violated [%]")
        ax.set_xlabel(f"{f} [{FACTORS[f].unit}]")
        ax.grid(alpha=0.3, which="both" if log else "major")
    if axes:
        fig.legend(*axes[0].get_legend_handles_labels(), loc="upper right", fontsize=8,
                   ncol=min(len(ctrls), 4))
    title = {"left_lane_pct": f"share of runs that {S.LEFT_LANE_TEXT}",
             "violated_pct": f"share of runs that violated the bound (|e_y| <= {E_YM:g} m "
                             "ellipse, true errors)",
             "peak": f"peak |e_y| of the runs that kept the lane: median (solid) and 95th "
                     f"percentile (dashed); red: e_ym = {E_YM:g} m"}[what]
    fig.suptitle(f"{title}\n{runs} runs, each factor cut into {S.BINS} equal bins",
                 fontsize=10, x=0.02, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return fig


def _boxes(ax, ctrls: list[str], values: list[np.ndarray], stat: str) -> None:
    """Box plots (whiskers at the 5th and 95th percentiles) with tagged medians."""
    keep = [i for i, v in enumerate(values) if len(v)]
    if keep:
        b = ax.boxplot([values[i] for i in keep], positions=keep, whis=(5, 95),
                       flierprops={"markersize": 2, "alpha": 0.4})
        for i, line in zip(keep, b["medians"]):
            line.set_gid(f"{ctrls[i]}:{stat}")
    if S.needs_log(np.concatenate([v for v in values if len(v)] or [np.zeros(0)])):
        _log_axis(ax)
    ax.set_xticks(range(len(ctrls)), ctrls, rotation=20)
    ax.set_xlim(-0.6, len(ctrls) - 0.4)
    ax.grid(alpha=0.3, which="both")


def distributions(df: pd.DataFrame, ctrls: list[str]):
    """Per controller: the share that left the lane, and the peak |e_y| and bound level
    (``1 - min h``) of the runs that kept it."""
    per = S.by_controller(df)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axes[0]
    for i, c in enumerate(ctrls):
        bar = ax.bar(i, per.loc[c, "left_lane_pct"], color=colour(ctrls, c), gid=f"{c}:left")
        ax.bar_label(bar, [f"{int(per.loc[c, 'left_lane'])} of {int(per.loc[c, 'runs'])}"],
                     fontsize=8)
    ax.set_ylim(0, 110)
    ax.set_xticks(range(len(ctrls)), ctrls, rotation=20)
    ax.set_ylabel(f"{S.LEFT_LANE_TEXT} [%]", fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    kept = [S.in_lane(df, c) for c in ctrls]
    _boxes(axes[1], ctrls, [k["peak_e_y"].to_numpy(dtype=float) for k in kept], "peak")
    axes[1].axhline(E_YM, color="r", ls=":", lw=1)
    axes[1].set_ylabel("peak |e_y| of runs in lane [m]")
    _boxes(axes[2], ctrls, [S.bound_level(k).to_numpy() for k in kept], "level")
    axes[2].axhline(1.0, color="r", ls=":", lw=1)
    axes[2].set_ylabel("1 - min h of runs in lane (> 1: bound violated)", fontsize=9)
    fig.suptitle(f"per controller, {len(df)} runs; boxes: quartiles and median, whiskers: "
                 "5th and 95th percentiles", fontsize=10)
    fig.tight_layout()
    return fig


def tagged_lines(fig) -> dict[tuple[str, str], list]:
    """``{(controller, statistic): [(axes, line), ...]}``: the lines of ``fig`` tagged
    with a gid ``"<controller>:<statistic>"``, in the order of the axes."""
    out: dict = {}
    for ax in fig.axes:
        for line in ax.get_lines():
            gid = line.get_gid()
            if gid and ":" in gid:
                out.setdefault(tuple(gid.split(":", 1)), []).append((ax, line))
    return out


def hundredth_share(ax, values) -> float:
    """The largest relative change of ``values`` that one hundredth of ``ax``'s height
    stands for: the readability of a line on its axis (0.1 or less: a step of 10 % of
    the line's values moves it a hundredth of the panel; a 0.18 m line on a 0-600 m
    linear axis has about 30, i.e. 3000 %)."""
    lo, hi = ax.get_ylim()
    v = np.abs(np.asarray(values, dtype=float))
    v = v[np.isfinite(v) & (v > 0)]
    if ax.get_yscale() == "log":
        return float(10 ** (0.01 * abs(np.log10(hi / lo))) - 1.0)
    return float(0.01 * abs(hi - lo) / v.min()) if v.size else float("nan")


def figures(df: pd.DataFrame) -> dict:
    """The report's matplotlib figures by file name (open; :func:`png` renders one)."""
    ctrls = S.controllers(df)
    stats = S.by_factor(df)
    return {"left_lane_by_factor.png": _by_factor_figure(stats, ctrls, len(df), "left_lane_pct"),
            "peak_e_y_by_factor.png": _by_factor_figure(stats, ctrls, len(df), "peak"),
            "violation_by_factor.png": _by_factor_figure(stats, ctrls, len(df), "violated_pct"),
            "distributions.png": distributions(df, ctrls)}


def pngs(df: pd.DataFrame) -> dict[str, bytes]:
    """:func:`figures` rendered as PNG bytes."""
    return {name: png(fig) for name, fig in figures(df).items()}
