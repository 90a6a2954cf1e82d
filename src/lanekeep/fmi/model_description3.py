"""FMI 3.0 modelDescription.xml from the same VarSpec table as the FMI 2.0 FMUs (issue 24).

The scalar table of :mod:`lanekeep.fmi.variables` is grouped into FMI 3.0 variables by
:func:`fmi3_variables`:

* the elements ``name[0]`` .. ``name[n-1]`` of one type and kind become one array variable
  ``name`` with ``<Dimension start="n"/>`` (``c_preview``: 101 Float64);
* an Integer with an Enumeration (``VarSpec.enum``) is an ``<Enumeration>`` of its
  ``<EnumerationType>`` (read and written with fmi3GetInt64/fmi3SetInt64), every other
  Integer an ``<Int32>``; Real is ``<Float64>``;
* the value reference of a variable is the index of its first element in the table, so every
  scalar keeps its FMI 2.0 value reference (an array takes its first element's; the others
  are unused); ``time``, the independent variable FMI 3.0 requires, is one past the table.

Units, display units, quantities, ranges, starts, causality, variability and initial are
those of the FMI 2.0 description (:func:`lanekeep.fmi.build.model_description`).
:func:`terminals` groups the controller's inputs (and the plant's outputs of the same names)
as FMI 3.0 terminals: the two marker records, the motion and the preview.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from xml.etree import ElementTree as ET

from lanekeep import __version__
from lanekeep.fmi.build import (
    AUTHOR,
    LICENSE,
    _fmt,
    generation_date,
    type_definitions,
    unit_and_range,
    unit_definitions,
)
from lanekeep.fmi.slave import LOG_CATEGORIES
from lanekeep.fmi.variables import VarSpec

#: VarSpec.type -> the FMI 3.0 element (an Integer with an enum is an Enumeration)
ELEMENT = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}

#: The description of an array variable (its elements' descriptions name their index).
ARRAY_DESCRIPTIONS = {
    "c_preview": "road curvature j = 0..100 controller steps ahead, c_R(k+j) (Eq. 12)",
}

#: The terminals of the marker, motion and preview signals (names without the side prefix).
MARKER_MEMBERS = ("ey", "ephi", "c", "dc", "quality", "range")
MOTION_MEMBERS = ("vx", "yaw_rate", "vy")


@dataclass(frozen=True)
class Var3:
    """One FMI 3.0 variable: ``rows`` of the scalar table (one, or an array's elements)."""

    name: str
    element: str                  # Float64 | Int32 | Enumeration | Boolean | String
    value_reference: int
    rows: tuple[VarSpec, ...]

    @property
    def spec(self) -> VarSpec:
        return self.rows[0]

    @property
    def size(self) -> int | None:
        """The array's length, None for a scalar."""
        return len(self.rows) if self.is_array else None

    @property
    def is_array(self) -> bool:
        return re.fullmatch(r".+\[\d+\]", self.spec.name) is not None


def _base(name: str) -> tuple[str, int] | None:
    m = re.fullmatch(r"(.+)\[(\d+)\]", name)
    return (m.group(1), int(m.group(2))) if m else None


def fmi3_variables(variables) -> list[Var3]:
    """The FMI 3.0 variables of a VarSpec table, in its order (see the module docstring).

    Raises
    ------
    ValueError
        An array whose elements are not contiguous, 0-based, of one type and kind.
    """
    out: list[Var3] = []
    rows = list(variables)
    i = 0
    while i < len(rows):
        v = rows[i]
        base = _base(v.name)
        element = "Enumeration" if v.enum is not None else ELEMENT[v.type]
        if base is None:
            out.append(Var3(v.name, element, i, (v,)))
            i += 1
            continue
        name, index = base
        j = i
        while j < len(rows) and (_base(rows[j].name) or ("", -1))[0] == name:
            j += 1
        members = rows[i:j]
        if index != 0 or [(_base(m.name) or ("", -1))[1] for m in members] != \
                list(range(len(members))) or {(m.type, m.kind, m.unit, m.min, m.max, m.enum)
                                               for m in members} != {
                (v.type, v.kind, v.unit, v.min, v.max, v.enum)}:
            raise ValueError(f"{name}[...]: the elements must be contiguous from 0 and alike")
        out.append(Var3(name, element, i, tuple(members)))
        i = j
    return out


def time_value_reference(variables) -> int:
    """The value reference of ``time``: one past the scalar table."""
    return len(tuple(variables))


def _variable(mv: ET.Element, var: Var3, continuous_outputs: bool) -> None:
    spec = var.spec
    attrs = {"name": var.name, "valueReference": str(var.value_reference),
             "description": ARRAY_DESCRIPTIONS.get(var.name, spec.description)
             if var.is_array else spec.description,
             "causality": spec.causality, "variability": spec.variability(continuous_outputs)}
    if spec.initial is not None:
        attrs["initial"] = spec.initial
    if spec.enum is not None:
        attrs["declaredType"] = spec.enum.name
    attrs.update(unit_and_range(spec))
    has_start = spec.start is not None and spec.initial != "calculated"
    if has_start and spec.type != "String":
        attrs["start"] = " ".join(_fmt(r.start) for r in var.rows)
    el = ET.SubElement(mv, var.element, attrs)
    if has_start and spec.type == "String":
        ET.SubElement(el, "Start", {"value": str(spec.start)})
    if var.is_array:
        ET.SubElement(el, "Dimension", {"start": str(len(var.rows))})


def model_description3(model_name: str, token: str, description: str, variables, *,
                       continuous_outputs: bool, stop_time: float, step_size: float,
                       generated: str | None = None) -> bytes:
    """modelDescription.xml (FMI 3.0, co-simulation) of a native FMU.

    Parameters
    ----------
    model_name : str
        modelName and modelIdentifier.
    token : str
        The instantiationToken (the C table's FW_GUID).
    variables : tuple of VarSpec
        The scalar table (the FMI 2.0 FMU's).
    continuous_outputs : bool
        Real outputs are continuous (the plant) or discrete (the controller).
    generated : str, optional
        generationDateAndTime (default :func:`lanekeep.fmi.build.generation_date`).
    """
    generated = generated or generation_date()
    variables = tuple(variables)
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": model_name, "instantiationToken": token,
        "description": description, "author": AUTHOR,
        "copyright": f"Copyright (c) {generated[:4]} {AUTHOR}", "license": LICENSE,
        "version": __version__, "generationTool": f"lanekeep {__version__} (native C99, FMI 3.0)",
        "generationDateAndTime": generated, "variableNamingConvention": "structured"})
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": model_name, "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false", "providesPerElementDependencies": "false",
        "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false", "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false"})
    unit_definitions(root, {v.unit for v in variables if v.unit} | {"s"})
    type_definitions(root, variables, fmi3=True)
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", {"name": name,
                                         "description": text.replace("fmi2", "fmi3")})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": _fmt(stop_time),
                                              "stepSize": _fmt(step_size)})
    mv = ET.SubElement(root, "ModelVariables")
    ET.SubElement(mv, "Float64", {"name": "time",
                                  "valueReference": str(time_value_reference(variables)),
                                  "causality": "independent", "variability": "continuous",
                                  "description": "simulation time", "quantity": "Time",
                                  "unit": "s"})
    grouped = fmi3_variables(variables)
    for var in grouped:
        _variable(mv, var, continuous_outputs)
    ms = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in grouped if v.spec.causality == "output"]
    for v in outputs:       # co-simulation: outputs change in fmi3DoStep only, no feedthrough
        ET.SubElement(ms, "Output", {"valueReference": str(v.value_reference),
                                     "dependencies": ""})
    for v in outputs:
        if v.spec.initial in ("approx", "calculated"):
            ET.SubElement(ms, "InitialUnknown", {"valueReference": str(v.value_reference)})
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") \
        + b"\n"


def terminal_groups(variables) -> list[tuple[str, str, list[tuple[str, str]]]]:
    """The terminals of a table: (name, description, [(member, variable)]) of the marker
    records (``left``, ``right``), ``motion`` and ``preview``, each of the variables that
    carry it (the controller's inputs, the plant's outputs); none of them: empty."""
    names = {v.name for v in fmi3_variables(variables)}
    groups: list[tuple[str, str, list[tuple[str, str]]]] = []
    for side in ("left", "right"):
        members = [(m, f"{side}_{m}") for m in MARKER_MEMBERS if f"{side}_{m}" in names]
        if members:
            groups.append((f"{side}_marker", f"the {side} lane marker as the camera reports it "
                           "(Eqs. 1-2)", members))
    motion = [(m, m) for m in MOTION_MEMBERS if m in names]
    if motion:
        groups.append(("motion", "the vehicle's speed, yaw rate and lateral velocity", motion))
    if "c_preview" in names:
        groups.append(("preview", "the previewed road curvature, one array", [
            ("c_preview", "c_preview")]))
    return groups


def terminals(variables) -> bytes | None:
    """``terminalsAndIcons/terminalsAndIcons.xml``: the terminals of
    :func:`terminal_groups`; None if the table has none of them."""
    groups = terminal_groups(variables)
    if not groups:
        return None
    root = ET.Element("fmiTerminalsAndIcons", {"fmiVersion": "3.0"})
    ts = ET.SubElement(root, "Terminals")
    for name, text, members in groups:
        t = ET.SubElement(ts, "Terminal", {"name": name, "matchingRule": "bus",
                                           "description": text})
        for member, variable in members:
            ET.SubElement(t, "TerminalMemberVariable", {"variableName": variable,
                                                        "memberName": member,
                                                        "variableKind": "signal"})
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") \
        + b"\n"


def build_description(model_identifier: str, c_files: list[str]) -> bytes:
    """``sources/buildDescription.xml`` (FMI 3.0, 2.5.1): the C files of ``sources/``, C99,
    linked with libm."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    bc = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model_identifier})
    fs = ET.SubElement(bc, "SourceFileSet", {"language": "C99"})
    for name in c_files:
        ET.SubElement(fs, "SourceFile", {"name": name})
    ET.SubElement(bc, "Library", {"name": "m", "description": "the C maths library"})
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") \
        + b"\n"
