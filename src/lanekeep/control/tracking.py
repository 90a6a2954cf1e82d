r"""The controllers of the tracking design: thin wrappers that pin ``Tuning.tracking`` on.

The design itself — the steady arc (T1)-(T2), the change of input variable (T3), the
closed-form gains (T4)-(T5) and the augmented-DARE reference — lives in
:mod:`lanekeep.control.tracking_design` (re-exported here), and any
:class:`~lanekeep.control.controller.LaneKeepingController` runs it with
``Tuning(tracking=True)``. :class:`TrackingController` is that controller with the option
held on through every :meth:`~lanekeep.control.controller.LaneKeepingController.retune`
(and ``set_state``), as it was before the option existed.
"""

from __future__ import annotations

from dataclasses import replace

from lanekeep.control.controller import LaneKeepingController, Setup, Tuning
from lanekeep.control.tracking_design import (
    TrackingGainTable,
    cached_tracking_table,
    design_tracking,
    design_tracking_augmented,
    steady_arc,
    understeer_gradient,
)

__all__ = [
    "TrackingController",
    "TrackingGainTable",
    "cached_tracking_table",
    "design_tracking",
    "design_tracking_augmented",
    "steady_arc",
    "understeer_gradient",
]


class TrackingController(LaneKeepingController):
    """The lane-keeping controller with the tracking design (T5) in its gain table:
    ``tuning.tracking`` is forced to True at construction and on every retune.

    The other arguments go to the base class unchanged; the safeguard is chosen by
    ``setup.safeguard_mode`` (e.g. ``TrackingController(Setup(safeguard_mode="robust"))``).
    """

    design = "tracking"

    def __init__(self, setup: Setup = Setup(), tuning: Tuning = Tuning(), *args, **kwargs
                 ) -> None:
        super().__init__(setup, replace(tuning, tracking=True), *args, **kwargs)

    def retune(self, tuning: Tuning) -> None:
        super().retune(replace(tuning, tracking=True))
