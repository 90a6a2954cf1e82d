"""The layers of lanekeep import one way only (README, "Architecture").

Every ``import``/``from ... import`` in every module, at any depth (function-local imports
included), is read with :mod:`ast`; a module may import its own layer and the layers below
it, never one above. The check is on the source, so it cannot pass by accident of import
order.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "lanekeep"

#: Lowest first. A module may import lanekeep modules of its own rank or lower.
LAYERS = ["errors", "control", "world", "sim", "fmi", "system", "study", "cli"]
RANK = {name: i for i, name in enumerate(LAYERS)}


def layer_of(module: str) -> str:
    """``lanekeep.control.preview`` -> ``control``; ``lanekeep`` itself -> ``api``."""
    parts = module.split(".")
    if parts == ["lanekeep"]:
        return "api"
    return parts[1]


def imported_lanekeep_modules(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("lanekeep")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                raise AssertionError(f"{path}:{node.lineno}: relative import; use lanekeep.<layer>")
            mod = node.module or ""
            if mod == "lanekeep":      # from lanekeep import x: x is a layer or a base name
                found += [(node.lineno, f"lanekeep.{a.name}") for a in node.names
                          if a.name in RANK]
            elif mod.startswith("lanekeep."):
                found.append((node.lineno, mod))
    return found


def modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        yield path, ".".join(rel.parts).removesuffix(".__init__")


def test_every_module_is_in_a_known_layer():
    for _, module in modules():
        assert layer_of(module) in RANK or module == "lanekeep", module


def test_no_module_imports_a_higher_layer():
    bad = []
    for path, module in modules():
        if module == "lanekeep":
            continue                  # the public API re-exports (lazily) from every layer
        own = RANK[layer_of(module)]
        for line, target in imported_lanekeep_modules(path):
            if target == "lanekeep":
                continue
            if RANK[layer_of(target)] > own:
                bad.append(f"{path.relative_to(PACKAGE)}:{line} ({layer_of(module)}) imports "
                           f"{target} ({layer_of(target)})")
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_the_check_catches_an_upward_import(tmp_path):
    """The checker itself: an upward import in a module is found."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from lanekeep.study.sweep import plan\n")
    assert imported_lanekeep_modules(bad) == [(2, "lanekeep.study.sweep")]
    rel = tmp_path / "rel.py"
    rel.write_text("from .x import y\n")
    with pytest.raises(AssertionError, match="relative import"):
        imported_lanekeep_modules(rel)


def test_control_layer_needs_only_numpy_and_scipy():
    """control/ is the paper's maths: numpy, scipy and the standard library only (osqp is the
    optional baselines' solver, imported inside them)."""
    allowed = {"numpy", "scipy", "lanekeep", "osqp", "__future__"}
    import sys
    std = set(sys.stdlib_module_names)
    for path in sorted((PACKAGE / "control").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for n in names:
                top = n.split(".")[0]
                assert top in allowed or top in std, f"{path.name} imports {n}"
