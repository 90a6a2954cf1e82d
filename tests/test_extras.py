"""The extras of pyproject.toml match what each subcommand imports.

Each subcommand runs in a fresh interpreter; the distributions of every module it imported
(``importlib.metadata.packages_distributions``) must lie in the dependency closure of the
extras it promises (pyproject.toml, then each distribution's own requirements, as pip would
resolve them). And with an extra's modules made unimportable, the subcommand says which
extra to install, in one line, exit 2 (what a user of a smaller install sees).
"""

from __future__ import annotations

import re
import sys
from importlib import metadata

import pytest
import tomllib
from cli_helpers import imported_modules, run_cli_process
from fmu_helpers import ROOT
from packaging.requirements import Requirement

#: a dozen fresh interpreters running subcommands: the slow suite (CI runs it)
pytestmark = pytest.mark.slow

def _closure(extras: tuple[str, ...]) -> set[str]:
    """Distribution names (normalised) that installing lanekeep[extras] brings."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    todo = [Requirement(r) for r in project["dependencies"]]
    for extra in extras:
        todo += [Requirement(r) for r in project["optional-dependencies"][extra]]
    seen: set[str] = set()
    while todo:
        req = todo.pop()
        name = re.sub(r"[-_.]+", "-", req.name).lower()
        if name == "lanekeep":                            # lanekeep[fmu] inside an extra
            for extra in req.extras:
                todo += [Requirement(r) for r in project["optional-dependencies"][extra]]
            continue
        if name in seen:
            continue
        seen.add(name)
        for text in metadata.requires(req.name) or []:
            sub = Requirement(text)
            if sub.marker is None or any(sub.marker.evaluate({"extra": e})
                                         for e in ("", *req.extras)):
                todo.append(sub)
    return seen


#: modules a dependency imports only because they are installed (it works without them:
#: the blocked runs below show it), and the environment's own shims
OPTIONAL = {"pyarrow": "pandas uses it when installed",
            "cloudpickle": "pandas uses it when installed",
            "_distutils_hack": "setuptools' shim, loaded by site in every interpreter"}


def _imported_distributions(stdout: str) -> set[str]:
    dists = metadata.packages_distributions()
    out = set()
    for mod in imported_modules(stdout):
        if mod in sys.stdlib_module_names or mod not in dists or mod in OPTIONAL \
                or mod.startswith("__editable__"):
            continue
        out.update(re.sub(r"[-_.]+", "-", d).lower() for d in dists[mod])
    return out - {"lanekeep"}


@pytest.fixture(scope="module")
def cases(flavor_ssp):
    return {
        "help": (["--help"], ()),
        "simulate": (["simulate", str(flavor_ssp), "--parameter-set", "preview",
                      "--stop-time", "2", "--out", "out", "--quiet"], ()),
        "design": (["design", "--N", "20"], ()),
        "simulate --plot": (["simulate", str(flavor_ssp), "--stop-time", "2", "--out", "out",
                             "--quiet", "--plot"], ("fmu",)),
    }


@pytest.mark.parametrize("name", ["help", "simulate", "design", "simulate --plot"])
def test_a_subcommand_imports_only_what_its_extras_install(cases, tmp_path, name):
    args, extras = cases[name]
    res = run_cli_process(args, tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    outside = _imported_distributions(res.stdout) - _closure(extras)
    assert not outside, f"`lanekeep {name}` imports {sorted(outside)}, not in lanekeep" \
        f"[{','.join(extras)}]'s dependencies"


#: the modules each extra adds (what a smaller install lacks); matplotlib is not among them:
#: python-control, a base dependency, requires it
EXTRA_MODULES = {"fmu": ("pythonfmu", "pandas", "markdown"),
                 "study": ("pyarrow", "dask", "distributed", "plotly", "cloudpickle"),
                 "baselines": ("osqp",)}


@pytest.mark.parametrize("name, installed", [("help", ()), ("simulate", ()), ("design", ()),
                                             ("simulate --plot", ("fmu",))])
def test_a_smaller_install_runs_what_it_promises(cases, tmp_path, name, installed):
    """Every extra's modules unimportable but those of ``installed``."""
    blocked = tuple(m for extra, mods in EXTRA_MODULES.items() if extra not in installed
                    for m in mods)
    res = run_cli_process(cases[name][0], tmp_path, blocked)
    assert res.returncode == 0, (name, res.stderr[-2000:])


@pytest.mark.parametrize("args, module, extra", [
    (["sweep", "--samples", "1", "--stop-time", "1", "--quiet"], "distributed", "study"),
    (["report", "x.parquet"], "pandas", "fmu"),
    (["simulate", "SSP", "--stop-time", "1", "--quiet", "--plot"], "pandas", "fmu"),
    (["export", "--out", "e"], "pythonfmu", "fmu"),
])
def test_a_missing_extra_is_named_in_one_line(flavor_ssp, tmp_path, args, module, extra):
    args = [str(flavor_ssp) if a == "SSP" else a for a in args]
    res = run_cli_process(args, tmp_path, (module,))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, res.stderr[-2000:]
    assert len(lines) == 1 and f"pip install 'lanekeep[{extra}]'" in lines[0], res.stderr


def test_the_clis_module_to_extra_table_agrees_with_pyproject():
    """``cli.EXTRA_OF`` names, for a module that may be missing, the extra to install; it
    is a second statement of the extras (a missing module has no metadata to derive it
    from), so each module's distribution must be in that extra's closure and not in a
    smaller one's (the base install's)."""
    from lanekeep.cli import EXTRA_OF

    dists = metadata.packages_distributions()
    base = _closure(())
    for module, extra in EXTRA_OF.items():
        names = {re.sub(r"[-_.]+", "-", d).lower() for d in dists.get(module, [module])}
        assert names & _closure((extra,)), (module, extra)
        assert not names & base, f"{module} comes with the base install, not with [{extra}]"
