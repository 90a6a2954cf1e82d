"""The controller's enumerations: operating status and feedforward source."""

from __future__ import annotations

from enum import IntEnum


class Status(IntEnum):
    """The controller's operating status (output ``status``): the highest that applies."""

    OK = 0           #: both marker sides usable
    ONE_SIDE = 1     #: one marker side: Eq. (4) with the remembered lane width
    LANE_LOST = 2    #: no usable marker: dead reckoning, then feedforward only
    LOW_SPEED = 3    #: vx below v_min: last command held
    REJECTED = 4     #: an input was rejected (NaN/inf, speed above the gain table)

    @property
    def text(self) -> str:
        """Short description for log messages."""
        return _STATUS_TEXT[self]


_STATUS_TEXT = {Status.OK: "ok", Status.ONE_SIDE: "one lane side", Status.LANE_LOST: "lane lost",
                Status.LOW_SPEED: "below v_min", Status.REJECTED: "input rejected"}


class PreviewSource(IntEnum):
    """Where the feedforward takes the road curvature from (parameter ``preview_source``)."""

    CAMERA = 0       #: the camera's marker polynomial, Eq. (22)
    SAMPLES = 1      #: the previewed curvature samples, Eq. (20)
