"""The native pair gives the library's numbers: the six SSP controller cases, the three
scenarios with camera noise, and the same sweep draws, through the orchestrator.

Tolerance: 1e-9 absolute on every output (issue 11). The native cores mirror the library's
algorithms (counter-based normals, the fixed-step integrator, the DARE polished by Newton)
with the same IEEE operations where they can; what is left is the rounding of a different
order of operations in the matrix exponential and the DARE, 1e-13..1e-11 per step, well
inside 1e-9 (test_native_glue measures it at 8.5e-14 on step outputs).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from lanekeep.study import cases
from lanekeep.study.paper import paper_scenario
from lanekeep.study.scenarios import SCENARIOS
from lanekeep.system.cosim import FMUInstance, simulate_system
from lanekeep.world.camera import CameraParams

ATOL = 1e-9
NOISE = {"noise_ey": 0.02, "noise_ephi": 0.002, "noise_c": 5e-5, "dropout": 0.15,
         "latency": 0.08, "seed": 11}


def _library(scenario, case: str):
    return cases.case_scenario(scenario, case)


def _worst(fmu: pd.DataFrame, lib: pd.DataFrame) -> tuple[float, str]:
    lib = lib.copy()
    lib["delta_bar"] = lib["delta_bar"].clip(-10.0, 10.0)   # the FMU reports within +-10
    assert len(fmu) == len(lib)
    diffs = {c: float(np.abs(fmu[c].to_numpy(float) - lib[c].to_numpy(float)).max())
             for c in fmu.columns}
    name = max(diffs, key=diffs.get)
    return diffs[name], name


CAMERA_KEYS = ("noise_ey", "noise_ephi", "noise_c", "dropout", "latency", "seed")


def pair_and_library_scenario(pair, spec, stop: float, controller_parameters: dict,
                              plant: dict):
    """The FMU ``pair`` run ``stop`` s on the scenario ``spec`` with ``plant`` over its plant
    parameters, and the library's scenario of the same road, camera and side force."""
    fmu = simulate_system(pair["controller"], pair["plant"], stop,
                          controller_parameters=controller_parameters,
                          plant_parameters={**spec.plant_parameters(), **plant})
    cam = CameraParams(outages=spec.outages, **{k: v for k, v in plant.items()
                                                if k in CAMERA_KEYS})
    return fmu, spec.library_scenario(stop_time=stop, camera=cam,
                                      lateral_force=plant.get("lateral_force", 0.0))


#: The cases the fast suite runs here (every other one is in the slow suite).
FAST_CASES = ("preview", "pd_barrier", "preview_barrier", "preview_robust", "tracking",
              "pd_measurement")


@pytest.mark.parametrize("case", [c if c in FAST_CASES else pytest.param(c, marks=pytest.mark.slow)
                                  for c in cases.CONTROLLER_SETS])
def test_ssp_cases_native_equal_library(flavor_fmus, case):
    pair = flavor_fmus["native"]
    fmu = simulate_system(pair["controller"], pair["plant"], 20.0,
                          controller_parameters=cases.CONTROLLER_SETS[case],
                          plant_parameters=cases.PLANT_SETS["paper_road"])
    from lanekeep.sim.loop import simulate
    lib = simulate(_library(paper_scenario(20.0), case))
    worst, name = _worst(fmu, lib[fmu.columns])
    assert worst <= ATOL, (name, worst)
    # it drove the curve: the steady steering of R = 200 m is (lf + lr)/R = 0.014 rad
    assert fmu["delta"].abs().max() > 0.01


@pytest.mark.parametrize("name", [n if n == "paper" else pytest.param(n, marks=pytest.mark.slow)
                                  for n in SCENARIOS])
def test_noisy_scenarios_native_equal_library(flavor_fmus, name):
    """Camera noise, dropout and 80 ms latency on the paper's road (model 0) and the two
    tabulated roads (model 1, with outages), 30 s each: the counter-based generator gives
    the same draws in C."""
    from lanekeep.sim.loop import simulate
    spec = SCENARIOS[name]
    pair = flavor_fmus["native"]
    stop = min(30.0, spec.duration())
    fmu = simulate_system(pair["controller"], pair["plant"], stop,
                          controller_parameters={**cases.CONTROLLER_SETS["preview_barrier"],
                                                 "sensor_latency": NOISE["latency"]},
                          plant_parameters={**spec.plant_parameters(), **NOISE})
    cam = CameraParams(outages=spec.outages, **NOISE)
    sc = _library(spec.library_scenario(stop_time=stop, camera=cam), "preview_barrier")
    lib = simulate(replace(sc, setup=replace(sc.setup, sensor_latency=NOISE["latency"])))
    worst, col = _worst(fmu, lib[fmu.columns])
    assert worst <= ATOL, (col, worst)
    assert fmu["status"].isin([1, 2]).any() or name == "paper"   # degraded modes were hit


def _all_outputs(path) -> list[str]:
    f = FMUInstance(path, "names")
    try:
        return [v.name for v in f.md.modelVariables if v.causality == "output"]
    finally:
        f.close()


def test_every_output_equal_on_both_flavors(flavor_fmus):
    """Every output of both FMUs (markers, preview, ground truth, estimator, barrier) on the
    noisy open road: the native pair against the pythonfmu pair, which is the library."""
    nat, py = flavor_fmus["native"], flavor_fmus["python"]
    names = list(dict.fromkeys(_all_outputs(nat["controller"]) + _all_outputs(nat["plant"])))
    spec = SCENARIOS["open_road"]
    kw = dict(controller_parameters=cases.CONTROLLER_SETS["preview_barrier"],
              plant_parameters={**spec.plant_parameters(), **NOISE}, record=names)
    a = simulate_system(nat["controller"], nat["plant"], 16.0, **kw)
    b = simulate_system(py["controller"], py["plant"], 16.0, **kw)
    assert list(a.columns) == list(b.columns) and len(names) > 40
    worst = max(float(np.abs(a[c].to_numpy(float) - b[c].to_numpy(float)).max())
                for c in a.columns)
    assert worst <= ATOL, worst


_ROWS: dict = {}


def _sweep_rows(pair, specs):
    """The rows of ``specs`` on ``pair`` (computed once per session)."""
    key = (str(pair["controller"]), len(specs))
    if key not in _ROWS:
        _ROWS[key] = _run_rows(pair, specs)
    return _ROWS[key].copy()


def _run_rows(pair, specs):
    from lanekeep.study.sweep import _SIMS, run_one
    rows = [run_one(s, str(pair["controller"]), str(pair["plant"])) for s in specs]
    _SIMS.close()
    return pd.DataFrame(rows).drop(columns=["worker_pid"])


DISCRETE = ["run_id", "sample", "scenario", "controller", "seed", "bound_violated",
            "completed", "steps", "barrier_time", "lane_lost_time"]


def _compare_sweeps(flavor_fmus, samples: int):
    """Same draws, both flavors: every identity and discrete column equal, every metric
    equal to 1e-9 except in the runs whose closed loop amplifies rounding (below)."""
    from lanekeep.study.sweep import plan
    specs = plan("paper", samples, "all", seed=7)
    nat, py = (_sweep_rows(flavor_fmus[f], specs) for f in ("native", "python"))
    assert list(nat.columns) == list(py.columns)
    for c in DISCRETE + list(dict(specs[0].factors)):
        assert nat[c].tolist() == py[c].tolist(), c
    metrics = [c for c in nat.columns if c not in DISCRETE and nat[c].dtype.kind == "f"
               and c not in dict(specs[0].factors)]
    diff = np.abs(nat[metrics].to_numpy() - py[metrics].to_numpy())
    # the noisy runs that hold the barrier or the rate limit at its edge (and lose the lane)
    # are not continuous in their inputs: a 1e-12 difference of the gains flips a branch
    # some seconds in, and the traces part (test_sweep_divergence_starts_at_rounding shows
    # it starts at rounding). Their metrics still agree to 1e-3 relative (measured: 6e-4
    # at worst, rms_e_phi of a PD + barrier run that leaves the lane); the others to 1e-9.
    np.testing.assert_array_less(diff, 1e-3 * np.maximum(np.abs(py[metrics].to_numpy()), 1.0))
    exact = (diff <= ATOL).all(axis=1)
    rel = float((diff / np.maximum(np.abs(py[metrics].to_numpy()), 1e-300)).max())
    print(f"{samples} draws, {len(specs)} runs: {int(exact.sum())} equal to 1e-9 in every "
          f"metric; worst relative {rel:.2g}")
    assert exact.mean() >= 0.5
    assert nat["completed"].all()
    return nat, py, specs, diff


@pytest.mark.slow
def test_sweep_draws_same_rows_on_both_flavors(flavor_fmus):
    """6 draws of every factor x 4 controllers = 24 runs, through study.sweep.run_one."""
    _compare_sweeps(flavor_fmus, 6)


@pytest.mark.slow
def test_sweep_divergence_starts_at_rounding(flavor_fmus):
    """The sweep run whose metrics differ most: the two flavors' traces agree to rounding
    (1e-12) and then part gradually, never by a jump (a modelling difference would show as
    a first difference far above rounding)."""
    from lanekeep.study.sweep import duration, plan, plant_parameters
    specs = plan("paper", 6, "all", seed=7)
    nat, py = (_sweep_rows(flavor_fmus[f], specs) for f in ("native", "python"))
    worst = int(np.abs(nat["rms_e_y"] - py["rms_e_y"]).idxmax())
    s = specs[worst]
    kw = dict(controller_parameters={**cases.CONTROLLER_SETS[s.controller],
                                     "sensor_latency": 0.0},
              plant_parameters=plant_parameters(s))
    a, b = (simulate_system(flavor_fmus[f]["controller"], flavor_fmus[f]["plant"],
                            duration(s), **kw) for f in ("native", "python"))
    d = np.max([np.abs(a[c].to_numpy(float) - b[c].to_numpy(float)) for c in a.columns], axis=0)
    k = int(np.argmax(d > 1e-12))
    assert d[k] > 1e-12                      # they do part in this run
    # the first difference is a few ulp of the outputs' size (a_y ~ 5 m/s2: ulp 1e-15):
    # 1e-10 is 100x the largest seen at that step (1.4e-12), far below a modelling error
    assert d[k] <= 1e-10, (k, d[k])
    assert d[:k].max() <= 1e-12
    print(f"run {worst} ({s.controller}): first difference {d[k]:.2g} at step {k}, "
          f"{d[min(k + 100, len(d) - 1)]:.2g} 100 steps later, {d[-1]:.2g} at the end")


@pytest.mark.slow
def test_fifty_sweep_draws_same_rows_on_both_flavors(flavor_fmus):
    _compare_sweeps(flavor_fmus, 50)
