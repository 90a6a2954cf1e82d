"""What a Dask worker runs for a sweep: the FMUs shipped as bytes, a few runs per task.

This module is the whole worker side of :mod:`lanekeep.study.sweep`; it imports the standard
library, numpy, pandas, ``distributed`` and, at the first run, :mod:`lanekeep.system.cosim`
(FMPy). It does not import the scenario library, the gain design or the study code:
the client turns each :class:`~lanekeep.study.sweep.RunSpec` into a *task*, a plain dict of
start values, stop time and row fields (:func:`lanekeep.study.sweep.task_of`).

The FMUs travel with the work. :class:`FMUBundle` is a ``distributed`` worker plugin
that carries the archives' bytes and their SHA-256 digests. The client registers it
once; the scheduler hands it to every worker, including those that join or are
restarted later. In :meth:`FMUBundle.setup` each worker writes the archives into a
temporary folder of its own (under its local directory), reads them back and checks
each digest, so no path is shared between machines. Each worker thread then keeps one
:class:`~lanekeep.system.cosim.CoSimulation` (for an FMI 3.0 pair
:class:`~lanekeep.system.cosim3.CoSimulation3`) and reuses it with a reset between runs.

A run's row: the task's fields (run id, sample, scenario, controller, seed, factors),
the metrics of :func:`metrics` over the true errors, ``completed``/``error`` (a step
the FMUs refused ends that run, not the sweep) and ``worker_pid``.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import tempfile
import threading
from pathlib import Path

import numpy as np
from distributed.diagnostics.plugin import WorkerPlugin

#: The variables recorded for a run's metrics.
RECORD = ["true_e_y", "true_e_phi", "delta", "a_y", "h", "barrier_active", "status"]
#: Tolerance on |e_y| of ``min_h_true_tol`` (issue 13's criterion), m.
E_Y_TOLERANCE = 0.02
#: Roles of the two archives in a bundle, and their file names on the worker.
ROLES = {"controller": "LaneKeepingController.fmu", "plant": "BicyclePlant.fmu"}


class BundleError(RuntimeError):
    """An FMU bundle is incomplete, corrupt (digest mismatch) or not on this worker.

    (A ``RuntimeError`` of its own so that this module needs no more of lanekeep than
    it runs; :class:`lanekeep.errors.SweepError` is the client's counterpart.)
    """


def sha256(data: bytes) -> str:
    """Hex SHA-256 digest of ``data``."""
    return hashlib.sha256(data).hexdigest()


def _min(a: np.ndarray) -> float:
    """``Series.min()``: NaN skipped, NaN when nothing is left."""
    finite = a[~np.isnan(a)]
    return float(finite.min()) if finite.size else float("nan")


def metrics(df, dt: float, e_ym: float, e_phim: float) -> dict:
    """The row of a run: errors, steering rate, jerk, barrier activity, bound.

    ``min_h_true`` is the barrier function of Eq. (25) on the true errors,
    :math:`h = 1 - (e_y/e_{ym})^2 - (e_\\varphi/e_{\\varphi m})^2`; the bound is violated
    when it is negative at any step. ``min_h_true_tol`` is the same with
    :data:`E_Y_TOLERANCE` taken off :math:`|e_y|` (issue 13's "inside the ellipse with a
    2 cm tolerance on e_y"). Rates are first differences over ``dt``. ``df`` is the record,
    a DataFrame or a mapping of numpy columns (:meth:`CoSimulation.run_columns`).
    """
    ey, ephi = np.asarray(df["true_e_y"]), np.asarray(df["true_e_phi"])
    h_true = 1.0 - (ey / e_ym) ** 2 - (ephi / e_phim) ** 2
    ey_tol = np.maximum(np.abs(ey) - E_Y_TOLERANCE, 0.0)
    h_tol = 1.0 - (ey_tol / e_ym) ** 2 - (ephi / e_phim) ** 2
    d, ay = np.asarray(df["delta"]), np.asarray(df["a_y"])
    return {
        "peak_e_y": float(np.abs(ey).max()), "rms_e_y": float(np.sqrt(np.mean(ey ** 2))),
        "peak_e_phi": float(np.abs(ephi).max()),
        "rms_e_phi": float(np.sqrt(np.mean(ephi ** 2))),
        "peak_steer_rate": float(np.abs(np.diff(d)).max() / dt) if len(d) > 1 else 0.0,
        "peak_lateral_jerk": float(np.abs(np.diff(ay)).max() / dt) if len(ay) > 1 else 0.0,
        "barrier_time": float(np.asarray(df["barrier_active"]).sum() * dt),
        "min_h": _min(np.asarray(df["h"], dtype=float)), "min_h_true": float(h_true.min()),
        "min_h_true_tol": float(h_tol.min()),
        "bound_violated": bool(h_true.min() < 0.0),
        "lane_lost_time": float((np.asarray(df["status"]) == 2).sum() * dt),
        "steps": len(ey),
    }


_CURRENT = threading.local()   # per thread: the Simulations that ran last


class Simulations:
    """One reusable FMU pair per thread and per pair of archive paths.

    The first run on a thread instantiates a :class:`~lanekeep.system.cosim.CoSimulation`;
    later runs ``fmi2Reset`` it with their start values. A run whose step the FMUs
    refused closes its pair (the instances refuse further steps); the next run starts
    a new one. A thread keeps the pairs of one Simulations only: when another's run
    comes (a later sweep with other FMUs on a long-lived cluster), the previous one's
    pairs on this thread are freed, so a worker holds one pair per thread.
    """

    def __init__(self) -> None:
        self._local = threading.local()

    def __reduce__(self):                 # FMU instances do not travel: a copy starts empty
        return (Simulations, ())

    def _cache(self) -> dict:
        if not hasattr(self._local, "sims"):
            self._local.sims = {}
        return self._local.sims

    def run(self, task: dict, controller_fmu: str, plant_fmu: str,
            workdir: str | None = None) -> dict:
        """Run ``task`` (see :func:`lanekeep.study.sweep.task_of`) and return its row; a
        new pair is extracted into ``workdir`` (default: the system's temporary folder)."""
        from lanekeep.system.cosim import CosimError, CoSimulation

        # the FMUs' status messages stay in the instance (sim.ctrl.messages), not on stderr
        quiet = logging.getLogger("lanekeep.fmu")
        if quiet.level != logging.ERROR:      # setLevel clears every logger's cache: once
            quiet.setLevel(logging.ERROR)
        last = getattr(_CURRENT, "sims", None)
        if last is not self:
            if last is not None:
                last.close()
            _CURRENT.sims = self
        sims, key = self._cache(), (controller_fmu, plant_fmu)
        for k in [k for k in sims if k != key]:    # one pair per thread
            sims.pop(k).close()
        ctrl, plant = task["controller_parameters"], task["plant_parameters"]
        sim = sims.get(key)
        if sim is None:
            from lanekeep.system.cosim3 import CoSimulation3, fmi_version

            master = CoSimulation3 if fmi_version(Path(controller_fmu)) == "3.0" else \
                CoSimulation
            sim = sims[key] = master(controller_fmu, plant_fmu, controller_parameters=ctrl,
                                     plant_parameters=plant, record=RECORD, workdir=workdir)
        else:
            sim.reset(ctrl, plant)
        error = ""
        try:
            df = sim.run_columns(task["stop_time"])
        except CosimError as exc:             # a refused step ends the run, not the sweep
            df, error = exc.partial, str(exc)
            sims.pop(key).close()
        row = dict(task["row"])
        row.update(metrics(df, sim.dt, ctrl["e_ym"], ctrl["e_phim"]))
        row["completed"], row["error"] = not error, error
        row["worker_pid"] = os.getpid()
        return row

    def close(self) -> None:
        """Free this thread's FMU pairs (other threads' pairs go with the process)."""
        for sim in self._cache().values():
            sim.close()
        self._cache().clear()


class FMUBundle(WorkerPlugin):
    """A worker plugin carrying the sweep's two FMU archives as bytes.

    Parameters
    ----------
    archives : dict
        ``{"controller": bytes, "plant": bytes}``, the archives' content.
    digests : dict, optional
        Expected SHA-256 hex digests per role; default: those of ``archives`` (the
        client computes them from the files it read, see :func:`bundle_from_files`).

    The plugin's ``name`` holds the digests, so a sweep of other FMUs registers another
    bundle and a repeated registration of the same FMUs replaces the bundle by an equal
    one.
    """

    def __init__(self, archives: dict[str, bytes], digests: dict[str, str] | None = None):
        if set(archives) != set(ROLES):
            raise BundleError(f"an FMU bundle needs the archives {sorted(ROLES)}, got "
                              f"{sorted(archives)}")
        for role, data in archives.items():
            if not isinstance(data, (bytes, bytearray)) or not data:
                raise BundleError(f"the {role} archive must be non-empty bytes")
        self.archives = {r: bytes(archives[r]) for r in ROLES}
        self.digests = dict(digests) if digests is not None else \
            {r: sha256(b) for r, b in self.archives.items()}
        if set(self.digests) != set(ROLES):
            raise BundleError(f"digests needed for {sorted(ROLES)}, got {sorted(self.digests)}")
        combined = sha256("".join(self.digests[r] for r in ROLES).encode())
        self.name = f"lanekeep-fmus-{combined[:16]}"
        self.paths: dict[str, str] = {}
        self.folder: str | None = None
        self.sims = Simulations()

    def setup(self, worker=None) -> None:
        """Write the archives into a new temporary folder and check their digests."""
        base = getattr(worker, "local_directory", None)
        self.folder = tempfile.mkdtemp(prefix="lanekeep_fmus_", dir=base)
        try:
            for role, fname in ROLES.items():
                path = Path(self.folder) / fname
                path.write_bytes(self.archives[role])
                got = sha256(path.read_bytes())
                if got != self.digests[role]:
                    raise BundleError(f"the {role} FMU arrived corrupt: SHA-256 {got}, "
                                      f"expected {self.digests[role]}")
                self.paths[role] = str(path)
        except BaseException:
            shutil.rmtree(self.folder, ignore_errors=True)
            raise
        self.archives = {}                    # the files hold them now

    def teardown(self, worker=None) -> None:
        """Free the FMU pairs and remove the folder."""
        try:
            self.sims.close()
        finally:
            if self.folder:
                shutil.rmtree(self.folder, ignore_errors=True)

    def run(self, task: dict) -> dict:
        """Run ``task`` on this worker's copy of the FMUs."""
        if not self.paths:
            raise BundleError(f"{self.name} is not set up on this worker")
        return self.sims.run(task, self.paths["controller"], self.paths["plant"],
                             workdir=self.folder)


def bundle_from_files(controller_fmu, plant_fmu) -> FMUBundle:
    """Read both archives (once, on the client) into a bundle."""
    archives = {"controller": Path(controller_fmu).read_bytes(),
                "plant": Path(plant_fmu).read_bytes()}
    return FMUBundle(archives)


def run_batch(tasks: list[dict], bundle: str) -> list[dict]:
    """The Dask task of a few runs: each of ``tasks`` on the worker's plugin named
    ``bundle``, in order; their rows."""
    from distributed import get_worker

    plugin = get_worker().plugins.get(bundle)
    if not isinstance(plugin, FMUBundle):
        raise BundleError(f"no FMU bundle {bundle!r} on this worker (was it registered?)")
    return [plugin.run(task) for task in tasks]
