"""The command line turns every lanekeep error into one line on stderr and exit code 2."""

from __future__ import annotations

import subprocess
import sys

import pytest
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
    code = ("import sys, runpy; sys.argv = ['lanekeep', *sys.argv[1:]]\n"
            "try:\n    runpy.run_module('lanekeep.cli', run_name='__main__')\n"
            "except SystemExit as e:\n    assert e.code in (0, None), e.code\n"
            f"print('HEAVY:' + ','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                         timeout=120, cwd=cwd, check=True).stdout.splitlines()
    return set(filter(None, out[-1].removeprefix("HEAVY:").split(",")))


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
