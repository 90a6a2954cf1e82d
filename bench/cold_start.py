#!/usr/bin/env python3
"""What a user pays from a cold start: one command or one library call in a fresh process,
against the engines a user would pick instead, on the same SSP and case.

Each row runs in a new Python process per round (rounds interleaved, so a drift of this
machine's speed hits every row alike); the figures are the median over rounds of the
whole process's wall time and peak memory (``os.wait4``), and for library rows also the
call alone (timed inside the child, after its imports). Ratios are per round, then the
median. The case is the package's default (``SystemStructure.ssd``: the preview
controller on the paper's road), 60 s, the native FMUs of ``dist/``.

lanekeep's modules (and the baseline's) are byte-compiled first, as ``pip install`` does
for an installed package: a checkout imported with ``PYTHONDONTWRITEBYTECODE=1`` in the
environment has no ``.pyc`` files for them, and every round would pay for compiling its
sources (about 80 ms on this machine), which no installed package pays.

With ``--baseline SRC`` the ``simulate_system`` row is run a second time, interleaved,
with ``SRC`` (another checkout's ``src/``) first on ``PYTHONPATH``: the before and after of
a change in the same rounds. ``--only`` keeps the rows named (comma-separated).

Usage: python bench/cold_start.py [--dist dist] [--rounds 7] [--stop-time 60]
       [--baseline SRC] [--only simulate_system,libcosim_from_ssp]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LIBRARY_CALLS = {
    # the lanekeep calls return a DataFrame: pandas is imported with them, as a user of the
    # result has it (the CLI row imports none: it writes numpy columns)
    "simulate_system": (
        "import pandas\nfrom lanekeep.system.cosim import simulate_system\n",
        "simulate_system(D + '/LaneKeepingController.fmu', D + '/BicyclePlant.fmu', STOP)\n"),
    "run_ssp": (
        "import pandas\nfrom lanekeep.system.ssp import run_ssp\nimport lanekeep.system.cosim\n",
        "run_ssp(D + '/LaneKeeping.ssp', None, STOP)\n"),
    "libcosim_from_ssp": (
        "from libcosimpy.CosimExecution import CosimExecution\n"
        "from libcosimpy.CosimLogging import CosimLogLevel, log_output_level\n"
        "log_output_level(CosimLogLevel.ERROR)\n",
        "ex = CosimExecution.from_ssp_file(D + '/LaneKeeping.ssp', step_size=40_000_000)\n"
        "ex.simulate_until(int(STOP * 1e9))\n"),
    "fmpy_simulate_ssp": (
        "from fmpy.ssp.simulation import simulate_ssp\n",
        "simulate_ssp(D + '/LaneKeeping.ssp', stop_time=STOP, step_size=0.04)\n"),
}


BASE = "simulate_system (baseline)"


def child_code(name: str, dist: str, stop: float) -> str:
    setup, call = LIBRARY_CALLS[name]
    return (f"import time\nD, STOP = {dist!r}, {stop!r}\n{setup}"
            f"t = time.perf_counter()\n{call}"
            "print(f'CALL {time.perf_counter() - t!r}')\n")


def run(argv: list[str], cwd: str, env: dict | None = None) -> tuple[float, float, float | None]:
    """(wall s, peak MiB, the call's s or None) of one fresh process."""
    t = time.perf_counter()
    p = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                         env=env)
    out = p.stdout.read().decode() if p.stdout else ""
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(argv)} failed")
    call = next((float(x.split()[1]) for x in out.splitlines() if x.startswith("CALL ")), None)
    return wall, usage.ru_maxrss / 1024.0, call


def byte_compile(packages: list[Path]) -> None:
    """``python -m compileall -q`` of each package folder (writes ``__pycache__`` beside the
    sources, as importing them would without ``PYTHONDONTWRITEBYTECODE``)."""
    for folder in packages:
        subprocess.run([sys.executable, "-m", "compileall", "-q", str(folder)], check=True,
                       stdout=subprocess.DEVNULL)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dist", default="dist")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--stop-time", type=float, default=60.0)
    ap.add_argument("--baseline", default=None,
                    help="another checkout's src/: its simulate_system in the same rounds")
    ap.add_argument("--only", default=None, help="comma-separated rows to run")
    a = ap.parse_args()
    dist = str(Path(a.dist).resolve())
    if not (Path(dist) / "LaneKeeping.ssp").is_file():
        raise SystemExit(f"no {dist}/LaneKeeping.ssp: run `python build_fmu.py` first")
    py = sys.executable
    spec = importlib.util.find_spec("lanekeep")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("lanekeep is not importable: `make venv`, or PYTHONPATH=src")
    byte_compile([Path(p) for p in spec.submodule_search_locations]
                 + ([Path(a.baseline) / "lanekeep"] if a.baseline else []))
    with tempfile.TemporaryDirectory() as tmp:
        rows = {
            "lanekeep --help": [py, "-m", "lanekeep.cli", "--help"],
            "lanekeep simulate (CSV written)": [
                py, "-m", "lanekeep.cli", "simulate", f"{dist}/LaneKeeping.ssp",
                "--stop-time", str(a.stop_time), "--out", f"{tmp}/sim", "--quiet"],
            # the same case named: the name is looked up in every SSD's bindings
            "... --parameter-set preview": [
                py, "-m", "lanekeep.cli", "simulate", f"{dist}/LaneKeeping.ssp",
                "--parameter-set", "preview", "--stop-time", str(a.stop_time), "--out",
                f"{tmp}/sim_named", "--quiet"],
            **{n: [py, "-c", child_code(n, dist, a.stop_time)] for n in LIBRARY_CALLS},
        }
        envs: dict[str, dict | None] = {n: None for n in rows}
        if a.baseline:
            rows[BASE] = rows["simulate_system"]
            envs[BASE] = dict(os.environ, PYTHONPATH=os.pathsep.join(
                [str(Path(a.baseline).resolve())] + [p for p in [os.environ.get(
                    "PYTHONPATH")] if p]))
        if a.only:
            keep = set(a.only.split(",")) | ({BASE} if a.baseline else set())
            rows = {n: v for n, v in rows.items() if n in keep}
        got: dict[str, list] = {n: [] for n in rows}
        for _ in range(a.rounds):
            for name, argv in rows.items():
                got[name].append(run(argv, tmp, envs[name]))
    med = {n: [statistics.median(x[i] for x in v) if v[0][i] is not None else None
               for i in range(3)] for n, v in got.items()}
    print(f"{a.rounds} interleaved rounds, {a.stop_time:g} s of the default case, "
          f"{Path(dist).name}/ native FMUs; medians")
    print(f"{'row':34} {'process s':>10} {'peak MiB':>9} {'call s':>8}")
    for n, (wall, mem, call) in med.items():
        print(f"{n:34} {wall:10.3f} {mem:9.1f} " + (f"{call:8.4f}" if call else f"{'':8}"))

    def ratio(x: str, y: str, i: int) -> float:
        return statistics.median(b[i] / a_[i] for a_, b in zip(got[x], got[y]))

    print("ratios (median of per-round ratios; > 1: lanekeep faster)")
    for text, x, y, i in (
            ("simulate_system call vs libcosim from the SSP, call:   ", "simulate_system",
             "libcosim_from_ssp", 2),
            ("baseline's simulate_system vs libcosim, call:          ", BASE,
             "libcosim_from_ssp", 2),
            ("simulate_system call vs the baseline's, call:          ", "simulate_system",
             BASE, 2),
            ("run_ssp call vs FMPy simulate_ssp, call:               ", "run_ssp",
             "fmpy_simulate_ssp", 2),
            ("lanekeep simulate process vs libcosim process:         ",
             "lanekeep simulate (CSV written)", "libcosim_from_ssp", 0),
            ("lanekeep simulate process vs FMPy simulate_ssp process:",
             "lanekeep simulate (CSV written)", "fmpy_simulate_ssp", 0)):
        if x in got and y in got:
            print(f"  {text} {ratio(x, y, i):.2f}x")


if __name__ == "__main__":
    main()
