"""The report of a sweep, measured: how readable each controller's lines are, how large
report.html is and how long headless Chromium takes to show it.

    python bench/report_check.py RESULTS [RESULTS ...] [--out DIR] [--loads 3]

For each sweep (a dataset folder or a Parquet file) it writes ``lanekeep report`` into
``DIR/<name>`` and prints, per controller, the worst readability over every panel of the
peak |e_y| figures (:func:`lanekeep.study.report_plots.hundredth_share`: the relative
change of the line's values that one hundredth of the panel's height stands for; 0.10 or
less is readable) and the part of a panel's height its median line spans (median over
the factors' panels), then report.html's size, the time its figures took to render in the
page (``data-rendered-ms``, from the page's start) and the wall time of a whole
``chromium --headless --dump-dom`` (start and exit included), median of ``--loads`` runs.
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import matplotlib.pyplot as plt  # noqa: E402

from lanekeep.study import report_plots  # noqa: E402
from lanekeep.study import sweep_stats as S  # noqa: E402
from lanekeep.study.browser_check import console_lines, open_page  # noqa: E402
from lanekeep.study.report import read_results, report  # noqa: E402

PANELS = {"peak_e_y_by_factor.png": ("median", "p95"), "distributions.png": ("peak", "level")}


def _height_fraction(ax, y) -> float:
    """The height the values ``y`` span on ``ax``, as a fraction of the panel's height."""
    import numpy as np

    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    pts = ax.transAxes.inverted().transform(ax.transData.transform(
        np.column_stack([np.zeros(y.size), y])))
    return float(np.ptp(pts[:, 1])) if y.size else float("nan")


def readability(df) -> dict[str, tuple[float, float]]:
    """Per controller: the worst :func:`hundredth_share` over the peak figures' panels,
    and the median over the by-factor panels of the height its median line spans."""
    import numpy as np

    figs = report_plots.figures(df)
    worst: dict[str, list] = {}
    try:
        for name, stats in PANELS.items():
            for (ctrl, stat), lines in report_plots.tagged_lines(figs[name]).items():
                if stat in stats:
                    w = worst.setdefault(ctrl, [0.0, []])
                    for ax, line in lines:
                        w[0] = max(w[0], report_plots.hundredth_share(ax, line.get_ydata()))
                        if stat == "median":
                            w[1].append(_height_fraction(ax, line.get_ydata()))
    finally:
        for f in figs.values():
            plt.close(f)
    return {c: (a, float(np.median(b))) for c, (a, b) in worst.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", nargs="+")
    ap.add_argument("--out", default="out/report_check")
    ap.add_argument("--loads", type=int, default=3)
    args = ap.parse_args()
    print("| sweep | runs | controller | left the lane | worst readability (<= 0.10) | "
          "median line's span (fraction of the panel) |")
    print("| --- | --- | --- | --- | --- | --- |")
    pages = []
    for res in args.results:
        df = read_results(Path(res))
        per = S.by_controller(df)
        for ctrl, (share, span) in readability(df).items():
            print(f"| {Path(res).name} | {len(df)} | {ctrl} | {int(per.loc[ctrl, 'left_lane'])} "
                  f"of {int(per.loc[ctrl, 'runs'])} | {share:.3f} | {span:.2f} |")
        out = Path(args.out) / Path(res).name.replace(".parquet", "")
        report(Path(res), out)
        pages.append((Path(res).name, len(df), out / "report.html"))
    print()
    print("| sweep | runs | report.html [MB] | figures rendered [ms] | chromium --dump-dom [s] "
          "| console lines |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, n, page in pages:
        rendered, walls, console = [], [], 0
        for _ in range(args.loads):
            dom, log, took = open_page(page.resolve().as_uri(), "--dump-dom")
            m = re.search(r'data-rendered-ms="(\d+)"', dom)
            rendered.append(int(m.group(1)) if m else float("nan"))
            walls.append(took)
            console += len(console_lines(log))
        print(f"| {name} | {n} | {page.stat().st_size / 1e6:.2f} | "
              f"{statistics.median(rendered):.0f} | {statistics.median(walls):.1f} | {console} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
