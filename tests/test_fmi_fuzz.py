"""Randomised FMI call sequences against both flavors (issues 11 and 12), in child
processes in batches: a crash or a hang is caught with the seed being run.

The slow suite runs 200 and 2,000 sequences per FMU and flavor. What each sequence does
and the contract checked: tests/fmi_fuzz.py (the same driver for both flavors: it speaks
FMI 2.0 only).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
BATCH = 100
#: seconds per batch of 100 sequences: a hang (an unbounded step) ends the batch
TIMEOUT = 240


@pytest.fixture(scope="module")
def extracted(fmus, tmp_path_factory):
    out = {}
    for name, path in fmus.items():
        folder = tmp_path_factory.mktemp(f"fuzz_{name}")
        with zipfile.ZipFile(path) as z:
            z.extractall(folder)
        out[name] = folder
    return out


def fuzz(folder: Path, first: int, count: int, tmp: Path) -> list[str]:
    breaks = []
    for start in range(first, first + count, BATCH):
        n = min(BATCH, first + count - start)
        progress = tmp / f"progress_{start}"
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE), *sys.path]))
        try:
            proc = subprocess.run([sys.executable, str(HERE / "fmi_fuzz.py"), str(folder),
                                   str(start), str(n), str(progress)], capture_output=True,
                                  text=True, timeout=TIMEOUT, env=env)
        except subprocess.TimeoutExpired:
            breaks.append(f"hang: batch from seed {start} timed out at seed "
                          f"{progress.read_text() if progress.exists() else '?'}")
            continue
        if proc.returncode != 0:
            seed = progress.read_text() if progress.exists() else "?"
            breaks.append(f"crash (exit {proc.returncode}) at seed {seed}: "
                          f"{proc.stderr[-500:]}")
            continue
        breaks += json.loads(proc.stdout.strip().splitlines()[-1])["breaks"]
    return breaks


@pytest.fixture(scope="module")
def extracted_flavors(flavor_fmus, tmp_path_factory):
    """flavor -> {"controller", "plant"} -> the extracted FMU folder."""
    out: dict = {}
    for flavor, pair in flavor_fmus.items():
        for name, path in pair.items():
            folder = tmp_path_factory.mktemp(f"fuzz_{flavor}_{name}")
            with zipfile.ZipFile(path) as z:
                z.extractall(folder)
            out.setdefault(flavor, {})[name] = folder
    return out


@pytest.mark.slow
@pytest.mark.parametrize("flavor", ["python", "native"])
@pytest.mark.parametrize("fmu", ["controller", "plant"])
def test_fuzz_200_sequences(extracted_flavors, tmp_path, flavor, fmu):
    assert fuzz(extracted_flavors[flavor][fmu], 0, 200, tmp_path) == []


@pytest.mark.slow
@pytest.mark.parametrize("flavor", ["python", "native"])
@pytest.mark.parametrize("fmu", ["controller", "plant"])
def test_fuzz_2000_sequences(extracted_flavors, tmp_path, flavor, fmu):
    assert fuzz(extracted_flavors[flavor][fmu], 10_000, 2000, tmp_path) == []
