"""Benchmark: closed-form preview design (Eq. 18-23) against the augmented DARE, and
the per-step cost of LaneKeepingController.step().

Run:  .venv/bin/python bench/gains.py   (or `make bench`)

Reports medians of repeated timings in this process, and ratios against a
baseline measured in the same run:
* design: augmented (N+5)-state DARE (the baseline) over closed form, at N = 25, 50, 100,
  with the growth of each from N = 25 to N = 100;
* step(): the full controller step over the bare law evaluation -Kb@x + Kf@c
  (two numpy dot products: the floor of any implementation of Eq. 20 in numpy).
"""

from __future__ import annotations

import platform
import statistics
import timeit

import numpy as np

from lanekeep.control.controller import LaneKeepingController, Measurement
from lanekeep.control.lane import MarkerObservation
from lanekeep.control.preview import cached_gain_table, design_preview, design_preview_augmented
from lanekeep.control.vehicle import VehicleParams

Q = np.diag([1.0, 0.0, 1.0, 0.0])


def median_time(fn, number: int, repeat: int = 7) -> float:
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number


def main() -> None:
    v = VehicleParams()
    print(f"# bench/gains.py  (python {platform.python_version()}, numpy {np.__version__})\n")
    print("| N | closed form [ms] | augmented DARE [ms] | ratio DARE/closed |")
    print("| --- | --- | --- | --- |")
    t_cf, t_ar = {}, {}
    for N in (25, 50, 100):
        t_cf[N] = median_time(lambda: design_preview(v, 20.0, Q, 1000.0, N), 20)
        t_ar[N] = median_time(lambda: design_preview_augmented(v, 20.0, Q, 1000.0, N), 3, 5)
        print(f"| {N} | {1e3 * t_cf[N]:.3f} | {1e3 * t_ar[N]:.1f} | {t_ar[N] / t_cf[N]:.0f} |")
    print(f"\ngrowth N=25 -> 100: closed form x{t_cf[100] / t_cf[25]:.2f}, "
          f"augmented DARE x{t_ar[100] / t_ar[25]:.1f}\n")

    ctrl = LaneKeepingController()
    c = np.full(101, 0.004)
    m = Measurement(MarkerObservation(1.7, -0.01, 0.004, 0.0),
                    MarkerObservation(-1.9, -0.01, 0.004, 0.0), c, 20.0, 0.08, 0.01)
    Kb, Kf = ctrl.gain_table.at(20.0)[:2]
    x = np.array([0.1, 0.0, 0.01, 0.0])
    t_law = median_time(lambda: -Kb @ x + Kf @ c[:51], 20000)
    t_step = median_time(lambda: ctrl.step(m), 2000)
    t_retune = median_time(lambda: (ctrl.update(R=1001.0), ctrl.update(R=1000.0),
                                    cached_gain_table.cache_clear()), 3, 5) / 2
    print("| controller | median [us] | ratio to bare law |")
    print("| --- | --- | --- |")
    print(f"| bare law -Kb@x + Kf@c (baseline) | {1e6 * t_law:.2f} | 1 |")
    print(f"| LaneKeepingController.step() | {1e6 * t_step:.1f} | {t_step / t_law:.0f} |")
    print(f"| retune (gain table over {ctrl.gain_table.speeds.size} speeds, N = 50) | "
          f"{1e6 * t_retune:.0f} | {t_retune / t_law:.0f} |")


if __name__ == "__main__":
    main()
