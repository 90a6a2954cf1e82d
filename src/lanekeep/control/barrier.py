r"""Control-barrier safeguard, Eq. (25)-(35).

The safe set is the ellipse :math:`h(x) = 1 - x^T \omega x > 0` with
:math:`\omega = \mathrm{diag}(1/e_{ym}^2, 0, 1/e_{\varphi m}^2, 0)` (Eq. 25-26).
The barrier condition :math:`\dot h \ge -\gamma (h - \varepsilon)` (Eq. 27),
sampled at :math:`\Delta\tau` with a second-order Taylor step (Eq. 28-29), is

.. math::
    \dot h + \tfrac{\Delta\tau}{2}\ddot h \ge -\gamma (h - \varepsilon).

With :math:`\omega_e` holding :math:`1/e_{ym}^2` at (1, 2) and
:math:`1/e_{\varphi m}^2` at (3, 4) (1-based), :math:`\omega \dot x = \omega_e x`
and :math:`\omega \ddot x = \omega_e \dot x` (Eq. 31-32), so
:math:`\dot h = -2 x^T\omega_e x` does not depend on :math:`\delta` and

.. math::
    \ddot h = -2\,\dot x^T\omega\dot x - 2 x^T\omega_e (A_o x + B_o\delta + D_o c_R),

where :math:`\dot x^T\omega\dot x = \dot e_y^2/e_{ym}^2 + \dot e_\varphi^2/e_{\varphi m}^2`
depends on the state only. The condition is therefore linear in :math:`\delta`:

.. math::
    b\,\delta \le \hat\Phi,\quad b = x^T\omega_e B_o,\quad
    \hat\Phi = \frac{\gamma(h-\varepsilon) - 2x^T\omega_e x}{\Delta\tau}
               - x^T\omega_e A_o x - x^T\omega_e D_o c_R - \dot x^T\omega\dot x   \quad (33)

and :math:`\bar\delta = \hat\Phi / b` (Eq. 34). Eq. (35) supervises the nominal
command: :math:`\min(\delta^*, \bar\delta)` if :math:`b > 0`,
:math:`\max(\delta^*, \bar\delta)` if :math:`b < 0`, :math:`\delta^*` if
:math:`b = 0` — the switch tests :math:`x^T\omega_e B_o`; as printed
(:math:`x^T\omega B_o`) it would be identically zero. This is the exact solution
of :math:`\min (\delta-\delta^*)^2` subject to :math:`b\delta \le \hat\Phi`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from lanekeep.control.vehicle import VehicleParams, continuous_error_model
from lanekeep.errors import DimensionError, ParameterError, check_range


class BarrierResult(NamedTuple):
    """Outcome of one supervision step (immutable).

    Attributes
    ----------
    delta : float
        Supervised command :math:`\\bar\\delta^*` of Eq. (35), rad.
    h : float
        Barrier value :math:`1 - x^T \\omega x`.
    delta_bar : float
        Bound :math:`\\bar\\delta` of Eq. (34); ``inf`` when :math:`b = 0` (no bound).
    sense : int
        +1 if ``delta_bar`` is an upper bound, -1 a lower bound, 0 none.
    active : bool
        True when the bound changed the command (the barrier intervened).
    """

    delta: float
    h: float
    delta_bar: float
    sense: int
    active: bool


@dataclass(frozen=True)
class SafetyBarrier:
    """The safeguard of Section 4.

    Parameters
    ----------
    gamma : float
        Decay rate of Eq. (27), 1/s, > 0.
    e_ym : float
        Lateral bound, m, > 0.
    e_phim : float
        Heading bound, rad, in (0, pi/2).
    epsilon : float
        Slack of Eq. (27), in [0, 1): the barrier treats h = epsilon as its edge.
    """

    gamma: float
    e_ym: float
    e_phim: float
    epsilon: float = 0.0
    _memo: list[tuple] = field(default_factory=list, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_range("gamma", self.gamma, 0.0, None, low_open=True)
        check_range("e_ym", self.e_ym, 0.0, None, low_open=True)
        check_range("e_phim", self.e_phim, 0.0, math.pi / 2, low_open=True, high_open=True)
        check_range("epsilon", self.epsilon, 0.0, 1.0, high_open=True)
        # cache of the rows at the last (vehicle, vx, dt); not a field
        object.__setattr__(self, "_memo", [(None, None, None, None)])

    @property
    def omega(self) -> np.ndarray:
        """:math:`\\omega` of Eq. (25)."""
        return np.diag([1.0 / self.e_ym ** 2, 0.0, 1.0 / self.e_phim ** 2, 0.0])

    @property
    def omega_e(self) -> np.ndarray:
        """:math:`\\omega_e` of Eq. (31): :math:`\\omega \\dot x = \\omega_e x`."""
        w = np.zeros((4, 4))
        w[0, 1] = 1.0 / self.e_ym ** 2
        w[2, 3] = 1.0 / self.e_phim ** 2
        return w

    @functools.cached_property
    def _weights(self) -> tuple[float, float]:
        """:math:`(1/e_{ym}^2, 1/e_{\\varphi m}^2)`, the non-zero entries of :math:`\\omega`."""
        return 1.0 / self.e_ym ** 2, 1.0 / self.e_phim ** 2

    def h(self, x) -> float:
        """Barrier value :math:`h = 1 - x^T\\omega x`, Eq. (25)-(26)."""
        return 1.0 - (float(x[0]) / self.e_ym) ** 2 - (float(x[2]) / self.e_phim) ** 2

    def constraint(self, x, vx: float, c_R: float, vehicle: VehicleParams, dt: float
                   ) -> tuple[float, float, float]:
        r"""Return ``(b, Phi_hat, h)`` of the linear constraint ``b*delta <= Phi_hat``, Eq. (33).

        Computed in scalars: :math:`x^T\omega_e v = x_1 v_2/e_{ym}^2 + x_3 v_4/e_{\varphi m}^2`
        (1-based), so only rows 2 and 4 of :math:`A_o, B_o, D_o` enter; the tests check
        this against the matrix form.
        """
        if len(x) != 4:
            raise DimensionError(f"x must have 4 entries (e_y, de_y, e_phi, de_phi), got {len(x)}")
        x0, x1, x2, x3 = x.tolist() if isinstance(x, np.ndarray) else map(float, x)
        memo = self._memo[0]         # (vehicle, vx, dt, rows of A_o, B_o, D_o), one object
        if memo[0] is not vehicle or memo[1] != vx or memo[2] != dt:
            memo = self._memo[0] = (vehicle, vx, dt, self._rows(vx, vehicle, dt))
        a1, a2, a3, c1, c2, c3, b1, b3, d1, d3 = memo[3]
        ay, ap = self._weights
        a1x = a1 * x1 + a2 * x2 + a3 * x3                                  # (A_o x)_2
        a3x = c1 * x1 + c2 * x2 + c3 * x3                                  # (A_o x)_4
        h = 1.0 - ay * x0 * x0 - ap * x2 * x2
        xwex = ay * x0 * x1 + ap * x2 * x3                                 # x' w_e x
        qdot = ay * x1 * x1 + ap * x3 * x3                                 # xdot' w xdot
        phi_hat = ((self.gamma * (h - self.epsilon) - 2.0 * xwex) / dt
                   - (ay * x0 * a1x + ap * x2 * a3x) - (ay * x0 * d1 + ap * x2 * d3) * c_R - qdot)
        b = ay * x0 * b1 + ap * x2 * b3
        return b, phi_hat, h

    @staticmethod
    def _rows(vx: float, vehicle: VehicleParams, dt: float) -> tuple[float, ...]:
        """Rows 2 and 4 of :math:`A_o`, :math:`B_o`, :math:`D_o` (Eq. 6, from
        :func:`~lanekeep.control.vehicle.continuous_error_model`) at ``vx``."""
        if not dt > 0.0:
            raise ParameterError(f"dt must lie in (0, inf), got {dt!r}")
        if not vx > 0.0 or not math.isfinite(vx):
            raise ParameterError(f"vx must lie in (0, inf), got {vx!r}")
        Ao, Bo, Do = continuous_error_model(vehicle, vx)
        return (*Ao[1, 1:].tolist(), *Ao[3, 1:].tolist(), float(Bo[1]), float(Bo[3]),
                float(Do[1]), float(Do[3]))

    def supervise(self, delta_star: float, x, vx: float, c_R: float, vehicle: VehicleParams,
                  dt: float) -> BarrierResult:
        """Supervise the nominal command ``delta_star``, Eq. (34)-(35).

        Parameters
        ----------
        delta_star : float
            Nominal command (preview or PD), rad.
        x : (4,) array_like
            Error state.
        vx : float
            Speed, m/s, > 0.
        c_R : float
            Current road curvature, 1/m.
        vehicle : VehicleParams
        dt : float
            Sample time of Eq. (28), s.
        """
        b, phi_hat, h = self.constraint(x, vx, c_R, vehicle, dt)
        delta_star = float(delta_star)
        if b == 0.0:
            return BarrierResult(delta_star, h, math.inf, 0, False)
        delta_bar = phi_hat / b
        if b > 0.0:                                  # an upper bound: min(delta*, bound)
            delta = delta_bar if delta_bar < delta_star else delta_star
            return BarrierResult(delta, h, delta_bar, 1, delta != delta_star)
        delta = delta_bar if delta_bar > delta_star else delta_star       # a lower bound
        return BarrierResult(delta, h, delta_bar, -1, delta != delta_star)
