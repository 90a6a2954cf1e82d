"""A standard SSP (issue 12, item 10): each SSD, read by the SSP 1.0 rule, is its case.

SSP 1.0 (section 5.3.2, ParameterBindings): every binding of a component applies, in
document order, a later value of a name replacing an earlier one. The rule is applied
here with lxml alone (not through lanekeep's reader), and the result must be the case
the SSD is named after (``SystemStructure.ssd``: the paper's preview case on the paper's
road). Then every SSD of the package runs in libcosim and in the orchestrator.
"""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmu_helpers import ROOT
from lxml import etree

from lanekeep.study import cases
from lanekeep.system import ssp

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSDS = sorted(p.name for p in (ROOT / "ssp").glob("*.ssd"))


def _xs(tag: str, raw: str):
    """XML Schema lexical forms (boolean: true/false/1/0)."""
    if tag == "Boolean":
        return {"true": True, "1": True, "false": False, "0": False}[raw.strip()]
    if tag == "Integer":
        return int(raw)
    if tag == "Real":
        return float(raw)
    return raw


def bound_values(folder: Path, ssd: str) -> dict[str, dict]:
    """{component: values} by the SSP 1.0 rule: all bindings, in order, later ones win."""
    root = etree.parse(str(folder / ssd)).getroot()
    out = {}
    for comp in root.iter(f"{{{SSD_NS}}}Component"):
        values: dict = {}
        for b in comp.iter(f"{{{SSD_NS}}}ParameterBinding"):
            ssv = etree.parse(str(folder / b.get("source"))).getroot()
            for p in ssv.iter(f"{{{SSV_NS}}}Parameter"):
                typ = [e for e in p if isinstance(e.tag, str)][0]
                values[p.get("name")] = _xs(etree.QName(typ).localname, typ.get("value"))
        out[comp.get("name")] = values
    return out


def expected_case(ssd: str) -> tuple[str, str]:
    """(controller set, plant set) the SSD is named after."""
    stem = ssd.removesuffix(".ssd")
    if ssd == "SystemStructure.ssd":
        return "preview", "paper_road"
    if stem in cases.CONTROLLER_SETS:
        return stem, "paper_road"
    assert stem in cases.PLANT_SETS, ssd
    return "preview", stem


def test_every_case_has_an_ssd():
    named = {s.removesuffix(".ssd") for s in SSDS} - {"SystemStructure"}
    assert named == (set(cases.CONTROLLER_SETS) | set(cases.PLANT_SETS)) - {"preview",
                                                                              "paper_road"}


@pytest.fixture(scope="module")
def unpacked(ssp_package, tmp_path_factory):
    """The session's package (ssp/ packed with the FMUs: SSVs under resources/)."""
    folder = tmp_path_factory.mktemp("unpacked")
    with zipfile.ZipFile(ssp_package) as z:
        z.extractall(folder)
    assert sorted(p.name for p in folder.glob("*.ssd")) == SSDS
    return folder


@pytest.mark.parametrize("ssd", SSDS)
def test_ssp10_binding_rule_gives_the_named_case(unpacked, ssd):
    got = bound_values(unpacked, ssd)
    ctrl, plant = expected_case(ssd)
    assert got["controller"] == cases.CONTROLLER_SETS[ctrl]
    assert got["plant"] == cases.PLANT_SETS[plant]


@pytest.mark.parametrize("ssd", SSDS)
def test_every_ssd_validates(ssd):
    from lanekeep.system.archive import parse_xml
    data = (ROOT / "ssp" / ssd).read_bytes()
    assert ssp.schema_errors(parse_xml(data, ssd), "SystemStructureDescription.xsd") == []


def _libcosim(ssd_path: Path, steps: int) -> np.ndarray:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssd_path), step_size=40_000_000)
    idx = {i.name.decode(): i.index for i in ex.slave_infos()}
    ref = {v.name.decode(): v.reference for v in ex.slave_variables(idx["plant"])}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    rows = []
    for _ in range(steps):
        ex.step()
        rows.append(obs.last_real_values(idx["plant"], [ref["true_e_y"]])[0])
    return np.array(rows)


@pytest.mark.parametrize("ssd", [s if s == "SystemStructure.ssd" else pytest.param(s, marks=pytest.mark.slow)
                                 for s in SSDS])              # the other SSDs: slow suite
def test_ssd_runs_in_libcosim_and_the_orchestrator(ssp_package, tmp_path, ssd):
    """libcosim reads one SSD (the one given, or SystemStructure.ssd of a folder): run the
    unpacked package through each SSD; its Jacobi run equals the orchestrator's."""
    folder = tmp_path / "pkg"
    with zipfile.ZipFile(ssp_package) as z:
        z.extractall(folder)
    if ssd != "SystemStructure.ssd":      # the SSD as the folder's default system
        shutil.copy(folder / ssd, folder / "SystemStructure.ssd")
    n = 50
    lc = _libcosim(folder, n)
    ctrl, plant = expected_case(ssd)
    jac = ssp.run_ssp(ssp_package, ctrl, n * 0.04, plant_parameter_set=plant,
                      algorithm="jacobi")
    # same FMUs, same calls in the same order (libcosim observes after each step): exact
    np.testing.assert_array_equal(lc, jac["true_e_y"].to_numpy()[1:n + 1])


def test_import_guide_says_what_a_host_needs():
    """IMPORTING.md: numpy and scipy (not python-control), both kinds of host, one SSD per
    case."""
    from lanekeep.study.export import GUIDE
    text = GUIDE.format(sets="a, b", first="preview", python="3.11", numpy="2.0", scipy="1.1")
    assert "control installed" not in text and "python-control is not used" in text
    assert "In a Python host" in text and "In a host that is not Python" in text
    assert "LANEKEEP_PYTHONHOME" in text and "pd_barrier.ssd" in text


def test_import_guide_layout_wiring_tools_and_timing():
    """IMPORTING.md: the per-flavor packages, the wiring by the variable table, what a
    tool that drops String parameters gets (the FMUs' own message), the tested FMPy
    commands (they parse), the untested tools said to be so, the timing paragraph
    marked, and the Simulink block's own term (communication step size)."""
    import re
    import shlex

    from lanekeep.cli import build_parser
    from lanekeep.fmi.variables import CONTROLLER_VARIABLES, PLANT_VARIABLES
    from lanekeep.study.export import GUIDE

    text = GUIDE.format(sets="a, b", first="preview", python="3.11", numpy="2.0", scipy="1.1")
    assert "python/LaneKeeping.ssp" in text and "resources/python" not in text
    sections = dict(re.findall(r"^## ([^\n]+)\n(.*?)(?=^## |\Z)", text, re.M | re.S))
    heads = {h.split(" (")[0]: h for h in sections}
    for tool in ("FMPy", "libcosim"):
        assert "tested" in heads[tool]
    for tool in ("Simulink", "OMSimulator", "Dymola", "CANoe"):
        assert "not run" in heads[tool], heads[tool]
    simulink = sections[heads["Simulink"]]
    assert "communication step size" in simulink and "sample time" not in simulink
    assert "c_preview" in simulink and "vector" in simulink and "structured" in text
    assert text.count("<!-- timing -->") == 1 and text.count("<!-- /timing -->") == 1
    n_in = sum(v.causality == "input" for v in CONTROLLER_VARIABLES)
    n_out = sum(v.causality == "output" for v in PLANT_VARIABLES)
    assert f"{n_in} scalar inputs" in text and f"{n_out} outputs" in text
    extra = [v.name for v in PLANT_VARIABLES if v.causality == "output" and
             v.name not in {c.name for c in CONTROLLER_VARIABLES}]
    assert all(f"`{n}`" in sections["Wiring"] for n in extra)
    # what a tool that drops the SSV's Strings gets: the plant's own refusal, both flavors
    message = "road_type 2 needs road_table, the name of a CSV (s, curvature)"
    assert message in " ".join(text.split())
    assert message in (ROOT / "src/lanekeep/fmi/plant_slave.py").read_text()
    assert message in (ROOT / "plant_models/BicyclePlant/native/bp_params.c").read_text()
    tables = {"road_table": "road", "speed_table": "speed", "outage_table": "outages"}
    for road in ("open_road", "test_track"):
        assert cases.PLANT_SETS[road]["road_type"] == 2
        for key, stem in tables.items():
            assert cases.PLANT_SETS[road][key] == f"scenarios/{road}_{stem}.csv"
    flat = " ".join(text.split())
    for key, stem in tables.items():
        assert f'`{key} = "scenarios/open_road_{stem}.csv"`' in flat
    assert "the Integer `scenario` (1 open road, 2 test track)" in flat
    assert [cases.PLANT_SETS[r]["scenario"] for r in ("open_road", "test_track")] == [1, 2]
    # the FMPy section's commands are the command line's
    fmpy = sections[heads["FMPy"]].replace("\\\n", " ")
    commands = [ln.split("#")[0] for ln in fmpy.splitlines() if ln.startswith("lanekeep ")]
    assert len(commands) == 4
    for cmd in commands:
        build_parser().parse_args(shlex.split(cmd)[1:])
