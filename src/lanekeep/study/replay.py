"""``lanekeep replay RESULTS RUN_ID``: one run of a sweep again, with its whole record.

The run is rebuilt from its row (scenario, controller, camera seed, the factors' drawn
values, latency compensation) and, for a dataset folder, the stop time of its manifest's
plan; it runs on the two FMUs of ``--fmus`` as a sweep's worker would
(:func:`lanekeep.study.sweep.task_of`), and its record is written as CSV with a plot. The
replayed metrics are compared with the row's: on the FMUs the sweep ran (same digests)
they are the same, bit for bit.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from lanekeep.errors import ParameterError
from lanekeep.study.sweep import FACTORS, RunSpec, task_of


@dataclass(frozen=True)
class Replay:
    """What :func:`replay` wrote and found."""

    csv: Path
    png: Path
    row: dict            # the sweep's row
    replayed: dict       # the same metrics, from the replayed record

    @property
    def same(self) -> bool:
        """The replayed peak |e_y| and min h are those of the row, bit for bit."""
        return all(self.row[k] == self.replayed[k] for k in ("peak_e_y", "min_h_true"))


def spec_of(row: dict, stop_time: float | None = None) -> RunSpec:
    """The :class:`~lanekeep.study.sweep.RunSpec` of a sweep's row."""
    factors = tuple((f, float(row[f])) for f in FACTORS if f in row and pd.notna(row[f]))
    return RunSpec(int(row["run_id"]), int(row["sample"]), str(row["scenario"]),
                   str(row["controller"]), int(row["seed"]), factors,
                   bool(row.get("compensate_latency", False)), stop_time)


def _stop_time(results: Path) -> float | None:
    """The plan's stop time of a dataset folder (None: the scenario's length)."""
    from lanekeep.study.sweep_store import MANIFEST, read_manifest

    if results.is_dir() and (results / MANIFEST).is_file():
        value = read_manifest(results).get("plan", {}).get("stop_time")
        return None if value is None else float(value)
    return None


def replay(results, run_id: int, fmus, out) -> Replay:
    """Run ``run_id`` of the sweep in ``results`` again on the FMUs in the folder ``fmus``;
    write ``run-<id>.csv`` and ``run-<id>.png`` into ``out``."""
    from lanekeep.study.plots import plot_run
    from lanekeep.study.report import read_results
    from lanekeep.study.sweep_worker import ROLES, metrics
    from lanekeep.system.cosim import CoSimulation

    results, fmus, out = Path(results), Path(fmus), Path(out)
    df = read_results(results)
    for col in ("run_id", "seed"):
        if col not in df.columns:
            raise ParameterError(f"{results.name}: no {col} column, so no run can be replayed")
    hit = df[df["run_id"] == run_id]
    if hit.empty:
        raise ParameterError(f"{results.name}: no run {run_id} (run ids "
                             f"{df['run_id'].min()} to {df['run_id'].max()})")
    row = hit.iloc[0].to_dict()
    paths = {r: fmus / name for r, name in ROLES.items()}
    for p in paths.values():
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such FMU (build them with build_fmu.py --out "
                                    f"{fmus}, or give --fmus)")
    task = task_of(spec_of(row, _stop_time(results)))
    ctrl = task["controller_parameters"]
    quiet = logging.getLogger("lanekeep.fmu")      # as in a sweep: status messages kept
    level = quiet.level                              # in the instance, not on stderr
    quiet.setLevel(logging.ERROR)
    try:
        sim = CoSimulation(paths["controller"], paths["plant"], controller_parameters=ctrl,
                           plant_parameters=task["plant_parameters"])
        try:
            rec = sim.run(task["stop_time"])
        finally:
            sim.close()
    finally:
        quiet.setLevel(level)
    again = metrics(rec, sim.dt, ctrl["e_ym"], ctrl["e_phim"])
    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"run-{run_id}.csv"
    rec.to_csv(csv, index=False)
    png = plot_run(rec, out / f"run-{run_id}.png", e_ym=ctrl["e_ym"],
                   title=f"{results.name}: run {run_id}, {row['controller']}, sample "
                         f"{row['sample']}, seed {row['seed']}")
    return Replay(csv, png, row, again)
