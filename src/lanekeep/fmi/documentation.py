"""``documentation/index.html`` of each FMU, per flavor, generated at build time.

A page has the model's own description (the sections of the FMU folder's ``readme.md``,
which say nothing of a flavor), then what is particular to the FMU it ships in, generated
here: what the flavor is and needs, the files of that very archive, the timing of
``fmi2DoStep``, the statuses of every refusal (:data:`BEHAVIOUR`, which
``tests/test_fmu_documentation.py`` checks call by call against both flavors), the
enumerations and the variable table (from :mod:`lanekeep.fmi.variables`).
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass
from fnmatch import fnmatch
from pathlib import Path

from lanekeep.fmi.variables import DISPLAY_UNITS, EnumType, VarSpec

FLAVOR_TITLE = {"native": "native C99 FMU", "python": "pythonfmu FMU"}


@dataclass(frozen=True)
class Behaviour:
    """One documented situation: what the FMU returns in it, per flavor ("NULL": the
    instantiation gives no instance), and what happens; ``models`` it applies to (all when
    empty)."""

    key: str
    situation: str
    returns: dict[str, str]
    effect: str
    models: tuple[str, ...] = ()


def _both(status: str) -> dict[str, str]:
    return {"native": status, "python": status}


UNCHANGED = "refused and logged; nothing changes"
KEPT = "the set call is refused as a whole and logged; the last valid values stay"

BEHAVIOUR: tuple[Behaviour, ...] = (
    Behaviour("wrong_state", "a function called in a state where FMI 2.0 does not allow it "
              "(e.g. fmi2DoStep before fmi2ExitInitializationMode)", _both("fmi2Error"),
              UNCHANGED),
    *(Behaviour(key, text, _both("fmi2Error"), UNCHANGED) for key, text in (
        ("unknown_vr", "an unknown value reference"),
        ("wrong_type", "a value reference of another type (fmi2SetReal on an Integer)"),
        ("write_output", "a write to an output, a local or a constant"))),
    *(Behaviour(key, text, _both("fmi2Discard"), KEPT) for key, text in (
        ("out_of_range", "a parameter outside its [min, max]"),
        ("not_finite", "a Real parameter that is NaN or infinite"))),
    Behaviour("fixed_after_init", "a fixed parameter set after fmi2ExitInitializationMode",
              _both("fmi2Discard"), "refused and logged; the value of the initialisation "
              "stays"),
    *(Behaviour("bad_combination", f"parameters valid one by one but not together ({text})",
                _both("fmi2Error"), "fmi2ExitInitializationMode refuses and logs the reason",
                models=(model,)) for model, text in (
        ("LaneKeepingController", "v_min above v_max"),
        ("BicyclePlant", "road_type 2 without a road_table"))),
    Behaviour("multiple_step", "fmi2DoStep over n dt, n a whole number >= 1",
              _both("fmi2OK"), "n model steps with the inputs held"),
    Behaviour("off_grid_step", "a communication step that is not a whole multiple of dt "
              "(any h > 0: 1 ms, 25 ms, 0.1 s; canHandleVariableCommunicationStepSize=true)",
              _both("fmi2OK"), "the step is cut at the sample instants it crosses (see "
              "Timing of fmi2DoStep)"),
    Behaviour("non_positive_step", "a communication step <= 0 or not finite",
              _both("fmi2Error"), "refused and logged; nothing is computed"),
    Behaviour("step_time_mismatch", "fmi2DoStep at a currentCommunicationPoint other than "
              "the counted time t0 + k dt", {"native": "fmi2Warning", "python": "fmi2OK"},
              "the step runs from the counted time; the difference is logged as a warning"),
    *(Behaviour("input_out_of_range", "a finite input outside its declared [min, max]",
                _both("fmi2Warning"), f"{what}; logged when the set of such inputs changes",
                models=(model,)) for model, what in (
        ("LaneKeepingController", "taken as not measured (NaN)"),
        ("BicyclePlant", "clamped to the range"))),
    Behaviour("no_stabilising_design", "tunables that give no stabilising design (every "
              "q_* zero)", _both("fmi2Warning"), "the step runs on the last valid tuning; the "
              "reason is logged", models=("LaneKeepingController",)),
    Behaviour("get_status", "fmi2GetStatus (fmi2DoStepStatus)",
              {"native": "fmi2Discard", "python": "fmi2Error"},
              "no status is available: fmi2DoStep is synchronous and never returns "
              "fmi2Pending"),
    Behaviour("last_successful_time", "fmi2GetRealStatus(fmi2LastSuccessfulTime)",
              _both("fmi2OK"), "the time reached by the last step"),
    Behaviour("foreign_guid", "fmi2Instantiate with another GUID", _both("NULL"),
              "no instance; the reason is logged"),
    Behaviour("model_exchange", "fmi2Instantiate for Model Exchange", _both("NULL"),
              "no instance: a co-simulation FMU only"),
)

#: What each kind of archive entry is (first match wins), per flavor.
FILES: dict[str, tuple[tuple[str, str], ...]] = {
    "native": (
        ("binaries/linux64/*.so", "x86_64 Linux, glibc 2.17 or newer; needs libc and libm"),
        ("binaries/win64/*.dll", "x86_64 Windows 10 or newer; needs KERNEL32 and the "
         "Universal C runtime"),
        ("binaries/darwin64/*.dylib", "one universal file: x86_64 macOS 10.15 or newer and "
         "arm64 macOS 11.0 or newer; needs libSystem"),
        ("sources/fmi2_framework.[ch]", "the model-free FMI 2.0 framework: every fmi2 "
         "function, the state machine, value arrays, FMU states"),
        ("sources/model.h", "the hooks a model implements for the framework"),
        ("sources/fw_vars.[ch]", "the variable table, generated from the one Python table"),
        ("sources/model_config.h", "the model's state type and input policy"),
        ("sources/*_model.c", "the glue between the framework and the model's core"),
        ("sources/*.[ch]", "the model's core, C99"),
        ("resources/scenarios/*.csv", "tables a String parameter can name (road, speed, "
         "outages)"),
        ("resources/*", "the resource folder"),
        ("documentation/index.html", "this page"),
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
    else:
        needs = ("The pythonfmu flavor: the lanekeep library and its slave script in "
                 f"{_code('resources/')}, run by CPython (3.10 or newer, with numpy and "
                 "scipy) through pythonfmu; needsExecutionTool=true. The native flavor of the "
                 "same model has the same variables, value references and numbers.")
    return (f"<p>{html.escape(description)}.</p>\n<p>{needs}</p>\n"
            f"<p>FMI 2.0 co-simulation; the other flavor of {html.escape(model)} has the same "
            "modelIdentifier, variable table and value references.</p>")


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


def _timing(model: str, flavor: str) -> str:
    mismatch = ("returns fmi2Warning" if flavor == "native" else
                "is logged as a warning, the step returning fmi2OK")
    return (
        "<p>fmi2DoStep(t, h) takes any communication step h > 0 (finite, crossing at most "
        "1000000 sample intervals of dt; canHandleVariableCommunicationStepSize=true). The "
        "step is cut at the sample instants t0 + k dt inside it; an instant within 1e-9 dt of "
        "a communication point is that communication point. "
        f"{html.escape(TIMING_MODEL.get(model, ''))} With h a whole multiple of dt this is "
        "n = h / dt whole model steps with the inputs held, bit for bit the numbers of a "
        "step of dt. The model time is counted, t0 + k dt + phase with k the sample "
        "intervals since the start time of fmi2SetupExperiment and phase the time since the "
        "last sample instant (0 at a multiple of dt), so no rounding accumulates over a run; "
        "fmi2GetRealStatus(fmi2LastSuccessfulTime) returns it and an FMU state holds it. A "
        f"step that starts at another currentCommunicationPoint runs from the counted time "
        f"and {mismatch}. The outputs at t0 are computed in fmi2ExitInitializationMode and "
        "change only in fmi2DoStep (no direct feedthrough).</p>")


def _behaviour(model: str, flavor: str) -> str:
    rows = [[html.escape(b.situation), _code(b.returns[flavor]), html.escape(b.effect)]
            for b in BEHAVIOUR if not b.models or model in b.models]
    return ("<p>Every refusal is logged with its reason, whatever loggingOn says; a refused "
            "call changes nothing.</p>\n" + _table(["situation", "returns", "what happens"],
                                                  rows))


def _enumerations(variables) -> str:
    enums: dict[EnumType, list[str]] = {}
    for v in variables:
        if v.enum is not None:
            enums.setdefault(v.enum, []).append(v.name)
    parts = []
    for enum, users in enums.items():
        parts.append(f"<h3>{html.escape(enum.name)} ({', '.join(map(_code, users))})</h3>\n"
                     f"<p>{html.escape(enum.description)}.</p>\n"
                     + _table(["value", "item", "meaning"],
                              [[str(v), _code(n), html.escape(d)] for n, v, d in enum.items]))
    return "\n".join(parts)


def variable_rows(variables, continuous_outputs: bool) -> list[list[str]]:
    rows = []
    for i, v in enumerate(variables):
        var: VarSpec = v
        start = "" if var.start is None else (f"{var.start:.6g}" if isinstance(var.start, float)
                                              else str(var.start))
        unit = var.unit or ""
        if var.display_unit:
            unit += f" (shown in {DISPLAY_UNITS[var.unit or ''][0]})"
        rows.append([str(i), _code(var.name), var.causality,
                     var.variability(continuous_outputs),
                     "Enumeration " + var.enum.name if var.enum is not None else var.type,
                     html.escape(unit), html.escape(start),
                     "" if var.min is None else f"{var.min:g}",
                     "" if var.max is None else f"{var.max:g}", html.escape(var.description)])
    return rows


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
    """``documentation/index.html`` of the ``flavor`` FMU of ``model`` whose archive has
    the entries ``entries`` (names)."""
    import markdown

    names = sorted(set(entries) | {"documentation/index.html"})
    body = [f"<h1>{html.escape(model)} ({FLAVOR_TITLE[flavor]})</h1>",
            _intro(model, flavor, description),
            "<h2>Files in this FMU</h2>", _table(["path", "what"], file_rows(flavor, names)),
            markdown.markdown(readme_sections(readme), extensions=["tables", "fenced_code"]),
            "<h2>Timing of fmi2DoStep</h2>", _timing(model, flavor),
            "<h2>Statuses and refusals</h2>", _behaviour(model, flavor)]
    if flavor == "python":
        body += ["<h2>Hosts</h2>", PYTHON_HOSTS.replace("&lt;model&gt;", html.escape(model))]
    body += ["<h2>Enumerations</h2>", _enumerations(variables),
             "<h2>Variables</h2>",
             _table(["vr", "name", "causality", "variability", "type", "unit", "start", "min",
                     "max", "description"], variable_rows(variables, continuous_outputs))]
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(model)}"
            f" ({FLAVOR_TITLE[flavor]})</title>"
            "<style>body{font-family:sans-serif;max-width:60em;margin:2em auto}"
            "table{border-collapse:collapse}td,th{border:1px solid #999;padding:2px 6px}"
            "code,pre{background:#f4f4f4}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n").encode()
