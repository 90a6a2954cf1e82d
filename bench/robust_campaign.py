"""Campaign of issues 13 and 23 through the sweep: the paper's, the robust and the
measurement-robust safeguard, and the tracking design, on the same seeded draws, on the
native FMUs.

Run:  .venv/bin/python bench/robust_campaign.py [--samples 1000] [--track-samples 250]
      [--workers 2] [--out docs/campaign/robust] [--measurement] [--scenarios a,b]

``--measurement`` adds the measurement-robust cases (``*_measurement``, safeguard_mode 2)
and writes issue 23's table (outside the ellipse, worse than the same law without a
safeguard, per scenario, latency setting and controller) into ``<out>/measurement.md``.

Every scenario is swept with every factor varied (lanekeep.study.sweep.plan, seed 2026),
with the camera latency not compensated and compensated (``sensor_latency`` told to the
controller); each draw runs every controller case (paired). The controller cases are
those of lanekeep.study.cases: preview / PD, each with no safeguard, the paper's barrier
(Eq. 25-35) and the robust one (lanekeep.control.robust_barrier, R1-R6); on the test
track also the tracking design (lanekeep.control.tracking_design, T1-T4) alone and with
the robust safeguard. Rows stream into ``<out>/<scenario>[_comp]_runs`` (resumable with
``lanekeep sweep --resume``), a report per sweep into ``<out>/<scenario>[_comp]/``, and
the issue's criteria, measured, into ``<out>/criteria.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]

from lanekeep.fmi.flavors import build_native_pair  # noqa: E402
from lanekeep.study.report import report  # noqa: E402
from lanekeep.study.sweep import plan, plan_info, run_sweep  # noqa: E402
from lanekeep.study.sweep_store import read_rows  # noqa: E402

SEED = 2026
BASE = ("preview", "preview_barrier", "preview_robust", "pd", "pd_barrier", "pd_robust")
TRACK = BASE + ("tracking", "tracking_robust")
MEAS = ("preview_measurement", "pd_measurement")
TRACK_MEAS = MEAS + ("tracking_measurement",)
WORSE = 0.01                  # issue 23: worse than the nominal law by more than 1 cm
E_YM = 0.3                    # the paper tuning's bound, m
TOL = 0.02                    # the tolerance on e_y for "inside the ellipse", m


def sweep(name: str, scenario: str, samples: int, comp: bool, controllers, fmus, out: Path,
          workers: int) -> tuple[pd.DataFrame, float]:
    specs = plan(scenario, samples, seed=SEED, controllers=list(controllers),
                 compensate_latency=comp)
    info = plan_info(scenario, samples, seed=SEED, controllers=list(controllers),
                     compensate_latency=comp)
    t0 = time.perf_counter()
    df = run_sweep(specs, fmus["controller"], fmus["plant"], workers=workers, progress=False,
                   out=out / f"{name}_runs", plan_info=info)
    wall = time.perf_counter() - t0
    report(out / f"{name}_runs", out / name)
    return df, wall


def paired(df: pd.DataFrame, a: str, b: str, col: str = "peak_e_y") -> pd.Series:
    """``col`` of controller ``a`` minus that of ``b`` on the same draws."""
    x = df[df.controller == a].set_index("sample")[col]
    y = df[df.controller == b].set_index("sample")[col]
    return (x - y).dropna()


def inside(df: pd.DataFrame, ctrl: str) -> pd.Series:
    """Runs of ``ctrl`` whose true state stayed inside the ellipse with TOL on e_y."""
    d = df[df.controller == ctrl]
    return d["min_h_true_tol"] >= 0.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--track-samples", type=int, default=250)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "campaign" / "robust")
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite criteria.md from the datasets already in --out")
    ap.add_argument("--measurement", action="store_true",
                    help="add the measurement-robust cases; write measurement.md")
    ap.add_argument("--scenarios", default="open_road,paper,test_track")
    ap.add_argument("--paper-samples", type=int, default=None,
                    help="with --measurement: draws of the paper's road (default --samples)")
    ap.add_argument("--controllers", default=None,
                    help="with --measurement: only these cases (those a scenario has)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="with --measurement: the rows of the cases not swept here are taken "
                         "from this earlier campaign's folder (the same seeded draws)")
    args = ap.parse_args(argv)
    if args.measurement:
        return measurement_campaign(args)
    args.out.mkdir(parents=True, exist_ok=True)
    lines = [f"# Issue 13 campaign (`bench/robust_campaign.py --samples {args.samples} "
             f"--track-samples {args.track_samples}`)", ""]
    names = [s + c for s in ("paper", "open_road", "test_track") for c in ("", "_comp")]
    walls_file = args.out / "walls.json"
    if args.report_only:
        res = {n: read_rows(args.out / f"{n}_runs") for n in names}
        walls = json.loads(walls_file.read_text(encoding="utf-8"))
    else:
        with tempfile.TemporaryDirectory() as tmp:
            fmus = build_native_pair(Path(tmp), cross=False)
            res, walls = {}, {}
            for scenario, n, ctrls in (("paper", args.samples, BASE),
                                       ("open_road", args.samples, BASE),
                                       ("test_track", args.track_samples, TRACK)):
                for comp in (False, True):
                    name = scenario + ("_comp" if comp else "")
                    res[name], walls[name] = sweep(name, scenario, n, comp, ctrls, fmus,
                                                   args.out, args.workers)
                    print(f"{name}: {len(res[name])} runs in {walls[name]:.0f} s", flush=True)
        walls_file.write_text(json.dumps(walls, indent=1), encoding="utf-8")
    lines += [f"| sweep | runs | wall on {args.workers} workers [s] |", "| --- | --- | --- |"]
    lines += [f"| {k} | {len(v)} | {walls[k]:.0f} |" for k, v in res.items()]
    lines += ["", "| criterion | goal | measured | met |", "| --- | --- | --- | --- |"]

    def row(text, goal, value, ok):
        lines.append(f"| {text} | {goal} | {value} | {'yes' if ok else '**no**'} |")

    pc = res["paper_comp"]
    ins = inside(pc, "pd_robust")
    row("paper, compensated: PD + robust inside the ellipse (2 cm on e_y)", ">= 99 %",
        f"{100 * ins.mean():.1f} %", ins.mean() >= 0.99)
    peak = pc[pc.controller == "pd_robust"]["peak_e_y"].max()
    row("paper, compensated: PD + robust max peak abs(e_y)", "< 0.5 m", f"{peak:.3f} m",
        peak < 0.5)
    worse = paired(pc, "preview_robust", "preview")
    row("paper, compensated: preview + robust minus preview, peak abs(e_y), worst run",
        "<= 1 cm", f"{100 * worse.max():.2f} cm", worse.max() <= 0.01)
    pu = res["paper"]
    for c in ("preview_robust", "pd_robust"):
        m = pu[pu.controller == c]["peak_e_y"].max()
        row(f"paper, not compensated: {c} max peak abs(e_y)", "< 1.0 m", f"{m:.3f} m", m < 1.0)
    ou = res["open_road"]
    broken = ou[ou.controller == "preview_robust"]["bound_violated"].mean()
    row("open road, not compensated: preview + robust breaks the ellipse", "<= 5 %",
        f"{100 * broken:.1f} %", broken <= 0.05)
    tc = res["test_track_comp"]
    for c in ("tracking", "tracking_robust"):          # the goal is the nominal run
        d = tc[tc.controller == c]                     # (tests/test_native_tracking.py)
        m, r = d["peak_e_y"].max(), d["peak_steer_rate"].max()
        row(f"test track, compensated, perturbed draws: {c} max peak abs(e_y) / max steer "
            "rate", "(nominal: < 0.4 m, <= 0.5 rad/s)", f"{m:.3f} m / {r:.3f} rad/s",
            m < 0.4 and r <= 0.5 + 1e-9)
    lines += ["", "Per sweep, controller: runs, bound broken [%], peak abs(e_y) mean / p95 / max "
              "[m], barrier active mean [s].", ""]
    lines += ["| sweep | controller | runs | broken [%] | peak mean | peak p95 | peak max | "
              "barrier [s] |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for k, df in res.items():
        for c, d in df.groupby("controller", sort=False):
            p = d["peak_e_y"]
            lines.append(f"| {k} | {c} | {len(d)} | {100 * d['bound_violated'].mean():.1f} | "
                         f"{p.mean():.3f} | {np.percentile(p, 95):.3f} | {p.max():.3f} | "
                         f"{d['barrier_time'].mean():.2f} |")
    (args.out / "criteria.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


def nominal_of(ctrl: str) -> str:
    """The same law without a safeguard: preview_measurement -> preview, ..."""
    return ctrl.split("_")[0]


def measurement_table(res: dict[str, pd.DataFrame]) -> list[str]:
    """Issue 23's table: per sweep and controller, the share of runs outside the ellipse
    (2 cm on e_y), the runs worse than the same law without a safeguard by more than 1 cm
    of peak abs(e_y) and the largest excess, the peaks and the time the safeguard acted."""
    out = ["| sweep | controller | runs | outside ellipse, 2 cm tolerance [%] | bound violated, "
           "no tolerance [%] | worse than nominal by > 1 cm | largest excess [m] | peak mean "
           "[m] | peak p95 [m] | peak max [m] | safeguard active, mean [s] |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for k, df in res.items():
        for c, d in df.groupby("controller", sort=False):
            p = d["peak_e_y"]
            nom = nominal_of(c)
            if nom != c and nom in set(df.controller):
                ex = paired(df, c, nom)
                worse, excess = f"{int((ex > WORSE).sum())}", f"{ex.max():+.4f}"
            else:
                worse = excess = "-"
            outside = 100 * (1.0 - inside(df, c).mean())
            out.append(f"| {k} | {c} | {len(d)} | {outside:.1f} | "
                       f"{100 * d['bound_violated'].mean():.1f} | {worse} | {excess} | "
                       f"{p.mean():.3f} | {np.percentile(p, 95):.3f} | {p.max():.3f} | "
                       f"{d['barrier_time'].mean():.2f} |")
    return out


def measurement_campaign(args) -> int:
    """The measurement-robust cases beside the paper's and the robust ones."""
    names, res, walls = [], {}, {}
    scenarios = args.scenarios.split(",")
    walls_file = args.out / "walls.json"
    if args.report_only:
        for sc in scenarios:
            for comp in (False, True):
                n = sc + ("_comp" if comp else "")
                if (args.out / f"{n}_runs").exists():
                    res[n] = read_rows(args.out / f"{n}_runs")
        walls = json.loads(walls_file.read_text(encoding="utf-8"))
    else:
        if walls_file.exists():                   # an earlier invocation's sweeps stay listed
            walls = json.loads(walls_file.read_text(encoding="utf-8"))
        with tempfile.TemporaryDirectory() as tmp:
            fmus = build_native_pair(Path(tmp), cross=False)
            for scenario in scenarios:
                track = scenario == "test_track"
                n = (args.track_samples if track else args.paper_samples or args.samples
                     if scenario == "paper" else args.samples)
                ctrls = (TRACK + TRACK_MEAS) if track else (BASE + MEAS)
                if args.controllers:
                    ctrls = tuple(c for c in args.controllers.split(",") if c in ctrls)
                for comp in (False, True):
                    name = scenario + ("_comp" if comp else "")
                    res[name], walls[name] = sweep(name, scenario, n, comp, ctrls, fmus,
                                                   args.out, args.workers)
                    names.append(name)
                    print(f"{name}: {len(res[name])} runs in {walls[name]:.0f} s", flush=True)
                    walls_file.write_text(json.dumps(walls, indent=1), encoding="utf-8")
    if args.baseline is not None:                 # the other cases from the earlier campaign
        for name, df in list(res.items()):
            base = read_rows(args.baseline / f"{name}_runs")
            base = base[~base.controller.isin(set(df.controller))]
            res[name] = pd.concat([base, df], ignore_index=True)
    lines = [f"# Issue 23 campaign (`bench/robust_campaign.py --measurement --samples "
             f"{args.samples} --paper-samples {args.paper_samples or args.samples} "
             f"--track-samples {args.track_samples} --workers {args.workers}`)",
             "", f"| sweep | runs | wall on {args.workers} workers [s] |", "| --- | --- | --- |"]
    lines += [f"| {k} | {len(v)} | {walls.get(k, float('nan')):.0f} |" for k, v in res.items()]
    lines += [""] + measurement_table(res)
    (args.out / "measurement.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
