"""Command line: ``lanekeep paper``, and the commands the later modules add."""

from __future__ import annotations

import argparse
import logging
import sys


def _cmd_paper(args) -> int:
    from .paper import reproduce

    res = reproduce(args.out, ssp=args.ssp)
    print(f"wrote {args.out}/fig3.png, fig4.png, fig6.png, fig6.csv, summary.md")
    m = res["metrics"]
    print(f"preview peak e_y {m['preview.peak_e_y']:.3f} m, PD {m['pd.peak_e_y']:.3f} m, "
          f"PD + barrier {m['pd_barrier.peak_e_y']:.3f} m")
    return 0


def _project_root():
    from pathlib import Path
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "fmu_src").is_dir() and (parent / "plant_models").is_dir():
            return parent
    raise OSError("the FMU sources (fmu_src/, plant_models/) are not found: run from a "
                  "checkout of lanekeep")


def _cmd_simulate(args) -> int:
    from pathlib import Path

    from .plots import plot_run
    from .ssp import run_ssp

    out = Path(args.out)
    df = run_ssp(Path(args.ssp), args.parameter_set, args.stop_time,
                 plant_parameter_set=args.plant_parameter_set, algorithm=args.algorithm,
                 progress=not args.quiet)
    out.mkdir(parents=True, exist_ok=True)
    name = args.parameter_set or "default"
    csv = out / f"{name}.csv"
    df.to_csv(csv, index=False)
    png = plot_run(df, out / f"{name}.png", title=f"{Path(args.ssp).name}: {name}")
    print(f"wrote {csv} and {png}: peak |e_y| {df['true_e_y'].abs().max():.3f} m, "
          f"min h {df['h'].min():.3g}, barrier active {int(df['barrier_active'].sum())} steps")
    return 0


def _cmd_export(args) -> int:
    from .export import export

    files = export(args.out, _project_root(), args.default_set)
    print(f"wrote {len(files)} files to {args.out} (see {args.out}/IMPORTING.md)")
    return 0


#: the sweep's plan options, their defaults, and how a manifest's value maps back
_PLAN_DEFAULTS = {"scenario": "paper", "samples": 25, "factors": "all", "seed": 0,
                  "controllers": "all", "compensate_latency": False, "stop_time": None}


def _sweep_plan(args) -> dict:
    """The plan's options: given ones, else (``--resume``) the manifest's, else defaults."""
    from .sweep import plan_info
    from .sweep_store import read_manifest

    known = read_manifest(args.resume)["plan"] if args.resume else {}
    info = {}
    for k, default in _PLAN_DEFAULTS.items():
        v = getattr(args, k)
        info[k] = v if v is not None else known.get(k, default)
    for k in ("factors", "controllers"):
        if isinstance(info[k], str) and info[k] != "all":
            info[k] = [x for x in info[k].split(",") if x]
    return plan_info(**info)


def _cmd_sweep(args) -> int:
    import signal
    import tempfile
    from pathlib import Path

    from .sweep import plan, run_sweep

    if args.resume and args.out and Path(args.out) != Path(args.resume):
        raise ValueError(f"--out {args.out} and --resume {args.resume}: one folder, please")
    out = Path(args.resume or args.out or "out/sweep/sweep.parquet")
    info = _sweep_plan(args)
    specs = plan(info["scenario"], info["samples"], info["factors"], info["seed"],
                 info["controllers"], compensate_latency=info["compensate_latency"],
                 stop_time=info["stop_time"])

    def stop(signum, frame):               # a dropped SSH session or a kill: as Ctrl-C
        raise KeyboardInterrupt(signal.Signals(signum).name)

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, stop)
    fmus = Path(args.fmus) if args.fmus else None
    try:
        with tempfile.TemporaryDirectory(prefix="lanekeep_sweep_") as tmp:
            if fmus is None:
                from .fmu_build import build_all
                built = build_all(Path(tmp), _project_root())
                c, p = built["controller"], built["plant"]
            else:
                c, p = fmus / "LaneKeepingController.fmu", fmus / "BicyclePlant.fmu"
            df = run_sweep(specs, c, p, workers=args.workers, scheduler=args.scheduler,
                           progress=not args.quiet, out=out, resume=bool(args.resume),
                           plan_info=info, part_rows=args.part_rows)
    except KeyboardInterrupt:
        from .sweep_store import Dataset
        n = len(Dataset(out).done_ids()) if out.is_dir() else 0
        print(f"lanekeep: interrupted; {n} of {len(specs)} runs are in {out}: "
              f"`lanekeep sweep --resume {out}` runs the rest", file=sys.stderr)
        return 130
    print(f"wrote {out}: {len(df)} runs; bound violated in "
          f"{100 * df['bound_violated'].mean():.1f} % of them")
    return 0


def _cmd_report(args) -> int:
    from .report import report

    path = report(args.results, args.out)
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="lanekeep", description="Safeguard-protected preview "
                                "lane keeping: reproduction, FMUs, co-simulation.")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="also log the FMUs' information messages")
    sub = p.add_subparsers(dest="command", required=True)
    sp = sub.add_parser("paper", help="reproduce the paper's Figs. 3, 4 and 6 in-process")
    sp.add_argument("--out", default="out/paper", help="output folder (default out/paper)")
    sp.add_argument("--ssp", default=None,
                    help="run Fig. 6 through this SSP package (FMUs) instead of in-process")
    sp.set_defaults(func=_cmd_paper)

    sp = sub.add_parser("simulate", help="run an SSP package with the FMPy orchestrator")
    sp.add_argument("ssp", help="the .ssp package (e.g. dist/LaneKeeping.ssp)")
    sp.add_argument("--parameter-set", default=None,
                    help="controller parameter set (default: the first bound)")
    sp.add_argument("--plant-parameter-set", default=None, help="plant parameter set")
    sp.add_argument("--stop-time", type=float, default=None, help="s (default: the SSD's)")
    sp.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="gauss-seidel",
                    help="master algorithm (jacobi reproduces libcosim)")
    sp.add_argument("--out", default="out/simulate", help="output folder")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=_cmd_simulate)

    from .scenarios import SCENARIOS
    from .sweep import FACTORS

    sp = sub.add_parser("sweep", help="Monte Carlo sweep of the FMUs on Dask",
                        description="Rows stream into the --out folder (a Parquet dataset "
                        "with a manifest) as runs finish; --resume OUT runs the missing ones, "
                        "taking the plan options not given from OUT's manifest.")
    sp.add_argument("--scenario", default=None, help=f"one of {', '.join(SCENARIOS)} "
                    "(default paper)")
    sp.add_argument("--samples", type=int, default=None,
                    help="random draws of the factors; each runs every controller (default 25)")
    sp.add_argument("--factors", default=None,
                    help=f"comma-separated, or 'all' (default): {', '.join(FACTORS)}")
    sp.add_argument("--controllers", default=None,
                    help="comma-separated parameter sets, or 'all' (default: preview, "
                    "preview_barrier, pd, pd_barrier)")
    sp.add_argument("--seed", type=int, default=None, help="seed of the draws (default 0)")
    sp.add_argument("--compensate-latency", action="store_true", default=None,
                    help="tell each controller its run's camera latency (sensor_latency)")
    sp.add_argument("--stop-time", type=float, default=None,
                    help="s, shortens every run (default: the scenario's length)")
    sp.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    sp.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler "
                    "(the FMUs are sent to its workers)")
    sp.add_argument("--fmus", default=None,
                    help="folder with the two FMUs (default: build them into a temporary folder)")
    sp.add_argument("--out", default=None, help="dataset folder to write (default "
                    "out/sweep/sweep.parquet; a finished sweep there is replaced)")
    sp.add_argument("--resume", default=None, metavar="OUT",
                    help="continue the sweep in OUT: run only its missing run ids (refused "
                    "when OUT's manifest differs from this sweep)")
    sp.add_argument("--part-rows", type=int, default=500,
                    help="rows per part file (a part is also written every 30 s)")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=_cmd_sweep)

    sp = sub.add_parser("report", help="plots and a markdown table from a sweep")
    sp.add_argument("results", help="the sweep's dataset folder (or a single Parquet file)")
    sp.add_argument("--out", default="out/report", help="output folder")
    sp.set_defaults(func=_cmd_report)

    sp = sub.add_parser("export", help="write FMUs, SSP, reference CSVs and an import guide")
    sp.add_argument("--out", default="out/export", help="output folder")
    sp.add_argument("--default-set", default="preview",
                    help="controller parameter set bound first in the SSD (libcosim's choice)")
    sp.set_defaults(func=_cmd_export)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    from .errors import LanekeepError

    try:
        return args.func(args)
    except (ValueError, OSError, LanekeepError) as exc:
        print(f"lanekeep: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
