"""What a co-simulation needs of an FMI 2.0 modelDescription.xml, read from the root the
archive check (:func:`lanekeep.system.archive.open_fmu`) has already parsed and checked.

FMPy's ``read_model_description`` reads the file a second time and builds an object for
every unit, type, variable and unknown: several milliseconds an FMU in a cold
``simulate_system`` or ``run_ssp``, after the archive check has parsed it. This reader
keeps what the orchestrator (:mod:`lanekeep.system.cosim`) and the SSP checks
(:mod:`lanekeep.system.ssp`) use: the guid, the co-simulation modelIdentifier and each
variable's name, value reference, type, causality, variability, initial (its default
derived as FMPy derives it), declared type (with its enumeration items), unit, min and
max, under FMPy's attribute names. It refuses what FMPy's reader refuses in an FMI 2.0
description that :func:`lanekeep.system.fmu_checks.check_model_description` has passed:

* a ``declaredType`` that no ``SimpleType`` of ``TypeDefinitions`` defines;
* a variable without ``initial`` whose causality and variability FMI 2.0 does not
  combine (table of section 2.2.7: FMPy derives ``initial`` from it);
* a ``ModelStructure`` ``Unknown`` whose ``index`` or ``dependencies`` do not name a
  variable (1-based indices into ``ModelVariables``), and a ``derivative`` that does not
  (stricter than FMPy, which lets 0 and negative indices wrap round to the last
  variables).

FMPy's reader also fails on malformed parts this one does not read (unit definitions,
unknown attributes of a type or an item, the default experiment); they do not enter a
run or a check and are not refused here.

Each refusal is an :class:`~lanekeep.errors.ArchiveError` naming the variable or element.
``tests/test_model_facts.py`` checks every refusal against FMPy on the same edit of a
built FMU's description, and the facts against FMPy's on both FMUs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from lanekeep.errors import ArchiveError
from lanekeep.system.fmu_checks import TYPES

if TYPE_CHECKING:
    from lxml import etree

#: FMI 2.0 (section 2.2.7): the default ``initial`` of each variability and causality
#: (a pair not listed does not combine when ``initial`` is not given).
_INITIAL_DEFAULTS: dict[str, dict[str, str | None]] = {
    "constant": {"output": "exact", "local": "exact"},
    "fixed": {"parameter": "exact", "calculatedParameter": "calculated", "local": "calculated"},
    "tunable": {"parameter": "exact", "calculatedParameter": "calculated",
                "local": "calculated"},
    "discrete": {"input": "exact", "output": "calculated", "local": "calculated"},
    "continuous": {"input": "exact", "output": "calculated", "local": "calculated",
                   "independent": None},
}


@dataclass(frozen=True)
class Item:
    """An enumeration item."""

    name: str
    value: str


@dataclass(frozen=True)
class DeclaredType:
    """A SimpleType a variable declares: its name and, for an enumeration, its items."""

    name: str
    items: tuple[Item, ...]


@dataclass(frozen=True)
class Variable:
    """One ScalarVariable: the attributes FMPy's ``ModelVariable`` has under these names
    (``unit`` of a Real and ``min``/``max`` of a Real, Integer or Enumeration as written on
    the variable, text or None)."""

    name: str
    valueReference: int   # noqa: N815 - FMPy's and the standard's spelling
    type: str
    causality: str
    variability: str
    initial: str | None
    declaredType: DeclaredType | None = None   # noqa: N815
    unit: str | None = None
    min: str | None = None
    max: str | None = None


@dataclass(frozen=True)
class CoSimulation:
    """The CoSimulation element's model identifier."""

    modelIdentifier: str   # noqa: N815


@dataclass(frozen=True)
class ModelFacts:
    """The facts of a modelDescription a co-simulation uses (FMPy's attribute names)."""

    fmiVersion: str        # noqa: N815
    guid: str
    coSimulation: CoSimulation   # noqa: N815
    modelVariables: tuple[Variable, ...]   # noqa: N815


def _children(el, tag: str) -> list:
    return [e for e in el if isinstance(e.tag, str) and e.tag == tag]


def _index(raw: str | None, n: int, where: str) -> int:
    """A 1-based variable index of ``where`` as an int, refused unless in 1..n."""
    text = (raw or "").strip()
    if not text.isdigit() or not 1 <= int(text) <= n:
        raise ArchiveError(f"{where}: index {text[:20]!r} names no variable (1 to {n})")
    return int(text)


def read_facts(root: etree._Element, what: str) -> ModelFacts:
    """The :class:`ModelFacts` of a checked FMI 2.0 modelDescription root.

    Parameters
    ----------
    root : lxml element
        The root ``check_model_description`` has passed (fmiVersion 2.0, one
        CoSimulation with a C identifier, one ModelVariables of well-formed
        ScalarVariables).
    what : str
        The FMU's file name, for the messages.

    Raises
    ------
    ArchiveError
        On what FMPy's reader refuses (see the module docstring), with the reason.
    """
    md = f"{what}/modelDescription.xml"
    declared = {t.get("name"): DeclaredType(t.get("name"), tuple(
        Item(i.get("name"), i.get("value")) for e in _children(t, "Enumeration")
        for i in _children(e, "Item"))) for td in _children(root, "TypeDefinitions")
        for t in _children(td, "SimpleType")}
    variables = []
    svs = [e for e in _children(root, "ModelVariables")[0] if isinstance(e.tag, str)]
    derivatives = []
    for sv in svs:
        name = sv.get("name")
        typed = next(e for e in sv if isinstance(e.tag, str) and e.tag in TYPES)
        dt = typed.get("declaredType")
        if dt is not None and dt not in declared:
            raise ArchiveError(f"{md}: variable {name[:80]!r} has declaredType {dt[:80]!r}, "
                               "which TypeDefinitions does not define")
        causality = sv.get("causality", "local")
        variability = sv.get("variability") or "continuous"
        initial = sv.get("initial")
        if initial is None:
            defaults = _INITIAL_DEFAULTS.get(variability, {})
            if causality not in defaults:
                raise ArchiveError(f"{md}: variable {name[:80]!r}: causality {causality!r} and "
                                   f"variability {variability[:40]!r} do not combine (FMI "
                                   "2.0, 2.2.7)")
            initial = defaults[causality]
        if typed.tag == "Real" and typed.get("derivative") is not None:
            derivatives.append((name, typed.get("derivative")))
        ranged = typed.tag in ("Real", "Integer", "Enumeration")
        variables.append(Variable(name, int(sv.get("valueReference")), typed.tag, causality,
                                  variability, initial, declared.get(dt) if dt else None,
                                  typed.get("unit") if typed.tag == "Real" else None,
                                  typed.get("min") if ranged else None,
                                  typed.get("max") if ranged else None))
    n = len(variables)
    for name, raw in derivatives:
        _index(raw, n, f"{md}: the derivative of {name[:80]!r}")
    for ms in _children(root, "ModelStructure"):
        for group in ("Outputs", "Derivatives", "InitialUnknowns"):
            for el in _children(ms, group):
                for k, u in enumerate(_children(el, "Unknown")):
                    where = f"{md}: ModelStructure/{group}/Unknown {k + 1}"
                    _index(u.get("index"), n, where)
                    deps = u.get("dependencies")
                    for dep in deps.strip().split(" ") if deps else ():   # FMPy's split
                        _index(dep, n, f"{where} dependencies")
    ident = _children(root, "CoSimulation")[0].get("modelIdentifier")
    return ModelFacts(root.get("fmiVersion"), root.get("guid"), CoSimulation(ident),
                      tuple(variables))
