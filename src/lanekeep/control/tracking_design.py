r"""A tracking option of the preview design: the cost measured from the steady arc.

The design only (numpy/scipy, no controller): :class:`~lanekeep.control.controller.Tuning`'s
``tracking`` option selects :func:`cached_tracking_table` for the gain table, and
:mod:`lanekeep.control.tracking` keeps the controller classes that pin it on. The native
core mirrors it in ``fmu_src/LaneKeepingController/native/lk_tracking.c``.

Why the paper's design under-steers
-----------------------------------
Eq. (9) penalises :math:`x^T Q x + R\delta^2`, and the augmented model (12)-(14) fills the
window's end with zeros: beyond :math:`N` steps the road is assumed straight. On a
long arc of curvature :math:`c` the car must hold the steady-state steering
:math:`\delta_{ss}(c)`; the law trades part of it against :math:`R\delta^2` and the
straight road it expects, so a steady arc leaves a steady :math:`e_y \neq 0` (1.2 m in the
R = 25 m turns of the test track).

The steady arc
--------------
On an arc of constant curvature :math:`c` at speed :math:`v_x` the error model (6) has the
equilibrium :math:`A_o x_{ss} + B_o\delta_{ss} + D_o c = 0` with
:math:`e_y = \dot e_y = \dot e_\varphi = 0`, i.e. :math:`x_{ss} = s\,c`,
:math:`s = (0, 0, \varphi_{ss}, 0)^T`, :math:`\delta_{ss} = b\,c`, where rows 2 and 4 of
(6) give the 2×2 system

.. math::
    \frac{\sigma_1}{m}\varphi_{ss} + \frac{2C_{\alpha f}}{m} b = v_x^2 - \frac{\sigma_2}{m},\qquad
    -\frac{\sigma_2}{I_z}\varphi_{ss} + \frac{2 l_f C_{\alpha f}}{I_z} b = -\frac{\sigma_3}{I_z},
    \qquad (T1)

whose solution is the kinematic steering plus the understeer term and the sideslip
(Rajamani, Sec. 3.2):

.. math::
    b = L + K_{us} v_x^2,\quad K_{us} = \frac{m}{2L}\Big(\frac{l_r}{C_{\alpha f}}
    - \frac{l_f}{C_{\alpha r}}\Big),\qquad
    \varphi_{ss} = -l_r + \frac{l_f m v_x^2}{2 C_{\alpha r} L},\quad L = l_f + l_r.
    \qquad (T2)

As the ZOH map (8) integrates the same continuous right-hand side,
:math:`A x_{ss} + B\delta_{ss} + D c = x_{ss}` holds for the discrete model too.

The change of variables
-----------------------
With :math:`\tilde x_k = x_k - s\,c_R(k)` and :math:`u_k = \delta_k - b\,c_R(k)`,

.. math::
    \tilde x_{k+1} = A\tilde x_k + B u_k + (A s + B b + D) c_R(k) - s\,c_R(k+1)
                   = A\tilde x_k + B u_k + \tilde D\, w_k,\quad
    \tilde D = -s,\; w_k = c_R(k+1) - c_R(k).                                \qquad (T3)

The tracking cost is Eq. (9) in the new variables,
:math:`\sum \tilde x^T Q\tilde x + R u^2`: the steering is penalised for its deviation from
the steady-state steering of the previewed curvature, and the heading error for its
deviation from the arc's sideslip (without the second shift the law would still trade
:math:`e_y` against the unavoidable :math:`q_{e_\varphi}\varphi_{ss}^2`). (T3) has exactly the
structure of Eq. (8) with :math:`D \to \tilde D` and the curvature replaced by its
increments, of which the window :math:`c_R(k..k+N)` gives :math:`N`; beyond it the
increments are zero (the road keeps its last curvature, rather than turning straight).
So Eq. (18)-(20) apply unchanged — the same :math:`P, K_b, \zeta` —

.. math::
    u_k = -K_b\tilde x_k + \sum_{j=0}^{N-1}\tilde K_j w_{k+j},\qquad
    \tilde K_j = -g^{-1}B^T\zeta^j P\tilde D,                               \qquad (T4)

and in the controller's variables (telescoping the increments)

.. math::
    \delta_k = -K_b x_k + \sum_{j=0}^{N} K_{f,j}\, c_R(k+j),\quad
    K_{f,0} = K_b s + b - \tilde K_0,\; K_{f,j} = \tilde K_{j-1} - \tilde K_j,\;
    K_{f,N} = \tilde K_{N-1},                                              \qquad (T5)

the form of Eq. (20), so the controller's step is unchanged. The compact gains of
Eq. (22) are :math:`K_c = \sum_j K_{f,j} = K_b s + b` and
:math:`K_{cd} = v_x\Delta\tau\sum_j jK_{f,j} = v_x\Delta\tau\sum_{j=0}^{N-1}\tilde K_j`
(summation by parts), in closed form
:math:`-g^{-1}B^T(I-\zeta)^{-1}(I-\zeta^N)P\tilde D\, v_x\Delta\tau`. On a steady arc
:math:`w = 0`, the loop :math:`\tilde x_{k+1} = (A - BK_b)\tilde x_k` converges to
:math:`\tilde x = 0`: :math:`e_y \to 0`, :math:`\delta \to \delta_{ss}`.
"""

from __future__ import annotations

import functools

import numpy as np

from lanekeep.control.preview import (
    DEFAULT_DT,
    DEFAULT_N,
    DEFAULT_Q,
    DEFAULT_R,
    GainTable,
    PreviewGains,
    check_weights,
    design_preview,
)
from lanekeep.control.vehicle import VehicleParams, continuous_error_model, discrete_error_model
from lanekeep.errors import check_int, check_range


def steady_arc(vehicle: VehicleParams, vx: float) -> tuple[float, np.ndarray]:
    """``(b, s)`` of (T1): :math:`\\delta_{ss} = b c` and :math:`x_{ss} = s c` per unit
    curvature, by solving rows 2 and 4 of Eq. (6)."""
    Ao, Bo, Do = continuous_error_model(vehicle, vx)
    M = np.array([[Ao[1, 2], Bo[1]], [Ao[3, 2], Bo[3]]])
    phi, b = np.linalg.solve(M, -np.array([Do[1], Do[3]]))
    return float(b), np.array([0.0, 0.0, float(phi), 0.0])


def understeer_gradient(vehicle: VehicleParams) -> float:
    """:math:`K_{us}` of (T2), rad s^2/m (per unit lateral acceleration over curvature)."""
    L = vehicle.lf + vehicle.lr
    return vehicle.m / (2.0 * L) * (vehicle.lr / vehicle.Caf - vehicle.lf / vehicle.Car)


def design_tracking(vehicle: VehicleParams, vx: float, Q=np.diag(DEFAULT_Q),
                    R: float = DEFAULT_R, N: int = DEFAULT_N, dt: float = DEFAULT_DT
                    ) -> PreviewGains:
    """Closed-form gains of the tracking design, (T4)-(T5), in the form of Eq. (20).

    Parameters and errors as :func:`lanekeep.control.preview.design_preview` (whose
    :math:`P, K_b, \\zeta` it reuses). ``Kc_inf`` and ``Kcd_inf`` are the N -> infinity
    limits of ``Kc`` (independent of N) and ``Kcd``.
    """
    g0 = design_preview(vehicle, vx, Q, R, 0, dt)
    N = check_int("N", N, 0)
    _, B, _ = discrete_error_model(vehicle, vx, dt)
    b, s = steady_arc(vehicle, vx)
    P, Kb, zeta = g0.P, g0.Kb, g0.zeta
    gg = R + float(B @ P @ B)
    Kt = np.empty(N)
    v = P @ (-s)
    for j in range(N):
        Kt[j] = -float(B @ v) / gg                     # (T4)
        v = zeta @ v
    Kf = np.zeros(N + 1)
    Kf[0] = float(Kb @ s) + b
    if N:
        Kf[0] -= Kt[0]
        Kf[1:N] = Kt[:-1] - Kt[1:]
        Kf[N] = Kt[-1]
    I = np.eye(4)
    inv1 = np.linalg.inv(I - zeta)
    Kc = float(Kb @ s) + b
    Kcd = -float(B @ inv1 @ (I - np.linalg.matrix_power(zeta, N)) @ P @ (-s)) / gg * dt * vx
    Kcd_inf = -float(B @ inv1 @ P @ (-s)) / gg * dt * vx
    return PreviewGains(vx=float(vx), dt=float(dt), Kb=Kb, Kf=Kf, Kc=Kc, Kcd=Kcd, Kc_inf=Kc,
                        Kcd_inf=Kcd_inf, P=P, zeta=zeta)


def design_tracking_augmented(vehicle: VehicleParams, vx: float, Q=np.diag(DEFAULT_Q),
                              R: float = DEFAULT_R, N: int = DEFAULT_N, dt: float = DEFAULT_DT
                              ) -> tuple[np.ndarray, np.ndarray]:
    """Reference: the (N+4)-state augmented DARE of (T3), solved directly.

    The state is :math:`[\\tilde x_k, w_k, \\dots, w_{k+N-1}]`, the increments shifted
    with a zero fill; returns ``(Kb, Kt)`` with :math:`u = -K_b\\tilde x + \\sum_j \\tilde K_j
    w_{k+j}`.
    """
    import scipy.linalg  # here: importing lanekeep.control stays light

    Q, R = check_weights(Q, R)
    N = check_int("N", N, 1)
    A, B, _ = discrete_error_model(vehicle, vx, dt)
    _, s = steady_arc(vehicle, vx)
    n = N + 4
    Abar = np.zeros((n, n))
    Abar[:4, :4] = A
    Abar[:4, 4] = -s
    Abar[4:n - 1, 5:] = np.eye(N - 1)
    Bbar = np.zeros(n)
    Bbar[:4] = B
    Qbar = np.zeros((n, n))
    Qbar[:4, :4] = Q
    Pbar = scipy.linalg.solve_discrete_are(Abar, Bbar.reshape(-1, 1), Qbar, np.array([[R]]))
    Kbar = (Bbar @ Pbar @ Abar) / (R + float(Bbar @ Pbar @ Bbar))
    return Kbar[:4].copy(), -Kbar[4:].copy()


class TrackingGainTable(GainTable):
    """:class:`~lanekeep.control.preview.GainTable` of :func:`design_tracking` gains."""

    def __init__(self, vehicle: VehicleParams, Q, R: float, N: int, dt: float,
                 speeds) -> None:
        check_range("dt", dt, 0.0, None, low_open=True)
        super().__init__(vehicle, Q, R, N, dt, speeds)

    design = staticmethod(design_tracking)


@functools.lru_cache(maxsize=16)
def cached_tracking_table(vehicle: VehicleParams, q: tuple[float, ...], R: float, N: int,
                          dt: float, speeds: tuple[float, ...]) -> TrackingGainTable:
    """A :class:`TrackingGainTable`, shared per process (as
    :func:`~lanekeep.control.preview.cached_gain_table`)."""
    return TrackingGainTable(vehicle, np.diag(q), R, N, dt, speeds)
