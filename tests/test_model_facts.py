"""lanekeep.system.model_facts against FMPy's read_model_description: the same facts on
both FMUs, and a refusal wherever FMPy's reader refuses an edit of a built description."""

import re
import zipfile

import pytest
from fmpy import read_model_description
from lxml import etree

from lanekeep.errors import ArchiveError
from lanekeep.system.model_facts import read_facts


def _xml(fmu) -> bytes:
    with zipfile.ZipFile(fmu) as z:
        return z.read("modelDescription.xml")


def _first(pattern: bytes, data: bytes) -> re.Match:
    m = re.search(pattern, data)
    assert m, pattern
    return m


@pytest.mark.parametrize("which", ["controller", "plant"])
def test_facts_equal_fmpys(fmus, which):
    ours = read_facts(etree.fromstring(_xml(fmus[which])), "x.fmu")
    theirs = read_model_description(str(fmus[which]), validate=False)
    assert (ours.fmiVersion, ours.guid, ours.coSimulation.modelIdentifier) == \
        (theirs.fmiVersion, theirs.guid, theirs.coSimulation.modelIdentifier)
    fields = ("name", "valueReference", "type", "causality", "variability", "initial",
              "unit", "min", "max")

    def declared(v):
        t = v.declaredType
        return None if t is None else (t.name, [(i.name, i.value) for i in t.items])

    assert [(*(getattr(v, f) for f in fields), declared(v)) for v in ours.modelVariables] == \
        [(*(getattr(v, f) for f in fields), declared(v)) for v in theirs.modelVariables]
    assert len(ours.modelVariables) > 100
    assert any(v.declaredType is not None and v.declaredType.items
               for v in ours.modelVariables)        # an enumeration compared
    assert sum(v.min is not None for v in ours.modelVariables) > 50


def _undefined_type(d: bytes) -> bytes:
    m = _first(rb"<Real ", d)
    return d[:m.end()] + b'declaredType="NoSuchType" ' + d[m.end():]


def _illegal_combination(d: bytes) -> bytes:
    # an input (no initial) made a constant: FMI 2.0 has no default initial for it
    m = _first(rb'causality="input" variability="continuous"', d)
    return d[:m.start()] + b'causality="input" variability="constant"' + d[m.end():]


def _unknown_beyond(d: bytes) -> bytes:
    return re.sub(rb'(<Unknown index=")\d+', rb"\g<1>99999", d, count=1)


def _dependency_beyond(d: bytes) -> bytes:
    return re.sub(rb'(<Unknown index="\d+") dependencies="[^"]*"', rb'\1 dependencies="1 99999"',
                  d, count=1)


def _dependency_blank(d: bytes) -> bytes:
    return re.sub(rb'(<Unknown index="\d+") dependencies="[^"]*"', rb'\1 dependencies="1  2"',
                  d, count=1)


def _derivative_beyond(d: bytes) -> bytes:
    m = _first(rb"<Real ", d)
    return d[:m.end()] + b'derivative="99999" ' + d[m.end():]


EDITS = {"undefined declaredType": (_undefined_type, "declaredType"),
         "causality and variability": (_illegal_combination, "do not combine"),
         "Unknown index beyond the variables": (_unknown_beyond, "names no variable"),
         "dependency beyond the variables": (_dependency_beyond, "names no variable"),
         "empty dependency between two spaces": (_dependency_blank, "names no variable"),
         "derivative beyond the variables": (_derivative_beyond, "names no variable")}


@pytest.mark.parametrize("edit", sorted(EDITS))
def test_refused_where_fmpy_refuses(fmus, tmp_path, edit):
    fn, says = EDITS[edit]
    data = fn(_xml(fmus["controller"]))
    assert data != _xml(fmus["controller"])
    path = tmp_path / "modelDescription.xml"
    path.write_bytes(data)
    with pytest.raises(Exception):        # noqa: B017 - FMPy raises what it raises
        read_model_description(str(path), validate=False)
    with pytest.raises(ArchiveError, match=says) as info:
        read_facts(etree.fromstring(data), "x.fmu")
    assert "x.fmu/modelDescription.xml" in str(info.value)


def test_index_zero_refused_though_fmpy_wraps_it(fmus):
    """Stricter than FMPy: index 0 would name the last variable there."""
    data = re.sub(rb'(<Unknown index=")\d+', rb"\g<1>0", _xml(fmus["controller"]), count=1)
    with pytest.raises(ArchiveError, match="names no variable"):
        read_facts(etree.fromstring(data), "x.fmu")


def test_the_orchestrator_refuses_before_extracting(flavor_fmus, tmp_path, watch_tmp):
    """On the native flavor (the pythonfmu one's GUID, a hash of its content, would refuse
    any edit first)."""
    from lanekeep.system.cosim import CoSimulation
    fmus = flavor_fmus["native"]
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(fmus["controller"]) as z, zipfile.ZipFile(bad, "w") as out:
        for info in z.infolist():
            data = z.read(info)
            out.writestr(info, _undefined_type(data) if info.filename == "modelDescription.xml"
                         else data)
    with pytest.raises(ArchiveError, match="declaredType 'NoSuchType'"):
        CoSimulation(bad, fmus["plant"])
    assert list(watch_tmp.iterdir()) == []
