"""The design report: python-control's figures against independent evaluations."""

import numpy as np
import pytest

from lanekeep import cli
from lanekeep.control.controller import Setup, Tuning
from lanekeep.control.vehicle import discrete_error_model
from lanekeep.study.design import design_point


@pytest.mark.parametrize("vx", [5.0, 20.0, 40.0])
def test_design_point_against_direct_evaluation(vx):
    setup, tuning = Setup(), Tuning()
    p = design_point(setup, tuning, vx)
    # dlqr and lanekeep's K_b solve the same DARE: equal to round-off (1e-12 absolute on
    # gains of order 0.01-0.4)
    assert p.dlqr_difference < 1e-12
    A, B, _ = discrete_error_model(setup.vehicle, vx, setup.dt)
    Kb = np.array(p.Kb)
    eig = np.linalg.eigvals(A - np.outer(B, Kb))
    assert p.slowest_pole_abs == pytest.approx(np.abs(eig).max(), rel=1e-9)
    assert p.slowest_pole_abs < 1.0                       # the LQR loop is stable
    # the stability margin is min |1 + L| on the unit circle: brute force on a dense grid
    # (4,000 points up to Nyquist; the grid minimum can only be >= the true minimum, and
    # python-control refines its minimum, so it may be at most the grid's, and close to it)
    z = np.exp(1j * np.linspace(1e-4, np.pi, 4000))
    L = np.array([Kb @ np.linalg.solve(zi * np.eye(4) - A, B) for zi in z])
    grid_min = np.abs(1.0 + L).min()
    assert p.stability_margin <= grid_min + 1e-9
    assert p.stability_margin == pytest.approx(grid_min, rel=2e-3)
    assert 40.0 < p.phase_margin_deg < 90.0              # LQR: at least 60 deg in continuous
    assert 0.0 < p.min_damping < 1.0


def test_design_command_writes_the_report(tmp_path, capsys):
    assert cli.main(["design", "--speeds", "10,20", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "design.md").read_text()
    assert "| 10 |" in text and "| 20 |" in text
    assert (tmp_path / "design.png").stat().st_size > 1000


def test_design_command_refuses_a_bad_tuning(capsys):
    assert cli.main(["design", "--R", "-1"]) == 2
    assert "R must lie in" in capsys.readouterr().err


@pytest.mark.parametrize("vx", [10.0, 40.0])
def test_gain_margins_are_what_the_note_says(vx):
    """The gain-increase margin is where a pole leaves the unit circle; below the
    gain-reduction margin the loop is still stable (the note says so)."""
    setup, tuning = Setup(), Tuning()
    p = design_point(setup, tuning, vx)
    A, B, _ = discrete_error_model(setup.vehicle, vx, setup.dt)
    Kb = np.array(p.Kb)

    def radius(k):
        return np.abs(np.linalg.eigvals(A - k * np.outer(B, Kb))).max()

    assert 1.0 < p.gain_increase_margin < 100.0
    assert radius(p.gain_increase_margin * (1 - 1e-6)) < 1.0 <= radius(
        p.gain_increase_margin * (1 + 1e-6))
    assert 0.0 < p.gain_margin < 1e-3 and radius(p.gain_margin / 10) < 1.0


def test_design_printout_names_the_margins(capsys):
    assert cli.main(["design", "--speeds", "20"]) == 0
    out = capsys.readouterr().out
    assert "gain-reduction margin | gain-increase margin" in out
    assert "Gain-reduction margin (python-control's gain margin): the factor below 1" in out
    assert "| gain margin |" not in out


def test_design_figure_labels_both_panels():
    import matplotlib.pyplot as plt

    from lanekeep.study.design import design_report, figure

    fig = figure(design_report(speeds=[10.0, 20.0]))
    try:
        for ax in fig.axes:
            assert ax.get_xlabel() and ax.get_ylabel(), ax.get_title()
        assert fig.axes[0].get_xlabel() == "Re z" and fig.axes[0].get_ylabel() == "Im z"
    finally:
        plt.close(fig)
