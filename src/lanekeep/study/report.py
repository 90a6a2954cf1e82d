"""``lanekeep report``: plots, a markdown table and an HTML report from a sweep's rows."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from lanekeep.study import sweep_stats as S
from lanekeep.study.sweep import FACTORS


def summary(df: pd.DataFrame) -> pd.DataFrame:
    """One row per controller: runs, the share that left the lane, the errors of those
    that kept it, violations, barrier activity (see :mod:`lanekeep.study.sweep_stats`)."""
    g = df.groupby("controller")
    kept = df[~S.left_lane(df)].groupby("controller")
    out = pd.DataFrame({
        "runs": g.size(),
        f"{S.LEFT_LANE_TEXT} [%]": 100.0 * S.left_lane(df).groupby(df["controller"]).mean(),
        "in lane: peak e_y median [m]": kept["peak_e_y"].median(),
        "in lane: peak e_y p95 [m]": kept["peak_e_y"].quantile(0.95),
        "in lane: RMS e_y median [m]": kept["rms_e_y"].median(),
        "in lane: min h (truth)": kept["min_h_true"].min(),
        "bound violated [%]": 100.0 * g["bound_violated"].mean(),
        "barrier active mean [s]": g["barrier_time"].mean(),
        "peak steer rate p95 [rad/s]": g["peak_steer_rate"].quantile(0.95),
        "peak lateral jerk p95 [m/s3]": g["peak_lateral_jerk"].quantile(0.95),
    })
    return out.loc[S.controllers(df)]


def markdown(table: pd.DataFrame) -> str:
    cols = ["controller"] + [c.replace("|", "\\|") for c in table.columns]
    lines = ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    for name, row in table.iterrows():
        cells = [str(name)] + [f"{v:.0f}" if c == "runs" else
                               "-" if pd.isna(v) else f"{v:.3g}" for c, v in row.items()]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: the columns :func:`summary`, the figures and :func:`report` read, and what each holds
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
    """Write the figures, report.md and report.html for the sweep in ``results`` (a
    dataset folder or one Parquet file). Nothing is written before the whole report is
    computed, so a refused input leaves no file behind."""
    from lanekeep.study.html_report import sweep_page
    from lanekeep.study.report_plots import pngs

    df = read_results(results)
    out = Path(out)
    files = pngs(df)
    table = summary(df)
    scen = ", ".join(sorted(set(df["scenario"])))
    varied = [f for f in FACTORS if f in df.columns]
    intro = (f"{len(df)} runs ({df['sample'].nunique()} samples x "
             f"{df['controller'].nunique()} controllers) from {Path(results).name}; factors "
             f"varied: {', '.join(varied) or 'none'}. The bound is the ellipse of Eq. (25) "
             "with e_ym = 0.3 m, e_phim = 15 deg, judged on the true errors. A run whose "
             f"peak |e_y| exceeds {S.LANE_HALF_WIDTH:g} m (half of a 3.7 m lane) has left "
             "the lane; the peak errors shown are those of the runs that kept it.")
    title = f"Robustness sweep: {scen}"
    text = [f"# {title}", "", intro.replace(f"from {Path(results).name};",
                                            f"from `{Path(results).name}`;"), "",
            markdown(table), "", *[f"![{Path(n).stem}]({n})" for n in files], "",
            "The same, interactive (filter by controller, every run with its factors, the "
            "worst runs and the command that replays each): [report.html](report.html).", ""]
    page = sweep_page(df, title, intro, table, str(results))
    # everything is computed: only now is anything written
    out.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (out / name).write_bytes(data)
    (out / "report.html").write_text(page, encoding="utf-8")
    path = out / "report.md"
    path.write_text("\n".join(text))
    return path
