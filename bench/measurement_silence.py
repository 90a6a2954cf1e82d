"""Silence of the safeguards behind preview on the three nominal roads (issue 23).

Run:  PYTHONPATH=src .venv/bin/python bench/measurement_silence.py

Nominal, delay-free, default bounds, preview law: the steps each safeguard mode acts, and
of those the steps where preview alone (no safeguard) stays below 0.2 m for the next second
(where a safeguard that knows its sensor has no reason to act), with the distance along
the road of the latter.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lanekeep.sim.loop import simulate
from lanekeep.study.paper import PAPER_TUNING, paper_scenario
from lanekeep.study.scenarios import get

WINDOW = 25                      # steps: 1 s at 0.04 s
CALM = 0.2                       # m


def main() -> None:
    print("| road | preview alone, peak [m] | mode | active steps | of those, preview alone "
          "below 0.2 m for 1 s | where [m] |")
    print("| --- | --- | --- | --- | --- | --- |")
    for road in ("paper", "open_road", "test_track"):
        base = paper_scenario() if road == "paper" else get(road).library_scenario(
            tuning=PAPER_TUNING)
        ref = simulate(base.with_tuning(preview_enabled=True, barrier_enabled=False))
        ey = ref["true_e_y"].abs().to_numpy()
        calm = np.array([ey[i:i + WINDOW].max() for i in range(len(ey))]) < CALM
        for mode in ("paper", "robust", "measurement"):
            df = simulate(replace(base, setup=replace(base.setup, safeguard_mode=mode))
                          .with_tuning(preview_enabled=True, barrier_enabled=True))
            act = df["barrier_active"].to_numpy()
            quiet = act & calm[:len(act)]
            s = df["s"].to_numpy()[quiet]
            where = f"{s.min():.0f}-{s.max():.0f}" if len(s) else "-"
            print(f"| {road} | {ey.max():.3f} | {mode} | {int(act.sum())} | {int(quiet.sum())} "
                  f"| {where} |")


if __name__ == "__main__":
    main()
