"""The controller's enumerations: operating status, feedforward source, safeguard mode."""

from __future__ import annotations

from enum import IntEnum

from lanekeep.errors import ParameterError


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


class SafeguardMode(IntEnum):
    """Which safeguard supervises the law (fixed parameter ``safeguard_mode``, FMU Integer).

    ``Setup(safeguard_mode=...)`` takes a member, its value (0/1/2) or its name
    ("paper"/"robust"/"measurement").
    """

    PAPER = 0        #: the paper's closed-form barrier, Eq. (33)-(35)
    ROBUST = 1       #: the robust safeguard, (R1)-(R6) of lanekeep.control.robust_barrier
    #: the measurement-robust safeguard, (M1)-(M5) of lanekeep.control.measurement_safeguard
    MEASUREMENT = 2

    @property
    def text(self) -> str:
        """"paper", "robust" or "measurement"."""
        return self.name.lower()

    @classmethod
    def of(cls, value: object) -> SafeguardMode:
        """The member named or numbered by ``value``; ValueError (ParameterError) otherwise."""
        if isinstance(value, str):
            for m in cls:
                if value == m.text:
                    return m
        elif isinstance(value, (int, IntEnum)) and not isinstance(value, bool):
            for m in cls:
                if value == m.value:
                    return m
        raise ParameterError(f"safeguard_mode must be one of ('paper', 'robust', 'measurement') "
                             f"or 0/1/2, "
                             f"got {value!r}")
