"""The plain C host of the tests (tests/native/fmi_host.c): compiled once per session (the
``host`` fixture of conftest.py), configured by a text file of ``fmu``/``link``/``record``/
``param`` lines, run in a clean environment (no PYTHONPATH, PYTHONHOME or LD_PRELOAD)."""

from __future__ import annotations

import io
import shutil
import subprocess
from pathlib import Path

from fmu_helpers import ROOT

HOST_SRC = ROOT / "tests" / "native" / "fmi_host.c"
CLEAN = {"PATH": "/usr/bin:/bin"}
#: what a coupled-pair run records: (name, slot) with the controller in slot 0, the plant in 1
PAIR_RECORDS = (("true_e_y", 1), ("true_e_phi", 1), ("delta", 0), ("h", 0), ("delta_star", 0))


def compile_host(folder: Path) -> Path:
    """fmi_host.c compiled with the system cc into ``folder``."""
    from lanekeep.fmi.build import fmi_headers

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("no C compiler: the C host needs cc (the native build needs it too)")
    exe = folder / "fmi_host"
    subprocess.run([cc, "-std=c11", "-O2", "-Wall", "-Werror", "-I", str(fmi_headers()), "-o",
                    str(exe), str(HOST_SRC), "-ldl"], check=True)
    return exe


def fmu_line(slot: int, unpacked) -> str:
    """The ``fmu`` line of an extracted FMU (native_fmu_helpers.Unpacked)."""
    return f"fmu {slot} {unpacked.dir} {unpacked.identifier} {unpacked.guid}"


def pair_lines(controller, plant) -> list[str]:
    """Controller (slot 0) and plant (slot 1) coupled both ways, recording PAIR_RECORDS."""
    c, p = controller.vr, plant.vr
    lines = [fmu_line(0, controller), fmu_line(1, plant)]
    lines += [f"link 1 {p[n]} 0 {c[n]}" for n in c
              if n in p and controller.var[n].causality == "input"]
    lines.append(f"link 0 {c['delta']} 1 {p['delta']}")
    lines += [f"record {slot} {(c, p)[slot][n]} {n}" for n, slot in PAIR_RECORDS]
    return lines


def write_config(lines: list[str], work: Path, name: str = "host.cfg") -> Path:
    cfg = work / name
    cfg.write_text("\n".join(lines) + "\n")
    return cfg


def run_host(host: Path, cfg: Path, steps, h: float = 0.04, env: dict | None = None,
             timeout: float = 120) -> subprocess.CompletedProcess:
    """``steps`` steps of ``h`` in the host (``env``: CLEAN unless given)."""
    return subprocess.run([str(host), str(cfg), str(steps), repr(h)],
                          env=CLEAN if env is None else env, capture_output=True, text=True,
                          timeout=timeout)


def host_output(res: subprocess.CompletedProcess):
    """The records of a run that exited 0, as a DataFrame (one row a step)."""
    import pandas as pd

    assert res.returncode == 0, res.stderr[-2000:]
    return pd.read_csv(io.StringIO(res.stdout))
