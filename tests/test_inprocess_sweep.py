"""lanekeep.study.inprocess_sweep: a sweep RunSpec as an in-process Scenario."""

import pytest

from lanekeep.control.modes import SafeguardMode
from lanekeep.control.vehicle import VehicleParams
from lanekeep.errors import ParameterError
from lanekeep.study.inprocess_sweep import controller_for, scenario_for
from lanekeep.study.sweep import plan, plant_parameters


@pytest.mark.parametrize("scenario", ["paper", "open_road", "test_track"])
@pytest.mark.parametrize("compensate", [False, True])
def test_scenario_carries_the_plant_fmu_values(scenario, compensate):
    """Each factor reaches the in-process plant and camera as plant_parameters gives it to
    the plant FMU (the same draws, so the same runs)."""
    for spec in plan(scenario, 3, seed=7, controllers=["preview"],
                     compensate_latency=compensate):
        p = plant_parameters(spec)
        sc = scenario_for(spec, "pd_robust")
        v = sc.plant_vehicle
        assert (v.Caf, v.Car, v.m, v.Iz) == (p["Caf"], p["Car"], p["m"], p["Iz"])
        assert sc.setup.vehicle == VehicleParams()             # the controller keeps Table 2
        assert sc.speed.scale == p["speed_scale"]
        assert sc.lateral_force == p["lateral_force"]
        cam = sc.camera
        assert (cam.noise_ey, cam.noise_ephi, cam.noise_c) == (p["noise_ey"], p["noise_ephi"],
                                                               p["noise_c"])
        assert (cam.latency, cam.dropout, cam.seed) == (p["latency"], p["dropout"], p["seed"])
        assert sc.setup.sensor_latency == (p["latency"] if compensate else 0.0)
        # every curvature divided by the road_radius factor (the FMU's curvature_scale)
        s_probe = 150.0 if scenario != "test_track" else 180.0
        base = scenario_for(plan(scenario, 1, factors=["latency"], seed=7,
                                 controllers=["preview"])[0]).road
        assert sc.road.curvature(s_probe) == pytest.approx(
            base.curvature(s_probe) * p["curvature_scale"], rel=1e-12)
        assert not sc.tuning.preview_enabled and sc.tuning.barrier_enabled
        assert sc.setup.safeguard_mode == SafeguardMode.ROBUST      # chosen by the setup


def test_a_run_is_named_by_its_controller_case():
    """The in-process runs take the controller cases' names (one scheme with the SSP's sets
    and the FMU sweep's controllers): the case's tuning, its safeguard as the setup's mode."""
    from lanekeep.study.cases import CONTROLLER_CASES, CONTROLLER_SETS

    for name, tuning in CONTROLLER_CASES.items():
        got, mode = controller_for(name)
        assert got == tuning
        assert int(mode) == CONTROLLER_SETS[name].get("safeguard_mode", 0)   # the FMU value
    assert controller_for("pd_barrier")[1] == SafeguardMode.PAPER
    assert controller_for("tracking_robust") == (CONTROLLER_CASES["tracking_robust"],
                                                 SafeguardMode.ROBUST)
    assert controller_for("pd_measurement")[1] == SafeguardMode.MEASUREMENT
    for bad in ("preview_none", "pd_paper", "mpc", "preview_qp", ""):
        with pytest.raises(ParameterError, match="no controller case"):
            controller_for(bad)
