"""What a tool user reads in the FMUs (issue 20): Enumerations of the modes and statuses,
display units, quantities, author/copyright/license, a reproducible generationDateAndTime
and model.png, in both flavors; FMPy's validation clean."""

from __future__ import annotations

import datetime
import math
import struct
import subprocess
import zipfile
from xml.etree import ElementTree as ET

import pytest
from fmu_helpers import ROOT
from native_fmu_helpers import Instance, Unpacked

from lanekeep.control.modes import PreviewSource, SafeguardMode, Status
from lanekeep.fmi.build import generation_date
from lanekeep.fmi.icons import model_icon
from lanekeep.fmi.variables import CONTROLLER_VARIABLES, PLANT_VARIABLES
from lanekeep.world.plant import PlantModel
from lanekeep.world.road import RoadType

#: variable -> (its library IntEnum or, for road_direction, the values the plant accepts)
MODES = {
    "LaneKeepingController": {"status": Status, "safeguard_mode": SafeguardMode,
                              "preview_source": PreviewSource},
    "BicyclePlant": {"model": PlantModel, "road_type": RoadType, "road_direction": None},
}
FLAVOR_MODEL = [(f, m) for f in ("native", "python") for m in MODES]
COMPONENT = {"LaneKeepingController": "controller", "BicyclePlant": "plant"}


def _md(flavor_fmus, flavor: str, model: str) -> ET.Element:
    with zipfile.ZipFile(flavor_fmus[flavor][COMPONENT[model]]) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def _variables(root: ET.Element) -> dict[str, ET.Element]:
    return {sv.get("name"): sv for sv in root.iter("ScalarVariable")}


def test_the_enumerations_are_the_librarys():
    """Item names and values are those of the library's IntEnums (lower case)."""
    specs = {v.name: v for v in CONTROLLER_VARIABLES + PLANT_VARIABLES}
    for model_modes in MODES.values():
        for name, members in model_modes.items():
            enum = specs[name].enum
            assert enum is not None and specs[name].type == "Integer", name
            if members is not None:
                assert [(n, v) for n, v, _ in enum.items] == \
                    [(m.name.lower(), int(m)) for m in members], name
            assert all(text for _, _, text in enum.items), name


def test_road_direction_items_are_the_values_the_plant_accepts(flavor_fmus, tmp_path):
    items = {v for _, v, _ in {s.name: s for s in PLANT_VARIABLES}["road_direction"].enum.items}
    inst = Instance(Unpacked(flavor_fmus["native"]["plant"], tmp_path))
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    accepted = {v for v in range(-3, 4) if inst.set("road_direction", v) == 0}
    inst.free()
    assert accepted == items == {-1, 1}


@pytest.mark.parametrize("flavor,model", FLAVOR_MODEL)
def test_modes_and_statuses_are_enumerations(flavor_fmus, flavor, model):
    root = _md(flavor_fmus, flavor, model)
    types = {st.get("name"): st for st in root.findall("TypeDefinitions/SimpleType")}
    svs = _variables(root)
    for name in MODES[model]:
        (typed,) = list(svs[name])
        assert typed.tag == "Enumeration", name
        st = types[typed.get("declaredType")]
        items = st.findall("Enumeration/Item")
        assert items and all(i.get("description") for i in items) and st.get("description")
        values = sorted(int(i.get("value")) for i in items)
        if typed.get("start") is not None:
            assert int(typed.get("start")) in values
        lo, hi = int(typed.get("min")), int(typed.get("max"))
        assert lo == values[0] and hi == values[-1]
    # the plain integers stay Integer
    for name in {"LaneKeepingController": ("N", "N_max", "last_set_refused"),
                 "BicyclePlant": ("seed", "last_set_refused")}[model]:
        assert [e.tag for e in svs[name]] == ["Integer"], name


@pytest.mark.parametrize("flavor,model", FLAVOR_MODEL)
def test_angles_and_speeds_have_display_units(flavor_fmus, flavor, model):
    root = _md(flavor_fmus, flavor, model)
    shown = {u.get("name"): {d.get("name"): float(d.get("factor", "1"))
                             for d in u.findall("DisplayUnit")}
             for u in root.findall("UnitDefinitions/Unit")}
    expected = {"rad": ("deg", math.degrees(1.0)), "rad/s": ("deg/s", math.degrees(1.0)),
                "m/s": ("km/h", 3600.0 / 1000.0)}
    reals = [e for sv in root.iter("ScalarVariable") for e in sv if e.tag == "Real"]
    for e in reals:
        unit = e.get("unit")
        if unit in expected:
            name, factor = expected[unit]
            assert e.get("displayUnit") == name
            assert shown[unit][name] == pytest.approx(factor, rel=1e-15)
            assert e.get("quantity") == {"rad": "Angle", "rad/s": "AngularVelocity",
                                         "m/s": "Velocity"}[unit]
        else:
            assert e.get("displayUnit") is None
    by_name = _variables(root)
    if model == "LaneKeepingController":         # the example: e_phim is 15 deg
        (e,) = list(by_name["e_phim"])
        assert float(e.get("start")) * shown["rad"]["deg"] == pytest.approx(15.0, abs=1e-12)
    (vx,) = list(by_name["vx" if model == "LaneKeepingController" else "vx0"])
    assert float(vx.get("start")) * shown["m/s"]["km/h"] == pytest.approx(72.0)


def _commit_date() -> str:
    iso = subprocess.run(["git", "-C", str(ROOT), "log", "-1", "--format=%cI"],
                         capture_output=True, text=True, check=True).stdout.strip()
    when = datetime.datetime.fromisoformat(iso).astimezone(datetime.timezone.utc)
    return when.strftime("%Y-%m-%dT%H:%M:%SZ")


@pytest.mark.parametrize("flavor,model", FLAVOR_MODEL)
def test_author_copyright_license_and_the_commits_date(flavor_fmus, flavor, model):
    attrs = _md(flavor_fmus, flavor, model).attrib
    assert attrs["author"] not in ("", "lanekeep")
    assert attrs["license"] == "MIT"
    assert attrs["author"] in attrs["copyright"] and attrs["copyright"].startswith("Copyright")
    assert attrs["generationDateAndTime"] == _commit_date()
    assert attrs["generationDateAndTime"][:4] in attrs["copyright"]


def test_generation_date_sources(monkeypatch, tmp_path):
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    assert generation_date(ROOT) == _commit_date()
    assert generation_date(tmp_path) == "1980-01-01T00:00:00Z"     # not a git checkout
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    assert generation_date(ROOT) == "2023-11-14T22:13:20Z"


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.mark.parametrize("flavor,model", FLAVOR_MODEL)
def test_model_png(flavor_fmus, flavor, model):
    with zipfile.ZipFile(flavor_fmus[flavor][COMPONENT[model]]) as z:
        png = z.read("model.png")
    assert _png_size(png) == (128, 128) and len(png) < 16_000
    assert png == model_icon(model)                     # drawn again: the same bytes
    assert b"tEXt" not in png and b"tIME" not in png    # no software name, no date


def test_the_two_icons_differ():
    assert model_icon("LaneKeepingController") != model_icon("BicyclePlant")


# fmpy's validate_fmu on each of the four: test_flavor_engines.test_fmpy_validate_finds_nothing
