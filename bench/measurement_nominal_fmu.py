"""Nominal runs through the native FMU pair (issue 23): active steps and peak |e_y| of
preview behind each safeguard mode on the three roads' plant sets (the SSP's cases).

Run:  PYTHONPATH=src .venv/bin/python bench/measurement_nominal_fmu.py
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path

from lanekeep.fmi.flavors import build_native_pair
from lanekeep.study import cases
from lanekeep.study.scenarios import SCENARIOS
from lanekeep.system.cosim import simulate_system

ROADS = {"paper_road": 20.0, "open_road": SCENARIOS["open_road"].duration(),
         "test_track": SCENARIOS["test_track"].duration()}


def main() -> None:
    logging.disable(logging.WARNING)
    with tempfile.TemporaryDirectory() as tmp:
        pair = build_native_pair(Path(tmp), cross=False)
        print("| plant set | case | active steps | peak abs(true e_y) [m] |")
        print("| --- | --- | --- | --- |")
        for road, stop in ROADS.items():
            for case in ("preview", "preview_barrier", "preview_robust", "preview_measurement",
                         "pd_robust", "pd_measurement"):
                df = simulate_system(pair["controller"], pair["plant"], stop,
                                     controller_parameters=cases.CONTROLLER_SETS[case],
                                     plant_parameters=cases.PLANT_SETS[road])
                print(f"| {road} | {case} | {int(df['barrier_active'].sum())} | "
                      f"{df['true_e_y'].abs().max():.4f} |", flush=True)


if __name__ == "__main__":
    main()
