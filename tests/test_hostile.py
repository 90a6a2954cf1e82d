"""Hostile and malformed inputs (issue 12) through every entry point.

Each kind below is built from the good package or FMU of the session, then driven
through every entry point that reads it: ``lanekeep simulate``/``report`` (through
``lanekeep.cli.main``), ``ssp.check_package``, ``ssp.run_ssp``, ``ssp.read_ssd``,
``ssp.parse_ssv``, ``archive.check_fmu`` and ``cosim.simulate_system``. Each must be
refused with a lanekeep error (or one CLI line and exit 2); the temporary folder must be
as empty after as before; a canary library whose constructor writes a file must never
have run; and no message may echo the content of a host file.
"""

from __future__ import annotations

import math
import os
import zipfile
from pathlib import Path

import hostile_inputs as H
import pandas as pd
import pytest

#: ~90 kinds of hostile input through every entry point: the slow suite (CI runs it)
pytestmark = pytest.mark.slow

from lanekeep import cli
from lanekeep.errors import LanekeepError
from lanekeep.system import archive, cosim, ssp

SECRET = "lanekeep-canary-secret-line"      # the content of a host file: never echoed


@pytest.fixture(scope="module")
def world(tmp_path_factory, fmus, ssp_package):
    """The good files, a host file with a secret line, and the canary library."""
    base = tmp_path_factory.mktemp("hostile")
    secret = base / "host_secret.csv"
    secret.write_text(f"{SECRET}\n1,2\n")
    canary = base / "canary_ran.txt"
    lib = H.canary_library(base, canary)
    return dict(base=base, ssp=ssp_package, fmus=fmus, secret=secret, canary=canary, lib=lib)


def _ssv_edit(name, old: bytes, new: bytes):
    def fn(data: bytes) -> bytes:
        assert old in data, (name, old)
        return data.replace(old, new, 1)
    return {f"resources/{name}": fn}


def _ssd_edit(old: bytes, new: bytes, name="SystemStructure.ssd"):
    def fn(data: bytes) -> bytes:
        assert old in data, old
        return data.replace(old, new, 1)
    return {name: fn}


def _ssv(*edit):
    """A case's builder: the good package with one edit of a parameter set (_ssv_edit)."""
    return lambda w, d: H.variant(w["ssp"], d, replace=_ssv_edit(*edit))


def _ssd(*edit, **where):
    """A case's builder: the good package with one edit of an SSD (_ssd_edit)."""
    return lambda w, d: H.variant(w["ssp"], d, replace=_ssd_edit(*edit, **where))


LAUGHS = (b'<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
          b'<!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">]>\n')
EXTERNAL = b'<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]>\n'
CONN_VX = (b'<ssd:Connection startElement="plant" startConnector="vx" endElement="controller" '
           b'endConnector="vx"/>')


# ------------------------------------------------------------------ SSP-level kinds
# name -> (builder(world, dst) -> .ssp, layer): layer "archive" (refused while unpacking),
# "ssd" (refused by read_ssd / parse_ssv), "fmu" (refused against the FMUs' descriptions),
# "package" (refused for the SSDs taken together: ssp.package_problems)
#: one value of pd.ssv replaced: case -> (the value's text, its replacement, the stage that refuses it)
PD_SSV_VALUES = {
    "ssv_real_nan": (b'<ssv:Real value="4.0"', b'<ssv:Real value="NaN"', "ssd"),
    "ssv_real_inf": (b'<ssv:Real value="4.0"', b'<ssv:Real value="INF"', "ssd"),
    "ssv_real_out_of_range": (b'<ssv:Real value="4.0"', b'<ssv:Real value="-4.0e12"', "fmu"),
    "ssv_duplicated_parameter": (b'<ssv:Parameter name="q_dey">', b'<ssv:Parameter name="q_ey">', "ssd"),
    "ssv_boolean_yes": (b'<ssv:Boolean value="false"', b'<ssv:Boolean value="no"', "ssd"),
    "ssv_real_for_integer": (b'<ssv:Integer value="50"/>', b'<ssv:Real value="50.7"/>', "fmu"),
    "ssv_string_for_real": (b'<ssv:Real value="1000.0" unit="1/rad2"/>', b'<ssv:String value="big"/>', "fmu"),
    "ssv_integer_overflow": (b'<ssv:Integer value="50"/>', b'<ssv:Integer value="99999999999"/>', "ssd"),
}

SSP_KINDS = {
    # archive attacks
    "dotdot_entry": (lambda w, d: H.variant(w["ssp"], d, extra={"../../evil.txt": b"x"}),
                     "archive"),
    "absolute_entry": (lambda w, d: H.variant(w["ssp"], d, extra={"/tmp/lk_evil.txt": b"x"}),
                       "archive"),
    "drive_entry": (lambda w, d: H.variant(w["ssp"], d, extra={"C:/evil.txt": b"x"}),
                    "archive"),
    "symlink_entry": (lambda w, d: H.variant(w["ssp"], d, links=[("resources/p", "/etc")]),
                      "archive"),
    "duplicate_case_entry": (lambda w, d: H.variant(
        w["ssp"], d, extra={"RESOURCES/PD.SSV": b"x"}), "archive"),
    "single_entry_bomb": (lambda w, d: H.variant(
        w["ssp"], d, extra={"resources/zeros.bin": bytes(40 << 20)}), "archive"),
    "many_entry_bomb": (lambda w, d: H.variant(w["ssp"], d, extra=H.many_entry_bomb()),
                        "archive"),
    "nested_many_entry_bomb": (lambda w, d: H.fmu_in_ssp(
        w["ssp"], d, H.variant(w["fmus"]["controller"], d.with_suffix(".fmu"),
                               extra=H.many_entry_bomb())), "fmu"),
    "deep_path": (lambda w, d: H.variant(w["ssp"], d, extra={"a/" * 1500 + "x": b"x"}),
                  "archive"),
    "control_char_name": (lambda w, d: H.variant(w["ssp"], d, extra={"resources/\x07.ssv": b""}),
                          "archive"),
    "bad_crc": (lambda w, d: H.bad_crc(w["ssp"], d), "archive"),
    "lying_size": (lambda w, d: H.lying_size(w["ssp"], d), "archive"),
    "corrupt_deflate": (lambda w, d: H.corrupt_deflate(w["ssp"], d), "archive"),
    "encrypted_flag": (lambda w, d: H.encrypted_flag(w["ssp"], d), "archive"),
    "unknown_method": (lambda w, d: H.unknown_method(w["ssp"], d), "archive"),
    "name_mismatch": (lambda w, d: H.name_mismatch(w["ssp"], d), "archive"),
    "overlapping_entries": (lambda w, d: H.overlapping(w["ssp"], d), "archive"),
    "truncated_zip": (lambda w, d: H.truncated(w["ssp"], d), "archive"),
    "not_a_zip": (lambda w, d: (d.write_bytes(b"PK\x03\x04 not really"), d)[1], "archive"),
    "empty_file": (lambda w, d: (d.write_bytes(b""), d)[1], "archive"),
    # XML attacks and syntax
    "billion_laughs_ssd": (lambda w, d: H.variant(w["ssp"], d, replace={
        "SystemStructure.ssd": lambda x: LAUGHS + x.split(b"?>", 1)[1]}), "ssd"),
    "external_entity_ssv": (lambda w, d: H.variant(w["ssp"], d, replace={
        "resources/pd.ssv": lambda x: EXTERNAL + x.split(b"?>", 1)[1]}), "ssd"),
    "malformed_ssd": (lambda w, d: H.variant(w["ssp"], d, replace={
        "SystemStructure.ssd": lambda x: x[: len(x) // 2]}), "ssd"),
    "schema_violation": (_ssd(
        b'kind="input"', b'kind="sideways"'), "ssd"),
    "no_ssd": (lambda w, d: H.variant(w["ssp"], d, drop=["SystemStructure.ssd"]), "ssd"),
    # SSV values
    **{case: (_ssv("pd.ssv", old, new), stage) for case, (old, new, stage) in PD_SSV_VALUES.items()},
    "ssv_unknown_parameter": (_ssv(
        "pd.ssv", b'name="gamma"', b'name="gama"'), "fmu"),
    "ssv_sets_an_input": (_ssv(
        "pd.ssv", b'<ssv:Parameter name="gamma">\n      <ssv:Real value="4.0" unit="1/s"/>',
        b'<ssv:Parameter name="vx">\n      <ssv:Real value="4.0"/>'), "fmu"),
    # run_ssp checks the SSDs of the case it runs: these run the open road's plant set
    "ssv_absolute_file": (lambda w, d: H.variant(w["ssp"], d, replace=_ssv_edit(
        "open_road.ssv", b'value="scenarios/open_road_road.csv"',
        f'value="{w["secret"]}"'.encode())), "fmu", "open_road"),
    "ssv_dotdot_file": (_ssv(
        "open_road.ssv", b'value="scenarios/open_road_road.csv"',
        b'value="../../../../../../etc/passwd"'), "fmu", "open_road"),
    # SSD structure
    "input_fed_twice": (_ssd(
        CONN_VX, CONN_VX + b'<ssd:Connection startElement="plant" startConnector="yaw_rate" '
        b'endElement="controller" endConnector="vx"/>'), "ssd"),
    "duplicate_component": (_ssd(
        b'<ssd:Component name="plant"', b'<ssd:Component name="controller"'), "ssd"),
    "duplicate_parameter_set": (_ssd(
        b'source="resources/preview.ssv"/>', b'source="resources/preview.ssv"/>'
        b'<ssd:ParameterBinding type="application/x-ssp-parameter-set" '
        b'source="resources/preview.ssv"/>'), "ssd"),
    "type_mismatch_connection": (_ssd(
        b'startElement="controller" startConnector="delta"',
        b'startElement="controller" startConnector="status"'), "ssd"),
    "direction_mismatch_connection": (_ssd(
        CONN_VX, b'<ssd:Connection startElement="controller" startConnector="yaw_rate" '
        b'endElement="plant" endConnector="delta"/>'), "ssd"),
    "connection_to_nothing": (_ssd(
        CONN_VX, CONN_VX.replace(b'endConnector="vx"', b'endConnector="vxx"')), "ssd"),
    "base_step_text": (_ssd(
        b'baseStepSize="0.04"', b'baseStepSize="fast"'), "ssd"),
    "base_step_nan": (_ssd(
        b'baseStepSize="0.04"', b'baseStepSize="NaN"'), "ssd"),
    "stop_time_negative": (_ssd(
        b'stopTime="20.0"', b'stopTime="-1.0"'), "ssd"),
    "binding_outside": (_ssd(
        b'source="resources/preview.ssv"', b'source="../../preview.ssv"'), "ssd"),
    "binding_absolute": (lambda w, d: H.variant(w["ssp"], d, replace=_ssd_edit(
        b'source="resources/preview.ssv"', f'source="{w["secret"]}"'.encode())), "ssd"),
    "binding_missing": (lambda w, d: H.variant(w["ssp"], d, drop=["resources/preview.ssv"]),
                        "ssd"),
    "component_source_missing": (lambda w, d: H.variant(w["ssp"], d, drop=[H.PLANT]), "fmu"),
    "bad_second_ssd": (_ssd(
        b'kind="input"', b'kind="sideways"', name="pd.ssd"), "ssd"),
    # the SSDs together: each one is valid alone
    "parameter_set_name_clash": (_ssv(
        "pd_barrier.ssv", b'version="1.0" name="pd_barrier"', b'version="1.0" name="pd"'),
        "package"),
    "third_component": (_ssd(
        b'<ssd:Elements>', b'<ssd:Elements><ssd:Component name="spare" '
        b'source="resources/BicyclePlant.fmu"/>'), "package"),
    "third_component_in_a_case": (_ssd(
        b'<ssd:Elements>', b'<ssd:Elements><ssd:Component name="spare" '
        b'source="resources/BicyclePlant.fmu"/>', name="pd.ssd"), "package"),
}


# ------------------------------------------------------------------ FMU-level kinds
def _ident(value: bytes):
    return lambda x: x.replace(b'modelIdentifier="LaneKeepingController"',
                               b'modelIdentifier="' + value + b'"')


FMU_KINDS = {
    "identifier_absolute_path": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, _ident(str(w["lib"])[:-3].encode())),
    "identifier_dotdot": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, _ident(b"../../../../" + str(w["lib"])[1:-3].encode())),
    "identifier_with_slash": lambda w, d: H.edit_md(w["fmus"]["controller"], d, _ident(b"a/b")),
    "binary_missing": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, lambda x: x,
        drop=["binaries/linux64/LaneKeepingController.so"]),
    "binary_not_elf": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, lambda x: x,
        replace={"binaries/linux64/LaneKeepingController.so": lambda b: b"MZ" + bytes(100)}),
    "binary_garbage": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, lambda x: x,
        replace={"binaries/linux64/LaneKeepingController.so": lambda b: b[:64] + bytes(4000)}),
    "binary_is_symlink": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, lambda x: x,
        drop=["binaries/linux64/LaneKeepingController.so"],
        links=[("binaries/linux64/LaneKeepingController.so", str(w["lib"]))]),
    "guid_changed": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, lambda x: x.replace(b'guid="{', b'guid="{1', 1),
        foreign=False),
    "content_changed": lambda w, d: H.variant(
        w["fmus"]["controller"], d, extra={"resources/extra.txt": b"not in the build"}),
    "no_cosimulation": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, lambda x: x.replace(b"<CoSimulation", b"<ModelExchange")),
    "variable_without_type": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, lambda x: x.replace(b"<Real", b"<Reel", 1)),
    "value_reference_text": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, lambda x: x.replace(b'valueReference="1"',
                                                        b'valueReference="one"', 1)),
    "fmi_version_1": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, lambda x: x.replace(b'fmiVersion="2.0"',
                                                        b'fmiVersion="1.0"')),
    "no_model_description": lambda w, d: H.variant(
        w["fmus"]["controller"], d, drop=["modelDescription.xml"]),
    "model_description_dtd": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, lambda x: LAUGHS + x.split(b"?>", 1)[1]),
    "model_description_not_xml": lambda w, d: H.edit_md(
        w["fmus"]["controller"], d, lambda x: b"\xff\xfe garbage <<<"),
}


# ------------------------------------------------------------------ drivers
def _assert_clean(world):
    if world["lib"] is not None:
        assert not world["canary"].exists(), "code from outside the FMU ran"
    assert not os.path.exists("/tmp/lk_evil.txt")


def _cli_refuses(capsys, *argv, needle=None):
    code = cli.main(list(argv))
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lanekeep: error: "), err
    assert "Traceback" not in err and SECRET not in err
    if needle:
        assert needle in lines[0], err
    return lines[0]


#: refused only when loaded (dlopen fails): a well-formed ELF header over garbage
LOAD_TIME_KINDS = {"binary_garbage"}


def _ssp_entry_points(path: Path, layer: str, tmp: Path, capsys, plant_set: str | None = None):
    """``plant_set``: the plant parameter set of the case run (run_ssp checks only the SSDs
    of the case it runs; check_package checks them all)."""
    problems = ssp.check_package(path)
    assert not any(SECRET in p for p in problems)
    plant = ["--parameter-set", "pd"] + ([] if plant_set is None
                                         else ["--plant-parameter-set", plant_set])
    if layer == "load":
        assert problems == []
        with pytest.raises(LanekeepError, match="cannot be loaded"):
            ssp.run_ssp(path, "pd", 0.2, plant_parameter_set=plant_set)
        return _cli_refuses(capsys, "simulate", str(path), "--stop-time", "0.2", "--quiet",
                            *plant, "--out", str(tmp / "out"))
    assert problems, "check_package accepted it"
    with pytest.raises(LanekeepError) as exc:
        ssp.run_ssp(path, "pd", 0.2, plant_parameter_set=plant_set)
    assert SECRET not in str(exc.value)
    _cli_refuses(capsys, "simulate", str(path), "--stop-time", "0.2", "--quiet", *plant,
                 "--out", str(tmp / "out"))
    assert not (tmp / "out").exists()             # nothing written on a refusal
    if layer == "package":                        # no SSD alone is wrong: nothing more to try
        return
    if layer == "archive":
        with pytest.raises(LanekeepError):
            archive.safe_extract(path, tmp / "x")
        assert not (tmp / "x").exists()
        return
    # the package unpacks: the SSD layer (read_ssd, parse_ssv) or the FMU check refuses
    folder = tmp / "unpacked"
    with zipfile.ZipFile(path) as z:
        z.extractall(folder)
    refused = []
    for name in dict.fromkeys(["SystemStructure.ssd", *ssp.ssd_names(folder)]):
        try:
            spec = ssp.read_ssd(folder, name)
            if layer == "fmu" and ssp.check_against_fmus(spec, folder):
                refused.append(name)
        except LanekeepError as exc:
            assert SECRET not in str(exc)
            refused.append(name)
    for ssv in folder.glob("resources/*.ssv"):     # parse_ssv on every SSV of the package
        try:
            ssp.parse_ssv(ssv.read_bytes(), ssv.name)
        except LanekeepError as exc:
            assert SECRET not in str(exc)
            refused.append(ssv.name)
    assert refused, "read_ssd, parse_ssv and check_against_fmus accepted it"


@pytest.mark.parametrize("kind", sorted(SSP_KINDS))
def test_hostile_package(world, tmp_path, watch_tmp, capsys, kind):
    build, layer, *plant_set = SSP_KINDS[kind]
    path = build(world, tmp_path / f"{kind}.ssp")
    _ssp_entry_points(path, layer, tmp_path, capsys, *plant_set)
    _assert_clean(world)


@pytest.mark.parametrize("kind", sorted(FMU_KINDS))
def test_hostile_fmu(world, tmp_path, watch_tmp, capsys, kind):
    if world["lib"] is None and "identifier" in kind:
        pytest.skip("no C compiler for the canary library")
    bad = FMU_KINDS[kind](world, tmp_path / "LaneKeepingController.fmu")
    if kind in LOAD_TIME_KINDS:
        archive.check_fmu(bad)
    else:
        with pytest.raises(LanekeepError):
            archive.check_fmu(bad)
    with pytest.raises(LanekeepError):
        cosim.simulate_system(bad, world["fmus"]["plant"], 0.2)
    pkg = H.fmu_in_ssp(world["ssp"], tmp_path / "nested.ssp", bad)
    _ssp_entry_points(pkg, "load" if kind in LOAD_TIME_KINDS else "fmu", tmp_path, capsys)
    _assert_clean(world)


BAD_TIMES = [math.inf, -math.inf, math.nan, -1.0, 0.0, 1e300, "abc", None, True]


@pytest.mark.parametrize("value", BAD_TIMES, ids=[repr(v) for v in BAD_TIMES])
def test_bad_times(world, watch_tmp, value):
    c, p = world["fmus"]["controller"], world["fmus"]["plant"]
    with pytest.raises(LanekeepError, match="stop_time"):
        cosim.simulate_system(c, p, value)
    with pytest.raises(LanekeepError, match="dt"):
        cosim.simulate_system(c, p, 0.2, dt=value)
    if value is not None:
        with pytest.raises(LanekeepError, match="stop_time"):
            ssp.run_ssp(world["ssp"], "pd", value)


@pytest.mark.parametrize("value", BAD_TIMES + [1e12, 5e8],
                         ids=[repr(v) for v in BAD_TIMES + [1e12, 5e8]])
def test_bad_scenario_stop_time(watch_tmp, value):
    """The library's entry points check a run's length as the CLI does: a ParameterError
    naming the field, the value and the range (inf raised OverflowError, NaN and -1 numpy
    errors, 1e12 a MemoryError for 4.6 PiB); 5e8 s lies in the range but its record would
    not fit in memory: refused before anything is allocated, with the longest that fits."""
    from lanekeep.errors import ParameterError
    from lanekeep.sim.loop import Scenario, simulate
    from lanekeep.study.scenarios import ScenarioSpec

    with pytest.raises(ParameterError, match=r"Scenario\.stop_time") as exc:
        simulate(Scenario(stop_time=value))
    assert repr(value) in str(exc.value) or "must be a" in str(exc.value)
    if value is not None:
        with pytest.raises(ParameterError, match=r"stop_time"):
            ScenarioSpec("x", "hostile", 0, vx=20.0, straight_then_arc=(100.0, 200.0),
                         stop_time=value) if value != 5e8 else simulate(Scenario(stop_time=value))


BAD_VALUES = {
    "integer_from_real": ({"N": 50.5}, {}),
    "integer_from_integral_real": ({"N": 50.0}, {}),
    "boolean_from_text": ({"barrier_enabled": "false"}, {}),
    "real_from_text": ({"gamma": "4"}, {}),
    "integer_overflow": ({"N": 2**40}, {}),
    "file_absolute": ({}, {"road_type": 2, "road_table": "SECRET"}),
    "file_dotdot": ({}, {"road_type": 2, "road_table": "../../../../../etc/passwd"}),
    "file_non_utf8": ({}, {"road_table": "\udcff.csv"}),
    "file_too_long": ({}, {"road_table": "a" * 5000}),
    # a folder of the plant's resources named as a table: refused when set, not opened
    # (a FIFO there blocked the native plant's open for ever: tests/test_fmu_contract.py)
    "file_is_a_directory": ({}, {"road_type": 2, "road_table": "scenarios"}),
}


@pytest.mark.parametrize("kind", sorted(BAD_VALUES))
def test_bad_parameter_values(world, watch_tmp, kind):
    cp, pp = BAD_VALUES[kind]
    pp = {k: (str(world["secret"]) if v == "SECRET" else v) for k, v in pp.items()}
    with pytest.raises(LanekeepError) as exc:
        cosim.simulate_system(world["fmus"]["controller"], world["fmus"]["plant"], 0.2,
                              controller_parameters=cp, plant_parameters=pp)
    assert SECRET not in str(exc.value)
    _assert_clean(world)


def test_processing_instruction_in_a_connector_is_read_past(world, tmp_path):
    """A processing instruction is legal XML: the connector's type is still read (it
    was "Invalid input tag of type <cython_function_or_method>")."""
    bad = H.variant(world["ssp"], tmp_path / "pi.ssp", replace=_ssd_edit(
        b'<ssd:Connector name="vx" kind="input" description="longitudinal speed">',
        b'<ssd:Connector name="vx" kind="input" description="longitudinal speed"><?pi x?>'))
    assert ssp.check_package(bad) == []
    folder = tmp_path / "pi"
    with zipfile.ZipFile(bad) as z:
        z.extractall(folder)
    assert ssp.read_ssd(folder).components["controller"].connectors["vx"][:2] == ("input",
                                                                                  "Real")


def test_ssv_boolean_lexical_forms():
    """xs:boolean is true, false, 1 or 0 (XML Schema Part 2, 3.2.2), blanks collapsed."""
    for raw, want in (("true", True), ("1", True), (" 1 ", True), ("false", False),
                      ("0", False)):
        assert ssp.xs_value("Boolean", raw, "x") is want
    for raw in ("True", "yes", "", "2", "on"):
        with pytest.raises(LanekeepError):
            ssp.xs_value("Boolean", raw, "x")


def _parquet_kinds(tmp: Path) -> dict[str, Path]:
    good = pd.DataFrame({"controller": ["pd"], "scenario": ["paper"], "sample": [0],
                         "peak_e_y": [0.1], "rms_e_y": [0.05], "bound_violated": [False],
                         "min_h_true": [0.2], "barrier_time": [0.0], "peak_steer_rate": [0.1],
                         "peak_lateral_jerk": [1.0]})
    out = {}
    for name, df in (("missing_columns", good.drop(columns=["peak_e_y", "controller"])),
                     ("zero_rows", good.iloc[:0]), ("unrelated_table", pd.DataFrame({"a": [1]})),
                     ("peak_as_strings", good.assign(peak_e_y=["0.1"])),
                     ("controller_as_floats", good.assign(controller=[1.5])),
                     ("violated_as_strings", good.assign(bound_violated=["no"]))):
        out[name] = tmp / f"{name}.parquet"
        df.to_parquet(out[name])
    out["not_parquet"] = tmp / "text.parquet"
    out["not_parquet"].write_text(f"{SECRET}\n")
    out["a_folder"] = tmp / "folder.parquet"
    out["a_folder"].mkdir()
    return out


#: the column each wrongly typed kind must name
TYPED_KINDS = {"peak_as_strings": "peak_e_y", "controller_as_floats": "controller",
               "violated_as_strings": "bound_violated"}


@pytest.mark.parametrize("kind", ["missing_columns", "zero_rows", "unrelated_table",
                                  "not_parquet", "a_folder", *TYPED_KINDS])
def test_report_refuses_before_writing(tmp_path, watch_tmp, capsys, kind):
    path = _parquet_kinds(tmp_path)[kind]
    line = _cli_refuses(capsys, "report", str(path), "--out", str(tmp_path / "r"),
                        needle=path.name)
    if kind in TYPED_KINDS:
        assert f"'{TYPED_KINDS[kind]}'" in line or f" {TYPED_KINDS[kind]}" in line, line
    assert not (tmp_path / "r").exists()


def test_kinds_are_at_least_forty():
    kinds = (len(SSP_KINDS) + len(FMU_KINDS) + len(BAD_VALUES) + len(BAD_TIMES) + 5
             + len(TYPED_KINDS))
    assert kinds >= 40, kinds


def test_ctrl_c_during_a_run_ends_cleanly(world, tmp_path):
    """SIGINT while the FMUs step: deferred out of the FMI calls, the run stops at the
    next communication point, what was computed is written, exit 130, no fmi2Fatal, no
    crash (it reached the slave's doStep as KeyboardInterrupt: fmi2Fatal, then SIGSEGV)."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "lanekeep.cli", "simulate", str(world["ssp"]),
                             "--parameter-set", "pd", "--stop-time", "2000", "--out", str(out)],
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, cwd=tmp_path)
    seen = b""
    deadline = time.monotonic() + 120
    while b"co-simulation" not in seen and time.monotonic() < deadline:
        ch = proc.stderr.read(1)            # tqdm's bar appears once the loop runs
        if not ch:
            break
        seen += ch
    assert b"co-simulation" in seen, seen
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    err = (seen + err).decode(errors="replace")
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and "Fatal" not in err and "fatal" not in err, err[-2000:]
    assert "lanekeep: interrupted" in err
    partial = pd.read_csv(out / "pd.partial.csv")
    assert 1 < len(partial) < 50_001 and partial["time"].is_monotonic_increasing


def _interrupted_run(monkeypatch, rows: int, second_sigint_after: float | None):
    """``ssp.run_ssp`` replaced by one that stops as Ctrl-C does, with a record of ``rows``
    rows as partial; a real SIGINT is sent ``second_sigint_after`` s later (while the CLI
    writes the partial record), as a user pressing Ctrl-C again would."""
    import signal
    import threading

    import numpy as np

    from lanekeep.errors import Interrupted

    rng = np.random.default_rng(7)
    partial = pd.DataFrame(rng.standard_normal((rows, 24)), columns=[f"c{i}" for i in range(24)])
    partial.insert(0, "time", np.arange(rows) * 0.04)
    partial["barrier_active"] = rng.random(rows) < 0.5
    partial.loc[3, "c1"] = np.nan

    def fake_run(*args, **kwargs):
        if second_sigint_after is not None:
            threading.Timer(second_sigint_after,
                            lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        raise Interrupted("interrupted at t = 1 s", partial)

    monkeypatch.setattr(ssp, "run_ssp", fake_run)
    return partial


def test_ctrl_c_twice_leaves_no_truncated_partial_record(world, tmp_path, monkeypatch, capsys):
    """A second Ctrl-C while the partial record is written: the file is whole or absent,
    and the message says which (it left a truncated *.partial.csv with no message)."""
    _interrupted_run(monkeypatch, 1_000_000, second_sigint_after=0.2)
    out = tmp_path / "out"
    code = cli.main(["simulate", str(world["ssp"]), "--parameter-set", "pd", "--quiet",
                     "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 130, err
    assert "interrupted again" in err and "was not written" in err, err
    assert sorted(p.name for p in out.iterdir()) == [], "a partial file was left"


def test_partial_record_is_written_whole_and_exact(world, tmp_path, monkeypatch, capsys):
    partial = _interrupted_run(monkeypatch, 5000, second_sigint_after=None)
    out = tmp_path / "out"
    code = cli.main(["simulate", str(world["ssp"]), "--parameter-set", "pd", "--quiet",
                     "--out", str(out)])
    assert code == 130
    assert sorted(p.name for p in out.iterdir()) == ["pd.partial.csv"]
    back = pd.read_csv(out / "pd.partial.csv")
    pd.testing.assert_frame_equal(back, partial, check_exact=True)
    assert "wrote" in capsys.readouterr().err


def test_export_refuses_an_unknown_default_set_before_building(tmp_path, watch_tmp, capsys):
    """It built and wrote four FMUs, then refused the name."""
    out = tmp_path / "deep" / "export"
    _cli_refuses(capsys, "export", "--out", str(out), "--default-set", "bogus",
                 needle="bogus")
    assert not (tmp_path / "deep").exists()


def test_paper_refuses_a_hostile_package_before_writing(world, tmp_path, watch_tmp, capsys):
    """It wrote fig3.png and fig4.png, then refused the package (a zip-slip member)."""
    bad = SSP_KINDS["dotdot_entry"][0](world, tmp_path / "slip.ssp")
    out = tmp_path / "paper"
    _cli_refuses(capsys, "paper", "--ssp", str(bad), "--out", str(out))
    assert not out.exists()
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    _cli_refuses(capsys, "paper", "--ssp", str(bad), "--out", str(out))
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    _assert_clean(world)


def test_run_ssp_checks_the_case_it_runs_and_check_package_all(world, tmp_path, watch_tmp):
    """A bad value in an SSV that the case run does not bind: check_package reports it,
    run_ssp runs the other cases (it checked every SSD against the FMUs for any run: 0.5 s
    of a 0.8 s run) and refuses the case that binds it."""
    bad = SSP_KINDS["ssv_dotdot_file"][0](world, tmp_path / "bad.ssp")
    assert any("open_road" in p for p in ssp.check_package(bad))
    assert len(ssp.run_ssp(bad, "pd", 0.2)) == 6
    with pytest.raises(LanekeepError, match="open_road"):
        ssp.run_ssp(bad, "pd", 0.2, plant_parameter_set="open_road")
