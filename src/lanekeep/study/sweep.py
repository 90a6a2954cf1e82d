"""Monte Carlo robustness sweeps of the coupled FMUs on Dask.

A sweep is a scenario (:mod:`lanekeep.study.scenarios`) times random variations of the
plant and the sensors, run for every controller variant on the same draws (a paired
comparison): preview and PD, each with and without the barrier. Each sample has its
own random stream, ``SeedSequence(seed).spawn``, so the rows do not depend on how
many workers run them or in which order.

The runs go to a ``dask.distributed`` cluster: a LocalCluster of worker processes by
default, or an existing scheduler (``scheduler="tcp://host:8786"``; the FMU files must
then be readable by the workers at the same paths). Each worker process keeps one
:class:`~lanekeep.system.cosim.CoSimulation` and reuses it with ``fmi2Reset`` between runs. A
worker that dies mid-run loses nothing: the scheduler reruns its tasks elsewhere, and
rows are collected by run id, once each.

The plant varies; the controller keeps the Table 2 design (model mismatch).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from lanekeep.control.vehicle import VehicleParams
from lanekeep.errors import ParameterError
from lanekeep.study.scenarios import SCENARIOS, ScenarioSpec, get


@dataclass(frozen=True)
class Factor:
    """A varied quantity: uniform on [low, high], mapped onto plant parameters."""

    low: float
    high: float
    unit: str
    description: str


FACTORS: dict[str, Factor] = {
    "cornering_stiffness": Factor(0.7, 1.3, "1", "scale on the plant's Caf and Car (+-30 %)"),
    "mass_inertia": Factor(0.8, 1.2, "1", "scale on the plant's m and Iz (+-20 %)"),
    "speed": Factor(0.8, 1.2, "1", "scale on the speed profile (+-20 %)"),
    "road_radius": Factor(0.8, 1.25, "1", "scale on every road radius (1/scale on curvature)"),
    "camera_noise": Factor(0.0, 1.0, "1", "camera noise level: 5 cm offset, 5 mrad heading, "
                           "2e-4 1/m curvature standard deviations at 1"),
    "latency": Factor(0.0, 0.2, "s", "camera latency"),
    "lateral_disturbance": Factor(-1500.0, 1500.0, "N",
                                  "constant lateral force at the c.g. (wind; 5 deg of bank is "
                                  "1540 N)"),
    "dropout": Factor(0.0, 0.3, "1", "probability a marker side is lost in a step"),
}

#: Controller variants run on every sample (names of lanekeep.study.cases.CONTROLLER_SETS).
CONTROLLERS = ("preview", "preview_barrier", "pd", "pd_barrier")
RECORD = ["true_e_y", "true_e_phi", "delta", "a_y", "h", "barrier_active", "status"]


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep."""

    run_id: int
    sample: int
    scenario: str
    controller: str
    seed: int
    factors: tuple[tuple[str, float], ...]
    compensate_latency: bool = False


def _check_names(kind: str, names, valid, default) -> list[str]:
    """``names`` ("all" or a list), or ParameterError listing the valid ones."""
    if names in (None, "all", ["all"]):
        return list(default)
    bad = [n for n in names if n not in valid]
    if bad:
        raise ParameterError(f"no {kind} {', '.join(map(repr, bad))}; valid: "
                             f"{', '.join(valid)}")
    return list(names)


def check_factors(names) -> list[str]:
    return _check_names("factor", names, FACTORS, FACTORS)


def check_controllers(names) -> list[str]:
    from lanekeep.study.cases import CONTROLLER_SETS
    return _check_names("controller", names, CONTROLLER_SETS, CONTROLLERS)


def plan(scenario: str, samples: int, factors="all", seed: int = 0,
         controllers="all", compensate_latency: bool = False) -> list[RunSpec]:
    """The runs of a sweep: ``samples`` draws of the factors, each for every controller.

    With ``compensate_latency`` each controller is told the camera's latency of its run
    (``sensor_latency``), as a system that timestamps its camera frames would be.
    """
    get(scenario)
    names = check_factors(factors)
    ctrls = check_controllers(controllers)
    if not isinstance(samples, int) or samples < 1:
        raise ParameterError(f"samples must be a positive integer, got {samples!r}")
    runs, rid = [], 0
    for i, ss in enumerate(np.random.SeedSequence(seed).spawn(samples)):
        rng = np.random.default_rng(ss)
        draws = tuple((n, float(rng.uniform(FACTORS[n].low, FACTORS[n].high))) for n in names)
        cam_seed = int(rng.integers(0, 2**31 - 1))
        for c in ctrls:
            runs.append(RunSpec(rid, i, scenario, c, cam_seed, draws, compensate_latency))
            rid += 1
    return runs


def plant_parameters(spec: RunSpec) -> dict:
    """The plant FMU's start values for ``spec``: scenario, then the factors."""
    sc: ScenarioSpec = SCENARIOS[spec.scenario]
    p = dict(sc.plant_parameters())
    v = VehicleParams()
    f = dict(spec.factors)
    p["seed"] = spec.seed
    p["Caf"] = v.Caf * f.get("cornering_stiffness", 1.0)
    p["Car"] = v.Car * f.get("cornering_stiffness", 1.0)
    p["m"] = v.m * f.get("mass_inertia", 1.0)
    p["Iz"] = v.Iz * f.get("mass_inertia", 1.0)
    p["speed_scale"] = f.get("speed", 1.0)
    p["curvature_scale"] = 1.0 / f.get("road_radius", 1.0)
    n = f.get("camera_noise", 0.0)
    p["noise_ey"], p["noise_ephi"], p["noise_c"] = 0.05 * n, 0.005 * n, 2e-4 * n
    p["latency"] = f.get("latency", 0.0)
    p["lateral_force"] = f.get("lateral_disturbance", 0.0)
    p["dropout"] = f.get("dropout", 0.0)
    return p


def duration(spec: RunSpec) -> float:
    """Run length: the scenario's, shortened for a faster speed (the road ends)."""
    sc = SCENARIOS[spec.scenario]
    t = sc.duration()
    if sc.straight_then_arc:
        return t
    return math.floor(t / max(1.0, dict(spec.factors).get("speed", 1.0)) / 0.04) * 0.04


def metrics(df: pd.DataFrame, dt: float, e_ym: float, e_phim: float) -> dict:
    """The row of a run: errors, steering rate, jerk, barrier activity, bound."""
    ey, ephi = df["true_e_y"].to_numpy(), df["true_e_phi"].to_numpy()
    h_true = 1.0 - (ey / e_ym) ** 2 - (ephi / e_phim) ** 2
    d, ay = df["delta"].to_numpy(), df["a_y"].to_numpy()
    return {
        "peak_e_y": float(np.abs(ey).max()), "rms_e_y": float(np.sqrt(np.mean(ey ** 2))),
        "peak_e_phi": float(np.abs(ephi).max()),
        "rms_e_phi": float(np.sqrt(np.mean(ephi ** 2))),
        "peak_steer_rate": float(np.abs(np.diff(d)).max() / dt) if len(d) > 1 else 0.0,
        "peak_lateral_jerk": float(np.abs(np.diff(ay)).max() / dt) if len(ay) > 1 else 0.0,
        "barrier_time": float(df["barrier_active"].sum() * dt),
        "min_h": float(df["h"].min()), "min_h_true": float(h_true.min()),
        "bound_violated": bool(h_true.min() < 0.0),
        "lane_lost_time": float((df["status"] == 2).sum() * dt),
        "steps": int(len(df)),
    }


# ---------------------------------------------------------------------- workers
_SIMS: dict = {}          # per worker process: (controller, plant) paths -> CoSimulation


def run_one(spec: RunSpec, controller_fmu: str, plant_fmu: str) -> dict:
    """Run ``spec`` on this process's FMU pair (created once, then reset)."""
    from lanekeep.study.cases import CONTROLLER_SETS
    from lanekeep.system.cosim import CosimError, CoSimulation

    # the FMUs' status messages stay in the instance (sim.ctrl.messages), not on stderr
    logging.getLogger("lanekeep.fmu").setLevel(logging.ERROR)
    key = (controller_fmu, plant_fmu)
    ctrl = dict(CONTROLLER_SETS[spec.controller])
    ctrl["sensor_latency"] = dict(spec.factors).get("latency", 0.0) \
        if spec.compensate_latency else 0.0
    plant = plant_parameters(spec)
    sim = _SIMS.get(key)
    if sim is None:
        sim = _SIMS[key] = CoSimulation(controller_fmu, plant_fmu, controller_parameters=ctrl,
                                        plant_parameters=plant, record=RECORD)
    else:
        sim.reset(ctrl, plant)
    error = ""
    try:
        df = sim.run(duration(spec))
    except CosimError as exc:             # a refused step ends the run, not the sweep
        df, error = exc.partial, str(exc)
        _SIMS.pop(key).close()            # the instances refuse further steps: start anew
    row = {"run_id": spec.run_id, "sample": spec.sample, "scenario": spec.scenario,
           "controller": spec.controller, "seed": spec.seed,
           "compensate_latency": spec.compensate_latency, **dict(spec.factors)}
    row.update(metrics(df, sim.dt, ctrl["e_ym"], ctrl["e_phim"]))
    row["completed"], row["error"] = not error, error
    row["worker_pid"] = os.getpid()
    return row


# ---------------------------------------------------------------------- driver
def local_cluster(workers: int):
    """``(client, cluster)``: worker processes with one thread each, on loopback only,
    no dashboards."""
    from distributed import Client, LocalCluster

    if not isinstance(workers, int) or workers < 1:
        raise ParameterError(f"workers must be a positive integer, got {workers!r}")
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None,
                           worker_dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), cluster


def run_sweep(specs: list[RunSpec], controller_fmu, plant_fmu, *, workers: int = 2,
              scheduler: str | None = None, progress: bool = True,
              client=None) -> pd.DataFrame:
    """Run ``specs`` on Dask; one row per run, sorted by run id.

    Parameters
    ----------
    workers : int
        Worker processes of the LocalCluster started here (ignored with ``scheduler``
        or ``client``).
    scheduler : str, optional
        Address of an existing Dask scheduler.
    client : distributed.Client, optional
        An existing client (the tests pass one to kill a worker).
    """
    from distributed import Client, as_completed

    logging.getLogger("distributed").setLevel(logging.ERROR)
    own = []
    if client is None:
        if scheduler:
            client = Client(scheduler)
        else:
            client, cluster = local_cluster(workers)
            own.append(cluster)
        own.insert(0, client)
    try:
        c, p = str(Path(controller_fmu).resolve()), str(Path(plant_fmu).resolve())
        # deterministic keys: a task rerun after a worker died is the same task
        futures = [client.submit(run_one, s, c, p, retries=2,
                                 key=f"lanekeep-run-{s.scenario}-{s.run_id}-{s.seed}")
                   for s in specs]
        rows: dict[int, dict] = {}
        it = as_completed(futures)
        if progress:
            from tqdm import tqdm
            it = tqdm(it, total=len(futures), desc="sweep", unit="run")
        for fut in it:
            row = fut.result()
            rows[row["run_id"]] = row
        if len(rows) != len(specs):
            raise RuntimeError(f"{len(specs) - len(rows)} runs are missing")
        return pd.DataFrame([rows[s.run_id] for s in specs])
    finally:
        for obj in own:
            obj.close()


def save(df: pd.DataFrame, path: Path) -> Path:
    """Parquet, one row per run."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    df.to_parquet(path, index=False)
    return path
