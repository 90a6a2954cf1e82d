"""The sweep's draws, run in-process: a :class:`~lanekeep.study.sweep.RunSpec` as a
:class:`~lanekeep.sim.loop.Scenario`.

:func:`scenario_for` maps a run of :func:`lanekeep.study.sweep.plan` onto the library's
closed loop with the same values :func:`lanekeep.study.sweep.plant_parameters` gives the plant
FMU: the plant's cornering stiffness and mass/inertia scaled, the speed profile scaled,
every curvature divided by the ``road_radius`` factor, camera noise, latency and dropout,
the lateral force, the camera seed, and the controller told the latency only when the
run compensates it. The controller keeps the Table 2 design (model mismatch), and the
paper's tuning (:data:`lanekeep.study.paper.PAPER_TUNING`).

A run's controller is a case of :data:`lanekeep.study.cases.CONTROLLER_CASES`, named as the
SSP's controller sets and the FMU sweep's controllers are (``preview``, ``pd_barrier``,
``preview_robust``, ``tracking_measurement``, ...): its tuning, and its safeguard as
``Setup.safeguard_mode`` (:data:`lanekeep.study.cases.CASE_SETUPS`). Gain tables and
prediction rows are shared through their caches (``cached_gain_table``,
``cached_robust_barrier``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lanekeep.control.controller import Setup
from lanekeep.control.vehicle import VehicleParams
from lanekeep.errors import ParameterError
from lanekeep.sim.loop import Scenario, simulate
from lanekeep.study.scenarios import SCENARIOS
from lanekeep.study.sweep import RunSpec, camera_noise, duration, metrics
from lanekeep.world.camera import CameraParams
from lanekeep.world.road import straight_then_arc, tabulated
from lanekeep.world.speed import SpeedProfile


def controller_for(case: str):
    """``(tuning, safeguard_mode)`` of the controller case ``case`` (a name of
    :data:`lanekeep.study.cases.CONTROLLER_CASES`; ParameterError naming the valid ones)."""
    from lanekeep.control.modes import SafeguardMode
    from lanekeep.study.cases import CASE_SETUPS, CONTROLLER_CASES

    if case not in CONTROLLER_CASES:
        raise ParameterError(f"no controller case {case!r}; valid: "
                             f"{', '.join(CONTROLLER_CASES)}")
    mode = CASE_SETUPS.get(case, {}).get("safeguard_mode", SafeguardMode.PAPER)
    return CONTROLLER_CASES[case], SafeguardMode.of(mode)


def scenario_for(spec: RunSpec, case: str = "preview", bounds=None) -> Scenario:
    """The in-process scenario of ``spec`` run by controller case ``case`` (see the module
    docstring); ``bounds`` (a :class:`~lanekeep.control.robust_bounds.RobustBounds`) for
    the robust cases."""
    tuning, mode = controller_for(case)
    sc = SCENARIOS[spec.scenario]
    f = dict(spec.factors)
    v = VehicleParams()
    cs, ms = f.get("cornering_stiffness", 1.0), f.get("mass_inertia", 1.0)
    plant_vehicle = replace(v, Caf=v.Caf * cs, Car=v.Car * cs, m=v.m * ms, Iz=v.Iz * ms)
    k = 1.0 / f.get("road_radius", 1.0)                   # the FMU's curvature_scale
    scale = f.get("speed", 1.0)
    if sc.straight_then_arc:
        s0, radius = sc.straight_then_arc
        road = straight_then_arc(s0, radius / k)
        assert sc.vx is not None              # a straight-then-arc scenario has a speed
        speed = SpeedProfile(sc.vx, scale=scale)
    else:
        s, kap = sc.road_table()
        road = tabulated(s, kap * k, sc.length + 200.0)
        x, vv = sc.speed_table()
        speed = SpeedProfile(float(vv[0]), tuple(x), tuple(vv), "distance", scale)
    noise_ey, noise_ephi, noise_c = camera_noise(f.get("camera_noise", 0.0))
    lat = f.get("latency", 0.0)
    camera = CameraParams(noise_ey=noise_ey, noise_ephi=noise_ephi, noise_c=noise_c,
                          latency=lat, dropout=f.get("dropout", 0.0), outages=sc.outages,
                          seed=spec.seed)
    setup = Setup(sensor_latency=lat if spec.compensate_latency else 0.0, safeguard_mode=mode,
                  **({"robust": bounds} if bounds is not None else {}))
    return Scenario(road=road, speed=speed, stop_time=duration(spec), model=sc.model,
                    camera=camera, setup=setup, tuning=tuning,
                    lateral_force=f.get("lateral_disturbance", 0.0),
                    plant_vehicle=plant_vehicle)


def run(spec: RunSpec, case: str, bounds=None) -> dict:
    """One row: the sweep's :func:`~lanekeep.study.sweep.metrics` of ``spec`` run in-process
    by controller case ``case`` (the row's ``variant``), plus the run's factors and the
    peak |e_y| where h < 0 on the truth with 2 cm of tolerance on e_y (``violated_2cm``)."""
    sc = scenario_for(spec, case, bounds)
    df = simulate(sc)
    t = sc.tuning
    row = {"sample": spec.sample, "scenario": spec.scenario, "variant": case,
           "compensate_latency": spec.compensate_latency, **dict(spec.factors)}
    row.update(metrics(df, sc.setup.dt, t.e_ym, t.e_phim))
    ey = np.abs(df["true_e_y"].to_numpy())
    ephi = df["true_e_phi"].to_numpy()
    # the ellipse widened by 2 cm in e_y: (|e_y| - 0.02)_+ in place of |e_y|
    h2 = 1.0 - (np.maximum(ey - 0.02, 0.0) / t.e_ym) ** 2 - (ephi / t.e_phim) ** 2
    row["violated_2cm"] = bool(h2.min() < 0.0)
    row["peak_rate_over"] = bool(np.abs(np.diff(df["delta"].to_numpy())).max()
                                 > sc.setup.delta_rate_max * sc.setup.dt * (1 + 1e-9))
    return row
