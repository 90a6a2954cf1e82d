"""The orchestrator's run loop (CoSimulation.run: FMI functions called through ctypes, the
record written into a preallocated table) against its step-by-step path
(CoSimulation.step: FMPy's wrappers, one record row at a time): the same FMI calls in the
same order, so the records must be equal bit for bit."""

from __future__ import annotations

import pandas as pd
import pytest

from lanekeep.system.cosim import CoSimulation

STOP = 4.0          # 100 communication steps: the curve starts at 2 s on the paper's road


@pytest.mark.parametrize("flavor, algorithm", [("native", "gauss-seidel"),
                                               ("native", "jacobi"),
                                               pytest.param("python", "gauss-seidel",
                                                            marks=pytest.mark.slow)])
def test_run_equals_step_by_step(flavor_fmus, flavor, algorithm):
    pair = flavor_fmus[flavor]
    params = {"model": 1, "noise_ey": 0.02, "noise_ephi": 0.002, "seed": 7}
    with CoSimulation(pair["controller"], pair["plant"], plant_parameters=params,
                      algorithm=algorithm) as sim:
        fast = sim.run(STOP)
    with CoSimulation(pair["controller"], pair["plant"], plant_parameters=params,
                      algorithm=algorithm) as sim:
        n = int(round(STOP / sim.dt))
        rows = [sim._advance(True, step_plant=k < n) for k in range(n + 1)]
        slow = sim._frame(rows)
    assert list(fast.columns) == list(slow.columns)
    assert len(fast) == n + 1
    pd.testing.assert_frame_equal(fast, slow, check_exact=True)
    assert fast["delta"].abs().max() > 0.0          # the run did steer
