"""Monte Carlo robustness sweeps of the coupled FMUs on Dask.

A sweep is a scenario (:mod:`lanekeep.study.scenarios`) times random variations of the
plant and the sensors, run for every controller variant on the same draws (a paired
comparison): preview and PD, each with and without the barrier. Each sample has its
own random stream, ``SeedSequence(seed).spawn``, so the rows do not depend on how
many workers run them or in which order.

The runs go to a ``dask.distributed`` cluster: a LocalCluster of worker processes by
default, or an existing scheduler (``scheduler="tcp://host:8786"``). The FMUs travel
with the work: the client reads the two archives once and registers them as a worker
plugin (:class:`lanekeep.study.sweep_worker.FMUBundle`); each worker writes them into a
temporary folder of its own and checks their SHA-256, so no path is shared. Each
worker keeps one :class:`~lanekeep.system.cosim.CoSimulation` and reuses it with
``fmi2Reset`` between runs. A worker that dies mid-run loses nothing: the scheduler
reruns its tasks elsewhere, and rows are collected by run id, once each.

With ``out`` the rows stream to disk as they arrive, a Parquet dataset in parts beside
a manifest (:mod:`lanekeep.study.sweep_store`); ``resume=True`` runs only the run ids
missing there, and refuses a folder whose manifest differs. The client side is
:mod:`lanekeep.study.sweep_driver`, the worker side :mod:`lanekeep.study.sweep_worker`.

The plant varies; the controller keeps the Table 2 design (model mismatch).
"""

from __future__ import annotations

import functools
import logging
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from lanekeep.control.vehicle import VehicleParams
from lanekeep.errors import ParameterError, SchedulerLost, check_range
from lanekeep.study.scenarios import SCENARIOS, ScenarioSpec, get
from lanekeep.study.sweep_worker import RECORD, Simulations, metrics  # noqa: F401 - re-exported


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

#: Camera noise standard deviations at level 1 of the ``camera_noise`` factor: offset [m],
#: heading [rad], curvature [1/m] (the factor scales all three).
NOISE_AT_ONE = (0.05, 0.005, 2e-4)


def camera_noise(level: float) -> tuple[float, float, float]:
    """``(noise_ey, noise_ephi, noise_c)`` of the ``camera_noise`` factor at ``level``."""
    return NOISE_AT_ONE[0] * level, NOISE_AT_ONE[1] * level, NOISE_AT_ONE[2] * level


#: Controller variants a sweep runs on every sample by default: the four of the paper's
#: Fig. 6 (names of lanekeep.study.cases.CONTROLLER_SETS; ``controllers="all"`` runs every
#: controller case of that table).
CONTROLLERS = ("preview", "preview_barrier", "pd", "pd_barrier")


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
    stop_time: float | None = None        # s; None: the scenario's (see duration)


def _check_names(kind: str, names, valid, default) -> list[str]:
    """``names`` (a list; None: ``default``; "all": every one of ``valid``), or
    ParameterError listing the valid ones."""
    if names is None:
        return list(default)
    if names in ("all", ["all"]):
        return list(valid)
    bad = [n for n in names if n not in valid]
    if bad:
        raise ParameterError(f"no {kind} {', '.join(map(repr, bad))}; valid: "
                             f"{', '.join(valid)}")
    return list(names)


def check_factors(names) -> list[str]:
    return _check_names("factor", names, FACTORS, FACTORS)


def check_controllers(names) -> list[str]:
    """The controller cases ``names`` means: None the four of :data:`CONTROLLERS`, "all"
    every case of :data:`lanekeep.study.cases.CONTROLLER_SETS`, else the names given."""
    from lanekeep.study.cases import CONTROLLER_SETS
    return _check_names("controller", names, CONTROLLER_SETS, CONTROLLERS)


def plan(scenario: str, samples: int, factors="all", seed: int = 0,
         controllers=None, compensate_latency: bool = False,
         stop_time: float | None = None) -> list[RunSpec]:
    """The runs of a sweep: ``samples`` draws of the factors, each for every controller
    (``controllers``: None the four of :data:`CONTROLLERS`, "all" every controller case).

    With ``compensate_latency`` each controller is told the camera's latency of its run
    (``sensor_latency``), as a system that timestamps its camera frames would be.
    ``stop_time`` (s) shortens every run (never beyond the scenario's own length).
    """
    if stop_time is not None:
        stop_time = check_range("stop_time", stop_time, 0.0, None, low_open=True)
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
            runs.append(RunSpec(rid, i, scenario, c, cam_seed, draws, compensate_latency,
                                stop_time))
            rid += 1
    return runs


def plan_info(scenario: str, samples: int, factors="all", seed: int = 0,
              controllers=None, compensate_latency: bool = False,
              stop_time: float | None = None) -> dict:
    """The arguments of :func:`plan`, names expanded, as a sweep's manifest records them
    (``lanekeep sweep --resume`` takes the options not given from there)."""
    return {"scenario": scenario, "samples": samples, "factors": check_factors(factors),
            "seed": seed, "controllers": check_controllers(controllers),
            "compensate_latency": bool(compensate_latency), "stop_time": stop_time}


@functools.cache
def _scenario_plant_parameters(name: str) -> tuple:
    """``SCENARIOS[name].plant_parameters()`` as items, computed once per process (it
    tabulates the road and speed: tens of ms, the bulk of preparing a sweep's tasks)."""
    return tuple(SCENARIOS[name].plant_parameters().items())


def plant_parameters(spec: RunSpec) -> dict:
    """The plant FMU's start values for ``spec``: scenario, then the factors."""
    sc: ScenarioSpec = SCENARIOS[spec.scenario]
    p = dict(_scenario_plant_parameters(spec.scenario))
    v = VehicleParams()
    f = dict(spec.factors)
    p["seed"] = spec.seed
    p["Caf"] = v.Caf * f.get("cornering_stiffness", 1.0)
    p["Car"] = v.Car * f.get("cornering_stiffness", 1.0)
    p["m"] = v.m * f.get("mass_inertia", 1.0)
    p["Iz"] = v.Iz * f.get("mass_inertia", 1.0)
    p["speed_scale"] = f.get("speed", 1.0)
    p["curvature_scale"] = 1.0 / f.get("road_radius", 1.0)
    p["noise_ey"], p["noise_ephi"], p["noise_c"] = camera_noise(f.get("camera_noise", 0.0))
    p["latency"] = f.get("latency", 0.0)
    p["lateral_force"] = f.get("lateral_disturbance", 0.0)
    p["dropout"] = f.get("dropout", 0.0)
    if sc.straight_then_arc and sc.vx is not None:
        p["road_length"] = road_length(sc.vx * p["speed_scale"], duration(spec))
    return p


#: Road tabulated past the distance a run drives: the camera's reach (camera_range at most
#: 200 m, plus the 5 m the fit samples beyond it) and a margin for the last step.
ROAD_MARGIN = 250.0


def road_length(vx: float, duration: float) -> float:
    """The tabulated length (the plant's ``road_length``) of a run at constant ``vx`` for
    ``duration`` s: its distance plus :data:`ROAD_MARGIN`, in whole metres, at most the
    plant's default 3000 m.

    The plant builds its road grid (0.05 m steps, cumulative Simpson integration of the
    heading) over the whole tabulated length at every initialisation; a 20 s run drives
    about 400 m of the default 3000 m. Every grid value short of the last interval is the
    same whatever the length (the integration runs forward), so the records do not change:
    checked on the 10,000 runs of the README's campaign (all rows bit for bit those on
    the default length, the 2,155 that left the road included; tests/test_sweep.py checks
    a few).
    """
    return float(min(3000.0, math.ceil(vx * duration + ROAD_MARGIN)))


@functools.cache
def _scenario_duration(name: str) -> float:
    """``SCENARIOS[name].duration()``, once per process (it integrates the speed table:
    tens of ms, the bulk of preparing a sweep's tasks, 4 min for 8,000 runs)."""
    return SCENARIOS[name].duration()


def duration(spec: RunSpec) -> float:
    """Run length: the scenario's, shortened for a faster speed (the road ends), and to
    ``spec.stop_time`` if that is shorter."""
    sc = SCENARIOS[spec.scenario]
    t = _scenario_duration(spec.scenario)
    if not sc.straight_then_arc:
        t = math.floor(t / max(1.0, dict(spec.factors).get("speed", 1.0)) / 0.04) * 0.04
    return t if spec.stop_time is None else min(t, spec.stop_time)


# ---------------------------------------------------------------------- workers
def task_of(spec: RunSpec) -> dict:
    """The worker's task for ``spec`` (run by :func:`lanekeep.study.sweep_worker.run_batch`): start
    values of both FMUs, stop time and the row's identifying fields, as plain data, so
    a worker needs neither the scenarios nor the gain design."""
    from lanekeep.study.cases import CONTROLLER_SETS

    ctrl = dict(CONTROLLER_SETS[spec.controller])
    ctrl["sensor_latency"] = dict(spec.factors).get("latency", 0.0) \
        if spec.compensate_latency else 0.0
    row = {"run_id": spec.run_id, "sample": spec.sample, "scenario": spec.scenario,
           "controller": spec.controller, "seed": spec.seed,
           "compensate_latency": spec.compensate_latency, **dict(spec.factors)}
    return {"row": row, "controller_parameters": ctrl, "plant_parameters":
            plant_parameters(spec), "stop_time": duration(spec)}


_SIMS = Simulations()     # this process's FMU pairs for run_one


def run_one(spec: RunSpec, controller_fmu: str, plant_fmu: str) -> dict:
    """Run ``spec`` in this process on the FMUs at these paths (created once, then
    reset); the row a sweep's worker would return."""
    return _SIMS.run(task_of(spec), str(controller_fmu), str(plant_fmu))


# ---------------------------------------------------------------------- driver
def local_cluster(workers: int):
    """``(client, cluster)``: worker processes with one thread each, on loopback only,
    no worker dashboards; the scheduler's HTTP server (which ``distributed`` starts even
    without a dashboard address, on 8787 by default, warning when that port is taken)
    on a free loopback port."""
    from distributed import Client, LocalCluster

    from lanekeep.system.syspath import drop_shadows

    if not isinstance(workers, int) or workers < 1:
        raise ParameterError(f"workers must be a positive integer, got {workers!r}")
    drop_shadows()                 # the workers are spawned with this process's sys.path
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address="127.0.0.1:0",
                           worker_dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), cluster


def scheduler_lost(client, exc: BaseException,
                   address: str | None = None) -> SchedulerLost | None:
    """``exc`` as a :class:`~lanekeep.errors.SchedulerLost` when it says that ``client``
    lost its scheduler (the client closed itself after failing to reconnect, or a
    connection error while it is no longer running), else None: an error of a disk or of
    a run is not relabelled."""
    from distributed.client import ClosedClientError
    from distributed.comm import CommClosedError

    status = getattr(client, "status", "running")
    if not (isinstance(exc, ClosedClientError) or (
            isinstance(exc, (CommClosedError, OSError, TimeoutError)) and status != "running")):
        return None
    address = address or getattr(getattr(client, "scheduler", None), "address", None)
    return SchedulerLost(f"the Dask scheduler {address or ''} is gone "
                         f"({type(exc).__name__})".replace("  ", " "), address)


def run_sweep(specs: list[RunSpec], controller_fmu, plant_fmu, *, workers: int = 2,
              scheduler: str | None = None, progress: bool = True,
              client=None, out=None, resume: bool = False, plan_info: dict | None = None,
              part_rows: int = 500, part_seconds: float = 30.0,
              retries: int = 2, batch: int | None = None) -> pd.DataFrame:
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
    out : path, optional
        Stream the rows into this dataset folder (:class:`lanekeep.study.sweep_store.Dataset`)
        as they arrive, a part per ``part_rows`` rows or ``part_seconds`` s; the result
        is then read back from it. Without it the rows are held in memory.
    resume : bool
        Continue the sweep in ``out``: only run ids without a row there are run;
        :class:`~lanekeep.errors.ManifestError` when its manifest differs from this
        sweep's (plan, FMU digests, lanekeep version).
    plan_info : dict, optional
        The plan's arguments, recorded in the manifest (see
        :func:`lanekeep.study.sweep_store.manifest_of`).
    retries : int
        Resubmissions of a run whose task raised before it counts as lost
        (:class:`~lanekeep.errors.SweepError` at the end; its rows are missing).
    batch : int, optional
        Runs per Dask task (default: :func:`lanekeep.study.sweep_driver.batch_size`, at
        most 32); the rows do not depend on it.

    An interrupt (``KeyboardInterrupt``) writes the rows received so far before it
    propagates.
    """
    from distributed import Client

    from lanekeep.study.sweep_driver import Progress, Sink, drive
    from lanekeep.study.sweep_store import Dataset, manifest_of, read_rows, specs_digest
    from lanekeep.study.sweep_worker import bundle_from_files, sha256

    if resume and out is None:
        raise ParameterError("resume needs out, the folder of the sweep to continue")
    logging.getLogger("distributed").setLevel(logging.ERROR)
    # its "Failed to reconnect to scheduler ..., closing client": SchedulerLost says it
    logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    bundle = bundle_from_files(controller_fmu, plant_fmu)     # the bytes, read once
    held: dict[int, dict] = {}
    done: set[int] = set()
    if out is not None:
        info = dict(plan_info or {})
        info["factor_ranges"] = {n: [FACTORS[n].low, FACTORS[n].high]
                                 for n, _ in (specs[0].factors if specs else ())}
        manifest = manifest_of(specs, bundle.digests, info)
        ds = Dataset.resume(out, manifest) if resume else Dataset.create(out, manifest)
        done = ds.done_ids() if resume else set()
        flush = ds.write
    else:
        def flush(rows):
            held.update((r["run_id"], r) for r in rows)
    todo = [s for s in specs if s.run_id not in done]
    prog = Progress(len(specs), len(specs) - len(todo),
                    stream=sys.stderr if progress else None)
    if todo:
        own = []
        if client is None:
            if scheduler:
                client = Client(scheduler)
            else:
                client, cluster = local_cluster(workers)
                own.append(cluster)
            own.insert(0, client)
        try:
            # deterministic keys (a task rerun after a worker died is the same task),
            # distinct for another plan or other FMUs on the same scheduler
            tag = sha256((specs_digest(specs) + bundle.name).encode())[:12]
            drive(client, [task_of(s) for s in todo], bundle,
                  Sink(flush, part_rows, part_seconds), prog, retries=retries,
                  key_prefix=f"lanekeep-run-{tag}", batch=batch)
        except Exception as exc:
            lost = scheduler_lost(client, exc, scheduler)
            if lost is None:
                raise
            raise lost from None
        finally:
            for obj in own:
                obj.close()
    else:
        prog.close()
    if out is None:
        if len(held) != len(specs):
            raise RuntimeError(f"{len(specs) - len(held)} runs are missing")
        return pd.DataFrame([held[s.run_id] for s in specs])
    ds.consolidate()
    return read_rows(out)


def save(df: pd.DataFrame, path: Path) -> Path:
    """One Parquet file, one row per run (``run_sweep(out=...)`` writes a dataset
    instead; :func:`lanekeep.study.sweep_store.read_rows` reads both)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    df.to_parquet(path, index=False)
    return path
