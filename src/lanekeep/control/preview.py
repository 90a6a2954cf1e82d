r"""Preview LQR gain design, Eq. (12)-(24), and the speed-scheduled gain table.

The law is

.. math::
    \delta^*(k) = -K_b x(k) + \sum_{j=0}^{N} K_{f,j}\, c_R(k+j)       \qquad (20)

with :math:`K_b` from the 4-state discrete Riccati equation and

.. math::
    K_{f,j} = -(R + B^T P B)^{-1} B^T \zeta^j P D,\qquad
    \zeta = A^T (I + P B R^{-1} B^T)^{-1} = (A - B K_b)^T.            \qquad (18)-(20)

For curvature linear in distance, :math:`c_R(k+j) = c_R + \dot c_R v_x \Delta\tau j`
(:math:`\dot c_R` per metre), the sum collapses to
:math:`K_c c_R + K_{cd} \dot c_R` with :math:`K_c = \sum_j K_{f,j}` and
:math:`K_{cd} = v_x \Delta\tau \sum_j j K_{f,j}` (Eq. 22), whose limits for
:math:`N\to\infty` are Eq. (23). Removing the preview part leaves the PD law of
Eq. (24), :math:`\delta = -K_b x`.
"""

from __future__ import annotations

import bisect
import functools
from dataclasses import dataclass, field

import numpy as np

from lanekeep.control.vehicle import VehicleParams, discrete_error_model
from lanekeep.errors import DesignError, ParameterError, check_int, check_range, check_shape

#: Default weights (documented in README): errors in m and rad, delta in rad.
DEFAULT_Q = (1.0, 0.0, 1.0, 0.0)
DEFAULT_R = 1000.0
DEFAULT_N = 50
DEFAULT_DT = 0.04


def check_weights(Q, R) -> tuple[np.ndarray, float]:
    """Validate LQR weights: Q symmetric positive semi-definite (4, 4), R > 0.

    Raises
    ------
    DimensionError
        If Q is not 4x4.
    ParameterError
        If Q is not symmetric PSD or R is not a positive finite number.
    """
    Q = check_shape("Q", Q, (4, 4))
    if not np.allclose(Q, Q.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(Q).max())):
        raise ParameterError(f"Q must be symmetric, got {Q.tolist()}")
    eig_min = float(np.linalg.eigvalsh(Q).min())
    if eig_min < -1e-12 * max(1.0, np.abs(Q).max()):
        raise ParameterError(
            f"Q must be positive semi-definite (eigenvalues >= 0), got smallest eigenvalue "
            f"{eig_min:g} for Q = {Q.tolist()}")
    R = check_range("R", R, 0.0, None, low_open=True)
    return Q, R


def _check_stabilisable(A: np.ndarray, B: np.ndarray) -> None:
    """PBH test: every eigenvalue with |lambda| >= 1 must be controllable."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1.0 - 1e-9:
            M = np.hstack([A - lam * np.eye(n), B.reshape(n, 1)])
            s = np.linalg.svd(M, compute_uv=False)
            if s[-1] <= 1e-9 * max(1.0, s[0]):
                raise DesignError(
                    f"(A, B) is not stabilisable: the mode at lambda = {lam:.6g} cannot be "
                    "moved by the steering input (check Caf and lf, which must be > 0)")


def _refine_dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: float, P: np.ndarray
                 ) -> np.ndarray:
    r"""One Newton (Kleinman) step on the DARE in correction form, from scipy's P.

    With :math:`g = R + B^T P B`, :math:`K = B^T P A / g`, :math:`A_{cl} = A - B K` and the
    residual :math:`\mathcal R(P) = Q + A^T P A - A^T P B\, g^{-1} B^T P A - P`, the
    correction solves the Stein equation :math:`E - A_{cl}^T E A_{cl} = \mathcal R(P)`
    and :math:`P + E` is returned (symmetrised). ``solve_discrete_are`` (QZ) leaves a
    relative residual up to ~1e-13 on slow closed loops; the step brings it to rounding
    (~1e-16), the accuracy the native core's Riccati solver reaches, so both agree.
    When the Stein equation is singular (no stabilising P, e.g. Q = 0) P is returned
    unchanged and the closed-loop test of :func:`design_preview` refuses it.
    """
    import scipy.linalg  # here: importing lanekeep.control stays light

    PA = P @ A
    bPA = B @ PA
    g = R + float(B @ P @ B)
    Acl = A - np.outer(B, bPA / g)
    res = Q + A.T @ PA - np.outer(bPA, bPA) / g - P
    try:
        E = scipy.linalg.solve_discrete_lyapunov(Acl.T, res)
    except (np.linalg.LinAlgError, ValueError):   # no stabilising P: the caller refuses it
        return P
    if not np.all(np.isfinite(E)):
        return P
    P = P + E
    return 0.5 * (P + P.T)


@dataclass(frozen=True)
class PreviewGains:
    """Gains of the preview law at one speed.

    Attributes
    ----------
    vx, dt : float
        Design speed (m/s) and sample time (s).
    Kb : (4,) ndarray
        State feedback gain of Eq. (20); ``delta_fb = -Kb @ x``.
    Kf : (N+1,) ndarray
        Feedforward gains on c_R(k), ..., c_R(k+N), Eq. (20).
    Kc, Kcd : float
        Compact gains of Eq. (22) on the current curvature (1/m) and its
        derivative per metre (1/m^2).
    Kc_inf, Kcd_inf : float
        Their limits for N -> infinity, Eq. (23).
    P : (4, 4) ndarray
        Stabilising solution of the 4-state DARE, Eq. (18).
    zeta : (4, 4) ndarray
        :math:`(A - B K_b)^T`.
    """

    vx: float
    dt: float
    Kb: np.ndarray
    Kf: np.ndarray
    Kc: float
    Kcd: float
    Kc_inf: float
    Kcd_inf: float
    P: np.ndarray = field(repr=False)
    zeta: np.ndarray = field(repr=False)

    @property
    def N(self) -> int:
        return self.Kf.size - 1

    def feedback(self, x: np.ndarray) -> float:
        """Feedback part :math:`-K_b x`."""
        return -float(self.Kb @ x)

    def feedforward_samples(self, c: np.ndarray) -> float:
        """Feedforward part :math:`\\sum_j K_{f,j} c_R(k+j)` from N+1 samples (Eq. 20)."""
        return float(self.Kf @ c)

    def feedforward_polynomial(self, c_R: float, dc_R: float) -> float:
        """Feedforward part :math:`K_c c_R + K_{cd} \\dot c_R` (Eq. 22)."""
        return self.Kc * c_R + self.Kcd * dc_R


def design_preview(vehicle: VehicleParams, vx: float, Q=np.diag(DEFAULT_Q), R: float = DEFAULT_R,
                   N: int = DEFAULT_N, dt: float = DEFAULT_DT) -> PreviewGains:
    r"""Closed-form preview gains, Eq. (18)-(23).

    Parameters
    ----------
    vehicle : VehicleParams
    vx : float
        Design speed, m/s, > 0.
    Q : (4, 4) array_like
        State weight, symmetric positive semi-definite (errors in m and rad).
    R : float
        Steering weight (delta in rad), > 0.
    N : int
        Preview steps, >= 0; the window holds N+1 curvature samples.
    dt : float
        Sample time, s, > 0.

    Returns
    -------
    PreviewGains

    Raises
    ------
    ParameterError
        For vx <= 0, R <= 0, Q not PSD, N < 0 or dt <= 0.
    DesignError
        If (A, B) is not stabilisable or the DARE has no stabilising solution
        (e.g. Q leaves an unstable mode unobserved).

    Notes
    -----
    :math:`P` solves :math:`P = Q + A^T P A - A^T P B (R + B^T P B)^{-1} B^T P A`.
    The second block row of the augmented Riccati equation (17) gives the columns
    of :math:`P_c` as :math:`p_i = \zeta^{i} P D` (Eq. 19, 0-based here), and
    substituting in Eq. (15) yields :math:`K_{f,j}` of Eq. (20). The compact
    gains are the geometric sums

    .. math::
        K_c = -g^{-1} B^T (I-\zeta)^{-1}(I-\zeta^{N+1}) P D,\quad
        K_{cd} = -g^{-1} B^T\!\left[(I-\zeta)^{-2}(\zeta-\zeta^{N+1})
                 - N (I-\zeta)^{-1}\zeta^{N+1}\right] P D\, \Delta\tau v_x

    with :math:`g = R + B^T P B`. Tests check these against the direct solution
    of the (N+5)-state augmented DARE (:func:`design_preview_augmented`).
    """
    import scipy.linalg  # here: importing lanekeep.control stays light

    Q, R = check_weights(Q, R)
    N = check_int("N", N, 0)
    vx = check_range("vx", vx, 0.0, None, low_open=True)
    A, B, D = discrete_error_model(vehicle, vx, dt)
    _check_stabilisable(A, B)
    try:
        P = scipy.linalg.solve_discrete_are(A, B.reshape(4, 1), Q, np.array([[R]]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"the DARE has no stabilising solution for Q = {Q.tolist()}, "
                          f"R = {R:g} at vx = {vx:g} m/s: {exc}") from None
    P = _refine_dare(A, B, Q, R, 0.5 * (P + P.T))
    g = R + float(B @ P @ B)
    Kb = (B @ P @ A) / g
    Acl = A - np.outer(B, Kb)
    rho = float(np.abs(np.linalg.eigvals(Acl)).max())
    if not rho < 1.0:
        raise DesignError(f"the design does not stabilise the loop (spectral radius {rho:.6g} "
                          f">= 1) for Q = {Q.tolist()}, R = {R:g}, vx = {vx:g} m/s; Q must "
                          "weigh e_y or e_phi")
    zeta = Acl.T
    v = P @ D
    Kf = np.empty(N + 1)
    for j in range(N + 1):
        Kf[j] = -float(B @ v) / g
        v = zeta @ v
    zN1 = np.linalg.matrix_power(zeta, N + 1)
    I = np.eye(4)
    inv1 = np.linalg.inv(I - zeta)
    PD = P @ D
    Kc = -float(B @ inv1 @ (I - zN1) @ PD) / g
    Kcd = -float(B @ (inv1 @ inv1 @ (zeta - zN1) - N * inv1 @ zN1) @ PD) / g * dt * vx
    Kc_inf = -float(B @ inv1 @ PD) / g
    Kcd_inf = -float(B @ inv1 @ inv1 @ zeta @ PD) / g * dt * vx
    return PreviewGains(vx=vx, dt=float(dt), Kb=Kb, Kf=Kf, Kc=Kc, Kcd=Kcd, Kc_inf=Kc_inf,
                        Kcd_inf=Kcd_inf, P=P, zeta=zeta)


def augmented_system(vehicle: VehicleParams, vx: float, Q, R: float, N: int, dt: float = DEFAULT_DT
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    r"""The (N+5)-state augmented system of Eq. (12)-(14).

    Returns
    -------
    Abar : (N+5, N+5) ndarray
        :math:`\begin{bmatrix}A & \bar D\\ 0 & L\end{bmatrix}`, L the shift matrix.
    Bbar : (N+5,) ndarray
    Qbar : (N+5, N+5) ndarray
    R : float
    """
    Q, R = check_weights(Q, R)
    N = check_int("N", N, 0)
    A, B, D = discrete_error_model(vehicle, vx, dt)
    n = N + 5
    Abar = np.zeros((n, n))
    Abar[:4, :4] = A
    Abar[:4, 4] = D
    Abar[4:n - 1, 5:] = np.eye(N)
    Bbar = np.zeros(n)
    Bbar[:4] = B
    Qbar = np.zeros((n, n))
    Qbar[:4, :4] = Q
    return Abar, Bbar, Qbar, R


def design_preview_augmented(vehicle: VehicleParams, vx: float, Q=np.diag(DEFAULT_Q),
                             R: float = DEFAULT_R, N: int = DEFAULT_N, dt: float = DEFAULT_DT
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Reference design: solve the (N+5)-state augmented DARE (16) directly.

    This is the expensive route the paper avoids; it exists as the independent
    check of :func:`design_preview` and as the benchmark baseline.

    Returns
    -------
    Kb : (4,) ndarray
    Kf : (N+1,) ndarray
        With the sign convention of Eq. (20): :math:`\delta = -K_b x + K_f C_R`.
    Pbar : (N+5, N+5) ndarray
    """
    import scipy.linalg  # here: importing lanekeep.control stays light

    Abar, Bbar, Qbar, R = augmented_system(vehicle, vx, Q, R, N, dt)
    Pbar = scipy.linalg.solve_discrete_are(Abar, Bbar.reshape(-1, 1), Qbar, np.array([[R]]))
    Kbar = (Bbar @ Pbar @ Abar) / (R + float(Bbar @ Pbar @ Bbar))
    return Kbar[:4].copy(), -Kbar[4:].copy(), Pbar


class GainTable:
    r"""Preview gains designed over a speed grid, linearly interpolated at run time.

    The controller's speed changes while it drives (the paper's road tests run
    from 30 to 50 km/h); rather than solve a DARE each step, the gains are
    designed once per grid speed and interpolated in :math:`v_x`.

    Parameters
    ----------
    vehicle : VehicleParams
    Q, R, N, dt
        As :func:`design_preview`.
    speeds : array_like
        Strictly increasing design speeds, m/s, all > 0.
    """

    #: The design at one speed, ``(vehicle, vx, Q, R, N, dt) -> PreviewGains``; a subclass
    #: names another design (e.g. :class:`lanekeep.control.tracking_design.TrackingGainTable`).
    design = staticmethod(design_preview)

    def __init__(self, vehicle: VehicleParams, Q, R: float, N: int, dt: float,
                 speeds) -> None:
        speeds = np.asarray(speeds, dtype=float)
        if speeds.ndim != 1 or speeds.size < 2 or np.any(np.diff(speeds) <= 0) or speeds[0] <= 0:
            raise ParameterError("speeds must be a strictly increasing 1-D grid of at least two "
                                 f"positive speeds, got {speeds.tolist()}")
        self.speeds = speeds
        self._speed_list = speeds.tolist()
        self._last_vx: float | None = None
        self._last: tuple[np.ndarray, np.ndarray, float, float] = (
            np.zeros(4), np.zeros(N + 1), 0.0, 0.0)       # valid once _last_vx is set
        self.designs = [self.design(vehicle, v, Q, R, N, dt) for v in speeds]
        self.Kb = np.array([g.Kb for g in self.designs])
        self.Kf = np.array([g.Kf for g in self.designs])
        self.Kc = np.array([g.Kc for g in self.designs])
        self.Kcd = np.array([g.Kcd for g in self.designs])

    @property
    def v_low(self) -> float:
        return float(self.speeds[0])

    @property
    def v_high(self) -> float:
        return float(self.speeds[-1])

    def at(self, vx: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Interpolated ``(Kb, Kf, Kc, Kcd)`` at ``vx``.

        Raises
        ------
        ParameterError
            If ``vx`` lies outside the grid (no extrapolation).
        """
        if vx == self._last_vx:                         # constant speed: same gains
            return self._last
        self._last = self._interpolate(vx)
        self._last_vx = vx
        return self._last

    def _interpolate(self, vx: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        if not self.v_low <= vx <= self.v_high:        # also refuses NaN
            check_range("vx", vx, self.v_low, self.v_high)
        sp = self._speed_list
        i = min(max(bisect.bisect_right(sp, vx) - 1, 0), len(sp) - 2)
        w = (vx - sp[i]) / (sp[i + 1] - sp[i])
        if w == 0.0:
            return self.Kb[i], self.Kf[i], float(self.Kc[i]), float(self.Kcd[i])
        if w == 1.0:
            j = i + 1
            return self.Kb[j], self.Kf[j], float(self.Kc[j]), float(self.Kcd[j])
        a = 1.0 - w
        return (a * self.Kb[i] + w * self.Kb[i + 1], a * self.Kf[i] + w * self.Kf[i + 1],
                float(a * self.Kc[i] + w * self.Kc[i + 1]),
                float(a * self.Kcd[i] + w * self.Kcd[i + 1]))


@functools.lru_cache(maxsize=32)
def cached_gain_table(vehicle: VehicleParams, q: tuple[float, ...], R: float, N: int, dt: float,
                      speeds: tuple[float, ...]) -> GainTable:
    """A :class:`GainTable` for diagonal Q = diag(``q``), shared per process.

    The design is a pure function of these frozen inputs, so every controller (and every
    ``fmi2Reset`` of an FMU instance, every run of a sweep worker) with the same tuning
    reuses one table instead of designing the 87 grid speeds again. Callers must not
    modify the arrays the table returns.
    """
    return GainTable(vehicle, np.diag(q), R, N, dt, speeds)
