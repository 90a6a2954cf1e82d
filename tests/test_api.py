"""The public API: every name of ``lanekeep.__all__`` resolves, from the module it names."""

import subprocess
import sys

import lanekeep


def test_every_public_name_resolves():
    for name in lanekeep.__all__:
        assert getattr(lanekeep, name) is not None, name
    assert lanekeep.LaneKeepingController.__module__ == "lanekeep.control.controller"
    assert lanekeep.simulate_system.__module__ == "lanekeep.system.cosim"


def test_unknown_name_is_an_attribute_error():
    try:
        lanekeep.no_such_name
    except AttributeError as exc:
        assert "no_such_name" in str(exc)
    else:
        raise AssertionError("no AttributeError")


def test_import_is_light():
    """``import lanekeep`` loads no layer, and the control layer pulls in no pandas/fmpy."""
    code = ("import sys, lanekeep; assert 'lanekeep.control' not in sys.modules; "
            "from lanekeep import LaneKeepingController; "
            "bad = [m for m in ('pandas', 'fmpy', 'pythonfmu', 'matplotlib', 'dask') "
            "if m in sys.modules]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_readme_example_runs():
    import numpy as np

    from lanekeep import Scenario, VehicleParams, design_preview, simulate
    g = design_preview(VehicleParams(), vx=20.0, Q=np.diag([1, 0, 1, 0]), R=1000.0, N=50)
    x, c = np.array([0.1, 0.0, 0.01, 0.0]), np.full(51, 1 / 200)
    delta = -g.Kb @ x + g.Kf @ c                                      # Eq. (20)
    assert np.isfinite(delta)
    df = simulate(Scenario(stop_time=1.0))
    assert len(df) == 26
