"""``lanekeep report``'s figures: every controller readable on every panel.

The values are read back from the plotted matplotlib lines (each tagged with a gid
``"<controller>:<statistic>"``) and compared with statistics computed here, independently,
from the input rows; then each line is checked to be readable on its axis: one
hundredth of the axis' height must stand for at most 10 % of the line's values (a
0.18 m line on a 0-600 m axis, as the old mean plots drew it, has 6 m per hundredth).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lanekeep.study import report_plots
from lanekeep.study.report import read_results

ROOT = Path(__file__).resolve().parents[1]
#: a committed campaign: 250 samples x the four paper controllers, PD + barrier leaving the road
CAMPAIGN = ROOT / "docs" / "campaign" / "paper_runs"
HALF_LANE = 1.85


@pytest.fixture(scope="module")
def rows() -> pd.DataFrame:
    return read_results(CAMPAIGN)


@pytest.fixture(scope="module")
def figures(rows):
    figs = report_plots.figures(rows)
    yield figs
    import matplotlib.pyplot as plt
    for f in figs.values():
        plt.close(f)


def _expected_by_bin(rows: pd.DataFrame, factor: str, ctrl: str, stat: str) -> np.ndarray:
    edges = np.linspace(rows[factor].min(), rows[factor].max(), 7)
    out = []
    for b in range(6):
        last = b == 5
        inside = (rows[factor] >= edges[b]) & ((rows[factor] <= edges[b + 1]) if last
                                                else (rows[factor] < edges[b + 1]))
        d = rows[inside & (rows["controller"] == ctrl)]
        kept = d.loc[d["peak_e_y"].abs() <= HALF_LANE, "peak_e_y"]
        if stat == "left_lane_pct":
            out.append(100.0 * (len(d) - len(kept)) / len(d))
        elif stat == "violated_pct":
            out.append(100.0 * d["bound_violated"].mean())
        else:
            out.append(kept.median() if stat == "median" else kept.quantile(0.95)
                       if len(kept) else np.nan)
    return np.array(out, dtype=float)


def test_the_campaign_has_a_controller_that_leaves_the_road(rows):
    """The case of the check: PD + barrier's peaks reach hundreds of metres."""
    assert rows.loc[rows["controller"] == "pd_barrier", "peak_e_y"].max() > 100.0
    assert rows.loc[rows["controller"] == "preview", "peak_e_y"].max() < 1.0


@pytest.mark.parametrize("stat", ["median", "p95"])
def test_peak_by_factor_is_readable_for_every_controller(rows, figures, stat):
    tagged = report_plots.tagged_lines(figures["peak_e_y_by_factor.png"])
    factors = [a.get_xlabel().split(" [")[0] for a in figures["peak_e_y_by_factor.png"].axes
               if a.get_xlabel()]
    assert len(factors) == 8
    for ctrl in ("preview", "preview_barrier", "pd", "pd_barrier"):
        panels = tagged[(ctrl, stat)]
        assert len(panels) == len(factors)
        for (ax, line), factor in zip(panels, factors):
            y = np.asarray(line.get_ydata(), dtype=float)
            np.testing.assert_allclose(y, _expected_by_bin(rows, factor, ctrl, stat),
                                       rtol=1e-12, equal_nan=True)
            assert np.isfinite(y).sum() >= 3, (ctrl, factor)
            share = report_plots.hundredth_share(ax, y)
            assert share <= 0.10, (ctrl, factor, stat, ax.get_ylim(), share)


@pytest.mark.parametrize("name, stat", [("left_lane_by_factor.png", "left_lane_pct"),
                                        ("violation_by_factor.png", "violated_pct")])
def test_shares_by_factor_are_the_rows_shares(rows, figures, name, stat):
    fig = figures[name]
    factors = [a.get_xlabel().split(" [")[0] for a in fig.axes if a.get_xlabel()]
    tagged = report_plots.tagged_lines(fig)
    for ctrl in ("preview", "preview_barrier", "pd", "pd_barrier"):
        for (ax, line), factor in zip(tagged[(ctrl, stat)], factors):
            np.testing.assert_allclose(line.get_ydata(),
                                       _expected_by_bin(rows, factor, ctrl, stat), atol=1e-9)
            assert ax.get_ylim()[1] - ax.get_ylim()[0] <= 110.0     # a share, 0-100 %


def test_distributions_are_readable_for_every_controller(rows, figures):
    fig = figures["distributions.png"]
    tagged = report_plots.tagged_lines(fig)
    bars = {p.get_gid(): p.get_height() for p in fig.axes[0].patches}
    for ctrl in ("preview", "preview_barrier", "pd", "pd_barrier"):
        d = rows[rows["controller"] == ctrl]
        kept = d[d["peak_e_y"].abs() <= HALF_LANE]
        assert bars[f"{ctrl}:left"] == pytest.approx(100.0 * (1 - len(kept) / len(d)))
        for stat, values in (("peak", kept["peak_e_y"]), ("level", 1.0 - kept["min_h_true"])):
            [(ax, line)] = tagged[(ctrl, stat)]
            assert np.asarray(line.get_ydata())[0] == pytest.approx(values.median())
            assert report_plots.hundredth_share(ax, values.quantile([0.05, 0.5]).to_numpy()) <= 0.10
