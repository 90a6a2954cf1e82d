"""Sweeps on Dask: determinism across worker counts, a killed worker, the barrier's
guarantee on the nominal model, refusals."""

import os
import signal
import threading
import time
from dataclasses import replace

import pytest

from lanekeep.errors import ParameterError
from lanekeep.sim.loop import simulate
from lanekeep.study import scenarios
from lanekeep.study.sweep import FACTORS, local_cluster, plan, run_sweep
from lanekeep.world.camera import CameraParams

#: On the nominal model (model 0, the controller's design model) with exact sensors, the
#: barrier keeps |e_y| within e_ym up to this margin: the Taylor step of Eq. (29) is
#: truncated at second order and the rate limit can bind at the edge. Measured largest
#: excess over the three roads at e_ym = 0.3 m and 0.1 m: -1e-5 m (none).
DISCRETISATION_MARGIN = 1e-3


def _rows(df):
    return df.drop(columns=["worker_pid"])


@pytest.mark.slow
def test_same_rows_with_one_and_two_workers(fmus):
    specs = plan("paper", 3, factors=["cornering_stiffness", "speed", "camera_noise",
                                      "dropout"], seed=11)
    one = run_sweep(specs, fmus["controller"], fmus["plant"], workers=1, progress=False)
    two = run_sweep(specs, fmus["controller"], fmus["plant"], workers=2, progress=False)
    fives = run_sweep(specs, fmus["controller"], fmus["plant"], workers=2, progress=False,
                      batch=5)                        # tasks of 5, 5 and 2 runs
    assert len(one) == len(specs) == 12
    assert _rows(one).equals(_rows(two))
    assert _rows(one).equals(_rows(fives))
    assert two["worker_pid"].nunique() == 2          # both workers did share the work
    # the paired draws: all four controllers saw the same plant
    assert (one.groupby("sample")["speed"].nunique() == 1).all()


@pytest.mark.slow
def test_killed_worker_loses_no_row(fmus):
    specs = plan("paper", 6, factors=["speed", "latency"], seed=5)
    reference = run_sweep(specs, fmus["controller"], fmus["plant"], workers=1, progress=False)
    client, cluster = local_cluster(2)
    try:
        victim = list(client.run(os.getpid).values())[0]
        killed = {}

        def killer():                       # 24 runs of ~0.5 s on 2 workers: ~6 s of work
            time.sleep(2.0)
            os.kill(victim, signal.SIGKILL)
            killed["at"] = time.monotonic()

        t = threading.Thread(target=killer)
        t.start()
        got = run_sweep(specs, fmus["controller"], fmus["plant"], client=client,
                        progress=False)
        end = time.monotonic()
        t.join()
        after = set(client.run(os.getpid).values())
    finally:
        client.close()
        cluster.close()
    assert killed["at"] < end                  # the worker died while the sweep ran
    assert victim not in after                 # ... for good (the nanny started another)
    assert sorted(got["run_id"]) == list(range(len(specs)))      # every row, once
    assert _rows(got).equals(_rows(reference))


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=[] if n == "paper" else [pytest.mark.slow])   # long roads: slow suite
    for n in scenarios.SCENARIOS])
@pytest.mark.parametrize("e_ym", [0.3, 0.1])
def test_barrier_holds_on_the_nominal_model(name, e_ym):
    spec = scenarios.get(name)
    sc = replace(spec.library_scenario(), model=0, camera=CameraParams())
    for preview in (False, True):
        df = simulate(sc.with_tuning(preview_enabled=preview, barrier_enabled=True, e_ym=e_ym))
        assert df["true_e_y"].abs().max() <= e_ym + DISCRETISATION_MARGIN


@pytest.mark.slow
def test_nominal_sweep_through_fmus_keeps_the_bound(fmus):
    specs = plan("paper", 3, factors=["speed", "road_radius"], seed=2,
                 controllers=["pd_barrier", "preview_barrier"])
    df = run_sweep(specs, fmus["controller"], fmus["plant"], workers=1, progress=False)
    assert (df["peak_e_y"] <= 0.3 + DISCRETISATION_MARGIN).all()


def test_unknown_names_are_refused_with_the_valid_ones():
    with pytest.raises(ParameterError, match="no scenario 'mcity'; valid: paper, open_road"):
        plan("mcity", 2)
    with pytest.raises(ParameterError, match="no factor 'wind'; valid: cornering_stiffness"):
        plan("paper", 2, factors=["speed", "wind"])
    with pytest.raises(ParameterError, match="no controller 'mpc'; valid: preview"):
        plan("paper", 2, controllers=["mpc"])
    with pytest.raises(ParameterError, match="samples must be a positive integer"):
        plan("paper", 0)
    assert set(FACTORS) >= {"cornering_stiffness", "mass_inertia", "latency", "dropout"}


def test_controllers_all_means_every_case_and_the_default_the_paper_four():
    from lanekeep.cli import _sweep_plan, build_parser
    from lanekeep.study.cases import CONTROLLER_SETS, FIG6_CASES
    from lanekeep.study.sweep import CONTROLLERS, plan_info

    assert len(CONTROLLER_SETS) == 13 and set(CONTROLLERS) == set(FIG6_CASES)
    every = {s.controller for s in plan("paper", 1, controllers="all")}
    assert every == set(CONTROLLER_SETS)
    assert [s.controller for s in plan("paper", 1)] == list(CONTROLLERS)
    assert plan_info("paper", 1, controllers="all")["controllers"] == list(CONTROLLER_SETS)
    for argv, want in ((["sweep", "--controllers", "all"], list(CONTROLLER_SETS)),
                       (["sweep"], list(CONTROLLERS)),
                       (["sweep", "--controllers", "pd,tracking"], ["pd", "tracking"])):
        assert _sweep_plan(build_parser().parse_args(argv))["controllers"] == want


def test_draws_depend_only_on_the_seed():
    a, b = plan("paper", 4, seed=9), plan("paper", 4, seed=9)
    assert a == b and plan("paper", 4, seed=10) != a
    assert plan("paper", 2, seed=9) == a[:8]           # a longer sweep extends a shorter one


@pytest.mark.slow
def test_a_sweep_leaves_no_folder_behind(fmus, tmp_path, monkeypatch):
    """The workers' FMU pairs are extracted into their bundle's folder, which the plugin's
    teardown removes; the workers inherit TMPDIR, so everything they write is here."""
    import tempfile

    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", None)      # this process re-reads TMPDIR
    specs = plan("paper", 1, factors=["speed"], seed=3)
    run_sweep(specs, fmus["controller"], fmus["plant"], workers=1, progress=False)
    left = [p for p in tmp_path.rglob("lanekeep_*")]
    assert left == []


def test_the_tolerant_bound_takes_two_centimetres_off_e_y():
    import pandas as pd

    from lanekeep.study.sweep_worker import E_Y_TOLERANCE, metrics

    def row(ey):
        df = pd.DataFrame({"true_e_y": [0.0, ey], "true_e_phi": [0.0, 0.0],
                           "delta": [0.0, 0.0], "a_y": [0.0, 0.0], "h": [1.0, 1.0],
                           "barrier_active": [0, 0], "status": [0, 0]})
        return metrics(df, 0.04, 0.3, 0.26)

    assert E_Y_TOLERANCE == 0.02
    just_out = row(0.31)                      # 1 cm beyond e_ym: broken, within tolerance
    assert just_out["bound_violated"] and just_out["min_h_true"] < 0.0
    assert just_out["min_h_true_tol"] == pytest.approx(1.0 - (0.29 / 0.3) ** 2, rel=1e-12)
    assert row(0.33)["min_h_true_tol"] < 0.0  # 3 cm beyond: outside the tolerance too


def test_the_sweeps_shorter_road_gives_the_same_rows(flavor_fmus):
    """A sweep tabulates the paper's road only as far as a run drives (plant_parameters'
    road_length, sweep.road_length); the rows equal those on the plant's default 3000 m."""
    from lanekeep.study.sweep import task_of
    from lanekeep.study.sweep_worker import Simulations

    pair = flavor_fmus["native"]
    sims = Simulations()
    try:
        for spec in plan("paper", 2, seed=21):
            task = task_of(spec)
            assert 500.0 < task["plant_parameters"]["road_length"] < 1000.0
            default = {**task, "plant_parameters": {
                k: v for k, v in task["plant_parameters"].items() if k != "road_length"}}
            rows = [sims.run(t, str(pair["controller"]), str(pair["plant"]))
                    for t in (task, default)]
            assert rows[0] == rows[1], spec
    finally:
        sims.close()
