"""Command line: ``lanekeep paper``, and the commands the later modules add."""

from __future__ import annotations

import argparse
import logging
import sys

from lanekeep.errors import LanekeepError, ParameterError, SchedulerLost, one_line

#: the extra (pyproject.toml) that brings a module a subcommand may import
#: (matplotlib is not among them: python-control, a base dependency, requires it;
#: tests/test_extras.py holds this table to pyproject.toml's extras)
EXTRA_OF = {"pythonfmu": "fmu", "pandas": "fmu", "markdown": "fmu",
            "pyarrow": "study", "dask": "study", "distributed": "study", "plotly": "study",
            "osqp": "baselines"}

#: exit status of a sweep whose Dask scheduler went away (sysexits' EX_TEMPFAIL: the rows
#: received are on disk; try again with --resume against a new scheduler)
EXIT_SCHEDULER_LOST = 75


def _cmd_paper(args) -> int:
    from lanekeep.study.paper import reproduce

    res = reproduce(args.out, ssp=args.ssp)
    print(f"wrote {args.out}/fig3.png, fig4.png, fig6.png, fig6.csv, summary.md, report.html")
    m = res["metrics"]
    print(f"preview peak e_y {m['preview.peak_e_y']:.3f} m, PD {m['pd.peak_e_y']:.3f} m, "
          f"PD + barrier {m['pd_barrier.peak_e_y']:.3f} m")
    return 0


def _project_root():
    """The FMUs' sources: the checkout's, or the copy in the installed package."""
    from lanekeep.fmi.native_build import project_root

    root = project_root()
    if not ((root / "fmu_src").is_dir() and (root / "plant_models").is_dir()):
        raise FileNotFoundError(f"the FMU sources (fmu_src/, plant_models/) are not in {root}: "
                                "this lanekeep was installed without them; reinstall it from "
                                "its wheel or a checkout")
    return root


def _start_values(items: list[str]) -> dict:
    """``--set COMPONENT.NAME=VALUE`` options as ``{component: {name: text}}`` (the
    values are read and checked against the FMU's variables by run_ssp)."""
    out: dict[str, dict[str, str]] = {}
    for item in items:
        target, eq, value = item.partition("=")
        comp, dot, name = target.strip().partition(".")
        if not (eq and dot and comp and name):
            raise ParameterError(f"--set {item!r}: write COMPONENT.NAME=VALUE, e.g. "
                                 "controller.R=500 or plant.vx0=15")
        if comp not in ("controller", "plant"):
            raise ParameterError(f"--set {item!r}: no component {comp!r}; valid: controller, "
                                 "plant")
        if name in out.get(comp, {}):
            raise ParameterError(f"--set {comp}.{name} is given twice")
        out.setdefault(comp, {})[name] = value
    return out


def _summary(df) -> str:
    """The run in a few figures, from the columns the record has."""
    n = len(df["time"]) if "time" in df else 0
    parts = [f"{n} records"]
    if "true_e_y" in df:
        parts.append(f"peak |e_y| {abs(df['true_e_y']).max():.3f} m")
    if "h" in df:
        parts.append(f"min h {df['h'].min():.3g}")
    if "barrier_active" in df:
        parts.append(f"barrier active {int(df['barrier_active'].sum())} steps")
    return ", ".join(parts)


def _cmd_simulate(args) -> int:
    from pathlib import Path

    from lanekeep.errors import Interrupted
    from lanekeep.system.csv_out import write_csv
    from lanekeep.system.ssp import run_ssp

    out = Path(args.out)
    name = args.parameter_set or "default"
    csv = Path(args.output_file) if args.output_file else out / f"{name}.csv"
    start = _start_values(args.set or [])
    record = None
    if args.output_variables is not None:
        record = [v.strip() for v in args.output_variables.split(",") if v.strip()]
        record = [v for v in dict.fromkeys(record) if v != "time"]   # time is always first
        if not record:
            raise ParameterError("--output-variables names no variable")
    try:                              # no --stop-time: that of the case's SSD
        df = run_ssp(Path(args.ssp), None, args.stop_time, case=args.parameter_set,
                     plant_parameter_set=args.plant_parameter_set, algorithm=args.algorithm,
                     progress=not args.quiet, flavor=args.flavor, columns=not args.plot,
                     start=start, record=record)
    except Interrupted as exc:        # Ctrl-C at a communication point: keep what was done
        if exc.partial is not None and len(exc.partial):
            csv.parent.mkdir(parents=True, exist_ok=True)
            # a second Ctrl-C while this is written removes it (WriteInterrupted): whole or none
            part = write_csv(exc.partial, csv.with_name(f"{csv.stem}.partial.csv"))
            print(f"wrote {part} ({len(exc.partial)} steps)", file=sys.stderr)
        raise
    csv.parent.mkdir(parents=True, exist_ok=True)
    written = [write_csv(df, csv)]
    if args.plot:                     # matplotlib only when asked: the CSV comes first
        from lanekeep.study.plots import plot_run
        out.mkdir(parents=True, exist_ok=True)
        written.append(plot_run(df, out / f"{name}.png", title=f"{Path(args.ssp).name}: {name}"))
    print(f"wrote {' and '.join(map(str, written))}: {_summary(df)}")
    return 0


def _cmd_export(args) -> int:
    from lanekeep.study.export import export

    files = export(args.out, _project_root(), args.default_set)
    print(f"wrote {len(files)} files to {args.out} (see {args.out}/IMPORTING.md)")
    return 0


#: the sweep's plan options, their defaults, and how a manifest's value maps back
_PLAN_DEFAULTS = {"scenario": "paper", "samples": 25, "factors": "all", "seed": 0,
                  "controllers": None, "compensate_latency": False, "stop_time": None}


def _sweep_plan(args) -> dict:
    """The plan's options: given ones, else (``--resume``) the manifest's, else defaults."""
    from lanekeep.study.sweep import plan_info
    from lanekeep.study.sweep_store import read_manifest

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

    from lanekeep.study.sweep import plan, run_sweep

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
                if args.flavor == "native":
                    from lanekeep.fmi.flavors import build_native_pair
                    built = build_native_pair(Path(tmp), cross=False)   # this machine only
                else:
                    from lanekeep.fmi.build import build_all
                    built = build_all(Path(tmp), _project_root())
                c, p = built["controller"], built["plant"]
            else:
                c, p = fmus / "LaneKeepingController.fmu", fmus / "BicyclePlant.fmu"
            df = run_sweep(specs, c, p, workers=args.workers, scheduler=args.scheduler,
                           progress=not args.quiet, out=out, resume=bool(args.resume),
                           plan_info=info, part_rows=args.part_rows)
    except (KeyboardInterrupt, SchedulerLost) as exc:
        from lanekeep.study.sweep_store import Dataset
        n = len(Dataset(out).done_ids()) if out.is_dir() else 0
        lost = isinstance(exc, SchedulerLost)
        print(f"lanekeep: {exc if lost else 'interrupted'}; {n} of {len(specs)} runs are in "
              f"{out}: `lanekeep sweep --resume {out}"
              f"{' --scheduler ADDRESS' if lost else ''}` runs the rest"
              f"{' on a new scheduler' if lost else ''}", file=sys.stderr)
        return EXIT_SCHEDULER_LOST if lost else 130
    print(f"wrote {out}: {len(df)} runs; bound violated in "
          f"{100 * df['bound_violated'].mean():.1f} % of them")
    return 0


def _cmd_report(args) -> int:
    from lanekeep.study.report import report

    path = report(args.results, args.out)
    print(f"wrote {path}, {path.with_name('report.html')} and the figures")
    return 0


def _cmd_replay(args) -> int:
    from lanekeep.study.replay import replay

    r = replay(args.results, args.run_id, args.fmus, args.out)
    print(f"wrote {r.csv} and {r.png}: peak |e_y| {r.replayed['peak_e_y']:.6g} m, min h "
          f"{r.replayed['min_h_true']:.6g} ({'as' if r.same else 'NOT as'} in the sweep's row: "
          f"{r.row['peak_e_y']:.6g} m, {r.row['min_h_true']:.6g})")
    return 0


def _cmd_design(args) -> int:
    from dataclasses import replace
    from pathlib import Path

    from lanekeep.control.controller import Tuning
    from lanekeep.study.design import design_report, markdown, plot

    tuning = Tuning()
    if args.q is not None:
        q = [float(v) for v in args.q.split(",")]
        if len(q) != 4:
            raise ParameterError(f"--q must hold 4 comma-separated weights, got {args.q!r}")
        tuning = replace(tuning, q=(q[0], q[1], q[2], q[3]))
    if args.R is not None:
        tuning = replace(tuning, R=args.R)
    if args.N is not None:
        tuning = replace(tuning, N=args.N)
    from lanekeep.control.controller import Setup
    tuning.validate(Setup().N_max)
    speeds = None if args.speeds is None else [float(v) for v in args.speeds.split(",")]
    points = design_report(tuning=tuning, speeds=speeds)
    text = markdown(points, tuning)
    print(text, end="")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "design.md").write_text(text)
        plot(points, out / "design.png")
        print(f"wrote {out / 'design.md'} and {out / 'design.png'}")
    return 0


def _positive_seconds(text: str) -> float:
    """argparse type: a finite time > 0 in seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not (value > 0.0 and value < 1e9):
        raise argparse.ArgumentTypeError(f"must be finite and > 0 (s), got {text!r}")
    return value


class _NamesInHelp(argparse.HelpFormatter):
    """Fills ``{scenarios}`` and ``{factors}`` in a help text when the help is printed, so
    that building the parser imports no study module (they import pandas, scipy, Dask)."""

    def _expand_help(self, action) -> str:
        text = super()._expand_help(action)
        if "{scenarios}" in text or "{factors}" in text:
            from lanekeep.study.scenarios import SCENARIOS
            from lanekeep.study.sweep import FACTORS
            text = text.replace("{scenarios}", ", ".join(SCENARIOS)).replace(
                "{factors}", ", ".join(FACTORS))
        return text


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="lanekeep", description="Safeguard-protected preview "
                                "lane keeping: reproduction, FMUs, co-simulation.")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="also log the FMUs' information messages")
    from lanekeep import __version__
    p.add_argument("--version", action="version", version=f"lanekeep {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    sp = sub.add_parser("paper", help="reproduce the paper's Figs. 3, 4 and 6 in-process")
    sp.add_argument("--out", default="out/paper", help="output folder (default out/paper)")
    sp.add_argument("--ssp", default=None,
                    help="run Fig. 6 through this SSP package (FMUs) instead of in-process")
    sp.set_defaults(func=_cmd_paper)

    sp = sub.add_parser("design", help="gains, closed-loop poles, damping and stability "
                        "margins of a tuning over the speed grid (python-control)")
    sp.add_argument("--q", default=None, help="diagonal of Q, 4 comma-separated weights")
    sp.add_argument("--R", type=float, default=None, help="steering weight")
    sp.add_argument("--N", type=int, default=None, help="preview steps")
    sp.add_argument("--speeds", default=None, help="comma-separated m/s (default 5, 10, ... 45)")
    sp.add_argument("--out", default=None, help="also write design.md and design.png here")
    sp.set_defaults(func=_cmd_design)

    sp = sub.add_parser("simulate", help="run an SSP package with the FMPy orchestrator")
    sp.add_argument("ssp", help="the .ssp package (e.g. dist/LaneKeeping.ssp)")
    sp.add_argument("--parameter-set", default=None, metavar="NAME",
                    help="the case to run, named as the package names it: a controller "
                    "parameter set (pd_barrier), a plant parameter set (open_road) or an "
                    "SSD (test_track for test_track.ssd: both sets it binds and its stop "
                    "time); default: SystemStructure.ssd's")
    sp.add_argument("--plant-parameter-set", default=None, help="plant parameter set")
    sp.add_argument("--set", action="append", default=None, metavar="COMPONENT.NAME=VALUE",
                    help="a start value after the parameter sets (repeatable): "
                    "controller.R=500, plant.vx0=15; checked against the FMU's variable "
                    "(a parameter, its type and range) before the run")
    sp.add_argument("--output-variables", default=None, metavar="A,B,...",
                    help="comma-separated variables to record (default: the orchestrator's "
                    "record; time is always the first column)")
    sp.add_argument("--output-file", default=None, metavar="PATH",
                    help="the CSV to write (default: OUT/NAME.csv)")
    sp.add_argument("--stop-time", type=_positive_seconds, default=None,
                    help="s (default: the SSD's)")
    sp.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="gauss-seidel",
                    help="master algorithm (jacobi reproduces libcosim)")
    sp.add_argument("--flavor", choices=["native", "python"], default=None,
                    help="FMUs to run (default: those of the package given): native "
                    "(dist/LaneKeeping.ssp) or pythonfmu (dist/python/LaneKeeping.ssp), "
                    "the package given or its sibling in that layout")
    sp.add_argument("--out", default="out/simulate", help="output folder")
    sp.add_argument("--plot", action="store_true",
                    help="also plot the run (<set>.png, after the CSV; needs matplotlib)")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=_cmd_simulate)

    sp = sub.add_parser("sweep", help="Monte Carlo sweep of the FMUs on Dask",
                        formatter_class=_NamesInHelp,
                        description="Rows stream into the --out folder (a Parquet dataset "
                        "with a manifest) as runs finish; --resume OUT runs the missing ones, "
                        "taking the plan options not given from OUT's manifest. Exit "
                        "status 0: done; 130: interrupted (Ctrl-C, SIGTERM, SIGHUP); 75: the "
                        "scheduler went away; 2: refused. The rows received are on disk in "
                        "every case.")
    sp.add_argument("--scenario", default=None, help="one of {scenarios} (default paper)")
    sp.add_argument("--samples", type=int, default=None,
                    help="random draws of the factors; each runs every controller (default 25)")
    sp.add_argument("--factors", default=None,
                    help="comma-separated, or 'all' (default): {factors}")
    sp.add_argument("--controllers", default=None,
                    help="comma-separated controller cases, or 'all' (every case of the "
                    "SSP package) (default: the paper's four, preview, preview_barrier, pd, "
                    "pd_barrier)")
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
    sp.add_argument("--flavor", choices=["native", "python"], default="native",
                    help="which FMUs to build when --fmus is not given (default native)")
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

    sp = sub.add_parser("replay", help="run one run of a sweep again and write its record "
                        "and plot (report.html lists the command for its worst runs)")
    sp.add_argument("results", help="the sweep's dataset folder (or a single Parquet file)")
    sp.add_argument("run_id", type=int, help="the run's run_id")
    sp.add_argument("--fmus", default="dist", help="folder with the two FMUs (default dist)")
    sp.add_argument("--out", default="out/replay", help="output folder (default out/replay)")
    sp.set_defaults(func=_cmd_replay)

    sp = sub.add_parser("export", help="write FMUs, SSP, reference CSVs and an import guide")
    sp.add_argument("--out", default="out/export", help="output folder")
    sp.add_argument("--default-set", default="preview",
                    help="controller parameter set bound first in the SSD (libcosim's choice)")
    sp.set_defaults(func=_cmd_export)
    return p


class _AboveBars(logging.Handler):
    """Log lines through ``tqdm.write``: above a progress bar, not on its line."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            from tqdm import tqdm
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:                 # noqa: BLE001 - logging's own convention
            self.handleError(record)


def _log_above_bars() -> None:
    """The root logger's plain stderr handlers (``basicConfig``'s) write through tqdm."""
    root = logging.getLogger()
    for i, h in enumerate(root.handlers):
        if type(h) is logging.StreamHandler and h.stream is sys.stderr:
            new = _AboveBars(h.level)
            new.setFormatter(h.formatter)
            root.handlers[i] = new


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")

    _log_above_bars()
    try:
        return args.func(args)
    except ModuleNotFoundError as exc:
        extra = EXTRA_OF.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        print(f"lanekeep: error: `lanekeep {args.command}` needs the '{extra}' extra (no "
              f"module {exc.name}): pip install 'lanekeep[{extra}]'", file=sys.stderr)
        return 2
    except (LanekeepError, OSError, ValueError) as exc:   # ValueError: numpy/pandas on bad data
        print(f"lanekeep: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        from lanekeep.system.csv_out import WriteInterrupted
        if isinstance(exc, WriteInterrupted):
            print(f"lanekeep: interrupted again: {exc}", file=sys.stderr)
        print("lanekeep: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
