"""``documentation/index.html`` of each FMU, per flavor, generated at build time.

A page has the model's own description (the sections of the FMU folder's ``readme.md``,
which say nothing of a flavor), then what is particular to the FMU it ships in, generated
here: what the flavor is and needs, the files of that very archive, the timing of
``fmi2DoStep``, the statuses of every refusal (:data:`BEHAVIOUR`, which
``tests/test_fmu_documentation.py`` checks call by call against every flavor), the
enumerations and the variable table (from :mod:`lanekeep.fmi.variables`).

The flavors are ``native`` and ``python`` (FMI 2.0) and ``fmi3``, the native FMI 3.0 build
(:mod:`lanekeep.fmi.native_build3`). One generator writes all three pages: the texts are
written once in FMI 2.0 terms and put in FMI 3.0 terms by :func:`fmi3_wording` (a function
FMI 3.0 has under another name, or not at all, is named explicitly); what FMI 3.0 has of its
own (the ``c_preview`` array, Int32/Int64/Float64, ``time``, terminals, the archive's
folders) comes from :mod:`lanekeep.fmi.model_description3`.
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass
from fnmatch import fnmatch
from pathlib import Path

from lanekeep.fmi.variables import DISPLAY_UNITS, EnumType, VarSpec

#: The native FMI 3.0 flavor (a page key; the FMU is built by native_build3).
FMI3 = "fmi3"
FLAVOR_TITLE = {"native": "native C99 FMU", "python": "pythonfmu FMU",
                FMI3: "native C99 FMU, FMI 3.0"}

#: FMI 2.0 names whose FMI 3.0 counterpart has another name (the rest: fmi2X -> fmi3X).
FMI3_NAMES = {
    "fmi2Instantiate": "fmi3InstantiateCoSimulation",
    "fmi2SetReal": "fmi3SetFloat64", "fmi2GetReal": "fmi3GetFloat64",
    "fmi2SetInteger": "fmi3SetInt32", "fmi2GetInteger": "fmi3GetInt32",
    "fmi2SetupExperiment": "fmi3EnterInitializationMode",
}
#: FMI 2.0 names FMI 3.0 has nothing of the kind for: a text with them says it in its own
#: FMI 3.0 words (Behaviour.situation3, the timing's phrases).
NO_FMI3 = frozenset({"fmi2GetStatus", "fmi2GetRealStatus", "fmi2LastSuccessfulTime",
                     "fmi2DoStepStatus", "fmi2Pending", "fmi2ModelExchange", "fmi2Real",
                     "fmi2Integer", "fmi2Component"})


def fmi_version(flavor: str) -> str:
    """"3.0" for the FMI 3.0 flavor, else "2.0"."""
    return "3.0" if flavor == FMI3 else "2.0"


def fmi3_wording(text: str) -> str:
    """``text`` (FMI 2.0 terms) in FMI 3.0 terms: "FMI 2.0" and every ``fmi2*`` name.

    Raises
    ------
    ValueError
        A name of :data:`NO_FMI3`: FMI 3.0 has no such function or type.
    """
    def one(match: re.Match) -> str:
        name = match.group(0)
        if name in NO_FMI3:
            raise ValueError(f"{name} has no FMI 3.0 counterpart: say it in FMI 3.0 terms")
        return FMI3_NAMES.get(name, "fmi3" + name[4:])

    return re.sub(r"\bfmi2\w*", one, text.replace("FMI 2.0", "FMI 3.0"))


def _worded(text: str, flavor: str) -> str:
    return fmi3_wording(text) if flavor == FMI3 else text


@dataclass(frozen=True)
class Behaviour:
    """One documented situation: what the FMU returns in it, per flavor ("NULL": the
    instantiation gives no instance; a flavor missing: the situation does not arise in it,
    the row is not on its page), and what happens; ``models`` it applies to (all when
    empty). ``situation``/``effect`` are in FMI 2.0 terms; the FMI 3.0 page has
    ``situation3``/``effect3`` when given, else their :func:`fmi3_wording`."""

    key: str
    situation: str
    returns: dict[str, str]
    effect: str
    models: tuple[str, ...] = ()
    situation3: str = ""
    effect3: str = ""

    def applies(self, model: str, flavor: str) -> bool:
        """The row is on the page of ``model``'s ``flavor`` FMU."""
        return flavor in self.returns and (not self.models or model in self.models)

    def text(self, flavor: str) -> tuple[str, str]:
        """(situation, what happens) as the page of ``flavor`` words them."""
        if flavor != FMI3:
            return self.situation, self.effect
        return (self.situation3 or fmi3_wording(self.situation),
                self.effect3 or fmi3_wording(self.effect))


def _all(status: str) -> dict[str, str]:
    """The same status in every flavor: ``status`` without its prefix ("Error"), or
    "NULL"."""
    if status == "NULL":
        return {"native": status, "python": status, FMI3: status}
    return {"native": f"fmi2{status}", "python": f"fmi2{status}", FMI3: f"fmi3{status}"}


UNCHANGED = "refused and logged; nothing changes"
KEPT = "the set call is refused as a whole and logged; the last valid values stay"

BEHAVIOUR: tuple[Behaviour, ...] = (
    Behaviour("wrong_state", "a function called in a state where FMI 2.0 does not allow it "
              "(e.g. fmi2DoStep before fmi2ExitInitializationMode)", _all("Error"),
              UNCHANGED),
    Behaviour("unknown_vr", "an unknown value reference", _all("Error"), UNCHANGED),
    Behaviour("wrong_type", "a value reference of another type (fmi2SetReal on an Integer)",
              _all("Error"), UNCHANGED,
              situation3="a value reference of another type (fmi3SetFloat64 on an Int32, "
              "fmi3SetInt32 on an Enumeration: Enumerations are Int64)"),
    Behaviour("write_output", "a write to an output, a local or a constant", _all("Error"),
              UNCHANGED, situation3="a write to an output, a local, a constant or time"),
    Behaviour("inside_array", "", {FMI3: "fmi3Error"}, UNCHANGED,
              situation3="the value reference of an element inside the c_preview array (the "
              "array is one variable, at the value reference of its first element)"),
    Behaviour("array_size", "", {FMI3: "fmi3Error"}, UNCHANGED,
              situation3="a get or set whose nValues is not the number of values of its value "
              "references (c_preview has 101)"),
    *(Behaviour(key, text, _all("Discard"), KEPT, situation3=text3) for key, text, text3 in (
        ("out_of_range", "a parameter outside its [min, max]", ""),
        ("not_finite", "a Real parameter that is NaN or infinite",
         "a Float64 parameter that is NaN or infinite"))),
    Behaviour("fixed_after_init", "a fixed parameter set after fmi2ExitInitializationMode",
              _all("Discard"), "refused and logged; the value of the initialisation stays"),
    *(Behaviour("bad_combination", f"parameters valid one by one but not together ({text})",
                _all("Error"), "fmi2ExitInitializationMode refuses and logs the reason",
                models=(model,)) for model, text in (
        ("LaneKeepingController", "v_min above v_max"),
        ("BicyclePlant", "road_type 2 without a road_table"))),
    Behaviour("multiple_step", "fmi2DoStep over n dt, n a whole number >= 1", _all("OK"),
              "n model steps with the inputs held"),
    Behaviour("off_grid_step", "a communication step that is not a whole multiple of dt "
              "(any h > 0: 1 ms, 25 ms, 0.1 s; canHandleVariableCommunicationStepSize=true)",
              _all("OK"), "the step is cut at the sample instants it crosses (see "
              "Timing of fmi2DoStep)"),
    Behaviour("non_positive_step", "a communication step <= 0 or not finite", _all("Error"),
              "refused and logged; nothing is computed"),
    Behaviour("step_time_mismatch", "fmi2DoStep at a currentCommunicationPoint other than "
              "the counted time t0 + k dt",
              {"native": "fmi2Warning", "python": "fmi2OK", FMI3: "fmi3Warning"},
              "the step runs from the counted time; the difference is logged as a warning"),
    *(Behaviour("input_out_of_range", "a finite input outside its declared [min, max]",
                _all("Warning"), f"{what}; logged when the set of such inputs changes",
                models=(model,)) for model, what in (
        ("LaneKeepingController", "taken as not measured (NaN)"),
        ("BicyclePlant", "clamped to the range"))),
    Behaviour("no_stabilising_design", "tunables that give no stabilising design (every "
              "q_* zero)", _all("Warning"), "the step runs on the last valid tuning; the "
              "reason is logged", models=("LaneKeepingController",)),
    Behaviour("get_status", "fmi2GetStatus (fmi2DoStepStatus)",
              {"native": "fmi2Discard", "python": "fmi2Error"},
              "no status is available: fmi2DoStep is synchronous and never returns "
              "fmi2Pending"),
    Behaviour("step_flags", "", {FMI3: "fmi3OK"},
              "all false: no events, no early return (a step runs whole or is refused)",
              situation3="fmi3DoStep's outputs eventHandlingNeeded, terminateSimulation and "
              "earlyReturn"),
    Behaviour("last_successful_time", "fmi2GetRealStatus(fmi2LastSuccessfulTime)",
              _all("OK"), "the time reached by the last step",
              situation3="fmi3DoStep's output lastSuccessfulTime, fmi3GetFloat64 of time"),
    Behaviour("foreign_guid", "fmi2Instantiate with another GUID", _all("NULL"),
              "no instance; the reason is logged",
              situation3="fmi3InstantiateCoSimulation with another instantiationToken"),
    Behaviour("model_exchange", "fmi2Instantiate for Model Exchange", _all("NULL"),
              "no instance: a co-simulation FMU only",
              situation3="fmi3InstantiateModelExchange or fmi3InstantiateScheduledExecution"),
    Behaviour("event_mode", "", {FMI3: "NULL"}, "no instance; the reason is logged "
              "(hasEventMode=false, providesIntermediateUpdate=false)",
              situation3="fmi3InstantiateCoSimulation with eventModeUsed, or with required "
              "intermediate variables"),
    Behaviour("unsupported", "", {FMI3: "fmi3Error"}, "refused and logged with the "
              "capability that says so; nothing changes",
              situation3="a function of an interface the FMU does not implement "
              "(fmi3EnterEventMode, fmi3EnterConfigurationMode, fmi3GetOutputDerivatives)"),
)

#: The native flavors' entries after their framework's (model, glue, generated tables).
_MODEL_SOURCES: tuple[tuple[str, str], ...] = (
    ("sources/model.h", "the hooks a model implements for the framework"),
    ("sources/fw_vars.[ch]", "the variable table, generated from the one Python table"),
    ("sources/fw_params.h", "the copies between the value slots and the model's "
     "parameter structs, generated"),
    ("sources/model_config.h", "the model's state type and input policy"),
    ("sources/*_model.c", "the glue between the framework and the model's core"),
    ("sources/*.[ch]", "the model's core, C99"),
    ("resources/scenarios/*.csv", "tables a String parameter can name (road, speed, "
     "outages)"),
    ("resources/*", "the resource folder"),
    ("documentation/index.html", "this page"),
)

#: The model-free core both native frameworks share (fmu_src/framework/fw_*).
_CORE_SOURCES: tuple[tuple[str, str], ...] = (
    ("sources/fw_core.[ch]", "the model-free core both FMI versions share: the instance, "
     "logging, the instance's life"),
    ("sources/fw_internal.h", "the core's functions for the FMI version's layer"),
    ("sources/fw_values.c", "the core: start values, range checks, a write's checks"),
    ("sources/fw_state.c", "the core: FMU states (snapshot, checks, serialisation)"),
    ("sources/fw_step.c", "the core: the step cut at the sample instants, input ranges"),
)

#: What each kind of archive entry is (first match wins), per flavor.
FILES: dict[str, tuple[tuple[str, str], ...]] = {
    "native": (
        ("binaries/linux64/*.so", "x86_64 Linux, glibc 2.17 or newer; needs libc and libm"),
        ("binaries/win64/*.dll", "x86_64 Windows 10 or newer; needs KERNEL32 and the "
         "Universal C runtime"),
        ("binaries/darwin64/*.dylib", "one universal file: x86_64 macOS 10.15 or newer and "
         "arm64 macOS 11.0 or newer; needs libSystem"),
        ("sources/fmi2_*.[ch]", "the FMI 2.0 layer of the model-free framework: every fmi2 "
         "function, the state machine, value arrays, FMU states"),
        *_CORE_SOURCES,
        *_MODEL_SOURCES,
        ("model.png", "the icon"),
        ("modelDescription.xml", "the interface"),
    ),
    "python": (
        ("binaries/linux64/pythonfmu-export.so", "pythonfmu's FMI 2.0 export library"),
        ("binaries/linux64/*.so", "lanekeep's loader: loads CPython (in a host that is not "
         "Python) and pythonfmu-export.so"),
        ("binaries/win64/*.dll", "pythonfmu's own Windows binary, without lanekeep's loader"),
        ("resources/lanekeep_python.cfg", "the interpreter the loader starts: libpython, "
         "prefix, site-packages, the GUID"),
        ("resources/lanekeep/*", "the lanekeep library (control, world and fmi layers)"),
        ("resources/pythonfmu/*", "pythonfmu's Python package"),
        ("resources/*.py", "the slave script"),
        ("resources/slavemodule.txt", "pythonfmu: the slave script's name"),
        ("resources/scenarios/*.csv", "tables a String parameter can name (road, speed, "
         "outages)"),
        ("documentation/index.html", "this page"),
        ("model.png", "the icon"),
        ("modelDescription.xml", "the interface"),
    ),
    FMI3: (
        ("binaries/x86_64-linux/*.so", "x86_64 Linux; needs libc and libm"),
        ("binaries/x86_64-windows/*.dll", "x86_64 Windows 10 or newer; needs KERNEL32 and "
         "the Universal C runtime"),
        ("binaries/x86_64-darwin/*.dylib", "x86_64 macOS 10.15 or newer; needs libSystem"),
        ("binaries/aarch64-darwin/*.dylib", "arm64 macOS 11.0 or newer; needs libSystem"),
        ("sources/buildDescription.xml", "how to build the binary from sources/: the C99 "
         "files, linked with libm"),
        ("sources/fmi3_*.[ch]", "the FMI 3.0 layer of the model-free framework: every fmi3 "
         "function, the state machine, arrays, FMU states"),
        ("sources/fw_hook_types.h", "the C types of the hooks a model implements"),
        *_CORE_SOURCES,
        ("sources/fw3_vars.c", "the FMI 3.0 view of the variable table (arrays, types), "
         "generated"),
        *_MODEL_SOURCES,
        ("terminalsAndIcons/icon.png", "the icon"),
        ("terminalsAndIcons/terminalsAndIcons.xml", "the terminals (see Terminals)"),
        ("modelDescription.xml", "the interface"),
    ),
}


def _code(text: str) -> str:
    return f"<code>{html.escape(text)}</code>"


def _table(head: list[str], rows: list[list[str]]) -> str:
    out = ["<table>", "<tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
    out += ["<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows]
    return "\n".join(out + ["</table>"])


def file_rows(flavor: str, names) -> list[list[str]]:
    """(path or folder, what) of every entry of the archive, folders of many files once."""
    rows: dict[str, str] = {}
    for name in sorted(names):
        for pattern, what in FILES[flavor]:
            if fnmatch(name, pattern):        # a folder of a package: one row
                folder = pattern[:-1] if pattern.endswith("/*") and pattern != "resources/*" \
                    else None
                rows.setdefault(folder or name, what)
                break
        else:
            rows.setdefault(name, "")
    return [[_code(k), html.escape(v)] for k, v in rows.items()]


def _intro(model: str, flavor: str, description: str) -> str:
    if flavor == "native":
        needs = ("The native flavor: the model compiled from C99 sources, with "
                 "binaries for Linux, Windows and macOS and the sources themselves in "
                 f"{_code('sources/')} (any C99 compiler builds them; with "
                 f"{_code(f'FMI2_FUNCTION_PREFIX={model}_')} every external name carries the "
                 "model identifier, so several source FMUs link into one binary). It needs "
                 "the platform's C library and nothing else (needsExecutionTool=false).")
    elif flavor == FMI3:
        return _intro3(model, description)
    else:
        needs = ("The pythonfmu flavor: the lanekeep library and its slave script in "
                 f"{_code('resources/')}, run by CPython (3.10 or newer, with numpy and "
                 "scipy) through pythonfmu; needsExecutionTool=true. The native flavor of the "
                 "same model has the same variables, value references and numbers.")
    return (f"<p>{html.escape(description)}.</p>\n<p>{needs}</p>\n"
            f"<p>FMI 2.0 co-simulation; the other flavor of {html.escape(model)} has the same "
            "modelIdentifier, variable table and value references.</p>")


def _intro3(model: str, description: str) -> str:
    return (
        f"<p>{html.escape(description)}.</p>\n"
        "<p>The native flavor built for FMI 3.0 co-simulation: the model compiled from the "
        "same C99 sources as its FMI 2.0 FMU, on the FMI 3.0 framework, with a binary per "
        "platform (FMI 3.0 has one folder per architecture) and the sources themselves in "
        f"{_code('sources/')} with {_code('sources/buildDescription.xml')} (any C99 compiler "
        f"builds them; with {_code(f'FMI3_FUNCTION_PREFIX={model}_')} every external name "
        "carries the model identifier). It needs the platform's C library and nothing else "
        "(needsExecutionTool=false); no Event Mode, no intermediate update, no early return "
        "(hasEventMode=false).</p>\n"
        f"<p>The variables are those of the FMI 2.0 FMUs of {html.escape(model)}, grouped: "
        "every scalar keeps its FMI 2.0 value reference; the elements c_preview[0] .. "
        "c_preview[100] are one Float64 array of 101 (one row of the table below, at the "
        "value reference of its first element; the others are not variables); a Real is a "
        "Float64, an Integer an Int32, an Integer with an enumeration an Enumeration read "
        "and written with fmi3GetInt64/fmi3SetInt64; time, the independent variable, is one "
        "past the table. The numbers are those of the FMI 2.0 FMUs, bit for bit.</p>")


#: What a piece of a step between two sample instants does, per model (issue 20).
TIMING_MODEL = {
    "LaneKeepingController": (
        "The controller is a sampled system: it takes its k-th sample at the instant t0 + k "
        "dt, from the inputs as the host set them before the fmi2DoStep whose step [t, t + h) "
        "contains that instant (inputs are held over a step: canInterpolateInputs=false), and "
        "its outputs hold until the next sample. A step between two sample instants changes "
        "nothing; a step that spans several takes each of those samples (with the same "
        "inputs), and its outputs at t + h are the last sample's. So a host at 1 ms sees the "
        "outputs change once every dt, in the step that starts at a sample instant."),
    "BicyclePlant": (
        "The plant integrates every step: the steering input is held over the step, the "
        "speed vx (and model 0's road curvature) over each sample interval at its value of "
        "the interval's sample instant t0 + k dt (the zero-order hold of Eq. 8). Model 0 "
        "uses the exact discretisation over each part of an interval (cached by speed and "
        "span), model 1 classical RK4 in equal sub-steps no longer than those of a whole dt. "
        "The camera (noise, latency, dropout) measures at the sample instants only, as at a "
        "step of dt; between them its outputs are the last measurement's, while the ground "
        "truth, the speed signals and the curvature preview are those of t + h."),
}


#: The timing's phrases FMI 3.0 says in other words (fmi3_wording does the rest).
TIMING_PHRASES = {
    "2.0": {"start": "the start time of fmi2SetupExperiment",
            "reads": "fmi2GetRealStatus(fmi2LastSuccessfulTime) returns it"},
    "3.0": {"start": "the startTime of fmi2EnterInitializationMode",
            "reads": "fmi2DoStep returns it in lastSuccessfulTime, fmi2GetFloat64 of time "
                     "reads it"},
}


def _timing(model: str, flavor: str) -> str:
    mismatch = ("is logged as a warning, the step returning fmi2OK" if flavor == "python"
                else "returns fmi2Warning")
    words = TIMING_PHRASES[fmi_version(flavor)]
    return _worded(
        "<p>fmi2DoStep(t, h) takes any communication step h > 0 (finite, crossing at most "
        "1000000 sample intervals of dt; canHandleVariableCommunicationStepSize=true). The "
        "step is cut at the sample instants t0 + k dt inside it; an instant within 1e-9 dt of "
        "a communication point is that communication point. "
        f"{html.escape(TIMING_MODEL.get(model, ''))} With h a whole multiple of dt this is "
        "n = h / dt whole model steps with the inputs held, bit for bit the numbers of a "
        "step of dt. The model time is counted, t0 + k dt + phase with k the sample "
        f"intervals since {words['start']} and phase the time since the "
        "last sample instant (0 at a multiple of dt), so no rounding accumulates over a run; "
        f"{words['reads']} and an FMU state holds it. A "
        f"step that starts at another currentCommunicationPoint runs from the counted time "
        f"and {mismatch}. The outputs at t0 are computed in fmi2ExitInitializationMode and "
        "change only in fmi2DoStep (no direct feedthrough).</p>", flavor)


def _behaviour(model: str, flavor: str) -> str:
    rows = [[html.escape(situation), _code(b.returns[flavor]), html.escape(effect)]
            for b in BEHAVIOUR if b.applies(model, flavor)
            for situation, effect in [b.text(flavor)]]
    return ("<p>Every refusal is logged with its reason, whatever loggingOn says; a refused "
            "call changes nothing.</p>\n" + _table(["situation", "returns", "what happens"],
                                                  rows))


def _enumerations(variables, flavor: str = "native") -> str:
    enums: dict[EnumType, list[str]] = {}
    for v in variables:
        if v.enum is not None:
            enums.setdefault(v.enum, []).append(v.name)
    parts = ["<p>An Enumeration is read and written as an Int64 (fmi3GetInt64, "
             "fmi3SetInt64); fmi3GetInt32/fmi3SetInt32 refuse it.</p>"] if flavor == FMI3 \
        else []
    for enum, users in enums.items():
        parts.append(f"<h3>{html.escape(enum.name)} ({', '.join(map(_code, users))})</h3>\n"
                     f"<p>{html.escape(_worded(enum.description, flavor))}.</p>\n"
                     + _table(["value", "item", "meaning"],
                              [[str(v), _code(n), html.escape(_worded(d, flavor))]
                               for n, v, d in enum.items]))
    return "\n".join(parts)


def _start(value) -> str:
    return "" if value is None else (f"{value:.6g}" if isinstance(value, float)
                                     else str(value))


def _cells(var: VarSpec, start: str) -> list[str]:
    """unit, start, min, max of a row."""
    unit = var.unit or ""
    if var.display_unit:
        unit += f" (shown in {DISPLAY_UNITS[var.unit or ''][0]})"
    return [html.escape(unit), html.escape(start), "" if var.min is None else f"{var.min:g}",
            "" if var.max is None else f"{var.max:g}"]


def variable_rows(variables, continuous_outputs: bool) -> list[list[str]]:
    """The FMI 2.0 variable table: one row per scalar, its value reference its index."""
    rows = []
    for i, v in enumerate(variables):
        var: VarSpec = v
        rows.append([str(i), _code(var.name), var.causality,
                     var.variability(continuous_outputs),
                     "Enumeration " + var.enum.name if var.enum is not None else var.type,
                     *_cells(var, _start(var.start)), html.escape(var.description)])
    return rows


def variable_rows3(variables, continuous_outputs: bool) -> list[list[str]]:
    """The FMI 3.0 variable table of the same scalar table: time, then one row per FMI 3.0
    variable (:func:`lanekeep.fmi.model_description3.fmi3_variables`), an array with its
    size."""
    from lanekeep.fmi.model_description3 import (
        ARRAY_DESCRIPTIONS,
        fmi3_variables,
        time_value_reference,
    )

    rows = [[str(time_value_reference(variables)), _code("time"), "independent", "continuous",
             "Float64", "", "s", "", "", "", "simulation time"]]
    for v in fmi3_variables(variables):
        spec = v.spec
        starts = {_start(r.start) for r in v.rows}
        start = starts.pop() if len(starts) == 1 else "per element"
        if v.is_array and start not in ("", "per element"):
            start += " (each)"
        kind = f"Enumeration {spec.enum.name} (Int64)" if spec.enum is not None \
            and v.element == "Enumeration" else v.element
        description = ARRAY_DESCRIPTIONS.get(v.name, spec.description) if v.is_array \
            else spec.description
        rows.append([str(v.value_reference), _code(v.name), spec.causality,
                     spec.variability(continuous_outputs), kind,
                     "" if v.size is None else str(v.size), *_cells(spec, start),
                     html.escape(fmi3_wording(description))])
    return rows


def _terminals(variables) -> str:
    from lanekeep.fmi.model_description3 import terminal_groups

    rows = [[_code(name), ", ".join(f"{_code(member)} = {_code(variable)}"
                                    if member != variable else _code(member)
                                    for member, variable in members), html.escape(text)]
            for name, text, members in terminal_groups(variables)]
    return ("<p>terminalsAndIcons/terminalsAndIcons.xml groups signals as terminals "
            "(matchingRule bus): a tool connects two FMUs terminal to terminal.</p>\n"
            + _table(["terminal", "members (member = variable)", "what"], rows))


def readme_sections(readme: Path) -> str:
    """The model's sections of ``readme.md`` (every ``##`` section but Variables)."""
    text = readme.read_text(encoding="utf-8")
    sections = re.split(r"(?m)^(?=## )", text)[1:]
    return "".join(s for s in sections if not s.startswith("## Variables"))


PYTHON_HOSTS = (
    "<p>In a Python host the slave runs in that interpreter. In a host that is not Python, "
    f"{_code('binaries/linux64/<model>.so')} is lanekeep's loader: it loads the interpreter "
    f"recorded in {_code('resources/lanekeep_python.cfg')} (libpython with RTLD_GLOBAL, its "
    "prefix and site-packages); another Python (3.10 or newer, with numpy and scipy) is "
    "chosen with LANEKEEP_LIBPYTHON (its libpython), LANEKEEP_PYTHONHOME (its sys.base_prefix)"
    " and LANEKEEP_PYTHONPATH (its site-packages). The loader reads the variable "
    f"{_code('last_set_refused')} after each set and step to return fmi2Discard for a refused "
    "value. On win64 pythonfmu's own binary runs without the loader.</p>")


def documentation_page(model: str, flavor: str, description: str, variables, readme: Path,
                       entries, *, continuous_outputs: bool) -> bytes:
    """``documentation/index.html`` of the ``flavor`` FMU of ``model``.

    Parameters
    ----------
    model : str
        The model identifier.
    flavor : str
        "native" or "python" (FMI 2.0), or :data:`FMI3` (the native FMI 3.0 build).
    description : str
        The model's description (modelDescription.xml's).
    variables : tuple of VarSpec
        The scalar table (the FMI 3.0 page groups it as the FMI 3.0 build does).
    readme : Path
        The model's ``readme.md`` (:func:`readme_sections`).
    entries : iterable of str
        The names of the archive's entries.
    continuous_outputs : bool
        Real outputs are continuous (the plant) or discrete (the controller).
    """
    import markdown

    variables = tuple(variables)
    names = sorted(set(entries) | {"documentation/index.html"})
    do_step = _worded("fmi2DoStep", flavor)
    body = [f"<h1>{html.escape(model)} ({FLAVOR_TITLE[flavor]})</h1>",
            _intro(model, flavor, description),
            "<h2>Files in this FMU</h2>", _table(["path", "what"], file_rows(flavor, names)),
            markdown.markdown(_worded(readme_sections(readme), flavor),
                              extensions=["tables", "fenced_code"]),
            f"<h2>Timing of {do_step}</h2>", _timing(model, flavor),
            "<h2>Statuses and refusals</h2>", _behaviour(model, flavor)]
    if flavor == "python":
        body += ["<h2>Hosts</h2>", PYTHON_HOSTS.replace("&lt;model&gt;", html.escape(model))]
    if flavor == FMI3 and any(n.endswith("terminalsAndIcons.xml") for n in names):
        body += ["<h2>Terminals</h2>", _terminals(variables)]
    body += ["<h2>Enumerations</h2>", _enumerations(variables, flavor), "<h2>Variables</h2>"]
    if flavor == FMI3:
        body.append(_table(["vr", "name", "causality", "variability", "type", "size", "unit",
                            "start", "min", "max", "description"],
                           variable_rows3(variables, continuous_outputs)))
    else:
        body.append(_table(["vr", "name", "causality", "variability", "type", "unit", "start",
                            "min", "max", "description"],
                           variable_rows(variables, continuous_outputs)))
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(model)}"
            f" ({FLAVOR_TITLE[flavor]})</title>"
            "<style>body{font-family:sans-serif;max-width:60em;margin:2em auto}"
            "table{border-collapse:collapse}td,th{border:1px solid #999;padding:2px 6px}"
            "code,pre{background:#f4f4f4}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n").encode()
