#!/usr/bin/env python3
"""Are two native FMU pairs' outputs equal bit for bit? Every controller case of
lanekeep.study.cases on every plant set, nominal and with a noisy, delayed, dropping camera
on the bicycle model, 30 s each, every recorded column.

Usage: python bench/equal_outputs.py record DIR OUT.npz   (DIR holds the two FMUs)
       python bench/equal_outputs.py compare A.npz B.npz
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import numpy as np

NOISY = {"noise_ey": 0.04, "noise_ephi": 0.004, "noise_c": 1.5e-4, "seed": 11, "latency": 0.12,
         "dropout": 0.2, "model": 1}


def record(folder: Path, out: str) -> None:
    from lanekeep.study.cases import CONTROLLER_SETS, PLANT_SETS
    from lanekeep.system.cosim import CoSimulation

    logging.disable(logging.CRITICAL)
    res = {}
    for pname, pset in PLANT_SETS.items():
        for variant, extra in (("nominal", {}), ("noisy", NOISY)):
            for cname, cset in CONTROLLER_SETS.items():
                with CoSimulation(folder / "LaneKeepingController.fmu",
                                  folder / "BicyclePlant.fmu", controller_parameters=cset,
                                  plant_parameters={**pset, **extra}) as sim:
                    for k, v in sim.run_columns(30.0).items():
                        res[f"{pname}/{variant}/{cname}/{k}"] = np.asarray(v, dtype=float)
    np.savez(out, **res)
    print(f"{len(res)} arrays")


def compare(a_path: str, b_path: str) -> None:
    a, b = np.load(a_path), np.load(b_path)
    common = sorted(set(a.files) & set(b.files))
    only = sorted(set(a.files) ^ set(b.files))
    bad = [k for k in common if a[k].shape != b[k].shape
           or not np.array_equal(a[k], b[k], equal_nan=True)]
    for k in bad[:10]:
        print("differs:", k)
    print(f"{len(common)} arrays in both, {len(bad)} differ; {len(only)} in one only")


if __name__ == "__main__":
    if len(sys.argv) != 4 or sys.argv[1] not in ("record", "compare"):
        sys.exit(__doc__)
    if sys.argv[1] == "record":
        record(Path(sys.argv[2]), sys.argv[3])
    else:
        compare(sys.argv[2], sys.argv[3])
