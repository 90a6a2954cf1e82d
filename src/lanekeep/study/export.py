"""``lanekeep export``: everything an integrator needs, in one folder.

FMUs, the SSP package, the ``ssp/`` sources, the FMUs' reference CSVs and readmes,
and IMPORTING.md, a short guide to importing them into Simulink, OMSimulator and
libcosim.
"""

from __future__ import annotations

import shutil
from pathlib import Path

GUIDE = """# Importing the lanekeep FMUs and SSP

Files: `LaneKeepingController.fmu` and `BicyclePlant.fmu` (FMI 2.0 co-simulation),
`LaneKeeping.ssp` (SSP 1.0: both FMUs, their connections and the parameter sets
{sets}), `ssp/` (the same SSD and SSV files unpacked), `reference/` (each FMU's input
and expected output, FMI cross-check layout, and its readme).

The FMUs are native C99 (no Python, no runtime beyond the platform's C library):
binaries for linux64 (x86_64, glibc 2.17 or newer), win64 (Windows 10+, UCRT) and
darwin64 (one universal x86_64 + arm64 file) when the exporting machine has the
`ziglang` package, linux64 only otherwise; `sources/` (listed in modelDescription.xml)
compiles with any C99 compiler for any other target. `python/` holds the pythonfmu
flavor of both FMUs (same modelIdentifier and variables; it needs a CPython with numpy
and scipy on the target, see its `resources/lanekeep_python.cfg`).
Use a communication step of 0.04 s (or a multiple): the controller samples at
`dt = 0.04` s and refuses other steps.

## Simulink (FMU Import block)

1. Add an *FMU* block (Simulink Extras / FMU Import) and select
   `LaneKeepingController.fmu`; choose *Co-Simulation*. Set the block's sample time to
   0.04 s.
2. On the *Parameters* tab set the tunable parameters (`q_ey`, `R`, `N`, `e_ym`,
   `gamma`, `preview_enabled`, `barrier_enabled`, ...); they can change during the run.
3. The native FMU runs in process; only the pythonfmu flavor (`python/`) should run
   *out of process* (Advanced tab), so that its embedded interpreter cannot take MATLAB
   down.
4. Wire your vehicle's camera, preview and motion signals to the inputs (names and
   units in the block's input list, or in `reference/LaneKeepingController.readme.md`),
   and `delta` (front wheel, rad) to your steering actuator; `status` tells the mode.
5. To try the plant, add a second FMU block with `BicyclePlant.fmu` and connect
   same-name ports; `delta` closes the loop.

## OMSimulator

```
oms_setCommandLineOption("--suppressPath=true")
oms_importFile("LaneKeeping.ssp")          -- model name: LaneKeeping
oms_setFixedStepSize("LaneKeeping.LaneKeeping", 0.04)
oms_setResultFile("LaneKeeping", "lanekeeping.mat")
oms_instantiate("LaneKeeping"); oms_initialize("LaneKeeping")
oms_simulate("LaneKeeping"); oms_terminate("LaneKeeping"); oms_delete("LaneKeeping")
```
From Python (`pip install OMSimulator`) the same calls exist on `OMSimulator()`. Use
the master algorithm that steps the controller before the plant to avoid a one-step
delay; a parallel (Jacobi) master delays `delta` by one step.

## libcosim (Open Simulation Platform)

```python
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
ex = CosimExecution.from_ssp_file("LaneKeeping.ssp", step_size=40_000_000)  # ns
obs = CosimObserver.create_last_value(); ex.add_observer(obs)
ex.simulate_until(int(20e9))
```
libcosim applies each component's first parameter binding (here `{first}` and
`paper_road`); to run another case, reorder the bindings in the SSD (`lanekeep
export --default-set NAME` writes the package that way). Its fixed-step algorithm is
Jacobi: `delta` reaches the plant one step later than with lanekeep's orchestrator
(`lanekeep simulate --algorithm jacobi` reproduces libcosim's run exactly).

## FMPy

```
lanekeep simulate LaneKeeping.ssp --parameter-set pd_barrier --stop-time 20 --out out
```
or, from Python, `lanekeep.system.cosim.simulate_system(controller_fmu, plant_fmu, 20.0)`.
FMPy's own `fmpy.ssp.simulate_ssp` also runs the package (Jacobi, all connectors start
at 0, parameter sets must be passed by the caller).
"""


def export(out: Path, project_root: Path, default_set: str = "preview") -> list[Path]:
    """Build and collect the integration package into ``out``; returns the files."""
    from lanekeep.fmi.flavors import build_flavors
    from lanekeep.study.cases import CONTROLLER_SETS, PLANT_SETS, pack_flavors, ssp_files

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    built = build_flavors(out, project_root)        # native here, pythonfmu in python/
    ssp_dir = out / "ssp"
    ssp_dir.mkdir(exist_ok=True)
    for name, data in ssp_files(default_set).items():
        (ssp_dir / name).write_bytes(data)
    pkg = pack_flavors(ssp_dir, built, out / "LaneKeeping.ssp")
    ref = out / "reference"
    ref.mkdir(exist_ok=True)
    files = [*built["native"].values(), *built["python"].values(), pkg]
    for folder in (project_root / "fmu_src" / "LaneKeepingController",
                   project_root / "plant_models" / "BicyclePlant"):
        for f in sorted(folder.glob("*.csv")):
            files.append(Path(shutil.copy2(f, ref / f.name)))
        files.append(Path(shutil.copy2(folder / "readme.md", ref / f"{folder.name}.readme.md")))
    guide = out / "IMPORTING.md"
    guide.write_text(GUIDE.format(sets=", ".join(list(CONTROLLER_SETS) + list(PLANT_SETS)),
                                  first=default_set))
    files.append(guide)
    return files
