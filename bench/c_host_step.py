#!/usr/bin/env python3
"""One communication step of each native FMU in a minimal C host (``bench/c_host_step.c``):
all Real inputs set in one fmi2SetReal, fmi2DoStep, all Real outputs got in one
fmi2GetReal (and the FMI 3.0 builds of both in ``bench/c_host_step3.c``: one fmi3SetFloat64
of the inputs, the preview array included), against the trivial FMU (y = u) built by the
same pipeline and against a
Reference-FMUs-style feedthrough with the controller's 116 Real inputs
(``bench/Feedthrough/feedthrough.c``, written here, compiled with -O2: the floor of taking
116 values and stepping), in interleaved rounds; the ratios are per round, then the median.

Usage: python bench/c_host_step.py [--steps 200000] [--rounds 15] [--fmus DIR]
                                  [--baseline DIR] [--set-only]
(default: the native FMUs built here into a temporary folder, linux64 with cc; --baseline:
another build's pair, e.g. of an older commit, timed in the same rounds, with its ratio;
--set-only: time the fmi2SetReal of all inputs alone, the input path).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import subprocess
import tempfile
from pathlib import Path

from fmpy import extract, read_model_description

from lanekeep.fmi.build import fmi_headers
from lanekeep.fmi.flavors import build_native_pair
from lanekeep.fmi.native_build import build_trivial
from lanekeep.fmi.native_build3 import build_fmi3_pair

HERE = Path(__file__).resolve().parent


def host(tmp: Path, name: str = "c_host_step") -> Path:
    """The C host ``bench/<name>.c`` (c_host_step: FMI 2.0, c_host_step3: FMI 3.0)."""
    exe = tmp / name
    subprocess.run([shutil.which("cc") or "cc", "-std=c99", "-O2", "-Wall", "-Wextra",
                    "-Werror", "-I", str(fmi_headers()), "-o", str(exe),
                    str(HERE / f"{name}.c"), "-ldl"], check=True)
    return exe


def argv_of3(exe: Path, fmu: Path, into: Path, steps: int, rounds: int) -> list[str]:
    """The FMI 3.0 host's arguments: Float64 inputs and outputs, arrays by their size."""
    md = read_model_description(str(fmu))
    d = Path(extract(str(fmu), str(into)))

    def group(causality: str) -> list[str]:
        vs = [v for v in md.modelVariables if v.type == "Float64" and v.causality == causality]
        size = sum(math.prod(int(x.start) for x in v.dimensions) if v.dimensions else 1
                   for v in vs)
        return [str(len(vs)), str(size), *(str(v.valueReference) for v in vs)]

    ident = md.coSimulation.modelIdentifier
    return [str(exe), str(d / "binaries" / "x86_64-linux" / f"{ident}.so"),
            md.instantiationToken, str(d / "resources") + "/", str(steps), str(rounds),
            str(md.defaultExperiment.stepSize if md.defaultExperiment and
                md.defaultExperiment.stepSize else 0.04), *group("input"), *group("output")]


def feedthrough(tmp: Path, n_in: int = 116, check: bool = False) -> Path:
    """The feedthrough FMU (``n_in`` Real inputs, y = u[0]) compiled here with -O2; with
    ``check`` each input is also checked finite and within its range at set time."""
    import zipfile

    d = tmp / f"feedthrough{int(check)}"
    (d / "binaries" / "linux64").mkdir(parents=True)
    subprocess.run([shutil.which("cc") or "cc", "-std=c99", "-O2", "-Wall", "-Wextra",
                    "-Werror", "-shared", "-fPIC", f"-DFT_NIN={n_in}", f"-DFT_CHECK={int(check)}", "-I",
                    str(fmi_headers()), "-o", str(d / "binaries" / "linux64" / "Feedthrough.so"),
                    str(HERE / "Feedthrough" / "feedthrough.c")], check=True)
    inputs = "".join(f'<ScalarVariable name="u[{i}]" valueReference="{i}" causality="input" '
                     f'variability="continuous"><Real start="0"/></ScalarVariable>'
                     for i in range(n_in))
    (d / "modelDescription.xml").write_text(
        '<?xml version="1.0" encoding="UTF-8"?><fmiModelDescription fmiVersion="2.0" '
        'modelName="Feedthrough" guid="{feedthrough}" numberOfEventIndicators="0">'
        '<CoSimulation modelIdentifier="Feedthrough"/><DefaultExperiment stepSize="0.04"/>'
        f'<ModelVariables>{inputs}<ScalarVariable name="y" valueReference="{n_in}" '
        'causality="output" variability="continuous" initial="calculated"><Real/>'
        '</ScalarVariable></ModelVariables><ModelStructure><Outputs>'
        f'<Unknown index="{n_in + 1}"/></Outputs></ModelStructure></fmiModelDescription>')
    fmu = tmp / f"Feedthrough{int(check)}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        for f in sorted(d.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(d).as_posix())
    return fmu


def argv_of(exe: Path, fmu: Path, into: Path, steps: int, rounds: int) -> list[str]:
    md = read_model_description(str(fmu))
    d = Path(extract(str(fmu), str(into)))
    ident = md.coSimulation.modelIdentifier
    reals = [v for v in md.modelVariables if v.type == "Real"]
    vin = [str(v.valueReference) for v in reals if v.causality == "input"]
    vout = [str(v.valueReference) for v in reals if v.causality == "output"]
    return [str(exe), str(d / "binaries" / "linux64" / f"{ident}.so"), ident, md.guid,
            (d / "resources").as_uri(), str(steps), str(rounds),
            str(md.defaultExperiment.stepSize if md.defaultExperiment and
                md.defaultExperiment.stepSize else 0.04),
            str(len(vin)), *vin, str(len(vout)), *vout]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--fmus", default=None)
    ap.add_argument("--baseline", default=None, help="folder of another native pair")
    ap.add_argument("--set-only", action="store_true", help="time fmi2SetReal alone")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        exe = host(tmp)
        if a.fmus:
            pair = {"controller": Path(a.fmus) / "LaneKeepingController.fmu",
                    "plant": Path(a.fmus) / "BicyclePlant.fmu"}
        else:
            pair = build_native_pair(tmp / "native", cross=False)
        fmus = {"trivial (1 in, 1 out)": build_trivial(tmp / "trivial"),
                "feedthrough (116 in, 1 out)": feedthrough(tmp),
                "feedthrough, inputs checked": feedthrough(tmp, check=True),
                "controller": pair["controller"], "plant (model 0)": pair["plant"]}
        if a.baseline:
            fmus["baseline controller"] = Path(a.baseline) / "LaneKeepingController.fmu"
            fmus["baseline plant (model 0)"] = Path(a.baseline) / "BicyclePlant.fmu"
        cmds = {n: argv_of(exe, f, tmp / f"x{i}", a.steps, 1)
                for i, (n, f) in enumerate(fmus.items())}
        exe3 = host(tmp, "c_host_step3")
        pair3 = build_fmi3_pair(tmp / "fmi3", cross=False)
        for n, f in (("controller, FMI 3.0", pair3["controller"]),
                     ("plant (model 0), FMI 3.0", pair3["plant"])):
            cmds[n] = argv_of3(exe3, f, tmp / f"x3{len(cmds)}", a.steps, 1)
        got: dict[str, list[float]] = {n: [] for n in cmds}
        for _ in range(a.rounds):                 # interleaved: one round of each in turn
            for n, cmd in cmds.items():
                env = {**os.environ, "C_HOST_SET_ONLY": "1" if a.set_only else "0"}
                got[n].append(float(subprocess.run(cmd, check=True, capture_output=True,
                                                   text=True, env=env).stdout.split()[0]))
    floor = got["trivial (1 in, 1 out)"]
    baselines = {n: n.removeprefix("baseline ") for n in got if n.startswith("baseline ")}
    what = "set the inputs" if a.set_only else "set inputs, step, get outputs"
    print(f"{a.rounds} interleaved rounds of {a.steps} steps; median us per step ({what})")
    for n, v in got.items():
        ratio = statistics.median(x / f for x, f in zip(v, floor))
        print(f"  {n:24} {statistics.median(v):7.3f} us  ({ratio:.2f}x the trivial FMU)")
    for name in ("feedthrough (116 in, 1 out)", "feedthrough, inputs checked"):
        ratio = statistics.median(x / f for x, f in zip(got["controller"], got[name]))
        print(f"  controller: {ratio:.2f}x the {name} (median of per-round ratios)")
    for v3, v2 in (("controller, FMI 3.0", "controller"),
                   ("plant (model 0), FMI 3.0", "plant (model 0)")):
        ratio = statistics.median(x / y for x, y in zip(got[v3], got[v2]))
        print(f"  {v3}: {ratio:.2f}x the FMI 2.0 build's time (median of per-round ratios)")
    for base, new in baselines.items():
        speedup = statistics.median(b / x for b, x in zip(got[base], got[new]))
        print(f"  {new}: {speedup:.2f}x faster than the baseline (median of per-round ratios)")


if __name__ == "__main__":
    main()
