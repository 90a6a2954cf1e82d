"""SSP 1.0: write, read, validate and run the LaneKeeping system (one module for SSP).

The package ``LaneKeeping.ssp`` holds ``SystemStructure.ssd`` (canonical prefixes
``ssd:``, ``ssc:``, ``ssv:``; components, connectors with units, connections, units,
DefaultExperiment with the OSP fixed-step annotation) and, under ``resources/``, the
two FMUs and one ``.ssv`` parameter set per case. Parameter sets are bound to their
component (names relative to it), as libcosim reads them; each component's first
binding is the default (libcosim applies the first).

Reading treats the package as hostile (:mod:`lanekeep.system.archive`), validates the SSD
and SSVs against the SSP 1.0 schemas FMPy ships, and checks every connector and
parameter name against the FMUs' model descriptions: importers silently ignore a
name that matches nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from lanekeep.errors import SSPError
from lanekeep.fmi.variables import CONTROLLER_VARIABLES, PLANT_VARIABLES, UNITS, VarSpec
from lanekeep.system.archive import ArchiveError, extracted, parse_xml

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
SYSTEM = "LaneKeeping"
COMPONENTS = {"controller": ("LaneKeepingController", CONTROLLER_VARIABLES),
              "plant": ("BicyclePlant", PLANT_VARIABLES)}
STEP = 0.04
STOP = 20.0

@dataclass(frozen=True)
class ParameterSet:
    name: str
    values: dict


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

    def parameter_set(self, component: str, name: str | None) -> ParameterSet | None:
        sets = self.components[component].parameter_sets
        if name is None:
            return sets[0] if sets else None
        for s in sets:
            if s.name == name:
                return s
        return None

    def parameter_set_names(self, component: str) -> list[str]:
        return [s.name for s in self.components[component].parameter_sets]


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


def ssd_document(controller_sets: list[str], plant_sets: list[str]) -> bytes:
    """``SystemStructure.ssd`` of the LaneKeeping system (sets bound in the given order)."""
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
    units = etree.SubElement(root, _q("ssd", "Units"))
    for name in sorted(used_units):
        _unit(units, name)
    de = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0",
                          stopTime=repr(STOP))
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
             extra_entries: dict[str, bytes] | None = None) -> Path:
    """``LaneKeeping.ssp``: the SSD at the root, FMUs and SSVs under resources/.

    ``ssd`` replaces ``ssp_dir``'s ``SystemStructure.ssd`` when given; ``extra_entries``
    (archive name -> bytes) are added as they are (the other flavor's FMUs,
    :mod:`lanekeep.fmi.flavors`).

    The package is checked (schema, names against the FMUs) before it is written.
    """
    from lanekeep.fmi.build import write_zip

    ssp_dir = Path(ssp_dir)
    entries = {}
    for f in sorted(ssp_dir.glob("*.ssv")):
        entries[f"resources/{f.name}"] = f.read_bytes()
    entries["SystemStructure.ssd"] = ssd if ssd is not None else \
        (ssp_dir / "SystemStructure.ssd").read_bytes()
    for comp, (model, _) in COMPONENTS.items():
        entries[f"resources/{model}.fmu"] = Path(fmus[comp]).read_bytes()
    entries.update(extra_entries or {})
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".ssp.partial")
    write_zip(tmp, entries)
    try:
        problems = check_package(tmp)
        if problems:
            raise SSPError(f"{out.name} is not valid:\n  " + "\n  ".join(problems))
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


# ------------------------------------------------------------------------ reading
def _schema(name: str) -> etree.XMLSchema:
    import fmpy
    path = Path(fmpy.__file__).parent / "ssp" / "schema" / name
    return etree.XMLSchema(etree.parse(str(path)))


def schema_errors(root: etree._Element, schema: str) -> list[str]:
    """Errors of ``root`` against one of FMPy's SSP 1.0 schemas (empty when valid)."""
    xsd = _schema(schema)
    if xsd.validate(root):
        return []
    return [f"line {e.line}: {e.message}" for e in xsd.error_log]


def parse_ssv(data: bytes, what: str) -> ParameterSet:
    root = parse_xml(data, what)
    errs = schema_errors(root, "SystemStructureParameterValues.xsd")
    if errs:
        raise SSPError(f"{what} does not validate: " + "; ".join(errs))
    values = {}
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        typ = p[0]
        tag = etree.QName(typ).localname
        raw = typ.get("value")
        values[p.get("name")] = (raw == "true" if tag == "Boolean" else int(raw)
                                 if tag in ("Integer", "Enumeration") else float(raw)
                                 if tag == "Real" else raw)
    return ParameterSet(root.get("name"), values)


def read_ssd(folder: Path) -> SystemSpec:
    """Parse and validate an extracted SSP folder (``SystemStructure.ssd`` + sources)."""
    folder = Path(folder)
    ssd_path = folder / "SystemStructure.ssd"
    if not ssd_path.is_file():
        raise SSPError("the package has no SystemStructure.ssd")
    root = parse_xml(ssd_path.read_bytes(), "SystemStructure.ssd")
    errs = schema_errors(root, "SystemStructureDescription.xsd")
    if errs:
        raise SSPError("SystemStructure.ssd does not validate against the SSP 1.0 schema:\n  "
                       + "\n  ".join(errs))
    system = root.find("ssd:System", NS)
    comps = {}
    for c in system.findall("ssd:Elements/ssd:Component", NS):
        comp = Component(c.get("name"), c.get("source"))
        for k in c.findall("ssd:Connectors/ssd:Connector", NS):
            typ = k[0] if len(k) else None
            comp.connectors[k.get("name")] = (k.get("kind"),
                                              etree.QName(typ).localname if typ is not None
                                              else "", typ.get("unit") if typ is not None
                                              else None)
        for b in c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            src = b.get("source")
            if src is None:
                inline = b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
                if inline is not None:
                    comp.parameter_sets.append(parse_ssv(etree.tostring(inline),
                                                         f"{comp.name} inline set"))
                continue
            path = _inside(folder, src)
            comp.parameter_sets.append(parse_ssv(path.read_bytes(), src))
        comps[comp.name] = comp
    conns = [(x.get("startElement"), x.get("startConnector"), x.get("endElement"),
              x.get("endConnector")) for x in system.findall("ssd:Connections/ssd:Connection",
                                                              NS)]
    de = root.find("ssd:DefaultExperiment", NS)
    step = None
    if de is not None:
        fs = de.find(".//osp:FixedStepAlgorithm", NS)
        if fs is not None:
            step = float(fs.get("baseStepSize"))
    return SystemSpec(system.get("name"), comps, conns,
                      float(de.get("startTime", 0.0)) if de is not None else 0.0,
                      float(de.get("stopTime")) if de is not None and de.get("stopTime")
                      else None, step)


def _inside(folder: Path, rel: str) -> Path:
    p = (folder / rel).resolve()
    if folder.resolve() not in p.parents:
        raise SSPError(f"{rel!r} points outside the package")
    if not p.is_file():
        raise SSPError(f"{rel!r} is referenced but not in the package")
    return p


def check_against_fmus(spec: SystemSpec, folder: Path) -> list[str]:
    """Problems of ``spec`` against the FMUs' model descriptions (empty when none)."""
    from fmpy import read_model_description

    from lanekeep.system.archive import check_fmu

    problems = []
    mds = {}
    for name, comp in spec.components.items():
        fmu = _inside(folder, comp.source)
        check_fmu(fmu)
        md = read_model_description(str(fmu), validate=False)
        vars_ = {v.name: v for v in md.modelVariables}
        mds[name] = vars_
        for cname, (kind, typ, unit) in comp.connectors.items():
            v = vars_.get(cname)
            if v is None:
                problems.append(f"{name}: connector {cname!r} matches no variable of "
                                f"{Path(comp.source).name}")
            elif v.causality != kind or v.type != typ:
                problems.append(f"{name}: connector {cname!r} is {kind} {typ}, the FMU has "
                                f"{v.causality} {v.type}")
            elif unit and v.declaredType is None and getattr(v, "unit", None) not in (None, unit):
                problems.append(f"{name}: connector {cname!r} unit {unit!r}, the FMU "
                                f"{v.unit!r}")
        for ps in comp.parameter_sets:
            for pname in ps.values:
                v = vars_.get(pname)
                if v is None:
                    problems.append(f"{name}: parameter set {ps.name!r} sets {pname!r}, which "
                                    f"matches no variable of {Path(comp.source).name}")
                elif v.causality != "parameter":
                    problems.append(f"{name}: parameter set {ps.name!r} sets {pname!r}, a "
                                    f"{v.causality}, not a parameter")
    for a, sa, e, se in spec.connections:
        for el, con in ((a, sa), (e, se)):
            if el not in spec.components or con not in spec.components[el].connectors:
                problems.append(f"connection {a}.{sa} -> {e}.{se}: no connector {el}.{con}")
    return problems


def check_package(path: Path) -> list[str]:
    """All problems of an ``.ssp`` package (archive, schema, names); empty when valid."""
    try:
        with extracted(Path(path), "lanekeep_ssp_") as folder:
            return check_against_fmus(read_ssd(folder), folder)
    except (ArchiveError, SSPError) as exc:
        return [str(exc)]


# ------------------------------------------------------------------------ running
def run_ssp(path: Path, parameter_set: str | None = None, stop_time: float | None = None,
            plant_parameter_set: str | None = None, record: list[str] | None = None,
            algorithm: str = "gauss-seidel", progress: bool = False, flavor: str = "native"):
    """Run an SSP with the orchestrator; returns the record as a DataFrame.

    ``flavor="python"`` runs the pythonfmu FMUs the package carries under
    ``resources/python/`` in place of the SSD's (native) sources (:mod:`lanekeep.fmi.flavors`).

    Raises
    ------
    SSPError
        If the package is invalid or a parameter set does not exist (the message lists
        the valid ones).
    """
    from lanekeep.fmi.flavors import check_flavor, flavor_source
    from lanekeep.system.cosim import CoSimulation

    check_flavor(flavor)
    with extracted(Path(path), "lanekeep_ssp_") as folder:
        spec = read_ssd(folder)
        problems = check_against_fmus(spec, folder)
        if problems:
            raise SSPError(f"{Path(path).name} is not valid:\n  " + "\n  ".join(problems))
        if set(spec.components) != set(COMPONENTS):
            raise SSPError(f"the system must have components {sorted(COMPONENTS)}, got "
                           f"{sorted(spec.components)}")
        chosen = {}
        for comp, name in (("controller", parameter_set), ("plant", plant_parameter_set)):
            ps = spec.parameter_set(comp, name)
            if name is not None and ps is None:
                raise SSPError(f"no {comp} parameter set {name!r}; valid: "
                               f"{', '.join(spec.parameter_set_names(comp))}")
            chosen[comp] = ps.values if ps else {}
        stop = stop_time if stop_time is not None else (spec.stop_time or STOP)
        src = {c: _inside(folder, flavor_source(spec.components[c].source, flavor))
               for c in ("controller", "plant")}      # SSPError if that flavor is not there
        with CoSimulation(src["controller"], src["plant"],
                          controller_parameters=chosen["controller"],
                          plant_parameters=chosen["plant"], dt=spec.step_size or STEP,
                          record=record, start_time=spec.start_time,
                          connections=spec.connections, algorithm=algorithm) as sim:
            return sim.run(stop, progress=progress)
