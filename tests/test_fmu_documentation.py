"""documentation/index.html per flavor (issue 20): each page names only modules and files
that exist, the native one says nothing of a Python it does not need, and every status it
documents is what the FMU returns, call by call (tests/fmu_probes.py)."""

from __future__ import annotations

import html
import re
import zipfile
from fnmatch import fnmatch
from pathlib import Path

import pytest
from fmu_helpers import ROOT, resolves
from fmu_probes import PROBES, probe
from native_fmu_helpers import Unpacked

from lanekeep.fmi.documentation import BEHAVIOUR

MODELS = {"LaneKeepingController": ("controller", ROOT / "fmu_src" / "LaneKeepingController"),
          "BicyclePlant": ("plant", ROOT / "plant_models" / "BicyclePlant")}
CASES = [(f, m) for f in ("native", "python") for m in MODELS]
FILE_EXT = {"c", "h", "py", "cfg", "csv", "so", "dll", "dylib", "png", "xml", "html", "md",
            "txt"}
TOP_DIRS = {"binaries", "sources", "resources", "documentation", "fmu_src", "plant_models",
            "native", "scenarios"}


def _archive(flavor_fmus, flavor, model) -> tuple[str, list[str]]:
    with zipfile.ZipFile(flavor_fmus[flavor][MODELS[model][0]]) as z:
        return z.read("documentation/index.html").decode(), z.namelist()


def _text(page: str) -> str:
    return html.unescape(re.sub(r"<[^>]+>", " ", page))


@pytest.mark.parametrize("flavor,model", CASES)
def test_the_page_names_only_modules_that_exist(flavor_fmus, flavor, model):
    page, _ = _archive(flavor_fmus, flavor, model)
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


@pytest.mark.parametrize("flavor,model", CASES)
def test_the_page_names_only_files_that_exist(flavor_fmus, flavor, model):
    page, entries = _archive(flavor_fmus, flavor, model)
    names = _file_names(page, model)
    assert "modelDescription.xml" in names and "model.png" in names
    assert [n for n in sorted(names) if not _exists(n, entries, MODELS[model][1])] == []
    for entry in entries:           # the file table lists every entry (a package once)
        assert entry in names or any(entry.startswith(n) for n in names if n.endswith("/")), \
            entry


@pytest.mark.parametrize("model", MODELS)
def test_the_native_page_describes_the_native_fmu(flavor_fmus, model):
    page, _ = _archive(flavor_fmus, "native", model)
    text = _text(page)
    for python_only in ("libpython", "lanekeep_python.cfg", "pythonfmu-export", "bundled",
                        "resources/lanekeep", "LANEKEEP_PYTHON", "site-packages"):
        assert python_only not in text, python_only
    assert "sources/" in text and "needsExecutionTool=false" in text
    assert "fmi2Discard)" not in text.split("whole multiple")[1][:80]   # the old claim
    python_page = _text(_archive(flavor_fmus, "python", model)[0])
    assert "lanekeep_python.cfg" in python_page and "needsExecutionTool=true" in python_page


def _documented(page: str) -> list[tuple[str, str]]:
    """(situation, status) of the page's table of statuses and refusals."""
    section = page.split("<h2>Statuses and refusals</h2>")[1].split("<h2>")[0]
    rows = re.findall(r"<tr><td>(.*?)</td><td><code>(.*?)</code></td><td>", section)
    return [(html.unescape(a), html.unescape(b)) for a, b in rows]


@pytest.mark.parametrize("flavor,model", CASES)
def test_every_documented_status_is_what_the_fmu_returns(flavor_fmus, flavor, model, tmp_path):
    page, _ = _archive(flavor_fmus, flavor, model)
    rows = [b for b in BEHAVIOUR if not b.models or model in b.models]
    assert _documented(page) == [(b.situation, b.returns[flavor]) for b in rows]
    assert {b.key for b in rows} <= set(PROBES)
    u = Unpacked(flavor_fmus[flavor][MODELS[model][0]], tmp_path)
    answers = {b.key: probe(u, b.key) for b in rows}
    assert answers == {b.key: b.returns[flavor] for b in rows}
