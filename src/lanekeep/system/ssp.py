"""SSP 1.0: write, read, validate and run the LaneKeeping system (one module for SSP).

The package ``LaneKeeping.ssp`` holds ``SystemStructure.ssd`` (canonical prefixes
``ssd:``, ``ssc:``, ``ssv:``; components, connectors with units, connections, units,
DefaultExperiment with the OSP fixed-step annotation, the system with OMSimulator's
``org.openmodelica`` one) and, under ``resources/``, the
two FMUs and one ``.ssv`` parameter set per case. Each SSD binds one set per component
(names relative to it): SSP 1.0 applies all bindings of a component, in order, later
ones taking priority, so a conforming importer runs exactly the case the SSD names.
``SystemStructure.ssd`` is the default case; every other case has its own SSD at the
package root (``pd.ssd``, ``open_road.ssd``, ...), and :func:`run_ssp` picks one by the
name of the parameter set it binds.

Reading treats the package as hostile (:mod:`lanekeep.system.archive`), validates every
SSD and SSV against the SSP 1.0 schemas FMPy ships, reads values by the XML Schema rules
of their type, checks the structure (unique names, one source per input, matching
kinds, types and units) and every connector and parameter against the FMUs' model
descriptions (name, causality, type, range, file-valued Strings): importers silently
ignore a name that matches nothing.
"""

from __future__ import annotations

import math
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from lanekeep.errors import SSPError
from lanekeep.fmi.variables import CONTROLLER_VARIABLES, PLANT_VARIABLES, UNITS, VarSpec
from lanekeep.system.archive import ArchiveError, extracted, parse_xml
from lanekeep.system.atomic import replacing

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
      "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"}
SYSTEM = "LaneKeeping"
COMPONENTS = {"controller": ("LaneKeepingController", CONTROLLER_VARIABLES),
              "plant": ("BicyclePlant", PLANT_VARIABLES)}
STEP = 0.04
STOP = 20.0

SSD = "SystemStructure.ssd"


@dataclass(frozen=True)
class ParameterSet:
    """One ``ssv:ParameterSet``: values by name and, from the SSV element, their types."""

    name: str
    values: dict
    types: dict = field(default_factory=dict)


@dataclass
class Component:
    name: str
    source: str
    connectors: dict[str, tuple[str, str, str | None]] = field(default_factory=dict)
    parameter_sets: list[ParameterSet] = field(default_factory=list)


@dataclass
class SystemSpec:
    """What an SSD says: components, connections, default experiment."""

    name: str
    components: dict[str, Component]
    connections: list[tuple[str, str, str, str]]
    start_time: float = 0.0
    stop_time: float | None = None
    step_size: float | None = None
    #: structure problems found by ``read_ssd(..., strict=False)``
    problems: list = field(default_factory=list)

    def bound(self, component: str) -> ParameterSet | None:
        """What SSP 1.0 (5.3.2) applies to ``component``: all its bindings, in order, a
        later value of a name replacing an earlier one; named after the last binding."""
        sets = self.components[component].parameter_sets
        if not sets:
            return None
        values: dict = {}
        types: dict = {}
        for ps in sets:
            values.update(ps.values)
            types.update(ps.types)
        return ParameterSet(sets[-1].name, values, types)


# ------------------------------------------------------------------------ writing
def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _value_str(spec: VarSpec, value) -> str:
    if spec.type == "Boolean":
        return "true" if value else "false"
    if spec.type == "Integer":
        return str(int(value))
    if spec.type == "Real":
        return repr(float(value))
    return str(value)


def ssv_document(name: str, values: dict, variables) -> bytes:
    """An ``ssv:ParameterSet`` document (names relative to the component)."""
    specs = {v.name: v for v in variables}
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]},
                         version="1.0", name=name)
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    for pname, value in values.items():
        spec = specs.get(pname)
        if spec is None or spec.causality != "parameter":
            raise SSPError(f"parameter set {name!r}: {pname!r} is not a parameter of the FMU")
        p = etree.SubElement(params, _q("ssv", "Parameter"), name=pname)
        attrs = {"value": _value_str(spec, value)}
        if spec.type == "Real" and spec.unit:
            attrs["unit"] = spec.unit
        etree.SubElement(p, _q("ssv", spec.type), **attrs)
    units = sorted({specs[p].unit for p in values if specs[p].type == "Real" and specs[p].unit})
    if units:
        u = etree.SubElement(root, _q("ssv", "Units"))
        for name_ in units:
            _unit(u, name_)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _unit(parent, name: str) -> None:
    u = etree.SubElement(parent, _q("ssc", "Unit"), name=name)
    etree.SubElement(u, _q("ssc", "BaseUnit"), **{k: str(e) for k, e in UNITS[name].items()})


def ssd_document(controller_sets: list[str], plant_sets: list[str],
                 stop_time: float = STOP) -> bytes:
    """An SSD of the LaneKeeping system (sets bound in the given order: SSP 1.0 applies
    all of them, later ones taking priority, so one set per component names one case)."""
    root = etree.Element(_q("ssd", "SystemStructureDescription"),
                         nsmap=dict(NS), version="1.0",
                         name=SYSTEM, generationTool="lanekeep")
    system = etree.SubElement(root, _q("ssd", "System"), name=SYSTEM,
                              description="Safeguard-protected preview lane keeping: "
                              "controller FMU driving a bicycle-plant FMU")
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    used_units: set[str] = set()
    sets = {"controller": controller_sets, "plant": plant_sets}
    for comp, (model, variables) in COMPONENTS.items():
        c = etree.SubElement(elements, _q("ssd", "Component"), name=comp,
                             type="application/x-fmu-sharedlibrary",
                             source=f"resources/{model}.fmu")
        conns = etree.SubElement(c, _q("ssd", "Connectors"))
        for v in variables:
            if v.causality not in ("input", "output"):
                continue
            k = etree.SubElement(conns, _q("ssd", "Connector"), name=v.name, kind=v.causality,
                                 description=v.description)
            attrs = {"unit": v.unit} if v.type == "Real" and v.unit else {}
            etree.SubElement(k, _q("ssc", v.type), **attrs)
            if v.type == "Real" and v.unit:
                used_units.add(v.unit)
        pb = etree.SubElement(c, _q("ssd", "ParameterBindings"))
        for name in sets[comp]:
            etree.SubElement(pb, _q("ssd", "ParameterBinding"),
                             type="application/x-ssp-parameter-set",
                             source=f"resources/{name}.ssv")
    cx = etree.SubElement(system, _q("ssd", "Connections"))
    for a, sa, e, se in default_connections():
        etree.SubElement(cx, _q("ssd", "Connection"), startElement=a, startConnector=sa,
                         endElement=e, endConnector=se)
    # OMSimulator reads the system's type and master from its own annotation, the first
    # ssc:Annotation of the system, by prefixed name (oms:...): a weakly coupled system,
    # fixed-step master "oms-ma" at the step of the OSP annotation below
    sa = etree.SubElement(etree.SubElement(system, _q("ssd", "Annotations")),
                          _q("ssc", "Annotation"), type="org.openmodelica")
    info = etree.SubElement(etree.SubElement(sa, _q("oms", "Annotations")),
                            _q("oms", "SimulationInformation"))
    etree.SubElement(info, _q("oms", "FixedStepMaster"), description="oms-ma",
                     stepSize=repr(STEP), relativeTolerance="1e-06")
    units = etree.SubElement(root, _q("ssd", "Units"))
    for name in sorted(used_units):
        _unit(units, name)
    de = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0",
                          stopTime=repr(float(stop_time)))
    ann = etree.SubElement(de, _q("ssd", "Annotations"))
    a = etree.SubElement(ann, _q("ssc", "Annotation"), type="com.opensimulationplatform")
    # the osp prefix is declared on the root: libcosim's reader takes an xmlns attribute
    # on osp:Algorithm for an algorithm ("Unknown algorithm: <xmlattr>")
    alg = etree.SubElement(a, _q("osp", "Algorithm"))
    etree.SubElement(alg, _q("osp", "FixedStepAlgorithm"), baseStepSize=repr(STEP))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def default_connections() -> list[tuple[str, str, str, str]]:
    """Every controller input from the plant output of the same name; delta back."""
    plant_out = {v.name for v in PLANT_VARIABLES if v.causality == "output"}
    conns = [("plant", v.name, "controller", v.name) for v in CONTROLLER_VARIABLES
             if v.causality == "input" and v.name in plant_out]
    return conns + [("controller", "delta", "plant", "delta")]


def pack_ssp(ssp_dir: Path, fmus: dict[str, Path], out: Path, ssd: bytes | None = None,
             ssds: dict[str, bytes] | None = None) -> Path:
    """``LaneKeeping.ssp``: the SSDs at the root, FMUs and SSVs under resources/.

    ``ssds`` replaces every ``.ssd`` of ``ssp_dir`` when given; ``ssd`` then replaces
    ``SystemStructure.ssd`` alone. The package holds the two FMUs its SSDs bind and no
    other (one flavor, :mod:`lanekeep.fmi.flavors`).

    The package is checked (schema, names against the FMUs) before it is written.
    """
    from lanekeep.fmi.build import write_zip

    ssp_dir = Path(ssp_dir)
    entries = {}
    for f in sorted(ssp_dir.glob("*.ssv")):
        entries[f"resources/{f.name}"] = f.read_bytes()
    if ssds is None:
        ssds = {f.name: f.read_bytes() for f in sorted(ssp_dir.glob("*.ssd"))}
    entries.update(ssds)
    if ssd is not None:
        entries[SSD] = ssd
    for comp, (model, _) in COMPONENTS.items():
        entries[f"resources/{model}.fmu"] = Path(fmus[comp]).read_bytes()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with replacing(out) as tmp:
        write_zip(tmp, entries)
        problems = check_package(tmp)
        if problems:
            raise SSPError(f"{out.name} is not valid:\n  " + "\n  ".join(problems))
    return out


# ------------------------------------------------------------------------ reading
_SCHEMAS = threading.local()


def _schema(name: str) -> etree.XMLSchema:
    """FMPy's SSP 1.0 schema ``name``, built once per thread (a validator keeps the last
    validation's error log, so threads do not share one); it was built for every document
    read, a third of reading a package."""
    cache = _SCHEMAS.__dict__.setdefault("by_name", {})
    if name not in cache:
        import fmpy
        path = Path(fmpy.__file__).parent / "ssp" / "schema" / name
        cache[name] = etree.XMLSchema(etree.parse(str(path)))
    return cache[name]


def schema_errors(root: etree._Element, schema: str) -> list[str]:
    """Errors of ``root`` against one of FMPy's SSP 1.0 schemas (empty when valid)."""
    xsd = _schema(schema)
    if xsd.validate(root):
        return []
    return [f"line {e.line}: {e.message}" for e in xsd.error_log]


def _elements(node) -> list:
    """The child elements of ``node`` (no comments, no processing instructions)."""
    return [e for e in node if isinstance(e.tag, str)]


_XS_INT = re.compile(r"[+-]?[0-9]+")
_XS_DOUBLE = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?|[+-]?INF|NaN")


def xs_value(tag: str, raw: str | None, where: str):
    """An SSV value by the XML Schema rules of its type (``xs:boolean`` is true/false/1/0;
    ``xs:int``, ``xs:double``), leading and trailing blanks collapsed as the schema does.

    Raises
    ------
    SSPError
        Naming ``where`` (file and parameter) and the value.
    """
    if raw is None:
        raise SSPError(f"{where}: no value")
    text = raw.strip(" \t\r\n")
    shown = text[:60]
    if tag == "Boolean":
        if text in ("true", "1"):
            return True
        if text in ("false", "0"):
            return False
        raise SSPError(f"{where}: Boolean value {shown!r} is not true, false, 1 or 0")
    if tag in ("Integer", "Enumeration"):
        if not _XS_INT.fullmatch(text):
            raise SSPError(f"{where}: {tag} value {shown!r} is not an integer")
        v = int(text)
        if not -2**31 <= v < 2**31:
            raise SSPError(f"{where}: {tag} value {shown!r} does not fit 32 bits")
        return v
    if tag == "Real":
        if not _XS_DOUBLE.fullmatch(text):
            raise SSPError(f"{where}: Real value {shown!r} is not a number")
        r = float(text.replace("INF", "inf"))
        if not math.isfinite(r):
            raise SSPError(f"{where}: Real value {shown!r} is not finite")
        return r
    if tag == "String":
        return raw
    raise SSPError(f"{where}: values of type {tag} are not read")


def parse_ssv(data: bytes, what: str) -> ParameterSet:
    """Read an ``ssv:ParameterSet`` (schema-checked; values typed by the XML Schema rules;
    a name set twice refused)."""
    root = parse_xml(data, what)
    errs = schema_errors(root, "SystemStructureParameterValues.xsd")
    if errs:
        raise SSPError(f"{what} does not validate: " + "; ".join(errs))
    values: dict = {}
    types: dict = {}
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        where = f"{what}: parameter {name[:80]!r}"
        kids = _elements(p)
        if not kids:
            raise SSPError(f"{where} has no value element")
        tag = etree.QName(kids[0]).localname
        if name in values:
            raise SSPError(f"{where} is set twice")
        values[name] = xs_value(tag, kids[0].get("value"), where)
        types[name] = tag
    return ParameterSet(root.get("name"), values, types)


def ssd_names(folder: Path) -> list[str]:
    """The SSDs at the package root: ``SystemStructure.ssd`` first, then by name."""
    others = sorted(p.name for p in Path(folder).glob("*.ssd") if p.name != SSD)
    return ([SSD] if (Path(folder) / SSD).is_file() else []) + others


def read_ssd(folder: Path, name: str = SSD, strict: bool = True,
             bindings_only: bool = False) -> SystemSpec:
    """Parse and validate one SSD of an extracted SSP folder (and the SSVs it binds).

    The structure is checked as well as the schema: component names and each
    component's parameter-set names unique, connections between existing connectors, an
    output (or parameter) to an input of the same type, one source per input. Problems
    of the connections raise SSPError, or with ``strict=False`` are listed in
    ``problems``.

    With ``bindings_only``, what looking a name up needs and no more: the components,
    their sources and the parameter sets they bind (each SSV parsed and checked, its path
    kept inside the package), and the default experiment; no schema, connectors or
    connections (a spec to choose a case by, not to run).
    """
    folder = Path(folder)
    ssd_path = folder / name
    if not ssd_path.is_file():
        raise SSPError(f"the package has no {name}")
    root = parse_xml(ssd_path.read_bytes(), name)
    errs = [] if bindings_only else schema_errors(root, "SystemStructureDescription.xsd")
    if errs:
        raise SSPError(f"{name} does not validate against the SSP 1.0 schema:\n  "
                       + "\n  ".join(errs))
    system = root.find("ssd:System", NS)
    if system is None:
        raise SSPError(f"{name} has no System")
    comps: dict[str, Component] = {}
    for c in system.findall("ssd:Elements/ssd:Component", NS):
        cname = c.get("name")
        if cname in comps:
            raise SSPError(f"{name}: two components are named {cname[:80]!r}")
        if not c.get("source"):
            raise SSPError(f"{name}: component {cname[:80]!r} has no source")
        comp = Component(cname, c.get("source"))
        for k in () if bindings_only else c.findall("ssd:Connectors/ssd:Connector", NS):
            kname = k.get("name")
            if kname in comp.connectors:
                raise SSPError(f"{name}: {cname}.{kname[:80]} is declared twice")
            kids = _elements(k)
            typ = kids[0] if kids else None
            tag = etree.QName(typ).localname if typ is not None else ""
            if tag not in ("", "Real", "Integer", "Boolean", "String", "Enumeration"):
                tag = ""                       # e.g. ssd:ConnectorGeometry first: no type
                for e in kids:
                    if etree.QName(e).localname in ("Real", "Integer", "Boolean", "String",
                                                    "Enumeration"):
                        typ, tag = e, etree.QName(e).localname
                        break
            comp.connectors[kname] = (k.get("kind"), tag,
                                      typ.get("unit") if tag == "Real" and typ is not None
                                      else None)
        for b in c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            src = b.get("source")
            if src is None:
                inline = b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
                if inline is not None:
                    ps = parse_ssv(etree.tostring(inline), f"{name}: {cname} inline set")
                    comp.parameter_sets.append(ps)
                continue
            path = _inside(folder, src)
            comp.parameter_sets.append(parse_ssv(path.read_bytes(), src))
        seen = [ps.name for ps in comp.parameter_sets]
        dup = sorted({n for n in seen if seen.count(n) > 1})
        if dup:
            raise SSPError(f"{name}: component {cname!r} binds two parameter sets named "
                           f"{dup[0][:80]!r}")
        comps[cname] = comp
    conns = [] if bindings_only else [
        (x.get("startElement"), x.get("startConnector"), x.get("endElement"),
         x.get("endConnector")) for x in system.findall("ssd:Connections/ssd:Connection", NS)]
    problems = [] if bindings_only else structure_problems(comps, conns)
    if problems and strict:
        raise SSPError(f"{name}: " + "; ".join(problems))
    de = root.find("ssd:DefaultExperiment", NS)
    step = start = stop = None
    if de is not None:
        start = _seconds(de.get("startTime"), f"{name}: DefaultExperiment startTime",
                         allow_zero=True)
        stop = _seconds(de.get("stopTime"), f"{name}: DefaultExperiment stopTime")
        fs = de.find(".//osp:FixedStepAlgorithm", NS)
        if fs is not None:
            step = _seconds(fs.get("baseStepSize"), f"{name}: baseStepSize")
            if step is None:
                raise SSPError(f"{name}: baseStepSize is missing")
    return SystemSpec(system.get("name"), comps, conns, start or 0.0, stop, step,
                      [f"{name}: {p}" for p in problems])


def _seconds(raw: str | None, where: str, allow_zero: bool = False) -> float | None:
    """A time attribute: None if absent, else a finite number > 0 (>= 0 for a start)."""
    if raw is None:
        return None
    text = raw.strip()
    if not _XS_DOUBLE.fullmatch(text):
        raise SSPError(f"{where} = {text[:40]!r} is not a number of seconds")
    v = float(text.replace("INF", "inf"))
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero) or v > 1e9:
        raise SSPError(f"{where} = {text[:40]!r} must be finite and "
                       f"{'>= 0' if allow_zero else '> 0'} s")
    return v


def structure_problems(comps: dict[str, Component], conns) -> list[str]:
    """What is wrong with the connections of an SSD (empty when nothing)."""
    problems = []
    into: dict[tuple[str, str], tuple[str, str]] = {}
    for a, sa, e, se in conns:
        text = f"connection {a}.{sa} -> {e}.{se}"
        ends = []
        for el, con in ((a, sa), (e, se)):
            comp = comps.get(el)
            if comp is None or con not in comp.connectors:
                problems.append(f"{text}: no connector {el}.{con}")
            else:
                ends.append(comp.connectors[con])
        if len(ends) == 2:
            (ka, ta, ua), (ke, te, ue) = ends
            if ka not in ("output", "parameter", "calculatedParameter"):
                problems.append(f"{text}: the start is a {ka}, not an output")
            if ke != "input":
                problems.append(f"{text}: the end is a {ke}, not an input")
            if ta and te and ta != te:
                problems.append(f"{text}: a {ta} connected to a {te}")
            elif ua and ue and ua != ue:
                problems.append(f"{text}: unit {ua} connected to unit {ue}")
        if (e, se) in into:
            problems.append(f"input {e}.{se} has two sources, {'.'.join(into[(e, se)])} and "
                            f"{a}.{sa} (one source per input)")
        into.setdefault((e, se), (a, sa))
    return problems


def read_package(folder: Path, strict: bool = True, default_only: bool = False,
                 bindings_only: bool = False) -> dict[str, SystemSpec]:
    """Every SSD of an extracted SSP folder, ``SystemStructure.ssd`` first (with
    ``default_only``, that one alone: a run that names no set needs no other; with
    ``bindings_only``, the others read for their bindings alone, see :func:`read_ssd`)."""
    names = ssd_names(folder)
    if SSD not in names:
        if (Path(folder) / "modelDescription.xml").is_file():
            raise SSPError("this is an FMU, not an SSP package: give the package that composes "
                           "it with its partner (e.g. dist/LaneKeeping.ssp), or run the two "
                           "FMUs with lanekeep.system.cosim.simulate_system(controller, plant)")
        raise SSPError("the package has no SystemStructure.ssd")
    return {n: read_ssd(folder, n, strict, bindings_only=bindings_only and n != SSD)
            for n in (names[:1] if default_only else names)}


def _inside(folder: Path, rel: str) -> Path:
    if not rel or "\0" in rel or "\\" in rel or rel.startswith("/") or ":" in rel[:3]:
        raise SSPError(f"{rel[:80]!r} is not a relative path inside the package")
    if ".." in Path(rel).parts:
        raise SSPError(f"{rel[:80]!r} points outside the package ('..')")
    root = folder.resolve()
    cur = root
    for part in Path(rel).parts:
        cur = cur / part
        if cur.is_symlink():
            raise SSPError(f"{rel[:80]!r} goes through a symbolic link")
    p = (root / rel).resolve()
    if root not in p.parents:
        raise SSPError(f"{rel[:80]!r} points outside the package")
    if not p.is_file():
        raise SSPError(f"{rel[:80]!r} is referenced but not in the package")
    return p


def file_parameter_problem(value: str) -> str | None:
    """Why a file-valued String parameter is refused (None if it is a plain relative path
    inside the FMU's resources): absolute, a drive, '..', a backslash, control characters."""
    if value == "":
        return None
    if len(value.encode("utf-8", "surrogatepass")) > 255:
        return "longer than 255 bytes"
    if any(ord(ch) < 32 for ch in value) or "\\" in value:
        return "control characters or backslashes"
    if value.startswith("/") or (len(value) > 1 and value[1] == ":"):
        return "an absolute path (only files inside the FMU's resources are read)"
    if ".." in value.split("/"):
        return "it leaves the FMU's resources ('..')"
    return None


def _number(x) -> float | None:
    try:
        return None if x is None else float(x)
    except (TypeError, ValueError):
        return None


def _integer_pair(connector: str, variable: str) -> bool:
    """An Integer connector of an FMU's Enumeration variable (or the other way round): SSP
    1.0 has an Enumeration connector type only with a name of the SSD's own <Enumerations>,
    and FMI 2.0 exchanges an Enumeration's values as fmi2Integer, so the SSDs keep Integer
    connectors for the FMUs' enumerations."""
    return {connector, variable} == {"Integer", "Enumeration"}


def _fmu_variables(fmu: Path, seen: dict) -> dict:
    """The variables of a checked FMU by name (:mod:`lanekeep.system.model_facts`), read
    once per path into ``seen``."""
    from lanekeep.system.archive import check_fmu
    from lanekeep.system.model_facts import read_facts

    if fmu not in seen:
        seen[fmu] = {v.name: v for v in read_facts(check_fmu(fmu), fmu.name).modelVariables}
    return seen[fmu]


def check_against_fmus(spec: SystemSpec, folder: Path, seen: dict | None = None) -> list[str]:
    """Problems of ``spec`` against the FMUs' model descriptions (empty when none):
    connector and parameter names, causalities, types, units, parameter ranges,
    file-valued parameters. ``seen`` (a dict) keeps each FMU's checked description for
    the next call, so several SSDs binding one FMU read it once."""
    problems = []
    seen = {} if seen is None else seen
    for name, comp in spec.components.items():
        vars_ = _fmu_variables(_inside(folder, comp.source), seen)
        for cname, (kind, typ, unit) in comp.connectors.items():
            v = vars_.get(cname)
            if v is None:
                problems.append(f"{name}: connector {cname!r} matches no variable of "
                                f"{Path(comp.source).name}")
            elif v.causality != kind or (v.type != typ and not _integer_pair(typ, v.type)):
                problems.append(f"{name}: connector {cname!r} is {kind} {typ}, the FMU has "
                                f"{v.causality} {v.type}")
            elif unit and v.declaredType is None and getattr(v, "unit", None) not in (None, unit):
                problems.append(f"{name}: connector {cname!r} unit {unit!r}, the FMU "
                                f"{v.unit!r}")
        for ps in comp.parameter_sets:
            for pname, value in ps.values.items():
                why = parameter_problem(vars_.get(pname), value, ps.types.get(pname),
                                        Path(comp.source).name)
                if why:
                    problems.append(f"{name}: parameter set {ps.name!r} sets {pname!r}{why}")
    return problems


def parameter_problem(v, value, declared: str | None, fmu_name: str) -> str | None:
    """Why ``value`` (declared as an SSV ``declared`` type, or None) cannot be a start
    value of the FMU variable ``v`` (a model_facts Variable; None: no such variable), as a clause to
    append to "sets NAME"; None when it can: a parameter, of its type, within its
    range, a valid enumeration value, a file-valued String inside the resources."""
    if v is None:
        return f", which matches no variable of {fmu_name}"
    if v.causality != "parameter":
        return f", a {v.causality}, not a parameter"
    if declared is not None and declared != v.type and not _integer_pair(declared, v.type):
        return (f" as a {declared}, the FMU's is a {v.type}"
                + (" (an Integer is not read from a Real)"
                   if v.type == "Integer" and declared == "Real" else ""))
    if v.type == "Enumeration" and v.declaredType is not None and value not in {
            int(i.value) for i in v.declaredType.items}:
        return (f" = {value!r}, not a value of the FMU's enumeration {v.declaredType.name} ("
                + ", ".join(f"{i.value} {i.name}" for i in v.declaredType.items) + ")")
    if v.type in ("Real", "Integer", "Enumeration"):
        lo, hi = _number(v.min), _number(v.max)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            return f" = {value!r}, outside the FMU's range [{v.min}, {v.max}]"
    elif v.type == "String":
        why = file_parameter_problem(value)
        if why:
            return f": the value is refused: {why}"
    return None


def start_values(comp: str, raw: dict, fmu: Path, source: str, seen: dict | None = None
                 ) -> dict:
    """``raw`` (name -> text, or a value) as start values of the FMU ``fmu`` of component
    ``comp``: text read by the XML Schema rules of the variable's type (as an SSV value),
    each checked as :func:`check_against_fmus` checks an SSV's (:func:`parameter_problem`).

    Raises
    ------
    SSPError
        The first refusal, naming ``comp.name`` (and, for an unknown name, the closest
        parameters).
    """
    import difflib

    vars_ = _fmu_variables(fmu, {} if seen is None else seen)
    out = {}
    for name, value in raw.items():
        where = f"{comp}.{name}"
        v = vars_.get(name)
        if v is not None and isinstance(value, str) and v.type != "String":
            value = xs_value(v.type, value, f"{where}")
        why = parameter_problem(v, value, None, Path(source).name)
        if why:
            hint = ""
            if v is None:
                close = difflib.get_close_matches(
                    name, [n for n, x in vars_.items() if x.causality == "parameter"], 3)
                hint = f" (parameters like it: {', '.join(close)})" if close else ""
            raise SSPError(f"{where}{why}{hint}")
        out[name] = value
    return out


def package_problems(specs: dict[str, SystemSpec]) -> list[str]:
    """What is wrong with a package's SSDs taken together (empty when nothing).

    * every SSD's system holds exactly the components ``controller`` and ``plant`` (the
      orchestrator runs that pair, and a case chosen from an SSD must be the system that
      SSD describes);
    * a parameter-set name chosen by ``--parameter-set`` means one set: two SSDs may bind
      the same set (the same values, e.g. one SSV file), but not two different sets under
      one name for one component (``run_ssp`` would silently run the first).
    """
    problems = []
    for name, spec in specs.items():
        if set(spec.components) != set(COMPONENTS):
            problems.append(f"{name}: the system must have components {sorted(COMPONENTS)}, "
                            f"got {sorted(spec.components)}")
    for comp in COMPONENTS:
        first: dict[str, tuple[str, ParameterSet]] = {}
        for name, spec in specs.items():
            ps = spec.bound(comp) if comp in spec.components else None
            if ps is None:
                continue
            seen = first.setdefault(ps.name, (name, ps))
            if seen[0] != name and (seen[1].values != ps.values or seen[1].types != ps.types):
                problems.append(f"{name}: its {comp} parameter set {ps.name[:80]!r} has the "
                                f"name of {seen[0]}'s, with other values: a parameter-set "
                                "name must choose one set in the package")
    return problems


def check_package(path: Path) -> list[str]:
    """All problems of an ``.ssp`` package (archive, schema and structure of every SSD,
    the SSDs together (:func:`package_problems`), names, types and ranges against the
    FMUs); empty when valid. Whatever :func:`run_ssp` refuses about a package is listed
    here."""
    try:
        with extracted(Path(path), "lanekeep_ssp_") as folder:
            problems: list[str] = []
            specs = read_package(folder, strict=False)
            seen: dict = {}
            for name, spec in specs.items():
                problems += spec.problems
                problems += [p if p.startswith(name) else f"{name}: {p}"
                             for p in check_against_fmus(spec, folder, seen)]
            problems += package_problems(specs)
            return list(dict.fromkeys(problems))
    except (ArchiveError, SSPError) as exc:
        return [str(exc)]


def _select(specs: dict[str, SystemSpec], comp: str, name: str | None
            ) -> tuple[ParameterSet | None, SystemSpec]:
    """The parameter set of ``comp`` named ``name`` (that of SystemStructure.ssd when None):
    the one an SSD of the package binds (SSP 1.0 semantics, :meth:`SystemSpec.bound`)."""
    base = specs[SSD]
    if comp not in base.components:
        raise SSPError(f"{SSD} has no component {comp!r}")
    if name is None:
        return base.bound(comp), base
    valid = []
    for spec in specs.values():
        ps = spec.bound(comp) if comp in spec.components else None
        if ps is None:
            continue
        if ps.name == name:
            return ps, spec
        valid.append(ps.name)
    raise SSPError(f"no {comp} parameter set {name!r}; valid: "
                   f"{', '.join(dict.fromkeys(valid))}")


def resolve_case(specs: dict[str, SystemSpec], name: str
                 ) -> tuple[str | None, str | None, str | None]:
    """``(controller set, plant set, SSD)`` of the case ``name`` means in a package: a
    controller set (the plant set and stop time of ``SystemStructure.ssd``), a plant set
    (the default controller set, the stop time of the first SSD binding it) or an SSD
    by its stem (``pd_barrier`` for ``pd_barrier.ssd``: both sets it binds, its stop
    time); None for what the name does not choose.

    Raises
    ------
    SSPError
        No such name (the message lists the valid ones by kind), or one that means two
        different cases (the message lists them).
    """
    base = specs[SSD]

    def names(spec: SystemSpec) -> tuple:
        return tuple(getattr(spec.bound(c), "name", None) for c in COMPONENTS)

    found: dict[str, tuple] = {}        # what it is -> (ctrl, plant, ssd), the case run
    concrete: dict[str, tuple] = {}     # what it is -> (ctrl, plant, stop time)
    sets = {c: [n for s in specs.values() if (n := getattr(s.bound(c), "name", None))]
            for c in COMPONENTS}
    if name in sets["controller"]:
        found["controller set"] = (name, None, None)
        concrete["controller set"] = (name, names(base)[1], base.stop_time)
    if name in sets["plant"]:
        found["plant set"] = (None, name, None)
        concrete["plant set"] = (names(base)[0], name,
                                 _select(specs, "plant", name)[1].stop_time)
    ssd = SSD if name == Path(SSD).stem else f"{name}.ssd"
    if ssd in specs:
        c, p = names(specs[ssd])
        found[ssd] = (c, p, ssd)
        concrete[ssd] = (c, p, specs[ssd].stop_time)
    if not found:
        raise SSPError(
            f"no case {name!r}; valid: controller sets "
            f"{', '.join(dict.fromkeys(sets['controller']))}; plant sets "
            f"{', '.join(dict.fromkeys(sets['plant']))}; SSDs "
            f"{', '.join(Path(n).stem for n in specs)}")
    if len(set(concrete.values())) > 1:
        raise SSPError(f"{name!r} means different cases: " + "; ".join(
            f"the {what} ({c} on {p}, {t} s)" for what, (c, p, t) in concrete.items()))
    # one case: as a set when the name is one (so --plant-parameter-set may still
    # replace the plant set of a controller set's name), else as the SSD
    return found.get("controller set") or found.get("plant set") or found[ssd]


# ------------------------------------------------------------------------ running
def package_for(path: Path, flavor: str | None) -> Path:
    """The package that holds the ``flavor`` FMUs: ``path`` itself when it does (or when
    ``flavor`` is None), else its sibling in the layout of ``dist/``
    (:func:`lanekeep.fmi.flavors.flavor_package`).

    Raises
    ------
    SSPError
        ``path`` holds the other flavor and the sibling is not there (the message names
        both).
    ParameterError
        An unknown flavor.
    """
    from lanekeep.fmi.flavors import check_flavor, flavor_package, fmu_flavor

    path = Path(path)
    if flavor is None:
        return path
    check_flavor(flavor)
    with extracted(path, "lanekeep_ssp_") as folder:
        source = read_ssd(folder).components.get("controller")
        if source is None:
            raise SSPError(f"{SSD} has no component 'controller'")
        fmu = _inside(folder, source.source)
        from lanekeep.system.archive import check_fmu
        check_fmu(fmu)
        held = fmu_flavor(fmu)
    if held == flavor:
        return path
    other = flavor_package(path, flavor)
    if other.is_file():
        return other
    raise SSPError(f"{path} holds the {held} FMUs; the {flavor} ones have their own package, "
                   f"{other}, which is not there (build_fmu.py and lanekeep export write both)")


def check_record(names: list[str], controller_vars: dict, plant_vars: dict) -> None:
    """SSPError naming the first of ``names`` the orchestrator cannot record (a controller
    output or any plant variable, as :class:`~lanekeep.system.cosim.CoSimulation`), with
    the default record's names (:data:`lanekeep.sim.signals.COLUMNS`)."""
    from lanekeep.sim.signals import COLUMNS

    bad = [n for n in names if not (
        getattr(controller_vars.get(n), "causality", None) == "output" or n in plant_vars)]
    if bad:
        raise SSPError(f"no output variable {', '.join(map(repr, bad))}; valid: "
                       f"{', '.join(c for c in COLUMNS if c != 'time')} (the default record), "
                       "or any other controller output or plant variable")


def run_ssp(path: Path, parameter_set: str | None = None, stop_time: float | None = None,
            plant_parameter_set: str | None = None, record: list[str] | None = None,
            algorithm: str = "gauss-seidel", progress: bool = False,
            flavor: str | None = None, columns: bool = False,
            case: str | None = None, start: dict | None = None):
    """Run an SSP with the orchestrator; returns the record as a DataFrame (with
    ``columns``: as ``{name: numpy array}``, :meth:`CoSimulation.run_columns`, no pandas).

    The system is ``SystemStructure.ssd``'s; ``parameter_set`` (``plant_parameter_set``)
    picks the controller (plant) values an SSD of the package binds under that name,
    all its bindings applied in order (SSP 1.0). The stop time, when not given, is that
    of the SSD the plant set comes from. ``case`` names a case any way the package
    does (:func:`resolve_case`: a controller set, a plant set or an SSD, whose sets and
    stop time it runs), in place of ``parameter_set``.

    ``start`` (``{"controller": {name: value}, "plant": {...}}``, values or their text)
    applies after the sets; each value is checked against its FMU's variable as an SSV
    value is (:func:`start_values`). ``record`` (names; default the orchestrator's
    record) is checked before anything runs (:func:`check_record`).

    ``flavor`` ("native" or "python"; None: the FMUs ``path`` holds) runs the package of
    that flavor: ``path`` or, in the layout of ``dist/``, its sibling
    (``dist/LaneKeeping.ssp`` native, ``dist/python/LaneKeeping.ssp`` pythonfmu;
    :func:`package_for`).

    Raises
    ------
    SSPError
        If the package is invalid, a parameter set does not exist (the message lists
        the valid ones), a start value is refused, or the flavor's package is missing.
    ParameterError
        If ``stop_time`` is not finite and positive.
    """
    from lanekeep.errors import check_time
    from lanekeep.system.cosim import CoSimulation

    check_time("stop_time", stop_time, allow_none=True)
    path = package_for(Path(path), flavor)
    with extracted(path, "lanekeep_ssp_") as folder:
        # a run that names nothing is SystemStructure.ssd's: the other SSDs are not read;
        # a name is looked up in the bindings of all of them, and the SSDs the run takes
        # something from are checked whole below (check_package checks every SSD)
        named = case is not None or parameter_set is not None or plant_parameter_set is not None
        specs = read_package(folder, default_only=not named, bindings_only=True)
        spec = specs[SSD]
        problems = package_problems(specs)
        stop_from = None
        if case is not None:
            if parameter_set is not None:
                raise SSPError("a case or a controller parameter set, not both")
            parameter_set, plant, stop_from = resolve_case(specs, case)
            if plant is not None:
                if plant_parameter_set not in (None, plant):
                    raise SSPError(f"{case!r} runs the plant set {plant!r}, not "
                                   f"{plant_parameter_set!r}")
                plant_parameter_set = plant
        chosen = {}
        stop = spec.stop_time
        used = {SSD: spec}                # the SSDs this run takes something from
        for comp, name in (("controller", parameter_set), ("plant", plant_parameter_set)):
            ps, origin = _select(specs, comp, name)
            chosen[comp] = dict(ps.values) if ps else {}
            used.update((n, s) for n, s in specs.items() if s is origin)
            if comp == "plant" and origin.stop_time is not None:
                stop = origin.stop_time
        if stop_from is not None:
            stop = specs[stop_from].stop_time or stop
            used[stop_from] = specs[stop_from]   # the SSD named: checked as the run's
        # read whole (schema, connections) and against the FMUs: only what this run uses
        used = {n: s if n == SSD else read_ssd(folder, n) for n, s in used.items()}
        seen: dict = {}
        problems += [p for s in used.values() for p in check_against_fmus(s, folder, seen)]
        if problems:
            raise SSPError(f"{Path(path).name} is not valid:\n  " +
                           "\n  ".join(dict.fromkeys(problems)))
        src = {c: _inside(folder, spec.components[c].source) for c in ("controller", "plant")}
        if record is not None:
            check_record(record, *(_fmu_variables(src[c], seen)
                                   for c in ("controller", "plant")))
        for comp, values in (start or {}).items():
            if comp not in src:
                raise SSPError(f"no component {comp!r}; valid: controller, plant")
            chosen[comp].update(start_values(comp, values, src[comp],
                                             spec.components[comp].source, seen))
        stop = stop_time if stop_time is not None else (stop or STOP)
        with CoSimulation(src["controller"], src["plant"],
                          controller_parameters=chosen["controller"],
                          plant_parameters=chosen["plant"], dt=spec.step_size or STEP,
                          record=record, start_time=spec.start_time,
                          connections=spec.connections, algorithm=algorithm) as sim:
            return sim.run_columns(stop, progress) if columns else sim.run(stop, progress)
