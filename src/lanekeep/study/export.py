"""``lanekeep export``: everything an integrator needs, in one folder.

FMUs and their SSP package per flavor (``LaneKeeping.ssp`` native, ``python/`` the
pythonfmu FMUs and their own ``LaneKeeping.ssp``), the FMI 3.0 build of the native pair
(``fmi3/``, :mod:`lanekeep.fmi.native_build3`), the ``ssp/`` sources, the FMUs'
reference CSVs and readmes, and IMPORTING.md (:data:`GUIDE`): step by step for FMPy and
libcosim (tested), Simulink, OMSimulator, Dymola and CANoe (from their documentation).
"""

from __future__ import annotations

import shutil
from pathlib import Path

GUIDE = """# Importing the lanekeep FMUs and SSP

## What is here

* `LaneKeepingController.fmu`, `BicyclePlant.fmu`: FMI 2.0 co-simulation, native C99,
  no runtime beyond the platform's C library;
* `LaneKeeping.ssp`: SSP 1.0, the SSDs and parameter sets and the two native FMUs they
  bind, nothing else;
* `python/LaneKeepingController.fmu`, `python/BicyclePlant.fmu`: the pythonfmu flavor
  (same modelIdentifier, variables and value references; needs CPython);
* `python/LaneKeeping.ssp`: the same SSDs and sets with the pythonfmu pair;
* `fmi3/LaneKeepingController.fmu`, `fmi3/BicyclePlant.fmu`: the native pair as FMI 3.0
  co-simulation FMUs, from the same C sources (section "FMI 3.0" below; no SSP);
* `ssp/`: the SSD and SSV files unpacked;
* `reference/`: each FMU's input and expected output (FMI cross-check layout) and its
  readme with the variable table.

Each package holds one FMU of each name, the one its SSDs bind: a tool that flattens
paths when it unpacks takes the right one. Use `LaneKeeping.ssp` unless you need the
Python flavor.

The parameter sets: {sets}. Each case has its own SSD at the package root:
`SystemStructure.ssd` (what an importer runs by default) is the `{first}` controller on
the paper's road; every other controller case is `<case>.ssd` on the paper's road, and
`open_road.ssd` and `test_track.ssd` put the `{first}` controller on those roads, each
stopping at the end of its road. Each SSD binds exactly one parameter set per component,
so SSP 1.0's rule (all bindings of a component apply, in order, later ones win) gives
that case.

The native binaries: linux64 (x86_64, glibc 2.17 or newer), win64 (Windows 10+, UCRT)
and darwin64 (one universal x86_64 + arm64 file) when the exporting machine has the
`ziglang` package, linux64 only otherwise; `sources/` (listed in modelDescription.xml)
compiles with any C99 compiler for any other target. Both flavors are co-simulation
only (Model Exchange is refused).

<!-- timing -->
## Timing

Any host communication step works, and it may change from call to call (both FMUs declare
`canHandleVariableCommunicationStepSize="true"`). With Δτ = `dt` = 0.04 s and the sample
instants t_k = t0 + k·Δτ (two times closer than 1e-9·Δτ are one instant):

* **the controller is a sampled system**: its k-th sample is taken at t_k with the inputs
  the host set before the `fmi2DoStep` whose step contains t_k; its outputs hold until
  the next sample. A step between two instants changes nothing; a step that straddles
  instants takes those samples there (with that step's inputs), and its outputs are the
  last sample's. A 1 ms host sees `delta` change once every 40 ms;
* **the plant integrates any step** with `delta` held over it (model 0 by its exact
  discretisation over each part of a Δτ, model 1 by RK4 in sub-steps no longer than those
  of a whole Δτ); its camera measures at the sample instants only, as at a 40 ms step;
* **a step that divides Δτ** (1, 2, 5, 10, 20 or 40 ms) gives the 40 ms closed loop at the
  sample instants (equal to 1e-9 with model 0); a step that is a whole multiple of Δτ runs
  that many samples, bit for bit. A step that does not divide Δτ (25 ms, 0.1 s) makes the
  controller see inputs up to one host step old and the plant get `delta` at the host's
  next point: the loop is delayed by that much (on the paper's road, e_y differs by 1.9 cm at
  25 ms). Choose a step that divides 0.04 s;
* refused (`fmi2Error`, logged): a step <= 0 or not finite.
<!-- /timing -->

## Wiring

The controller has 116 scalar inputs; the plant has 124 outputs, the same 116 names and
8 more (`true_e_y`, `true_e_phi`, `X`, `Y`, `psi`, `s`, `curvature`, `a_y`, for
evaluation). Every controller input comes from the plant output of the same name, and
the controller's `delta` goes back to the plant's `delta` (117 connections, as in the
SSDs). The inputs, in three groups:

* camera, 6 per marker (12): `left_ey`, `left_ephi`, `left_c`, `left_dc`,
  `left_quality`, `left_range` and the same six `right_*` (m, rad, 1/m, 1/m2, 1, m):
  the lane camera's marker polynomial at the camera (Eqs. 1-2), quality 0 = not
  detected;
* motion (3): `vx`, `yaw_rate`, `vy` (m/s, rad/s, m/s): the vehicle's speed, yaw rate
  and lateral velocity (body frame, left positive);
* preview (101): `c_preview[0]` ... `c_preview[100]` (1/m): the road curvature j
  controller steps (j * 0.04 s at the current speed) ahead, from the map.

The names follow FMI 2.0's *structured* naming convention (`variableNamingConvention=
"structured"`), so `c_preview[j]` is element j of an array `c_preview` (index 0 first,
0-based as in the name); the preview window is `N + 1` of them (`N` = 50 by default).
Outputs: `delta` (front-wheel angle, rad, left positive) to your steering actuator, or
`steering_wheel_angle`; `status` (0 ok, 1 one lane side, 2 lane lost, 3 below `v_min`,
4 input rejected); `h`, `barrier_active` and the estimates for logging.

## Parameter sets and String parameters

`open_road.ssv` and `test_track.ssv` set `road_type = 2` and name the road, the speed
profile and the marker outages twice: as String parameters (`road_table`,
`speed_table`, `outage_table`, CSV files inside the plant FMU's `resources/scenarios/`)
and as the Integer `scenario` (1 open road, 2 test track), which gives the same files to
whichever of the three Strings is empty. A tool that applies the SSV's Real, Integer
and Boolean values but not its Strings (OMSimulator, below) therefore runs the same case
(tested: the same record, bit for bit, in both flavors). Without `scenario` (a set of
your own with `road_type = 2`) such a tool leaves the three empty, and the plant refuses
the run in `fmi2ExitInitializationMode` (fmi2Error, logged: "road_type 2 needs
road_table, the name of a CSV (s, curvature)"); set them in that tool, e.g.
`road_table = "scenarios/open_road_road.csv"`, `speed_table =
"scenarios/open_road_speed.csv"`, `outage_table = "scenarios/open_road_outages.csv"`,
or set `scenario`. Every other case (the controller cases on the paper's road) has no
String parameter.

## FMPy (tested)

The lanekeep command line runs the package with its FMPy-based orchestrator
(Gauss-Seidel: the controller, then the plant; `--algorithm jacobi` as libcosim):

```
lanekeep simulate LaneKeeping.ssp --parameter-set pd_barrier --stop-time 20 --out out
lanekeep simulate LaneKeeping.ssp --parameter-set open_road          # a plant set or an SSD
lanekeep simulate LaneKeeping.ssp --set controller.R=500 --set plant.vx0=15 \\
    --output-variables delta,true_e_y --output-file run.csv
lanekeep simulate python/LaneKeeping.ssp                           # the pythonfmu pair
```

`--parameter-set` takes a controller set, a plant set or an SSD's name (its two sets and
its stop time); `--set` values are checked against the FMU's variable (a parameter, its
type and range) before the run. From Python: `lanekeep.system.ssp.run_ssp(path,
case="pd_barrier")`.

FMPy's own `fmpy.ssp.simulate_ssp` runs the package too (tested on
`SystemStructure.ssd`):

```python
from fmpy.ssp.simulation import simulate_ssp
result = simulate_ssp("LaneKeeping.ssp", stop_time=20.0, step_size=0.04)
```

It is a Jacobi master that starts every connector at 0, and it does not apply the SSD's
parameter bindings: the FMUs run at their start values (the paper's road; the
controller with preview and barrier on, the `preview_barrier` case) unless you pass
values. Each FMU alone:
`fmpy.simulate_fmu("BicyclePlant.fmu", stop_time=20, output_interval=0.04)` (tested).

## libcosim (Open Simulation Platform; tested with libcosimpy 0.0.6)

```python
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
ex = CosimExecution.from_ssp_file("LaneKeeping.ssp", step_size=40_000_000)  # ns
obs = CosimObserver.create_last_value(); ex.add_observer(obs)
ex.simulate_until(int(20e9))
```

libcosim runs `SystemStructure.ssd` (here `{first}` on `paper_road`), all its parameter
bindings applied, at the step of the OSP annotation. To run another case, unpack the
package, copy that case's SSD (e.g. `pd_barrier.ssd`) over `SystemStructure.ssd` and
give libcosim the folder, or write the package with it as the default (`lanekeep export
--default-set NAME`). Its fixed-step algorithm is Jacobi: `delta` reaches the plant one
step later than with lanekeep's default master (`lanekeep simulate --algorithm jacobi`
reproduces libcosim's run exactly; tested).

## Simulink (FMU Import block; written from MathWorks' documentation, not run)

1. Add an *FMU* block (Simulink Extras / FMU Import) and enter
   `LaneKeepingController.fmu` as the FMU name; it is a co-simulation FMU.
2. Set the block's *communication step size* (its Simulation tab) to 0.04 s. Simulink
   exchanges values with the FMU at that step; with a fixed-step solver it must be a
   whole multiple of the solver's step.
3. On the *Parameters* tab set the tunable parameters (`q_ey`, `R`, `N`, `e_ym`,
   `gamma`, `preview_enabled`, `barrier_enabled`, ...); see `reference/` for all.
4. Inputs: with the structured naming convention the block can present `c_preview[0]`
   ... `c_preview[100]` as one vector port `c_preview` of 101 elements (element 1 in
   MATLAB's 1-based indexing is `c_preview[0]`) beside 15 scalar ports for the camera
   and motion inputs (our reading of the block's documentation; check the ports your
   release shows). Feed the preview from a 101-wide signal (a Mux, or your map's
   array); if the block shows a bus port instead, create its bus object with
   `fmudialog.createBusType` and drive it with a non-virtual bus.
5. Wire `delta` (rad) to your steering actuator; `status` tells the mode.
6. To try the plant, add a second FMU block with `BicyclePlant.fmu` (the same
   communication step), connect each controller input to the plant output of the same
   name, `c_preview` vector to `c_preview` vector, and `delta` back.
7. The native FMUs run in process. The pythonfmu flavor (`python/`) should run *out of
   process* (the block's Advanced tab), so that its embedded interpreter cannot take
   MATLAB down.

## OMSimulator (written from its documentation and source, not run)

Every SSD carries OMSimulator's own `org.openmodelica` annotation beside OSP's (OMSimulator
reads the system type and master from it): a weakly coupled system with the fixed-step
master `oms-ma` at 0.04 s.

```
oms_setCommandLineOption("--suppressPath=true")
oms_importFile("LaneKeeping.ssp")          -- model LaneKeeping, system LaneKeeping
oms_setResultFile("LaneKeeping", "lanekeeping.mat")
oms_setStopTime("LaneKeeping", 20.0)
oms_instantiate("LaneKeeping"); oms_initialize("LaneKeeping")
oms_simulate("LaneKeeping"); oms_terminate("LaneKeeping"); oms_delete("LaneKeeping")
```

The same calls exist on `OMSimulator()` from Python (`pip install OMSimulator`). The
package's other SSDs are the model's variants (`oms_listVariants`,
`oms_activateVariant`). OMSimulator does not apply String parameters from an SSV;
`open_road.ssd` and `test_track.ssd` still run their roads through the plant's Integer
`scenario` ("Parameter sets and String parameters"). Tables of your own are set before
`oms_initialize`, e.g. `oms_setString("LaneKeeping.LaneKeeping.plant.road_table",
"scenarios/open_road_road.csv")`.

## Dymola (from the FMI chapter of Dymola's User Manual; not run)

1. *File > Import > FMU*, select `LaneKeepingController.fmu` and prefer co-simulation.
   Dymola writes a Modelica block wrapping the FMU; with the structured declaration of
   variables, `c_preview[0]` ... `c_preview[100]` become one array input of 101
   elements (Modelica indices 1 to 101).
2. Set the wrapper's communication step to 0.04 s (a parameter of the generated
   block; its name depends on the Dymola version).
3. Import `BicyclePlant.fmu` the same way, connect the same-name inputs and outputs
   (the arrays as arrays) and `delta` back, and set parameters on the wrapper blocks.

## CANoe (from Vector's documentation; not run)

CANoe imports an FMU into its simulation setup; the FMU's variables become system
variables (a namespace per FMU) and CANoe steps the FMU at the step configured for it:
set 0.04 s. Map the
controller's inputs to the system variables of your camera, map or vehicle model (or to
the plant FMU's outputs of the same name), and `delta` to your actuator. Use the native
FMU (win64 or linux64); the pythonfmu flavor needs a CPython on the CANoe host. We have
not checked how CANoe presents `c_preview[*]` (as 101 scalars or an array).

## The pythonfmu flavor (`python/`)

It embeds Python: CPython {python} with numpy {numpy} and scipy {scipy} (the same
major versions); nothing else (python-control is not used by the FMUs). Its binaries:
linux64 (with lanekeep's loader), win64 (pythonfmu's own).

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

## FMI 3.0 (`fmi3/`)

The same two models, the same C model code and variable table, built against an FMI 3.0
framework: the numbers are those of the FMI 2.0 native pair, bit for bit (tested on every
SSD's case and a noisy camera, at 40 ms and 10 ms host steps). What FMI 3.0 changes:

* `c_preview` is one `Float64` array of 101 elements (`<Dimension start="101"/>`),
  input of the controller and output of the plant: one value reference, 101 values per
  `fmi3GetFloat64`/`fmi3SetFloat64` (nValues must be 101 per array);
* the modes and statuses are `Enumeration` variables (`status`, `safeguard_mode`,
  `preview_source`; the plant's `model`, `road_type`, `road_direction`, `scenario`),
  read and written with `fmi3GetInt64`/`fmi3SetInt64`; the other Integers (`N`, `N_max`,
  `seed`, `last_set_refused`) are `Int32`, Real is `Float64`;
* every scalar keeps its FMI 2.0 value reference; `c_preview` has the one of
  `c_preview[0]` (the next 100 are unused); `time` (the independent variable) is one past
  the table;
* `terminalsAndIcons/terminalsAndIcons.xml` groups the wiring: `left_marker` and
  `right_marker` (the six marker signals each), `motion` (`vx`, `yaw_rate`, `vy`) and
  `preview` (`c_preview`), on the controller's inputs and the plant's outputs alike;
* units, display units (deg, deg/s, km/h), ranges, starts, the timing of any host step
  and every refusal are those of the FMI 2.0 FMUs; the FMUs have no Event Mode, clocks or
  Configuration Mode (instantiate with `eventModeUsed = false`), and an FMU state is
  get/set/serialised as in FMI 2.0 (`canGetAndSetFMUState`, `canSerializeFMUState`);
* binaries: `x86_64-linux` (glibc 2.17 or newer), with the `ziglang` package also
  `x86_64-windows`, `x86_64-darwin` and `aarch64-darwin` (FMI 3.0 has a folder per
  architecture); `sources/buildDescription.xml` lists the C99 files of `sources/`.

There is no SSP package of the FMI 3.0 pair (the SSPs bind the FMI 2.0 pair); wire it
by name as under "Wiring": 16 connections (12 marker signals, 3 motion signals, the
`c_preview` array) and `delta` back.

**FMPy (tested)**. The orchestrator's FMI 3.0 path (Gauss-Seidel at a fixed step, the
same calls as the FMI 2.0 master):

```python
from lanekeep.system.cosim3 import simulate_system3
from lanekeep.study.cases import CONTROLLER_SETS, PLANT_SETS
df = simulate_system3("fmi3/LaneKeepingController.fmu", "fmi3/BicyclePlant.fmu", 20.0,
                      controller_parameters=CONTROLLER_SETS["preview_barrier"],
                      plant_parameters=PLANT_SETS["paper_road"])
```

Each FMU alone: `fmpy.simulate_fmu("fmi3/BicyclePlant.fmu", stop_time=20,
output_interval=0.04)` (tested); `fmpy.fmi3.FMU3Slave` for your own loop
(`instantiate()`, `enterInitializationMode(startTime=0.0)`, `setFloat64(...)`,
`exitInitializationMode()`, `doStep(t, 0.04)`). `python -m fmpy validate` reports no
problem on either FMU. `lanekeep simulate`, the SSPs and the sweeps run the FMI 2.0 pair
only.

**Simulink (written from MathWorks' documentation, not run).** The FMU Import block of
the releases that import FMI 3.0 co-simulation FMUs takes `fmi3/LaneKeepingController.fmu`
as in the Simulink section above; `c_preview` is then a 101-element vector port and the
Enumerations appear as integer (or enumerated) signals. Use a communication step that
divides 0.04 s. Check that your release lists FMI 3.0 co-simulation import; otherwise use
the FMI 2.0 FMUs.

**Dymola (from its User Manual's FMI chapter; not run).** *File > Import > FMU* of a
Dymola version with FMI 3.0 import writes a wrapper block in which `c_preview` is a
Modelica array `Real c_preview[101]` (indices 1 to 101) and each Enumeration a Modelica
enumeration or Integer; connect and parametrise as in the Dymola section above.

**OMSimulator (from its documentation; not run).** Versions that import FMI 3.0 FMUs add
them as sub-models (`oms_addSubModel("model.root.controller",
"fmi3/LaneKeepingController.fmu")`) in a weakly coupled system with a fixed-step master of
0.04 s; connect the 16 signals and `delta` with `oms_addConnection` (the array as
`c_preview`, or per element, as your version shows it). The packaged SSPs do not carry
the FMI 3.0 pair. Older OMSimulator versions import FMI 2.0 only: use the SSP then.

## What was run

FMPy (the orchestrator, `simulate_ssp`, `simulate_fmu`) and libcosim (libcosimpy 0.0.6)
run these packages in lanekeep's tests; the FMI 3.0 pair runs in FMPy (`FMU3Slave`, the
orchestrator's `cosim3`, `simulate_fmu`) only. Simulink, OMSimulator, Dymola and CANoe
were not run, with either FMI version: their sections follow those tools' documentation
(and OMSimulator's source for its annotation) and may differ in your version.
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

    from lanekeep.fmi.flavors import build_flavors, cross_available
    from lanekeep.fmi.native_build3 import build_fmi3_pair
    from lanekeep.study.cases import CONTROLLER_SETS, PLANT_SETS, pack_flavors, ssp_files
    from lanekeep.study.output import staged

    out = Path(out)
    ssp_sources = ssp_files(default_set)            # refuses an unknown set: before building
    with staged(out) as stage:
        built = build_flavors(stage, project_root)  # native here, pythonfmu in python/
        build_fmi3_pair(stage / "fmi3", cross=cross_available())   # FMI 3.0 in fmi3/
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
