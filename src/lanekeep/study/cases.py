"""The paper's tuning and cases, defined once: the library, the SSP and the sweeps use these.

* :data:`PAPER_TUNING` is :class:`~lanekeep.control.controller.Tuning`'s defaults: Q =
  diag(1, 0, 1, 0), R = 1000, N = 50 (the paper does not give Q and R; README, "Tuning
  used"), barrier γ = 4, e_ym = 0.3 m, e_φm = 15°, ε = 0, curvature-sample preview.
* :data:`CONTROLLER_CASES`: the four cases of Fig. 6 and six more, as tunings (with
  :data:`CASE_SETUPS` for the robust safeguard's cases; :func:`case_scenario` applies
  both to a library scenario).
* :data:`CONTROLLER_SETS` / :data:`PLANT_SETS`: the same as FMU parameter values (names of
  the FMUs' variables, mapped through their fields), which the SSP package carries.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from lanekeep.control.controller import PreviewSource, Setup, Tuning
from lanekeep.control.modes import SafeguardMode
from lanekeep.errors import ParameterError
from lanekeep.fmi.variables import CONTROLLER_VARIABLES, PLANT_VARIABLES, values_of
from lanekeep.sim.loop import Scenario
from lanekeep.study.scenarios import SCENARIOS
from lanekeep.system import ssp

PAPER_TUNING = Tuning()

#: The four cases of Fig. 6, in the paper's order.
FIG6_CASES: tuple[str, ...] = ("preview", "pd", "pd_barrier", "preview_barrier")

#: Controller cases: Fig. 6, the tight bound (e_ym = 0.1 m), Eq. (22) from the camera, the
#: robust and the measurement-robust safeguard behind preview and PD, and the tracking
#: design alone and with them.
CONTROLLER_CASES: dict[str, Tuning] = {
    "preview": replace(PAPER_TUNING, preview_enabled=True, barrier_enabled=False),
    "pd": replace(PAPER_TUNING, preview_enabled=False, barrier_enabled=False),
    "pd_barrier": replace(PAPER_TUNING, preview_enabled=False, barrier_enabled=True),
    "preview_barrier": replace(PAPER_TUNING, preview_enabled=True, barrier_enabled=True),
    "tight_bound": replace(PAPER_TUNING, preview_enabled=True, barrier_enabled=True, e_ym=0.1),
    "preview_camera": replace(PAPER_TUNING, preview_enabled=True, barrier_enabled=False,
                              preview_source=PreviewSource.CAMERA),
    # issue 13: the robust safeguard (its mode in CASE_SETUPS) and the tracking design
    "preview_robust": replace(PAPER_TUNING, preview_enabled=True, barrier_enabled=True),
    "pd_robust": replace(PAPER_TUNING, preview_enabled=False, barrier_enabled=True),
    "tracking": replace(PAPER_TUNING, preview_enabled=True, barrier_enabled=False,
                        tracking=True),
    "tracking_robust": replace(PAPER_TUNING, preview_enabled=True, barrier_enabled=True,
                               tracking=True),
    # issue 23: the measurement-robust safeguard (its mode in CASE_SETUPS)
    "preview_measurement": replace(PAPER_TUNING, preview_enabled=True, barrier_enabled=True),
    "pd_measurement": replace(PAPER_TUNING, preview_enabled=False, barrier_enabled=True),
    "tracking_measurement": replace(PAPER_TUNING, preview_enabled=True, barrier_enabled=True,
                                    tracking=True),
}

#: Setup fields of the cases whose fixed parameters differ from the paper's setup: the
#: robust safeguard (lanekeep.control.robust_barrier) and the measurement-robust one
#: (lanekeep.control.measurement_safeguard) at their default bounds.
CASE_SETUPS: dict[str, dict] = {
    **{name: {"safeguard_mode": SafeguardMode.ROBUST}
       for name in ("preview_robust", "pd_robust", "tracking_robust")},
    **{name: {"safeguard_mode": SafeguardMode.MEASUREMENT}
       for name in ("preview_measurement", "pd_measurement", "tracking_measurement")}}


def _setup_values(name: str) -> dict:
    """FMU values of the setup fields ``CASE_SETUPS[name]`` changes (none for most)."""
    changed = CASE_SETUPS.get(name, {})
    setup = replace(Setup(), **changed)
    specs = [v for v in CONTROLLER_VARIABLES
             if v.field is not None and v.field.split(".")[1] in changed]
    return {k: int(v) if isinstance(v, SafeguardMode) else v
            for k, v in values_of(specs, {"setup": setup}).items()}


def case_scenario(scenario: Scenario, name: str) -> Scenario:
    """``scenario`` (the library's) run by controller case ``name``: its tuning and, for
    the robust cases, its setup fields."""
    if name not in CONTROLLER_CASES:
        raise ParameterError(f"no controller case {name!r}; valid: {', '.join(CONTROLLER_CASES)}")
    return replace(scenario, tuning=CONTROLLER_CASES[name],
                   setup=replace(scenario.setup, **CASE_SETUPS.get(name, {})))


def _scenario_item(name: str) -> int:
    """The plant's ``scenario`` value whose built-in tables are scenario ``name``'s."""
    from lanekeep.fmi.variables import SCENARIO_TABLES
    return next(v for n, v, _ in SCENARIO_TABLES.items if n == name)


#: The controller cases as FMU parameter values.
CONTROLLER_SETS: dict[str, dict] = {
    name: {**values_of(CONTROLLER_VARIABLES, {"tuning": t}), **_setup_values(name)}
    for name, t in CONTROLLER_CASES.items()}

#: Plant parameter sets: the paper's road (Section 5.B) and the scenario library's roads.
#: The tabulated roads name their tables twice: as the String parameters and as the
#: built-in ``scenario`` (the same files), so a host that applies no String parameter of an
#: SSV (OMSimulator) runs the same case.
PLANT_SETS: dict[str, dict] = {
    "paper_road": SCENARIOS["paper"].plant_parameters(),
    "open_road": {**SCENARIOS["open_road"].plant_parameters(),
                  "scenario": _scenario_item("open_road")},
    "test_track": {**SCENARIOS["test_track"].plant_parameters(),
                   "scenario": _scenario_item("test_track")},
}

#: The scenario each plant set drives (its duration is the run's default stop time).
PLANT_SET_SCENARIO = {"open_road": "open_road", "test_track": "test_track"}


#: The plant set of ``SystemStructure.ssd`` and of every controller case's SSD.
DEFAULT_PLANT_SET = "paper_road"


def ssp_files(first_controller_set: str = "preview") -> dict[str, bytes]:
    """The files of ``ssp/``: the SSDs and the SSVs.

    ``SystemStructure.ssd`` binds ``first_controller_set`` and the paper's road; every
    other controller case has ``<case>.ssd`` (on the paper's road) and every other plant
    set ``<set>.ssd`` (with ``first_controller_set``, stopping at the end of its road).
    Each SSD binds one set per component, so SSP 1.0's rule (all bindings in order)
    gives the case it is named after.
    """
    if first_controller_set not in CONTROLLER_SETS:
        raise ssp.SSPError(f"no controller parameter set {first_controller_set!r}; valid: "
                           f"{', '.join(CONTROLLER_SETS)}")
    files = {ssp.SSD: ssp.ssd_document([first_controller_set], [DEFAULT_PLANT_SET])}
    for name in CONTROLLER_SETS:
        if name != first_controller_set:
            files[f"{name}.ssd"] = ssp.ssd_document([name], [DEFAULT_PLANT_SET])
    for name in PLANT_SETS:
        if name != DEFAULT_PLANT_SET:
            files[f"{name}.ssd"] = ssp.ssd_document(
                [first_controller_set], [name], stop_time=default_stop_time(name) or ssp.STOP)
    for name, values in CONTROLLER_SETS.items():
        files[f"{name}.ssv"] = ssp.ssv_document(name, values, CONTROLLER_VARIABLES)
    for name, values in PLANT_SETS.items():
        files[f"{name}.ssv"] = ssp.ssv_document(name, values, PLANT_VARIABLES)
    return files


def write_ssp_dir(folder: Path) -> list[Path]:
    """Write the committed ``ssp/`` folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, data in ssp_files().items():
        (folder / name).write_bytes(data)
        out.append(folder / name)
    return out


def pack_ssp(ssp_dir: Path, fmus: dict[str, Path], out: Path,
             first_controller_set: str | None = None) -> Path:
    """:func:`lanekeep.system.ssp.pack_ssp` with, optionally, another default controller set
    (the SSDs of :func:`ssp_files` for it)."""
    ssds = None if first_controller_set is None else \
        {n: d for n, d in ssp_files(first_controller_set).items() if n.endswith(".ssd")}
    return ssp.pack_ssp(ssp_dir, fmus, out, ssds=ssds)


def pack_flavors(ssp_dir: Path, built: dict[str, dict[str, Path]], out: Path,
                 first_controller_set: str | None = None) -> dict[str, Path]:
    """One ``LaneKeeping.ssp`` per flavor of ``built`` (flavor -> {"controller", "plant"},
    :func:`lanekeep.fmi.flavors.build_flavors`): the native pair's at ``out``, the
    pythonfmu pair's at ``python/<out's name>`` beside it
    (:func:`lanekeep.fmi.flavors.flavor_package`). Each holds only the FMUs it binds.

    Returns
    -------
    dict
        flavor -> the package written.
    """
    from lanekeep.fmi.flavors import flavor_package

    ssd = None if first_controller_set is None else \
        ssp_files(first_controller_set)["SystemStructure.ssd"]
    return {flavor: ssp.pack_ssp(ssp_dir, pair, flavor_package(Path(out), flavor), ssd=ssd)
            for flavor, pair in built.items()}


def default_stop_time(plant_parameter_set: str | None) -> float | None:
    """The whole road's duration for a scenario's plant set, else None (the SSD's)."""
    name = PLANT_SET_SCENARIO.get(plant_parameter_set or "")
    return None if name is None else SCENARIOS[name].duration()
