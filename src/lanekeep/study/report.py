"""``lanekeep report``: plots and a markdown table from a sweep's Parquet file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from lanekeep.study.sweep import FACTORS

ORDER = ["preview", "preview_barrier", "pd", "pd_barrier"]


def summary(df: pd.DataFrame) -> pd.DataFrame:
    """One row per controller: runs, errors, violations, barrier activity."""
    g = df.groupby("controller")
    out = pd.DataFrame({
        "runs": g.size(),
        "peak e_y mean [m]": g["peak_e_y"].mean(),
        "peak e_y p95 [m]": g["peak_e_y"].quantile(0.95),
        "peak e_y max [m]": g["peak_e_y"].max(),
        "RMS e_y mean [m]": g["rms_e_y"].mean(),
        "bound violated [%]": 100.0 * g["bound_violated"].mean(),
        "min h (truth)": g["min_h_true"].min(),
        "barrier active mean [s]": g["barrier_time"].mean(),
        "peak steer rate p95 [rad/s]": g["peak_steer_rate"].quantile(0.95),
        "peak lateral jerk p95 [m/s3]": g["peak_lateral_jerk"].quantile(0.95),
    })
    order = [c for c in ORDER if c in out.index] + [c for c in out.index if c not in ORDER]
    return out.loc[order]


def markdown(table: pd.DataFrame) -> str:
    cols = ["controller"] + list(table.columns)
    lines = ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    for name, row in table.iterrows():
        cells = [name] + [f"{v:.0f}" if c == "runs" else f"{v:.3g}" for c, v in row.items()]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _png(fig) -> bytes:
    """``fig`` as PNG bytes; the figure is closed."""
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def plots(df: pd.DataFrame) -> dict[str, bytes]:
    """The report's figures as PNG bytes, by file name (nothing is written here)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files: dict[str, bytes] = {}
    factors = [f for f in FACTORS if f in df.columns and df[f].nunique() > 1]
    ctrls = [c for c in ORDER if c in set(df["controller"])]
    for what, col, agg in (("violation", "bound_violated", "mean"),
                           ("peak_e_y", "peak_e_y", "mean")):
        n = max(len(factors), 1)
        fig, axes = plt.subplots((n + 3) // 4, min(n, 4), figsize=(4.2 * min(n, 4),
                                                                    3.4 * ((n + 3) // 4)),
                                 squeeze=False)
        for ax, f in zip(axes.flat, factors):
            bins = np.linspace(df[f].min(), df[f].max(), 7)
            mid = 0.5 * (bins[1:] + bins[:-1])
            for c in ctrls:
                d = df[df["controller"] == c]
                idx = np.clip(np.digitize(d[f], bins) - 1, 0, len(mid) - 1)
                vals = d.groupby(idx)[col].agg(agg).reindex(range(len(mid)))
                ax.plot(mid, vals.to_numpy() * (100 if what == "violation" else 1), "o-",
                        label=c)
            ax.set_xlabel(f"{f} [{FACTORS[f].unit}]")
            ax.set_ylabel("bound violated [%]" if what == "violation" else "mean peak |e_y| [m]")
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(factors):]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=8)
        fig.suptitle(f"{'violation rate' if what == 'violation' else 'peak e_y'} against each "
                     f"factor ({len(df)} runs)")
        fig.tight_layout()
        files[f"{what}_by_factor.png"] = _png(fig)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, col, lab in ((axes[0], "peak_e_y", "peak |e_y| [m]"),
                         (axes[1], "min_h_true", "min h (true errors)")):
        ax.boxplot([df[df["controller"] == c][col] for c in ctrls], tick_labels=ctrls)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.tick_params(axis="x", rotation=20)
    axes[0].axhline(0.3, color="r", ls=":", lw=1)
    axes[1].axhline(0.0, color="r", ls=":", lw=1)
    fig.suptitle("distributions per controller")
    fig.tight_layout()
    files["distributions.png"] = _png(fig)
    return files


#: the columns :func:`summary`, :func:`plots` and :func:`report` read, and what each holds
REQUIRED_COLUMNS = {"controller": "text", "scenario": "text", "sample": "integer",
                    "peak_e_y": "number", "rms_e_y": "number", "bound_violated": "flag",
                    "min_h_true": "number", "barrier_time": "number",
                    "peak_steer_rate": "number", "peak_lateral_jerk": "number"}
#: columns read when present: the run's identity (the replay command) and the factors
OPTIONAL_COLUMNS = {"run_id": "integer", "seed": "integer", "compensate_latency": "flag",
                    **{f: "number" for f in FACTORS}}
_KIND_WORDS = {"text": "text", "integer": "integers", "number": "numbers",
               "flag": "true/false flags"}


def _holds(col: pd.Series, kind: str) -> bool:
    """Whether ``col`` holds values of ``kind`` (see :data:`REQUIRED_COLUMNS`)."""
    from pandas.api import types as t

    if kind == "flag":
        return bool(t.is_bool_dtype(col))
    if kind in ("integer", "number"):
        ok = t.is_integer_dtype(col) if kind == "integer" else t.is_numeric_dtype(col)
        return bool(ok) and not t.is_bool_dtype(col)
    return bool(t.is_string_dtype(col)) and bool(col.map(lambda v: isinstance(v, str)).all())


def check_columns(df: pd.DataFrame, name: str) -> None:
    """FileFormatError naming the file ``name`` and the first column that is missing or
    holds values of the wrong kind (strings where numbers belong, numbers for names)."""
    from lanekeep.errors import FileFormatError

    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise FileFormatError(f"{name}: not a sweep's results, columns missing: "
                              f"{', '.join(missing)}")
    kinds = {**{c: k for c, k in OPTIONAL_COLUMNS.items() if c in df.columns},
             **REQUIRED_COLUMNS}
    for col, kind in kinds.items():
        if not _holds(df[col], kind):
            raise FileFormatError(f"{name}: column '{col}' holds {df[col].dtype} values, "
                                  f"expected {_KIND_WORDS[kind]}")


def read_results(results: Path) -> pd.DataFrame:
    """A sweep's rows (a dataset folder of :mod:`lanekeep.study.sweep_store`, or one Parquet
    file), or FileFormatError naming the file and what is wrong (not Parquet, columns
    missing or of the wrong kind, no rows): refused before anything is written."""
    from lanekeep.errors import FileFormatError
    from lanekeep.study.sweep_store import read_rows

    results = Path(results)
    if not results.is_file() and not results.is_dir():
        raise FileFormatError(f"{results}: no such file or dataset folder")
    try:
        df = read_rows(results)
    except Exception as exc:     # noqa: BLE001 - pyarrow's ArrowInvalid, OSError, ...
        raise FileFormatError(f"{results.name}: not a readable Parquet file "
                              f"({type(exc).__name__})") from None
    check_columns(df, results.name)
    if len(df) == 0:
        raise FileFormatError(f"{results.name}: no rows (an empty sweep)")
    return df


def report(results: Path, out: Path) -> Path:
    """Write plots and report.md for the sweep in ``results`` (a dataset folder or one
    Parquet file). Nothing is written before the whole report is computed, so a refused
    input leaves no file behind."""
    df = read_results(results)
    out = Path(out)
    files = plots(df)
    table = summary(df)
    scen = ", ".join(sorted(set(df["scenario"])))
    varied = [f for f in FACTORS if f in df.columns]
    text = [f"# Robustness sweep: {scen}", "",
            f"{len(df)} runs ({df['sample'].nunique()} samples x "
            f"{df['controller'].nunique()} controllers) from `{Path(results).name}`; factors "
            f"varied: {', '.join(varied) or 'none'}. The bound is the ellipse of Eq. (25) with "
            "e_ym = 0.3 m, e_phim = 15 deg, judged on the true errors.", "",
            markdown(table), "", *[f"![{Path(n).stem}]({n})" for n in files], ""]
    # everything is computed: only now is anything written
    out.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (out / name).write_bytes(data)
    path = out / "report.md"
    path.write_text("\n".join(text))
    return path
