"""documentation/index.html per flavor (issue 20): each page names only modules and files
that exist, the native one says nothing of a Python it does not need, and every status it
documents is what the FMU returns, call by call (tests/fmu_probes.py; the native FMI 3.0
FMUs' page, flavor "fmi3", through tests/fmu_probes3.py)."""

from __future__ import annotations

import html
import re
import zipfile
from fnmatch import fnmatch
from pathlib import Path

import pytest
from fmu_helpers import ROOT, resolves
from fmu_probes import PROBES, probe
from fmu_probes3 import PROBES as PROBES3
from fmu_probes3 import Unpacked3, probe3
from native_fmu_helpers import Unpacked

from lanekeep.fmi.documentation import BEHAVIOUR, FMI3, fmi3_wording

MODELS = {"LaneKeepingController": ("controller", ROOT / "fmu_src" / "LaneKeepingController"),
          "BicyclePlant": ("plant", ROOT / "plant_models" / "BicyclePlant")}
CASES = [(f, m) for f in ("native", "python") for m in MODELS]
ALL_CASES = CASES + [(FMI3, m) for m in MODELS]
FILE_EXT = {"c", "h", "py", "cfg", "csv", "so", "dll", "dylib", "png", "xml", "html", "md",
            "txt"}
TOP_DIRS = {"binaries", "sources", "resources", "documentation", "fmu_src", "plant_models",
            "native", "scenarios"}


@pytest.fixture(scope="module")
def fmi3_fmus(fmi3_pair):
    """The native FMI 3.0 pair (the session's)."""
    return fmi3_pair


@pytest.fixture
def fmu_of(request):
    """flavor, model -> the FMU; builds only the flavors a test asks for."""
    def get(flavor: str, model: str) -> Path:
        if flavor == FMI3:
            return request.getfixturevalue("fmi3_fmus")[MODELS[model][0]]
        return request.getfixturevalue("flavor_fmus")[flavor][MODELS[model][0]]
    return get


def _archive(fmu: Path) -> tuple[str, list[str]]:
    with zipfile.ZipFile(fmu) as z:
        return z.read("documentation/index.html").decode(), z.namelist()


def _text(page: str) -> str:
    return html.unescape(re.sub(r"<[^>]+>", " ", page))


@pytest.mark.parametrize("flavor,model", ALL_CASES)
def test_the_page_names_only_modules_that_exist(fmu_of, flavor, model):
    page, _ = _archive(fmu_of(flavor, model))
    names = set(re.findall(r"\blanekeep(?:\.[A-Za-z_]\w*)+", _text(page)))
    assert names, "the page names the library's modules where the maths is derived"
    assert [n for n in names if not resolves(n.rstrip("."))] == []


def _file_names(page: str, model: str) -> set[str]:
    out = set()
    for raw in re.findall(r"<code>(.*?)</code>", page, flags=re.S):
        text = html.unescape(raw).strip().replace("<model>", model)
        if " " in text or "=" in text or not re.fullmatch(r"[\w.*/\[\]{},-]+", text):
            continue
        parts = text.rstrip("/").split("/")
        ext = parts[-1].rsplit(".", 1)[-1] if "." in parts[-1] else ""
        if ext in FILE_EXT or text.endswith("/") or (len(parts) > 1 and parts[0] in TOP_DIRS):
            out.add(text)
    return out


def _exists(name: str, entries: list[str], folder: Path) -> bool:
    if any(fnmatch(e, name) or fnmatch(e, "*/" + name) or e.startswith(name.rstrip("/") + "/")
           for e in entries):
        return True
    for base in (folder, folder / "native", ROOT):
        if list(base.glob(name.rstrip("/"))):
            return True
    return False


@pytest.mark.parametrize("flavor,model", ALL_CASES)
def test_the_page_names_only_files_that_exist(fmu_of, flavor, model):
    page, entries = _archive(fmu_of(flavor, model))
    names = _file_names(page, model)
    icon = "terminalsAndIcons/icon.png" if flavor == FMI3 else "model.png"
    assert "modelDescription.xml" in names and icon in names
    assert [n for n in sorted(names) if not _exists(n, entries, MODELS[model][1])] == []
    for entry in entries:           # the file table lists every entry (a package once)
        assert entry in names or any(entry.startswith(n) for n in names if n.endswith("/")), \
            entry


@pytest.mark.parametrize("model", MODELS)
def test_the_native_page_describes_the_native_fmu(flavor_fmus, model):
    page, _ = _archive(flavor_fmus["native"][MODELS[model][0]])
    text = _text(page)
    for python_only in ("libpython", "lanekeep_python.cfg", "pythonfmu-export", "bundled",
                        "resources/lanekeep", "LANEKEEP_PYTHON", "site-packages"):
        assert python_only not in text, python_only
    assert "sources/" in text and "needsExecutionTool=false" in text
    assert "fmi2Discard)" not in text.split("whole multiple")[1][:80]   # the old claim
    python_page = _text(_archive(flavor_fmus["python"][MODELS[model][0]])[0])
    assert "lanekeep_python.cfg" in python_page and "needsExecutionTool=true" in python_page


def _documented(page: str) -> list[tuple[str, str]]:
    """(situation, status) of the page's table of statuses and refusals."""
    section = page.split("<h2>Statuses and refusals</h2>")[1].split("<h2>")[0]
    rows = re.findall(r"<tr><td>(.*?)</td><td><code>(.*?)</code></td><td>", section)
    return [(html.unescape(a), html.unescape(b)) for a, b in rows]


@pytest.mark.parametrize("flavor,model", CASES)
def test_every_documented_status_is_what_the_fmu_returns(flavor_fmus, flavor, model, tmp_path):
    page, _ = _archive(flavor_fmus[flavor][MODELS[model][0]])
    rows = [b for b in BEHAVIOUR if b.applies(model, flavor)]
    assert _documented(page) == [(b.situation, b.returns[flavor]) for b in rows]
    assert {b.key for b in rows} <= set(PROBES)
    u = Unpacked(flavor_fmus[flavor][MODELS[model][0]], tmp_path)
    answers = {b.key: probe(u, b.key) for b in rows}
    assert answers == {b.key: b.returns[flavor] for b in rows}


@pytest.mark.parametrize("model", MODELS)
def test_every_fmi3_status_is_what_the_fmi3_fmu_returns(fmi3_fmus, model, tmp_path):
    """Each row of the FMI 3.0 page, call by call against the FMI 3.0 FMU (ctypes: warnings
    seen as such); a refusal (Discard, Error, no instance) is logged with its reason."""
    page, _ = _archive(fmi3_fmus[MODELS[model][0]])
    rows = [b for b in BEHAVIOUR if b.applies(model, FMI3)]
    assert _documented(page) == [(b.text(FMI3)[0], b.returns[FMI3]) for b in rows]
    assert {b.key for b in rows} <= set(PROBES3) == {b.key for b in BEHAVIOUR
                                                     if FMI3 in b.returns}
    u = Unpacked3(fmi3_fmus[MODELS[model][0]], tmp_path)
    answers, unlogged = {}, []
    for b in rows:
        answers[b.key], log = probe3(u, b.key)
        if answers[b.key] in ("fmi3Discard", "fmi3Error", "NULL") and not any(
                st >= 2 and text for st, text in log):
            unlogged.append(b.key)
    assert answers == {b.key: b.returns[FMI3] for b in rows}
    assert unlogged == []


@pytest.mark.parametrize("model", MODELS)
def test_the_fmi3_page_speaks_fmi3(fmi3_fmus, model):
    """FMI 3.0 names only (no fmi2 function, status or type), the FMI 3.0 archive's files,
    the c_preview array as one row with its size, time, the terminals."""
    page, entries = _archive(fmi3_fmus[MODELS[model][0]])
    text = _text(page)
    assert "fmi2" not in text and "linux64" not in text and "model.png" not in text
    assert "Timing of fmi3DoStep" in text and "fmi3Warning" in text
    assert "sources/buildDescription.xml" in text and "binaries/x86_64-linux/" in text
    for python_only in ("libpython", "lanekeep_python.cfg", "pythonfmu-export", "LANEKEEP_PYTHON"):
        assert python_only not in text, python_only
    table = page.split("<h2>Variables</h2>")[1]
    rows = re.findall(r"<tr><td>(\d+)</td><td><code>(.*?)</code></td>(.*?)</tr>", table)
    byname = {name: (int(vr), re.findall(r"<td>(.*?)</td>", rest)) for vr, name, rest in rows}
    md_vars = _md_variables(fmi3_fmus[MODELS[model][0]])
    assert {n: vr for n, (vr, _) in byname.items()} == {n: v[0] for n, v in md_vars.items()}
    for name, (_, cells) in byname.items():
        assert cells[2].startswith(md_vars[name][1]), name    # Float64, Int32, Enumeration
        assert cells[3] == md_vars[name][2], name             # the size: arrays only
    assert byname["c_preview"][1][3] == "101" and "c_preview[1]" not in byname
    if "terminalsAndIcons/terminalsAndIcons.xml" in entries:
        assert "<h2>Terminals</h2>" in page and "<code>preview</code>" in page


def _md_variables(fmu: Path) -> dict[str, tuple[int, str, str]]:
    from fmpy import read_model_description

    return {v.name: (v.valueReference, v.type,
                     str(int(v.dimensions[0].start)) if v.dimensions else "")
            for v in read_model_description(str(fmu)).modelVariables}


def test_fmi3_wording():
    """FMI 2.0 terms into FMI 3.0 ones; a name FMI 3.0 has nothing for is an error, so the
    FMI 3.0 page never names a function it does not have."""
    assert fmi3_wording("fmi2SetReal on an FMI 2.0 FMU, fmi2DoStep returns fmi2Discard") == \
        "fmi3SetFloat64 on an FMI 3.0 FMU, fmi3DoStep returns fmi3Discard"
    assert fmi3_wording("fmi2Instantiate") == "fmi3InstantiateCoSimulation"
    with pytest.raises(ValueError, match="fmi2GetStatus"):
        fmi3_wording("fmi2GetStatus")
