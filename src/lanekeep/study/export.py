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

The package holds one SSD per case. `SystemStructure.ssd` (what an importer runs by
default) is the `{first}` controller on the paper's road; every other case has its own
SSD at the package root (`pd.ssd`, `pd_barrier.ssd`, ..., `open_road.ssd`,
`test_track.ssd`), each binding exactly one parameter set per component, so SSP 1.0's
rule (all bindings of a component apply, in order, later ones win) gives that case.

The FMUs are native C99 (no Python, no runtime beyond the platform's C library):
binaries for linux64 (x86_64, glibc 2.17 or newer), win64 (Windows 10+, UCRT) and
darwin64 (one universal x86_64 + arm64 file) when the exporting machine has the
`ziglang` package, linux64 only otherwise; `sources/` (listed in modelDescription.xml)
compiles with any C99 compiler for any other target. `python/` holds the pythonfmu
flavor of both FMUs (same modelIdentifier and variables; it needs a CPython with numpy
and scipy on the target, see its `resources/lanekeep_python.cfg`).
Use a communication step of 0.04 s (or a multiple): the controller samples at
`dt = 0.04` s and refuses other steps.

The pythonfmu flavor in `python/` embeds Python. It needs CPython {python} with numpy
{numpy} and scipy {scipy} (the same major versions); nothing else
(python-control is not used by the FMUs).

* **In a host that is not Python** (Simulink, OMSimulator, libcosim, a C program) the
  FMU's loader starts the interpreter recorded in `resources/lanekeep_python.cfg`:
  `libpython` (override: `LANEKEEP_LIBPYTHON`), its prefix `home`
  (`LANEKEEP_PYTHONHOME`; checked before the interpreter starts: a home without the
  standard library of that libpython's version is an fmi2Error, never a host exit) and
  the site-packages `path` (`LANEKEEP_PYTHONPATH`). Only those site-packages are on
  `sys.path` (no user or system site-packages). If numpy or scipy is missing there, or
  of another major version, `fmi2Instantiate` returns NULL and logs why (with
  `loggingOn` false too).
* **In a Python host** (FMPy, or libcosimpy in Python) the FMU uses the host's
  interpreter and its `sys.path`; `LANEKEEP_PYTHONPATH`, if set, is appended. The host
  process must be able to import numpy and scipy; if it cannot, `fmi2Instantiate`
  returns NULL with an error naming the missing module and the paths searched.

Its binaries: linux64 (with the loader), win64 (pythonfmu's own). Both flavors are
co-simulation only (Model Exchange is refused).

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
libcosim runs `SystemStructure.ssd` (here `{first}` on `paper_road`). To run another
case, unpack the package, copy that case's SSD (e.g. `pd_barrier.ssd`) over
`SystemStructure.ssd` and give libcosim the folder, or write the package with it as the
default (`lanekeep export --default-set NAME`). Its fixed-step
algorithm is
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
    """Build and collect the integration package into ``out``; returns every file written.

    ``default_set`` is checked before anything is built, and the package is assembled in
    a staging folder (:func:`~lanekeep.study.output.staged`): on any refusal or failure
    ``out`` is left as it was.

    Raises
    ------
    SSPError
        ``default_set`` is not a controller parameter set of the package.
    """
    import sys

    import numpy
    import scipy

    from lanekeep.fmi.flavors import build_flavors
    from lanekeep.study.cases import CONTROLLER_SETS, PLANT_SETS, pack_flavors, ssp_files
    from lanekeep.study.output import staged

    out = Path(out)
    ssp_sources = ssp_files(default_set)            # refuses an unknown set: before building
    with staged(out) as stage:
        built = build_flavors(stage, project_root)  # native here, pythonfmu in python/
        # an SSP per flavor: LaneKeeping.ssp here, python/LaneKeeping.ssp
        ssp_dir = stage / "ssp"
        ssp_dir.mkdir()
        for name, data in ssp_sources.items():
            (ssp_dir / name).write_bytes(data)
        pack_flavors(ssp_dir, built, stage / "LaneKeeping.ssp")
        ref = stage / "reference"
        ref.mkdir()
        for folder in (project_root / "fmu_src" / "LaneKeepingController",
                       project_root / "plant_models" / "BicyclePlant"):
            for f in sorted(folder.glob("*.csv")):
                shutil.copy2(f, ref / f.name)
            shutil.copy2(folder / "readme.md", ref / f"{folder.name}.readme.md")
        (stage / "IMPORTING.md").write_text(GUIDE.format(
            sets=", ".join(list(CONTROLLER_SETS) + list(PLANT_SETS)), first=default_set,
            python=f"{sys.version_info[0]}.{sys.version_info[1]}",
            numpy=numpy.__version__, scipy=scipy.__version__))
        written = sorted(p.relative_to(stage) for p in stage.rglob("*") if p.is_file())
    return [out / p for p in written]
