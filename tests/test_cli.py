"""The command line turns every lanekeep error into one line on stderr and exit code 2."""

from __future__ import annotations

import subprocess
import sys

import pytest
from cli_helpers import imported_modules, run_cli_process
from fmu_helpers import ROOT

from lanekeep import cli
from lanekeep.study import cases
from lanekeep.system import ssp


def run_cli(capsys, *argv) -> tuple[int, str]:
    code = cli.main(list(argv))
    return code, capsys.readouterr().err


def assert_one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err                      # one line, no traceback
    assert lines[0].startswith("lanekeep: error: "), err
    for n in needles:
        assert n in lines[0], err


@pytest.fixture(scope="module")
def bad_step_ssp(fmus, tmp_path_factory):
    """The package with a base step of 50000 s, more than the 10^6 samples of dt = 0.04 s
    the FMUs take in one step (any smaller step is taken since issue 20)."""
    ssd = cases.ssp_files()["SystemStructure.ssd"].replace(b'baseStepSize="0.04"',
                                                           b'baseStepSize="50000"')
    assert b'baseStepSize="50000"' in ssd
    return ssp.pack_ssp(ROOT / "ssp", fmus, tmp_path_factory.mktemp("bad") / "bad.ssp", ssd=ssd)


def test_refused_cosimulation_step(capsys, bad_step_ssp, tmp_path):
    code, err = run_cli(capsys, "simulate", str(bad_step_ssp), "--stop-time", "50000",
                        "--quiet", "--out", str(tmp_path / "out"))
    assert_one_line_error(code, err, "communication step 50000.0 s", "refused")


def test_unknown_parameter_set(capsys, ssp_package, tmp_path):
    code, err = run_cli(capsys, "simulate", str(ssp_package), "--parameter-set", "no_such",
                        "--stop-time", "1", "--quiet", "--out", str(tmp_path / "out"))
    assert_one_line_error(code, err, "no_such", "preview")     # names the valid ones


def test_bad_parameter(capsys, tmp_path):
    code, err = run_cli(capsys, "sweep", "--samples", "-3", "--out", str(tmp_path / "s.parquet"))
    assert_one_line_error(code, err, "samples")


def test_missing_file(capsys, tmp_path):
    code, err = run_cli(capsys, "simulate", str(tmp_path / "nothing.ssp"), "--quiet",
                        "--out", str(tmp_path / "out"))
    assert_one_line_error(code, err, "nothing.ssp")


def test_report_of_a_missing_file(capsys, tmp_path):
    code, err = run_cli(capsys, "report", str(tmp_path / "none.parquet"),
                        "--out", str(tmp_path / "r"))
    assert_one_line_error(code, err, "none.parquet")


@pytest.mark.parametrize("value", ["inf", "-1", "nan", "abc"])
def test_bad_stop_time_is_refused_by_the_parser(value, capsys):
    """argparse refuses it before anything runs (its own exit code 2, usage line)."""
    with pytest.raises(SystemExit) as exc:
        cli.main(["simulate", "x.ssp", "--stop-time", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "--stop-time" in err


@pytest.mark.slow                       # a fresh interpreter: about 1.5 s
def test_error_in_a_subprocess_has_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "lanekeep.cli", "simulate",
                           str(tmp_path / "missing.ssp"), "--quiet"], capture_output=True,
                          text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.startswith("lanekeep: error: ")


HEAVY = ("pandas", "pyarrow", "scipy", "matplotlib", "dask", "distributed", "tqdm")


def _imported_by(args: list[str], cwd) -> set[str]:
    """The heavy packages a fresh ``lanekeep <args>`` imports (its exit code must be 0)."""
    res = run_cli_process(args, cwd)
    assert res.returncode == 0, res.stderr[-2000:]
    return imported_modules(res.stdout) & set(HEAVY)


@pytest.mark.slow                       # four fresh interpreters
def test_cold_start_imports_only_what_a_subcommand_needs(flavor_ssp, tmp_path):
    """`lanekeep --help` imported Dask, pandas and scipy (the help text's names); simulate
    imported Dask, matplotlib and scipy whatever it did, and pandas for its record: now it
    writes its CSV from numpy columns, and plots (matplotlib, pandas) only with --plot."""
    assert _imported_by(["--help"], tmp_path) == set()
    assert _imported_by(["--version"], tmp_path) == set()
    out = tmp_path / "out"
    assert _imported_by(["simulate", str(flavor_ssp), "--parameter-set", "preview",
                         "--stop-time", "2", "--out", str(out), "--quiet"], tmp_path) == set()
    assert sorted(p.name for p in out.iterdir()) == ["preview.csv"]
    plotted = _imported_by(["simulate", str(flavor_ssp), "--parameter-set", "preview",
                            "--stop-time", "2", "--out", str(out), "--quiet", "--plot"], tmp_path)
    assert "matplotlib" in plotted and "dask" not in plotted
    assert sorted(p.name for p in out.iterdir()) == ["preview.csv", "preview.png"]
    # a case by a plant set's name, start values, chosen outputs, another file: as light
    assert _imported_by(["simulate", str(flavor_ssp), "--parameter-set", "open_road",
                         "--set", "controller.R=500", "--set", "plant.vx0=15",
                         "--output-variables", "delta,true_e_y", "--output-file",
                         str(tmp_path / "run.csv"), "--stop-time", "2", "--quiet"],
                        tmp_path) == set()
    assert (tmp_path / "run.csv").read_text().splitlines()[0] == "time,delta,true_e_y"


def test_version(capsys):
    from lanekeep import __version__

    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"lanekeep {__version__}"


def test_log_lines_do_not_break_a_progress_bar(monkeypatch, capsys):
    """An FMU's warning during ``simulate``'s bar was written onto the bar's line."""
    import logging
    import re

    from tqdm import tqdm

    def command(args):
        with tqdm(total=3, desc="co-simulation", file=sys.stderr) as bar:
            bar.update(1)
            logging.getLogger("lanekeep.fmu.controller").warning("t = 0.04 s: status 1")
            bar.update(2)
        return 0

    monkeypatch.setattr(cli, "_cmd_report", command)
    root = logging.getLogger()
    plain = logging.StreamHandler(sys.stderr)        # what basicConfig installs, outside pytest
    plain.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    before = list(root.handlers)
    root.addHandler(plain)
    try:
        assert cli.main(["report", "x.parquet"]) == 0
    finally:
        root.handlers = before
    err = capsys.readouterr().err
    pieces = [p.strip() for p in re.split(r"[\r\n]", err) if "status 1" in p]
    assert pieces == ["WARNING lanekeep.fmu.controller: t = 0.04 s: status 1"], repr(err)


# ------------------------------------------------------------------ simulate: cases, values
def _simulate(capsys, pkg, tmp_path, *argv) -> tuple[int, str, str]:
    code = cli.main(["simulate", str(pkg), "--quiet", "--out", str(tmp_path / "out"), *argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _csv(path):
    import pandas as pd
    return pd.read_csv(path)


def test_parameter_set_names_a_plant_set_or_an_ssd(capsys, flavor_ssp, tmp_path):
    """`--parameter-set open_road` was refused ("no controller parameter set") although
    open_road.ssd is in the package: a plant set or an SSD's name runs its case."""
    import numpy as np

    code, out, err = _simulate(capsys, flavor_ssp, tmp_path, "--parameter-set", "open_road",
                               "--stop-time", "2")
    assert code == 0, err
    got = _csv(tmp_path / "out" / "open_road.csv")
    want = ssp.run_ssp(flavor_ssp, "preview", 2.0, plant_parameter_set="open_road")
    np.testing.assert_array_equal(got["true_e_y"].to_numpy(), want["true_e_y"].to_numpy())
    assert got["vx"].iloc[0] == want["vx"].iloc[0]
    # an SSD's name without --stop-time: its stop time (test_track.ssd: the whole track)
    code, out, err = _simulate(capsys, flavor_ssp, tmp_path, "--parameter-set", "test_track")
    assert code == 0, err
    t = _csv(tmp_path / "out" / "test_track.csv")["time"]
    assert t.iloc[-1] == pytest.approx(cases.default_stop_time("test_track"))
    # a controller set's name (pd, and pd.ssd) with another plant set, as before
    code, out, err = _simulate(capsys, flavor_ssp, tmp_path, "--parameter-set", "pd",
                               "--plant-parameter-set", "open_road", "--stop-time", "1")
    assert code == 0, err
    code, out, err = _simulate(capsys, flavor_ssp, tmp_path, "--parameter-set", "open_road",
                               "--plant-parameter-set", "test_track", "--stop-time", "1")
    assert_one_line_error(code, err, "'open_road' runs the plant set 'open_road', not "
                          "'test_track'")
    code, out, err = _simulate(capsys, flavor_ssp, tmp_path, "--parameter-set", "mcity")
    assert_one_line_error(code, err, "no case 'mcity'", "controller sets preview",
                          "plant sets paper_road, open_road", "SSDs SystemStructure")


def test_a_name_meaning_two_cases_is_refused_with_both(capsys, flavor_fmus, tmp_path):
    ssds = {n: d for n, d in cases.ssp_files().items() if n.endswith(".ssd")}
    ssds["pd.ssd"] = ssp.ssd_document(["pd"], ["open_road"])     # pd, but on the open road
    pkg = ssp.pack_ssp(ROOT / "ssp", flavor_fmus["native"], tmp_path / "two.ssp", ssds=ssds)
    code, out, err = _simulate(capsys, pkg, tmp_path, "--parameter-set", "pd",
                               "--stop-time", "1")
    assert_one_line_error(code, err, "'pd' means different cases", "controller set (pd on "
                          "paper_road", "pd.ssd (pd on open_road")


def test_set_applies_a_start_value_after_the_sets(capsys, flavor_ssp, tmp_path):
    import numpy as np

    code, out, err = _simulate(capsys, flavor_ssp, tmp_path, "--parameter-set", "pd_barrier",
                               "--set", "controller.e_ym=0.1", "--set", "plant.vx0=15",
                               "--stop-time", "6")
    assert code == 0, err
    got = _csv(tmp_path / "out" / "pd_barrier.csv")
    want = ssp.run_ssp(flavor_ssp, "pd_barrier", 6.0,
                       start={"controller": {"e_ym": 0.1}, "plant": {"vx0": 15.0}})
    base = ssp.run_ssp(flavor_ssp, "pd_barrier", 6.0)
    np.testing.assert_array_equal(got["true_e_y"].to_numpy(), want["true_e_y"].to_numpy())
    assert got["vx"].iloc[-1] == 15.0 and base["vx"].iloc[-1] == 20.0
    assert not np.array_equal(got["h"].to_numpy(), base["h"].to_numpy())


@pytest.mark.parametrize("setting,needles", [
    ("controller.R=-5", ["controller.R = -5.0, outside the FMU's range"]),
    ("controller.Rr=5", ["controller.Rr, which matches no variable of "
                         "LaneKeepingController.fmu", "parameters like it: R"]),
    ("plant.true_e_y=1", ["plant.true_e_y, a output, not a parameter"]),
    ("controller.N=2.5", ["controller.N: Integer value '2.5' is not an integer"]),
    ("controller.barrier_enabled=yes", ["Boolean value 'yes' is not true, false, 1 or 0"]),
    ("controller.safeguard_mode=7", ["controller.safeguard_mode = 7, not a value of the "
                                     "FMU's enumeration"]),
    ("plant.road_table=/etc/passwd", ["plant.road_table: the value is refused: an absolute "
                                      "path"]),
    ("R=500", ["write COMPONENT.NAME=VALUE"]),
    ("camera.R=500", ["no component 'camera'; valid: controller, plant"]),
])
def test_set_is_checked_as_the_fmu_checks(capsys, flavor_ssp, tmp_path, setting, needles):
    code, out, err = _simulate(capsys, flavor_ssp, tmp_path, "--set", setting,
                               "--stop-time", "1")
    assert_one_line_error(code, err, *needles)
    assert not (tmp_path / "out").exists()          # refused before anything ran


def test_output_variables_and_output_file(capsys, flavor_ssp, tmp_path):
    target = tmp_path / "elsewhere" / "run.csv"
    code, out, err = _simulate(capsys, flavor_ssp, tmp_path, "--output-variables",
                               "delta, true_e_y,curvature", "--output-file", str(target),
                               "--stop-time", "1")
    assert code == 0, err
    assert list(_csv(target).columns) == ["time", "delta", "true_e_y", "curvature"]
    assert len(_csv(target)) == 26 and not (tmp_path / "out").exists()
    assert str(target) in out and "peak |e_y|" in out
    code, out, err = _simulate(capsys, flavor_ssp, tmp_path, "--output-variables",
                               "delta,steer", "--stop-time", "1")
    assert_one_line_error(code, err, "no output variable 'steer'", "valid: ", "true_e_y",
                          "any other controller output or plant variable")


def test_simulate_given_an_fmu_says_it_wants_an_ssp(flavor_fmus, capsys, tmp_path):
    """It said "the package has no SystemStructure.ssd"."""
    code, err = run_cli(capsys, "simulate", str(flavor_fmus["native"]["controller"]),
                        "--stop-time", "1", "--quiet", "--out", str(tmp_path / "o"))
    assert code == 2 and "this is an FMU, not an SSP package" in err, err
    assert "simulate_system" in err and not (tmp_path / "o").exists()
