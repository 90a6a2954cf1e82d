"""The paper's Section 5.B results, with the documented tuning (the issue's bands)."""

import numpy as np
import pytest

from lanekeep.study.paper import PAPER_TUNING, fig4_surfaces, fig6_runs, metrics


@pytest.fixture(scope="module")
def runs():
    return fig6_runs()


@pytest.fixture(scope="module")
def m(runs):
    return metrics(runs)


def test_preview_accuracy(m):
    assert m["preview.peak_e_y"] <= 0.18
    assert m["preview.steady_e_y"] <= 0.06
    assert m["preview.steer_onset_t"] < m["curve_entry_t"] - 0.5   # steers before the curve


def test_pd_baseline(m):
    assert 0.5 <= m["pd.peak_e_y"] <= 0.75


# The barrier drives h to its edge 0 and holds it there, where round-off of a few ulps
# of 1.0 (2.2e-16 each) decides the sign; -1e-12 (~4500 ulps) still means "h >= 0".
H_ROUNDOFF = 1e-12


def test_pd_with_barrier_holds_the_bound(runs, m):
    assert m["pd_barrier.peak_e_y"] <= 0.31
    assert m["pd_barrier.min_h"] >= -H_ROUNDOFF
    df = runs["pd_barrier"]
    assert df["barrier_active"].any()
    # the bound it holds is the ellipse of Eq. (25)
    h = 1 - (df["true_e_y"] / PAPER_TUNING.e_ym) ** 2 - (df["true_e_phi"] / PAPER_TUNING.e_phim) ** 2
    assert h.min() >= -H_ROUNDOFF


def test_preview_barrier_is_silent(runs, m):
    assert m["preview_barrier.barrier_steps"] == 0
    np.testing.assert_array_equal(runs["preview_barrier"]["delta"], runs["preview"]["delta"])


def test_fig4_shapes():
    s = fig4_surfaces(n=21)
    E, F = np.meshgrid(s["e_y"], s["e_phi"])
    A = np.column_stack([E.ravel(), F.ravel(), np.ones(E.size)])
    coef, *_ = np.linalg.lstsq(A, s["delta_star"].ravel(), rcond=None)
    assert np.abs(A @ coef - s["delta_star"].ravel()).max() < 1e-12     # delta* linear
    changed = s["delta"] != s["delta_star"]
    assert 0.05 < changed.mean() < 0.95                                  # the barrier binds
    # where it binds, the result is the bound (Eq. 35)
    np.testing.assert_array_equal(s["delta"][changed], s["delta_bar"][changed])
