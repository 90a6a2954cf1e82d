r"""The two replaceable stages of a controller step: the nominal law and the safeguard.

:class:`~lanekeep.control.controller.LaneKeepingController` runs its pipeline (checked
inputs -> fusion -> estimate -> **law** -> **safeguard** -> limits) and takes the law and
the safeguard as objects, so a baseline or a new safeguard is a plug-in, not a subclass:

* a :class:`NominalLaw` maps the step's :class:`StepContext` to
  ``(delta_feedback, delta_feedforward)``; the default :class:`PaperLaw` is the preview
  law of Eq. (20)/(22), or the PD law of Eq. (24) with preview off;
* a :class:`Safeguard` maps the nominal command :math:`\delta^*` and the context to a
  :class:`SafeguardResult`; the default :class:`ClosedFormBarrier` is the paper's
  Eq. (34)-(35).

Both are called only when they apply (the law on every step that is not held, the
safeguard when ``barrier_enabled`` and the lane is not lost beyond ``lost_timeout``); both
may append messages to ``ctx.messages`` and must return finite values or fall back.
The MPC and CBF-QP baselines (:mod:`lanekeep.control.baselines`) implement them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

from lanekeep.control.barrier import SafetyBarrier
from lanekeep.control.lane import LanePath, MarkerObservation
from lanekeep.control.modes import PreviewSource

if TYPE_CHECKING:                              # no import cycle at run time
    from lanekeep.control.controller import Setup, Tuning


class StepContext(NamedTuple):
    """What a law and a safeguard see of one step (immutable).

    Attributes
    ----------
    x : tuple of 4 floats
        State estimate :math:`(e_y, \\dot e_y, e_\varphi, \\dot e_\varphi)`.
    vx : float
        Speed, m/s (within the gain table).
    c_now : float
        Current road curvature used by the kinematics and the barrier, 1/m.
    samples : ndarray or None
        The checked curvature samples :math:`c_R(k) .. c_R(k+N)`, None without valid ones.
    ff_samples : float or None
        :math:`\\sum_j K_{f,j} c_R(k+j)` over ``samples`` (computed once, as the check).
    path : LanePath or None
        The fused reference path (None: no usable marker).
    lost_long : bool
        The markers have been lost for longer than ``lost_timeout``.
    lost_time : float
        How long the markers have been lost, s (0 while a marker is usable).
    gains : tuple
        ``(K_b as 4 floats, K_f, K_c, K_cd)`` at ``vx``.
    delta_prev : float
        The previous command (what the rate limit starts from), rad.
    setup, tuning
        The controller's parameters.
    barrier : SafetyBarrier
        The paper's barrier for the current tuning (:math:`h`, Eq. 33's constraint).
    messages : list of str
        The step's log; a stage appends to it.
    left, right : MarkerObservation or None
        The step's markers after the input checks (a rejected side is None), as the
        fusion received them (it may still find them unusable: quality, range).
    width, width_prev : float
        The fusion's lane width after and before this step's markers (m).
    """

    x: tuple[float, float, float, float]
    vx: float
    c_now: float
    samples: np.ndarray | None
    ff_samples: float | None
    path: LanePath | None
    lost_long: bool
    lost_time: float
    gains: tuple
    delta_prev: float
    setup: Setup
    tuning: Tuning
    barrier: SafetyBarrier
    messages: list[str]
    left: MarkerObservation | None = None
    right: MarkerObservation | None = None
    width: float = 0.0
    width_prev: float = 0.0


class SafeguardResult(NamedTuple):
    """A safeguard's outcome: ``h``, the bound ``delta_bar`` (inf: none), whether it
    changed the command, and the supervised command (rad)."""

    h: float
    delta_bar: float
    active: bool
    delta: float


class NominalLaw(Protocol):
    """Stage 4 of the step: the nominal command, split as (feedback, feedforward)."""

    def __call__(self, ctx: StepContext) -> tuple[float, float]: ...

    def reset(self) -> None: ...


class Safeguard(Protocol):
    """Stage 5 of the step: supervise the nominal command ``delta_star``.

    ``observe(ctx)`` is called on every computed step, before the law, whether or not the
    safeguard then supervises (a safeguard with memory, such as the robust one, keeps its
    history there); ``__call__`` only while ``barrier_enabled``.
    """

    def observe(self, ctx: StepContext) -> None: ...

    def __call__(self, delta_star: float, ctx: StepContext) -> SafeguardResult: ...

    def reset(self) -> None: ...


class PaperLaw:
    r"""The paper's law: preview Eq. (20) from the samples or Eq. (22) from the camera
    polynomial, PD (Eq. 24) with preview off; no feedback once the lane is lost long.

    .. math::
        \delta^* = -K_b x + \sum_{j=0}^{N} K_{f,j} c_R(k+j)
        \quad\text{or}\quad -K_b x + K_c c_R + K_{cd} \dot c_R
    """

    def __call__(self, ctx: StepContext) -> tuple[float, float]:
        Kb, _, Kc, Kcd = ctx.gains
        x = ctx.x
        d_fb = 0.0 if ctx.lost_long else -(Kb[0] * x[0] + Kb[1] * x[1] + Kb[2] * x[2]
                                           + Kb[3] * x[3])
        tun, path = ctx.tuning, ctx.path
        if not tun.preview_enabled:
            return d_fb, 0.0                                                 # Eq. (24)
        samples_first = tun.preview_source == PreviewSource.SAMPLES
        if ctx.ff_samples is not None and (samples_first or path is None):
            return d_fb, ctx.ff_samples                                      # Eq. (20)
        if path is not None:
            return d_fb, Kc * path.c + Kcd * path.dc                         # Eq. (22)
        return d_fb, 0.0

    def reset(self) -> None:
        """Stateless."""


class ClosedFormBarrier:
    """The paper's safeguard: the closed form of Eq. (34)-(35) on ``ctx.barrier``."""

    safeguard_mode = "paper"

    def observe(self, ctx: StepContext) -> None:
        """Memoryless."""

    def __call__(self, delta_star: float, ctx: StepContext) -> SafeguardResult:
        s = ctx.setup
        delta, h, delta_bar, _, active = ctx.barrier.supervise(delta_star, ctx.x, ctx.vx,
                                                               ctx.c_now, s.vehicle, s.dt)
        return SafeguardResult(h, delta_bar, active, delta)

    def reset(self) -> None:
        """Stateless."""
