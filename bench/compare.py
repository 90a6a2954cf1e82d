"""Head-to-head: preview, PD and MPC, each bare, with the closed-form barrier, with
the CBF-QP, or with the robust safeguard (lanekeep.control.robust_barrier), on the same plants and scenarios, in one process.

Run:  .venv/bin/python bench/compare.py

Per scenario (nominal plant and sensors, the paper's tuning, e_ym = 0.3 m), for each
law x safeguard: peak and RMS e_y, the cost J of Eq. (9) on the true errors
(J = 1/2 sum q_ey e_y^2 + q_ephi e_phi^2 + R delta^2; q_dey = q_dephi = 0 in this
tuning), peak steering rate, time the safeguard changed the command, and the compute of
one controller step (median and 99th percentile). Ratios are against the preview law
without safeguard, measured in the same run.
"""

from __future__ import annotations

import platform
import statistics

import numpy as np

from lanekeep.control.baselines import make_controller
from lanekeep.sim.loop import run_closed_loop
from lanekeep.study.scenarios import SCENARIOS
from lanekeep.world.camera import Camera

LAWS = ("preview", "pd", "mpc")
GUARDS = ("none", "closed_form", "qp", "robust")


def run(spec, law, guard):
    sc = spec.library_scenario()
    ctrl = make_controller(law, guard, sc.setup, sc.tuning)    # robust: Setup.safeguard_mode
    times: list[float] = []
    n = int(round(sc.stop_time / sc.setup.dt))
    df = run_closed_loop(ctrl, sc.make_plant(), Camera(sc.camera, sc.setup.dt), n,
                         step_times=times)
    t = sc.tuning
    J = 0.5 * float(np.sum(t.q[0] * df["true_e_y"] ** 2 + t.q[2] * df["true_e_phi"] ** 2
                           + t.R * df["delta"] ** 2))
    ts = sorted(times)
    return {"peak": df["true_e_y"].abs().max(), "rms": np.sqrt(np.mean(df["true_e_y"] ** 2)),
            "J": J, "rate": np.abs(np.diff(df["delta"])).max() / sc.setup.dt,
            "active": df["barrier_active"].sum() * sc.setup.dt,
            "med": statistics.median(ts), "p99": ts[int(0.99 * len(ts))]}


def main() -> None:
    print(f"# bench/compare.py  (python {platform.python_version()})\n")
    for name, spec in SCENARIOS.items():
        rows = {(lw, g): run(spec, lw, g) for lw in LAWS for g in GUARDS}
        base = rows[("preview", "none")]
        print(f"## {name}: {spec.description}\n")
        print("| law | safeguard | peak e_y [m] | RMS e_y [m] | J | J / preview | peak rate "
              "[rad/s] | safeguard active [s] | step median [us] | step p99 [us] | "
              "median / preview |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for (lw, g), r in rows.items():
            print(f"| {lw} | {g} | {r['peak']:.3f} | {r['rms']:.3f} | {r['J']:.4g} | "
                  f"{r['J'] / base['J']:.2f} | {r['rate']:.3f} | {r['active']:.2f} | "
                  f"{1e6 * r['med']:.0f} | {1e6 * r['p99']:.0f} | {r['med'] / base['med']:.1f} |")
        print()


if __name__ == "__main__":
    main()
