"""Every ``lanekeep.<module>[.<name>]`` that the C sources and the native readmes cite (they
ship inside the FMUs: ``sources/``, ``documentation/``) names a module or an attribute that
exists: the layout moved modules into layers, and those texts kept the old names."""

from __future__ import annotations

import re

from fmu_helpers import ROOT, resolves

CITED = re.compile(r"lanekeep(?:\.[A-Za-z_][A-Za-z_0-9]*)+")


def test_every_lanekeep_name_the_fmu_sources_cite_exists():
    cited: dict[str, set[str]] = {}
    for folder in ("fmu_src", "plant_models"):
        for path in (ROOT / folder).rglob("*"):
            if path.suffix in (".c", ".h", ".md"):
                for name in CITED.findall(path.read_text()):
                    cited.setdefault(name.rstrip("."), set()).add(path.name)
    assert len(cited) > 20                          # the texts do cite the library
    stale = {n: sorted(f) for n, f in cited.items() if not resolves(n)}
    assert not stale, stale
