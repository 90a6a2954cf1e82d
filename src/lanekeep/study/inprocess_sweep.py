"""The sweep's draws, run in-process: a :class:`~lanekeep.study.sweep.RunSpec` as a
:class:`~lanekeep.sim.loop.Scenario`.

:func:`scenario_for` maps a run of :func:`lanekeep.study.sweep.plan` onto the library's
closed loop with the same values :func:`lanekeep.study.sweep.plant_parameters` gives the plant
FMU: the plant's cornering stiffness and mass/inertia scaled, the speed profile scaled,
every curvature divided by the ``road_radius`` factor, camera noise, latency and dropout,
the lateral force, the camera seed, and the controller told the latency only when the
run compensates it. The controller keeps the Table 2 design (model mismatch), and the
paper's tuning (:data:`lanekeep.study.paper.PAPER_TUNING`).

Controller variants are named ``<law>_<safeguard>[_tracking]`` with law ``preview`` or
``pd`` and safeguard ``none``, ``paper`` (Eq. 33-35), ``robust``
(:mod:`lanekeep.control.robust_barrier`) or ``measurement``
(:mod:`lanekeep.control.measurement_safeguard`), set as ``Setup.safeguard_mode``;
``_tracking`` sets ``Tuning.tracking`` (:mod:`lanekeep.control.tracking_design`). Gain
tables and prediction rows are shared through their caches (``cached_gain_table``,
``cached_robust_barrier``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lanekeep.control.controller import Setup
from lanekeep.control.vehicle import VehicleParams
from lanekeep.errors import ParameterError
from lanekeep.sim.loop import Scenario, simulate
from lanekeep.study.paper import PAPER_TUNING
from lanekeep.study.scenarios import SCENARIOS
from lanekeep.study.sweep import RunSpec, camera_noise, duration, metrics
from lanekeep.world.camera import CameraParams
from lanekeep.world.road import straight_then_arc, tabulated
from lanekeep.world.speed import SpeedProfile

LAWS = ("preview", "pd")
SAFEGUARDS = ("none", "paper", "robust", "measurement")


def controller_for(variant: str):
    """``(preview_enabled, barrier_enabled, safeguard_mode, tracking)`` of a variant name:
    the safeguard is chosen by ``Setup.safeguard_mode`` alone (``none`` runs the paper's
    mode with the barrier off)."""
    from lanekeep.control.modes import SafeguardMode

    parts = variant.split("_")
    tracking = parts[-1] == "tracking"
    if tracking:
        parts = parts[:-1]
    if len(parts) != 2 or parts[0] not in LAWS or parts[1] not in SAFEGUARDS:
        raise ParameterError(f"variant must be <law>_<safeguard>[_tracking] with law in {LAWS} "
                             f"and safeguard in {SAFEGUARDS}, got {variant!r}")
    law, guard = parts
    mode = SafeguardMode.PAPER if guard == "none" else SafeguardMode.of(guard)
    return law == "preview", guard != "none", mode, tracking


def scenario_for(spec: RunSpec, variant: str = "preview_none", bounds=None) -> Scenario:
    """The in-process scenario of ``spec`` (see the module docstring); ``bounds`` (a
    :class:`~lanekeep.control.robust_barrier.RobustBounds`) for the robust variants."""
    preview, barrier, mode, tracking = controller_for(variant)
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
    tuning = replace(PAPER_TUNING, preview_enabled=preview, barrier_enabled=barrier,
                     tracking=tracking)
    return Scenario(road=road, speed=speed, stop_time=duration(spec), model=sc.model,
                    camera=camera, setup=setup, tuning=tuning,
                    lateral_force=f.get("lateral_disturbance", 0.0),
                    plant_vehicle=plant_vehicle)


def run(spec: RunSpec, variant: str, bounds=None) -> dict:
    """One row: the sweep's :func:`~lanekeep.study.sweep.metrics` of ``spec`` run in-process
    with ``variant``, plus the run's factors and the peak |e_y| where h < 0 on the truth
    with 2 cm of tolerance on e_y (``violated_2cm``)."""
    sc = scenario_for(spec, variant, bounds)
    df = simulate(sc)
    t = sc.tuning
    row = {"sample": spec.sample, "scenario": spec.scenario, "variant": variant,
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
