"""The native pair in other engines (libcosim from the SSP, FMPy's simulate_fmu and
simulate_ssp (test_ssp.test_fmpy_simulate_ssp_runs_the_package[flavor_ssp]), the plain C
host), one SSP per flavor, and fmpy validate on all four FMUs."""

from __future__ import annotations

import shutil
import zipfile

import numpy as np
import pandas as pd
import pytest
from c_host import fmu_line, host_output, run_host, write_config
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from fmu_helpers import ROOT
from native_fmu_helpers import Unpacked

from lanekeep.fmi.flavors import FLAVOR_DIRS, FLAVORS, flavor_package
from lanekeep.study.cases import pack_flavors
from lanekeep.system import ssp


@pytest.mark.parametrize("flavor", FLAVORS)
@pytest.mark.parametrize("comp", ["controller", "plant"])
def test_fmpy_validate_finds_nothing(flavor_fmus, flavor, comp):
    assert validate_fmu(str(flavor_fmus[flavor][comp])) == []


def test_each_flavor_has_a_package_holding_what_it_binds(flavor_ssp, flavor_fmus):
    """dist/LaneKeeping.ssp holds the native pair only, dist/python/LaneKeeping.ssp the
    pythonfmu pair only: one FMU of each name in each, so a tool that flattens the
    paths when it unpacks takes the FMU the SSD binds."""
    python_ssp = flavor_ssp.parent / "python" / "LaneKeeping.ssp"
    assert flavor_package(flavor_ssp, "python") == python_ssp
    assert flavor_package(python_ssp, "native") == flavor_ssp
    assert flavor_package(python_ssp, "python") == python_ssp
    for flavor, pkg in (("native", flavor_ssp), ("python", python_ssp)):
        with zipfile.ZipFile(pkg) as z:
            fmus = sorted(n for n in z.namelist() if n.endswith(".fmu"))
            assert fmus == ["resources/BicyclePlant.fmu", "resources/LaneKeepingController.fmu"]
            ssd = z.read("SystemStructure.ssd").decode()
            for comp, model in (("controller", "LaneKeepingController"),
                                ("plant", "BicyclePlant")):
                assert f'source="resources/{model}.fmu"' in ssd
                assert z.read(f"resources/{model}.fmu") == \
                    flavor_fmus[flavor][comp].read_bytes()
        assert ssp.check_package(pkg) == []


def test_run_ssp_either_flavor(flavor_ssp):
    """Both flavors, each from its package (named, or found beside the other): the same
    run to 1e-9 (test_flavor_equality)."""
    python_ssp = flavor_ssp.parent / "python" / "LaneKeeping.ssp"
    nat = ssp.run_ssp(flavor_ssp, "pd_barrier", 8.0, flavor="native")
    py = ssp.run_ssp(flavor_ssp, "pd_barrier", 8.0, flavor="python")
    assert list(nat.columns) == list(py.columns)
    np.testing.assert_allclose(nat.to_numpy(float), py.to_numpy(float), rtol=0, atol=1e-9)
    assert ssp.package_for(flavor_ssp, "python") == python_ssp
    assert ssp.package_for(python_ssp, None) == python_ssp
    assert ssp.package_for(python_ssp, "native") == flavor_ssp
    with pytest.raises(ValueError, match="unknown FMU flavor"):
        ssp.run_ssp(flavor_ssp, None, 1.0, flavor="java")


def test_run_ssp_python_flavor_missing_is_refused(flavor_fmus, tmp_path):
    only_native = pack_flavors(ROOT / "ssp", {"native": flavor_fmus["native"]},
                               tmp_path / "native_only.ssp")["native"]
    assert len(ssp.run_ssp(only_native, None, 0.4, flavor="native")) == 11
    with pytest.raises(ssp.SSPError, match=r"native_only.ssp holds the native FMUs; the "
                       r"python ones have their own package, .*python/native_only.ssp, "
                       "which is not there"):
        ssp.run_ssp(only_native, None, 1.0, flavor="python")


@pytest.mark.slow                      # test_run_ssp_either_flavor covers it fast
def test_cli_simulate_flavor(flavor_ssp, tmp_path):
    from lanekeep.cli import main
    for flavor in FLAVORS:
        out = tmp_path / flavor
        assert main(["simulate", str(flavor_ssp), "--parameter-set", "preview",
                     "--stop-time", "4", "--flavor", flavor, "--out", str(out),
                     "--quiet"]) == 0
    a, b = (pd.read_csv(tmp_path / f / "preview.csv") for f in FLAVORS)
    # the CSV holds 17 significant digits: the 1e-9 agreement survives it
    np.testing.assert_allclose(a.to_numpy(float), b.to_numpy(float), rtol=0, atol=1e-9)


@pytest.mark.parametrize("case", ["preview", pytest.param("pd_barrier", marks=pytest.mark.slow)])
def test_libcosim_runs_the_native_pair_as_jacobi(flavor_fmus, tmp_path, case):
    from test_ssp import _libcosim_run

    pkg = pack_flavors(ROOT / "ssp", {"native": flavor_fmus["native"]},
                       tmp_path / f"{case}.ssp", first_controller_set=case)["native"]
    n = 400
    lc = _libcosim_run(pkg, n)
    jac = ssp.run_ssp(pkg, case, n * 0.04, algorithm="jacobi")
    # libcosim's fixed-step algorithm is Jacobi and its observer reads after each step:
    # the same FMU binary, the same calls in the same order: identical doubles
    np.testing.assert_array_equal(lc[:, 0], jac["true_e_y"].to_numpy()[1:n + 1])
    np.testing.assert_array_equal(lc[:, 1], jac["delta"].to_numpy()[1:n + 1])
    assert np.abs(lc[:, 0]).max() > 0.05


@pytest.mark.parametrize("comp", ["controller", "plant"])
def test_fmpy_simulate_fmu_on_each_native_fmu(flavor_fmus, comp):
    res = simulate_fmu(str(flavor_fmus["native"][comp]), stop_time=8.0, output_interval=0.04)
    assert len(res) == 201
    assert all(np.isfinite(res[n]).all() for n in res.dtype.names)
    if comp == "plant":                       # delta = 0: it leaves the lane in the curve (s > 100 m)
        assert np.abs(res["true_e_y"]).max() > 0.0


@pytest.mark.parametrize("comp,slot,records", [
    ("controller", 0, ["delta", "status", "h"]),
    ("plant", 1, ["true_e_y", "left_ey", "vx"])])
def test_each_native_fmu_alone_in_the_c_host(flavor_fmus, host, tmp_path, comp, slot,
                                             records):
    """Alone (no inputs connected), dlopen(RTLD_LOCAL), a clean environment: 250 steps,
    then fmi2Terminate and fmi2FreeInstance, and a clean exit (no abort at _dl_fini)."""
    u = Unpacked(flavor_fmus["native"][comp], tmp_path / comp)
    lines = [fmu_line(slot, u)] + [f"record {slot} {u.vr[n]} {n}" for n in records
                                   if u.var[n].type == "Real"]
    out = host_output(run_host(host, write_config(lines, tmp_path), 250))
    assert len(out) == 251 and np.isfinite(out.to_numpy(float)).all()


@pytest.mark.slow
def test_build_fmu_script_and_export_ship_native(tmp_path, monkeypatch):
    """build_fmu.py: native FMUs and their SSP in dist/, pythonfmu FMUs and theirs in
    dist/python/; lanekeep export ships the same layout (linux64-only native build here:
    LANEKEEP_NATIVE_CROSS=0, the cross build is test_native_glue's)."""
    import runpy

    from lanekeep.study.export import export

    monkeypatch.setenv("LANEKEEP_NATIVE_CROSS", "0")
    main = runpy.run_path(str(ROOT / "build_fmu.py"))["main"]
    assert main(["--out", str(tmp_path / "dist")]) == 0
    files = export(tmp_path / "export", ROOT)
    for folder in (tmp_path / "dist", tmp_path / "export"):
        for model in ("LaneKeepingController", "BicyclePlant"):
            native = read_model_description(str(folder / f"{model}.fmu"))
            python = read_model_description(str(folder / "python" / f"{model}.fmu"))
            assert native.coSimulation.needsExecutionTool is False
            assert python.coSimulation.needsExecutionTool is True
            assert native.coSimulation.modelIdentifier == python.coSimulation.modelIdentifier
        for flavor, pkg in (("native", folder / "LaneKeeping.ssp"),
                            ("python", folder / "python" / "LaneKeeping.ssp")):
            assert ssp.check_package(pkg) == []
            with zipfile.ZipFile(pkg) as z:
                assert sorted(n for n in z.namelist() if n.endswith(".fmu")) == \
                    ["resources/BicyclePlant.fmu", "resources/LaneKeepingController.fmu"]
                assert z.read("resources/BicyclePlant.fmu") == \
                    (folder / FLAVOR_DIRS[flavor] / "BicyclePlant.fmu").read_bytes()
    assert tmp_path / "export" / "LaneKeepingController.fmu" in files
    assert tmp_path / "export" / "python" / "LaneKeeping.ssp" in files
    assert "native C99" in (tmp_path / "export" / "IMPORTING.md").read_text()


@pytest.mark.slow                       # whole roads, twice each, both flavors
@pytest.mark.parametrize("flavor", FLAVORS)
@pytest.mark.parametrize("road", ["open_road", "test_track"])
def test_a_host_that_drops_string_parameters_runs_the_same_road(flavor_fmus, flavor_ssp,
                                                                tmp_path, flavor, road):
    """OMSimulator applies no String parameter of an SSV: the road's set without its three
    tables runs the same case from ``scenario`` (the built-in tables); without that too
    the plant refuses road_type 2 at initialisation, as IMPORTING.md says."""
    from lanekeep.fmi.variables import PLANT_VARIABLES
    from lanekeep.study.cases import PLANT_SETS

    def package(values, name):
        folder = tmp_path / name
        shutil.copytree(ROOT / "ssp", folder)
        (folder / f"{road}.ssv").write_bytes(ssp.ssv_document(road, values, PLANT_VARIABLES))
        return ssp.pack_ssp(folder, flavor_fmus[flavor], tmp_path / f"{name}.ssp")

    full = PLANT_SETS[road]
    no_strings = {k: v for k, v in full.items() if not isinstance(v, str)}
    assert len(full) - len(no_strings) == 3 and no_strings["scenario"] > 0
    pkg = flavor_ssp if flavor == "native" else flavor_ssp.parent / "python" / "LaneKeeping.ssp"
    want = ssp.run_ssp(pkg, None, 4.0, case=road)
    got = ssp.run_ssp(package(no_strings, "dropped"), None, 4.0, case=road)
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    # road_type 2 ran (it needs a road table) and the speed table was read (not vx0)
    assert got["vx"].iloc[0] != full.get("vx0", 20.0)
    bare = package({k: v for k, v in no_strings.items() if k != "scenario"}, "bare")
    with pytest.raises(Exception, match="road_type 2 needs road_table"):
        ssp.run_ssp(bare, None, 4.0, case=road)
