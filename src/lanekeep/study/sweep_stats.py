"""The statistics a sweep's report plots: runs that left the lane apart from the others.

A run whose peak lateral error exceeds the lane's half width, :data:`LANE_HALF_WIDTH`
(1.85 m of a 3.7 m lane: the vehicle's centre beyond the lane's edge), has *left the
lane*; its peak error (hundreds of metres for a car that drove off) says only that. Such
runs are counted as a share; the others are summarised by the median and the 95th
percentile of their peak error, so one controller's failures do not flatten the lines
of those that keep the lane. A run without a finite peak error counts as having left.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from lanekeep.study.sweep import FACTORS

#: Half the width of a 3.7 m lane, m: a peak |e_y| beyond it is a run that left the lane.
LANE_HALF_WIDTH = 1.85
#: Equal-width bins of a factor's range in the by-factor panels.
BINS = 6
#: How the report names the lane criterion (plot labels, tables).
LEFT_LANE_TEXT = f"left the lane (peak |e_y| > {LANE_HALF_WIDTH:g} m)"
#: Controllers in the report's order; others follow in order of appearance.
ORDER = ["preview", "preview_barrier", "pd", "pd_barrier"]


def controllers(df: pd.DataFrame) -> list[str]:
    """The controllers of ``df``: :data:`ORDER` first, then the others as they appear."""
    seen = list(dict.fromkeys(df["controller"]))
    return [c for c in ORDER if c in seen] + [c for c in seen if c not in ORDER]


def left_lane(df: pd.DataFrame) -> pd.Series:
    """Per run: its peak |e_y| is beyond :data:`LANE_HALF_WIDTH` (or not finite)."""
    peak = df["peak_e_y"].to_numpy(dtype=float)
    return pd.Series(~(np.abs(peak) <= LANE_HALF_WIDTH), index=df.index)


def varied_factors(df: pd.DataFrame) -> list[str]:
    """The factors of :data:`~lanekeep.study.sweep.FACTORS` that vary in ``df``."""
    return [f for f in FACTORS if f in df.columns and df[f].nunique() > 1]


def _stats(d: pd.DataFrame) -> dict:
    """Counts, shares and the in-lane peak |e_y| quantiles of the runs ``d``."""
    out = left_lane(d)
    kept = d.loc[~out, "peak_e_y"]
    n = len(d)
    return {"runs": n, "left_lane": int(out.sum()),
            "left_lane_pct": 100.0 * out.mean() if n else np.nan,
            "violated_pct": 100.0 * d["bound_violated"].mean() if n else np.nan,
            "in_lane": len(kept),
            "median": float(kept.median()) if len(kept) else np.nan,
            "p95": float(kept.quantile(0.95)) if len(kept) else np.nan}


def by_factor(df: pd.DataFrame) -> pd.DataFrame:
    """One row per (factor, bin, controller): the bin's middle and :func:`_stats`.

    Each varied factor's range in ``df`` is cut into :data:`BINS` equal bins (the last
    one closed). Columns: factor, bin, mid, controller, runs, left_lane, left_lane_pct,
    violated_pct, in_lane, median, p95.
    """
    ctrls = controllers(df)
    out = left_lane(df).to_numpy()
    peak = np.where(out, np.nan, df["peak_e_y"].to_numpy(dtype=float))
    frames = []
    for f in varied_factors(df):
        edges = np.linspace(df[f].min(), df[f].max(), BINS + 1)
        idx = np.clip(np.digitize(df[f].to_numpy(dtype=float), edges) - 1, 0, BINS - 1)
        g = pd.DataFrame({"controller": df["controller"].to_numpy(), "bin": idx,
                          "out": out, "violated": df["bound_violated"].to_numpy(dtype=float),
                          "peak": peak}).groupby(["controller", "bin"])
        full = pd.MultiIndex.from_product([ctrls, range(BINS)], names=["controller", "bin"])
        t = pd.DataFrame({"runs": g.size(), "left_lane": g["out"].sum(),
                          "violated_pct": 100.0 * g["violated"].mean(),
                          "in_lane": g["peak"].count(), "median": g["peak"].median(),
                          "p95": g["peak"].quantile(0.95)}).reindex(full)
        t[["runs", "left_lane", "in_lane"]] = t[["runs", "left_lane", "in_lane"]].fillna(0)
        t = t.astype({"runs": int, "left_lane": int, "in_lane": int}).reset_index()
        t["left_lane_pct"] = np.where(t["runs"] > 0, 100.0 * t["left_lane"]
                                      / t["runs"].clip(lower=1), np.nan)
        t.insert(0, "factor", f)
        t.insert(2, "mid", 0.5 * (edges[1:] + edges[:-1])[t["bin"].to_numpy()])
        frames.append(t)
    cols = ["factor", "bin", "mid", "controller", "runs", "left_lane", "left_lane_pct",
            "violated_pct", "in_lane", "median", "p95"]
    return pd.concat(frames, ignore_index=True)[cols] if frames else pd.DataFrame(columns=cols)


def by_controller(df: pd.DataFrame) -> pd.DataFrame:
    """One row per controller (index): :func:`_stats` of all its runs."""
    return pd.DataFrame({c: _stats(df[df["controller"] == c]) for c in controllers(df)}).T


def in_lane(df: pd.DataFrame, controller: str) -> pd.DataFrame:
    """The runs of ``controller`` that kept the lane."""
    d = df[df["controller"] == controller]
    return d[~left_lane(d)]


def bound_level(df: pd.DataFrame) -> pd.Series:
    r"""``1 - min_h_true``: the largest value of :math:`(e_y/e_{ym})^2 +
    (e_\varphi/e_{\varphi m})^2` over the run (above 1: the bound was violated); positive,
    so it reads on a log axis."""
    return 1.0 - df["min_h_true"].astype(float)


def worst_runs(df: pd.DataFrame, per_controller: int = 5) -> pd.DataFrame:
    """The ``per_controller`` runs of each controller with the largest peak |e_y|."""
    parts = [df[df["controller"] == c].nlargest(per_controller, "peak_e_y")
             for c in controllers(df)]
    return pd.concat(parts) if parts else df.iloc[:0]


def dodge(ctrls: list[str], c: str, width: float) -> float:
    """The x offset of controller ``c``'s markers in a panel ``width`` wide: shares that
    coincide (0 % for several controllers) are drawn side by side, not on top."""
    return (ctrls.index(c) - (len(ctrls) - 1) / 2) * 0.012 * (width or 1.0)


def peak_label(controller: str, in_lane: int) -> str:
    """A peak figure's legend entry: the controller, marked when none of its runs kept
    the lane (it has no line there; the share figure shows it)."""
    return controller if in_lane else f"{controller} (no run kept the lane)"


def needs_log(values) -> bool:
    """Whether positive ``values`` spread over more than a factor of 4 (a log axis then)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return bool(v.size) and float(v.max() / v.min()) > 4.0
