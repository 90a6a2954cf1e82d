"""``Tuning.tracking``: the tracking design as a tunable option of the library's controller
and its FMU variable (issue 13, item 2). The design itself is tested in test_tracking.py
and, against C, in test_native_tracking.py."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lanekeep.control.controller import LaneKeepingController, Setup, Tuning
from lanekeep.control.preview import GainTable, design_preview
from lanekeep.control.tracking import TrackingController
from lanekeep.control.tracking_design import TrackingGainTable, design_tracking
from lanekeep.errors import ParameterError
from lanekeep.fmi.variables import CONTROLLER_VARIABLES, from_values, values_of
from lanekeep.sim.loop import Scenario, simulate
from lanekeep.world.road import straight_then_arc
from lanekeep.world.speed import SpeedProfile


def test_default_is_the_papers_design():
    ctrl = LaneKeepingController()
    assert Tuning().tracking is False
    assert type(ctrl.gain_table) is GainTable


def test_option_selects_the_tracking_table_and_retune_switches_it():
    setup = Setup()
    ctrl = LaneKeepingController(setup, Tuning(tracking=True))
    table = ctrl.gain_table
    assert isinstance(table, TrackingGainTable)
    grid = setup.speed_grid()
    for i in (0, 40, len(grid) - 1):
        g = design_tracking(setup.vehicle, grid[i], np.diag(Tuning().q), Tuning().R,
                            Tuning().N, setup.dt)
        np.testing.assert_array_equal(table.Kf[i], g.Kf)      # the same computation
        np.testing.assert_array_equal(table.Kb[i], g.Kb)
    ctrl.update(tracking=False)
    assert type(ctrl.gain_table) is GainTable
    p = design_preview(setup.vehicle, grid[3], np.diag(Tuning().q), Tuning().R, Tuning().N,
                       setup.dt)
    np.testing.assert_array_equal(ctrl.gain_table.Kf[3], p.Kf)
    ctrl.update(tracking=True)
    assert ctrl.gain_table is table                            # per-process cache


def test_non_bool_refused_and_nothing_changes():
    ctrl = LaneKeepingController()
    with pytest.raises(ParameterError, match="tracking must be a bool"):
        ctrl.update(tracking="yes")
    assert ctrl.tuning.tracking is False and type(ctrl.gain_table) is GainTable


def test_tracking_controller_pins_the_option():
    ctrl = TrackingController()
    assert ctrl.tuning.tracking is True
    ctrl.retune(Tuning(R=500.0))
    assert ctrl.tuning.tracking is True and ctrl.tuning.R == 500.0
    assert isinstance(ctrl.gain_table, TrackingGainTable)
    plain = LaneKeepingController()
    ctrl.set_state(plain.get_state())                          # a state with tracking off
    assert ctrl.tuning.tracking is True


def test_state_round_trip_carries_the_option():
    a = LaneKeepingController(tuning=Tuning(tracking=True))
    b = LaneKeepingController()
    b.set_state(a.get_state())
    assert b.tuning.tracking is True and isinstance(b.gain_table, TrackingGainTable)


def test_option_equals_the_tracking_controller_on_an_arc():
    """The option on the base class and the wrapper class run the same steps (bit for bit):
    3 s of a R = 150 m arc on the linear model."""
    sc = Scenario(road=straight_then_arc(10.0, 150.0), speed=SpeedProfile(20.0),
                  stop_time=3.0, model=0, tuning=Tuning(barrier_enabled=False, tracking=True))
    a = simulate(sc)
    b = simulate(replace(sc, controller=TrackingController,
                         tuning=replace(sc.tuning, tracking=False)))
    assert a.equals(b)
    paper = simulate(replace(sc, tuning=replace(sc.tuning, tracking=False)))
    assert not np.allclose(paper["delta"], a["delta"], rtol=0, atol=1e-6)


def test_fmu_variable_is_bound_to_the_field():
    v = next(x for x in CONTROLLER_VARIABLES if x.name == "tracking")
    assert (v.type, v.kind, v.causality, v.variability(False), v.start, v.field) == \
        ("Boolean", "tunable", "parameter", "tunable", False, "tuning.tracking")
    values = values_of(CONTROLLER_VARIABLES, {"tuning": Tuning()})
    assert values["tracking"] is False
    values["tracking"] = True
    assert from_values(CONTROLLER_VARIABLES, values, "tuning", Tuning()).tracking is True
