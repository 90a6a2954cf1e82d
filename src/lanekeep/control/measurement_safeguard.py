r"""The measurement-robust safeguard (``safeguard_mode = "measurement"``): the robust
safeguard's prediction (R1)-(R5) on an estimate whose error is bounded each step from what
the camera reports, with the latency hypotheses (R6) kept only while the camera's own
heading history is consistent with them.

The robust safeguard (:mod:`lanekeep.control.robust_barrier`) takes the estimate
:math:`\hat x_k` as the state, or as one of a few hypotheses fixed in advance. Following
the measurement-robust CBFs of Cosner, Singletary, Taylor, Molnar, Bouman and Ames (IROS
2021) and Dean et al. (CoRL 2020), this one asks the barrier condition for *every* state
the measurement is consistent with, :math:`x_k = \tilde x_k + e`, :math:`e \in
\mathcal E_k`, where the error set is computed each step from the markers' quality and
range, the two markers' disagreement, the time the lane has been lost and the latency the
estimator compensates. It is empty (zero margin) when the markers are good, and the
safeguard is then the robust one on the hypotheses the measurements have not refuted.

1. The measurement's noise (M1)
-------------------------------
The two markers measure each other: their headings should agree, and their distance
should equal the lane width of the last step. With independent noise of std
:math:`n_\varphi/q` per marker of quality :math:`q`, :math:`|\hat e^L_\varphi -
\hat e^R_\varphi|` has mean :math:`2 n_\varphi/(q\sqrt\pi)`, and the width's change
between two steps (four noises) has mean :math:`2 n_y\sqrt{2/\pi}/q`. Running means
(forgetting factor :math:`\beta = 0.95`) of the quality-weighted disagreements
:math:`\bar q\,|\hat e^L_\varphi - \hat e^R_\varphi|` and :math:`\bar q\,|w_k - w_{k-1}|`
give the measured noise levels at quality 1, :math:`\hat n_\varphi = \tfrac{\sqrt\pi}{2}
\bar\nu_\varphi`, :math:`\hat n_y = \tfrac12\sqrt{\pi/2}\,\bar\nu_w` (zero for noise-free
markers). A faded marker is also declared to be noisier: the camera's noise std at
quality 1, :math:`\nu_y, \nu_\varphi` (declared), scaled by :math:`(1-q)/q` beyond it. Per
marker, with the heading fitted over a shorter base when the range :math:`r` is below
:math:`r_0`,

.. math::
    s_\varphi = \frac{\max(\hat n_\varphi, \nu_\varphi(1-q))}{q}
                \max\Big(1, \frac{r_0}{r}\Big),\qquad
    s_y = \sqrt{\Big(\frac{\max(\hat n_y, \nu_y(1-q))}{q}\Big)^2 + d_s^2 s_\varphi^2}

(the heading enters the offset through Eq. 3). The fused path (Eq. 5, weight :math:`\mu`)
has :math:`s^2 = \mu^2 s_L^2 + (1-\mu)^2 s_R^2`; one marker its own :math:`s`. A
compensated latency :math:`\tau_s` carries the offset forward with :math:`\dot e_y = v_y
+ v_x e_\varphi`, adding :math:`v_x\tau_s s_\varphi` to :math:`s_y`.           (M1)

2. The estimate and its error (M0)
----------------------------------
The offset and heading are weighed against their dead-reckoned prediction (the
estimator's own, :math:`e_y^- = \tilde e_y + \Delta\tau(v_y + v_x\tilde e_\varphi)`,
:math:`e_\varphi^- = \tilde e_\varphi + \Delta\tau\,\dot e_\varphi`, with the last step's
rates) by a scalar Kalman step for each, measurement variance :math:`s^2` of (M1) and a
declared prediction error :math:`q_y, q_\varphi` per step:

.. math::
    P^-_y = (\sqrt{P_y} + \Delta\tau|v_x|\sqrt{P_\varphi})^2 + q_y^2,\quad
    P^-_\varphi = P_\varphi + q_\varphi^2,\quad
    G = \frac{P^-}{P^- + s^2},\quad \tilde e = e^- + G(\hat e - e^-),\quad
    P = (1 - G)P^-                                                            \qquad (M0)

(:math:`G = 1`, :math:`\tilde e = \hat e`, :math:`P = 0` when :math:`s = 0`; without a
marker, the prediction alone). The error set is the box of :math:`k_\sigma` standard
deviations, the rate's error following from :math:`\dot e_y = v_y + v_x e_\varphi`
(:math:`\dot e_\varphi = r - v_x c_R` uses no marker):

.. math::
    \mathcal E_k = \{(s_1\sigma_y,\ s_2 v_x\sigma_\varphi,\ s_2\sigma_\varphi,\ 0) :
                    |s_1|, |s_2| \le 1\},\qquad
    \sigma_y = k_\sigma\sqrt{P_y},\ \sigma_\varphi = k_\sigma\sqrt{P_\varphi}.

3. The margin (M2)-(M3)
-----------------------
For one row :math:`r` of (R4) (model, force sign, step :math:`j`) the predicted errors
of the true state are :math:`z(u) + P_r e`, :math:`z(u) = (a_y + g_y u, a_\varphi +
g_\varphi u)`, :math:`P_r` the state columns of the row's :math:`e_y` and :math:`e_\varphi`
lines of (R3). In the ellipse's norm :math:`\|z\|_W^2 = z_y^2/e_{ym}^2 +
z_\varphi^2/e_{\varphi m}^2` (:math:`h = 1 - \|z\|_W^2`) the triangle inequality gives
:math:`\|z + P_r e\|_W \le \|z\|_W + \rho_r` with

.. math::
    \rho_r = \max_{e\in\mathcal E_k}\|P_r e\|_W,\qquad
    \rho_r^2 = w_y(A^2 + B^2) + w_\varphi(C^2 + D^2) + 2\,|w_y AB + w_\varphi CD|,
                                                                              \qquad (M2)

:math:`A = P_{y0}\sigma_y`, :math:`B = (P_{y1}v_x + P_{y2})\sigma_\varphi`,
:math:`C = P_{\varphi 0}\sigma_y`, :math:`D = (P_{\varphi 1}v_x + P_{\varphi 2})
\sigma_\varphi`: :math:`\|P_r e\|_W^2` is a convex quadratic in :math:`(s_1, s_2)`, so its
maximum over the square is at a vertex, and the vertices differ only in the sign of the
cross term. The right-hand side of (R1) on the truth is largest where :math:`h` is, at the
point of the box nearest the centre, :math:`\bar h = 1 - w_y(|\tilde e_y| -
\sigma_y)_+^2 - w_\varphi(|\tilde e_\varphi| - \sigma_\varphi)_+^2`, :math:`\bar t_j =
\varepsilon + \lambda^j(\bar h - \varepsilon)`. So (R1) holds for every state of the box
when

.. math::
    \|z(u)\|_W \le \sqrt{(1 - \bar t_j)_+} - \rho_r =: \bar r_r
    \iff \alpha_r u^2 + 2\beta_r u + \kappa^+_r \le 0,\quad
    \kappa^+_r = w_y a_y^2 + w_\varphi a_\varphi^2 - \operatorname{sgn}(\bar r_r)\,\bar r_r^2
                                                                              \qquad (M3)

(:math:`\alpha, \beta` those of R4; a negative :math:`\bar r_r` makes the row infeasible,
continuously). With :math:`\sigma = 0` this is (R4) itself, computed as (R4), bit for bit.

4. Do no harm (M6)
------------------
The box's margin may start a correction the estimate itself does not ask for only where
the noise could already put the truth outside the ellipse. With the box's present point
farthest from the centre (around the estimate, the first hypothesis)

.. math::
    h_{far} = 1 - w_y(|\tilde e_y| + \sigma_y)^2
              - w_\varphi(|\tilde e_\varphi| + \sigma_\varphi)^2,                 \qquad (M6)

if (M3) for the whole box does not hold :math:`\delta^*` (after R2) but (R4) on the
estimate's kept hypotheses :math:`\tilde x_k` (share :math:`s = 0` of the box) does, and
:math:`h_{far} \ge 0`, :math:`\delta^*` passes unchanged (not active) and the step says so:
``measurement safeguard: box margin not applied: the estimate certifies ... rad, the whole
error box (sigma_y=..., sigma_phi=...) does not``. Otherwise (M3), (M4) and (R5) apply.
Where :math:`h_{far} \ge 0` every state of the box is inside the ellipse now, and the
box's margin only guards a future that the estimate's own prediction, which (R4) checks,
already certifies: there the box never starts a correction, it only adds to one. Where
:math:`h_{far} < 0` the noise alone could put the truth outside now, and the box's
margin applies as (M3)-(M4) derive it. (Why the gate: the box models noise, not an
uncompensated latency; on the paper's road with 0.19 s of latency the controller is not
told, a small box (:math:`\sigma_y \approx` 2.5 cm) and the estimate well inside
(:math:`h \approx 0.7`), corrections the box alone asked for came 0.1-0.3 s late and
drove a growing oscillation, up to 33 cm worse than the law alone. Why :math:`h_{far}`:
with the open road's noisy cameras the box reaches past the bound while the estimate is
still inside; the gate without this condition let the truth out on 2 % of those draws.
``docs/measurement_safeguard.md``.)

5. When it must choose (M4)
---------------------------
If (R4) on the estimate rejects :math:`\delta^*` and no admissible command satisfies (M3)
for the whole box, the measurement cannot
certify a command for every consistent state. The rows (M3) of the box scaled by
:math:`s \in [0, 1]` shrink as :math:`s` grows (:math:`\bar h` grows and :math:`s\rho_r`
grows, so every :math:`\kappa^+_r` does), and at :math:`s = 0` they are (R4) on the
estimate :math:`\tilde x_k`. The safeguard takes the largest :math:`s` whose interval is
not empty (bisection, 52 steps, over the rows that restrict the admissible set for the
whole box: no other row can bind for a share of it) and clips :math:`\delta^*` into it:
the command certified for the largest share of the error set. (52 steps: near a row whose
interval shrinks to a point the command moves like the square root of the share's
error, so a coarser share would let the command jump with rounding-level changes of its
inputs.) If (R4) itself is empty, the least-violating
command (R5) of its rows. Both are reported in the step's messages. Because the
estimate's error is carried through a loss of the markers (M0), the safeguard keeps
supervising the dead-reckoned estimate after ``lost_timeout`` (the law drops its feedback
there; the host must still take over).

6. Latency the measurements refute (M5)
---------------------------------------
(R6) imposes the condition for the markers being :math:`d = 0..\bar n` samples older than
the estimator assumes. The camera's heading history tells them apart when the heading
rate changes (a curve entry): over :math:`W` steps the fused marker heading changes by
:math:`\Delta_k = m_k - m_{k-W}` (:math:`m = -\hat e_\varphi` of the path), while
hypothesis :math:`d` predicts :math:`p_{k,d} = \Delta\tau\sum_{i=k-W}^{k-1}
\dot e_{\varphi, i - n_s - d}` (:math:`n_s` the compensated latency). With
:math:`J_d \leftarrow \beta J_d + (\Delta_k - p_{k,d})^2` the hypothesis is kept while

.. math::
    J_d \le \min_{d'} J_{d'} + (\tau_\varphi + 4 s_\varphi)^2                 \qquad (M5)

(:math:`\tau_\varphi` declared, :math:`s_\varphi` the last measured heading noise of M1);
before any evidence every hypothesis is kept, as in (R6). The heading hypotheses (the
lens' :math:`d_s c_R`, :math:`\pm\bar e_\varphi`) are (R6)'s, around :math:`\tilde x_k`.

Assumptions
-----------
* (A1) The markers' noise is independent between the two sides and between steps, of std
  inversely proportional to the quality (the faded-marker model of
  :mod:`lanekeep.world.camera`); a declared part :math:`\nu(1-q)/q` covers a faded marker
  before its disagreement has been measured.
* (A2) The yaw rate, lateral velocity, speed and previewed curvature are exact; the
  estimate's error is that of its offset and heading, and the dead-reckoned prediction's
  error per step is within :math:`q_y, q_\varphi`.
* (A3) The error set is a box of :math:`k_\sigma` standard deviations (noise beyond it is
  not covered); (M2) is exact for the box, and the triangle inequality and the decoupled
  worst cases of the two sides of (R1) make (M3) sufficient, not necessary.
* (A4) (M5) is a test, not a proof: a latency hypothesis is dropped only once the
  heading history contradicts it beyond the measured noise; a history with no change of
  the heading rate refutes nothing.
* The model set, the force bound and the horizon are (R3)'s (``Setup.robust``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from lanekeep.control.ranges import check_ranges, ranged
from lanekeep.control.robust_safeguard import (
    RobustBarrier,
    RobustSafeguard,
    admissible,
    interval,
)
from lanekeep.control.stages import SafeguardResult, StepContext
from lanekeep.errors import ParameterError

if TYPE_CHECKING:                              # no import cycle at run time
    from lanekeep.control.controller import Setup

#: Forgetting factor of the disagreement levels (M1) and of the latency evidence (M5).
BETA = 0.95
#: Longest rate history of (M5), steps: window + compensated latency + latency bound.
MEAS_HIST_MAX = 128
#: Smallest quality the noise model divides by (a marker accepted at quality 0).
Q_FLOOR = 0.05
#: Bisection steps of (M4) on the share of the box (resolution 2^-30: the command then
#: moves with the inputs continuously to far below 1e-9).
BISECT = 52
#: sqrt(pi) / 2 and sqrt(pi / 2) / 2: a std from a mean absolute difference (M1).
K_PHI = 0.5 * math.sqrt(math.pi)
K_W = 0.5 * math.sqrt(0.5 * math.pi)


@dataclass(frozen=True)
class MeasurementBounds:
    """The sensor model of the measurement-robust safeguard (``Setup.measurement``).

    Attributes
    ----------
    noise_ey, noise_ephi : float
        :math:`\\nu_y, \\nu_\\varphi` of (M1): the camera's offset (m) and heading (rad)
        noise std at quality 1, declared for faded markers (scaled by (1 - q) / q).
    sigmas : float
        :math:`k_\\sigma`, standard deviations the error box spans (M0).
    range_ref : float
        :math:`r_0` of (M1), m.
    process_ey, process_ephi : float
        :math:`q_y, q_\\varphi` of (M0): the dead-reckoned prediction's error per step
        (std), m and rad.
    window : int
        :math:`W` of (M5), steps.
    latency_tol : float
        :math:`\\tau_\\varphi` of (M5), rad.
    """

    noise_ey: float = ranged(0.05, 0.0, 1.0)
    noise_ephi: float = ranged(0.005, 0.0, 0.5)
    sigmas: float = ranged(1.5, 0.0, 10.0)
    range_ref: float = ranged(40.0, 1.0, 500.0)
    process_ey: float = ranged(0.005, 0.0, 1.0)
    process_ephi: float = ranged(0.001, 0.0, 0.5)
    window: int = ranged(5, 1, 32)
    latency_tol: float = ranged(0.002, 0.0, 0.5)

    def __post_init__(self) -> None:
        check_ranges(self)


# ------------------------------------------------------------------ closed forms
def marker_noise(quality: float, rng: float, n_y: float, n_phi: float, d_s: float,
                 mb: MeasurementBounds) -> tuple[float, float]:
    """``(s_y, s_phi)`` of one marker, (M1), from the measured levels at quality 1."""
    q = quality if quality > Q_FLOOR else Q_FLOOR
    fade = 1.0 - q
    a_phi = mb.noise_ephi * fade
    a_y = mb.noise_ey * fade
    short = mb.range_ref / rng if rng > 0.0 else 1.0
    s_phi = (n_phi if n_phi > a_phi else a_phi) / q * (short if short > 1.0 else 1.0)
    y = (n_y if n_y > a_y else a_y) / q
    return math.sqrt(y * y + d_s * d_s * s_phi * s_phi), s_phi


def box_radius(py: np.ndarray, pp: np.ndarray, vx: float, sig_y: float, sig_phi: float,
               wy: float, wp: float) -> np.ndarray:
    """:math:`\\rho_r` of (M2) for rows with state columns ``py`` (e_y line) and ``pp``
    (e_phi line), each (rows, 4)."""
    A = py[:, 0] * sig_y
    B = (py[:, 1] * vx + py[:, 2]) * sig_phi
    Cc = pp[:, 0] * sig_y
    D = (pp[:, 1] * vx + pp[:, 2]) * sig_phi
    r2 = wy * (A * A + B * B) + wp * (Cc * Cc + D * D) + 2.0 * np.abs(wy * A * B + wp * Cc * D)
    return np.sqrt(r2)


def h_extremes(x: np.ndarray, sig_y: float, sig_phi: float, wy: float, wp: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """``(h_max, h_min)`` of h over the box around each hypothesis (rows of ``x``)."""
    ay, ap = np.abs(x[:, 0]), np.abs(x[:, 2])
    ny, npp = np.maximum(ay - sig_y, 0.0), np.maximum(ap - sig_phi, 0.0)
    fy, fp = ay + sig_y, ap + sig_phi
    return 1.0 - wy * ny * ny - wp * npp * npp, 1.0 - wy * fy * fy - wp * fp * fp


class MeasurementStep(NamedTuple):
    """What :meth:`MeasurementSafeguard.observe` measured in a step."""

    sigma_y: float
    sigma_phi: float
    kept: tuple[int, ...]          # latency hypotheses d kept by (M5), 0 first


class MeasurementResult(NamedTuple):
    """Outcome of one supervision step: the robust result's fields, the tier used (0: the
    estimate certifies the nominal command, which the whole error box does not, its far
    point inside the ellipse, M6; 1:
    certified for the whole error box, M3; 2: for the largest share ``scale`` of it, M4;
    3: the least-violating command of R4's rows, R5) and that share."""

    delta: float
    h: float
    lower: float
    upper: float
    feasible: bool
    active: bool
    violation: float
    tier: int
    scale: float               # the share of the error box certified (tier 2: < 1)


class BoxRows(NamedTuple):
    """The parts of (M3) for every row (the order of :meth:`RobustBarrier.quadratics`:
    sign, model, step, hypothesis), from which :func:`kappa_box` forms the rows for the
    error box scaled by ``s``."""

    alpha: np.ndarray          # (rows,)
    beta: np.ndarray           # (rows,)
    kappa0: np.ndarray         # (rows,): (R4) on the estimate
    q0: np.ndarray             # (rows per hypothesis, n): w_y a_y^2 + w_phi a_phi^2
    rho: np.ndarray            # (rows per hypothesis,): (M2) of the whole box
    xs: np.ndarray             # (n, 4) hypotheses
    lamj: np.ndarray           # (H, 1)
    h: float                   # h of the first hypothesis
    consts: tuple              # (sig_y, sig_phi, wy, wp, epsilon, H)


def box_rows(barrier: RobustBarrier, xs, vx: float, c_future, e_ym: float, e_phim: float,
             gamma: float, epsilon: float, sig_y: float, sig_phi: float) -> BoxRows:
    """The rows of (R4) and the parts of (M3) at ``vx`` for the hypotheses ``xs``."""
    H = barrier.H
    xs, a, X, g = barrier.predicted(xs, vx, c_future)
    n = xs.shape[0]
    ay, ap = a[0::2], a[1::2]
    gy, gp = g[0::2, None], g[1::2, None]
    wy, wp = 1.0 / e_ym ** 2, 1.0 / e_phim ** 2
    h = 1.0 - wy * xs[:, 0] ** 2 - wp * xs[:, 2] ** 2
    lam = 1.0 - gamma * barrier.dt
    lamj = (np.sign(lam) * np.abs(lam) ** np.arange(1, H + 1, dtype=float))[:, None]
    blocks = ay.shape[0] // H
    alpha = np.broadcast_to(wy * gy * gy + wp * gp * gp, ay.shape).ravel()
    beta = (wy * ay * gy + wp * ap * gp).ravel()
    q0 = wy * ay * ay + wp * ap * ap                                   # (rows, n)
    t = epsilon + lamj * (h - epsilon)
    kappa0 = ((q0 - 1.0).reshape(blocks, H, n) + t).ravel()           # (R4)
    rho = box_radius(X[0::2, :4], X[1::2, :4], vx, sig_y, sig_phi, wy, wp)
    return BoxRows(alpha, beta, kappa0, q0, rho, xs, lamj, float(h[0]),
                   (sig_y, sig_phi, wy, wp, epsilon, H))


def h_far(b: BoxRows) -> float:
    """:math:`h_{far}` of (M6): h at the present point of the whole error box around the
    estimate (the first hypothesis) farthest from the centre."""
    sig_y, sig_phi, wy, wp, _, _ = b.consts
    fy, fp = abs(float(b.xs[0, 0])) + sig_y, abs(float(b.xs[0, 2])) + sig_phi
    return 1.0 - wy * fy * fy - wp * fp * fp


def restrictive(b: BoxRows, lo: float, hi: float) -> np.ndarray:
    """Indices of the rows whose interval for the whole box (M3) does not contain
    ``[lo, hi]``: the only rows that can bind for any share of it (intervals shrink as the
    share grows), so (M4) searches over these."""
    k1 = kappa_box(b, 1.0)
    al, be = b.alpha, b.beta
    dep = al > 1e-18
    disc = be * be - al * k1
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        lower, upper = (-be - sq) / al, (-be + sq) / al
    return np.flatnonzero(np.where(dep, (disc < 0.0) | (lower > lo) | (upper < hi),
                                   ~(k1 <= 0.0)))


def kappa_box(b: BoxRows, s: float) -> np.ndarray:
    """:math:`\\kappa^+` of (M3) for the error box scaled by ``s`` (0: ``kappa0``)."""
    if s == 0.0:
        return b.kappa0
    sig_y, sig_phi, wy, wp, eps, H = b.consts
    n = b.xs.shape[0]
    h_hi, _ = h_extremes(b.xs, s * sig_y, s * sig_phi, wy, wp)
    s_hi = np.sqrt(np.maximum(1.0 - (eps + b.lamj * (h_hi - eps)), 0.0))        # (H, n)
    blocks = b.rho.shape[0] // H
    r = (s_hi[None, :, :] - (s * b.rho).reshape(blocks, H, 1)).reshape(-1, n)
    return (b.q0 - np.sign(r) * r * r).ravel()


# ---------------------------------------------------------------------- safeguard
class MeasurementSafeguard(RobustSafeguard):
    """The measurement-robust safeguard as a :class:`~lanekeep.control.stages.Safeguard`:
    (M0)-(M6) of the module docstring on the robust safeguard's prediction rows
    (``Setup.robust``), with the sensor model ``Setup.measurement``.

    Attributes
    ----------
    measured : MeasurementStep or None
        The last step's error box and kept latency hypotheses.
    last : MeasurementResult or None
    supervises_lost : bool
        True: it keeps supervising after ``lost_timeout`` (M4).
    """

    safeguard_mode = "measurement"
    supervises_lost = True

    def __init__(self, setup: Setup, barrier: RobustBarrier | None = None) -> None:
        self.bounds_m: MeasurementBounds = setup.measurement
        self._fusion = setup.fusion
        self._n_s = setup.latency_steps
        n_lat = setup.robust.latency_steps(setup.dt)
        self._n_keep = self.bounds_m.window + self._n_s + n_lat
        if self._n_keep > MEAS_HIST_MAX:
            raise ParameterError(f"measurement safeguard: measurement_window + sensor_latency / "
                                 f"dt + robust_latency / dt gives {self._n_keep} steps of "
                                 f"history; at most {MEAS_HIST_MAX}")
        super().__init__(setup, setup.robust, barrier)

    def reset(self) -> None:
        super().reset()
        self._heads: deque = deque(maxlen=self.bounds_m.window + 1)   # m_k or None
        self._rates_m: deque = deque(maxlen=self._n_keep)             # de_phi, oldest first
        self._J = [0.0] * (self._n_lat + 1)
        self._nu = [0.0, 0.0, 0.0]          # (nu_phi, nu_w, both sides seen last step)
        self._f: tuple[float, float, float, float] | None = None   # (e_y, e_phi, P_y, P_phi)
        self._rate_prev = (0.0, 0.0, 0.0)
        self._s_phi = 0.0                   # the last measured heading noise (M5's tolerance)
        self._sig = (0.0, 0.0)
        self.measured: MeasurementStep | None = None

    def get_state(self) -> dict:
        st = super().get_state()
        st.update(heads=[None if m is None else float(m) for m in self._heads],
                  rates_m=[float(v) for v in self._rates_m], J=list(self._J),
                  nu=list(self._nu), filt=None if self._f is None else list(self._f),
                  rate_prev=list(self._rate_prev), s_phi=self._s_phi)
        return st

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`; an inconsistent memory (wrong lengths, non-finite
        values, a negative variance, level or evidence) raises ParameterError and changes
        nothing of it (what ``lk_meas_memory_check`` refuses in C)."""
        J = [float(v) for v in state.get("J", [0.0] * (self._n_lat + 1))]
        nu = [float(v) for v in state.get("nu", [0.0, 0.0, 0.0])]
        heads = [None if m is None else float(m) for m in state.get("heads", [])]
        rates = [float(v) for v in state.get("rates_m", [])]
        filt = state.get("filt")
        f = None if filt is None else tuple(float(v) for v in filt)
        rate_prev = tuple(float(v) for v in state.get("rate_prev", (0.0, 0.0, 0.0)))
        s_phi = float(state.get("s_phi", 0.0))
        values = [*J, *nu, *(m for m in heads if m is not None), *rates, *(f or ()),
                  *rate_prev, s_phi]
        if (len(J) != self._n_lat + 1 or len(nu) != 3 or len(rate_prev) != 3
                or len(heads) > self.bounds_m.window + 1 or len(rates) > self._n_keep
                or (f is not None and len(f) != 4)):
            raise ParameterError("measurement safeguard state: a part of the wrong length")
        if not all(math.isfinite(v) for v in values) or min(*J, nu[0], nu[1], s_phi) < 0.0 \
                or (f is not None and min(f[2], f[3]) < 0.0):
            raise ParameterError("measurement safeguard state: non-finite values or a "
                                 "negative variance, level or evidence")
        super().set_state(state)
        self._heads.clear()
        self._heads.extend(heads)
        self._rates_m.clear()
        self._rates_m.extend(rates)
        self._J, self._nu = J, nu
        self._f = f
        self._rate_prev = rate_prev
        self._s_phi = s_phi

    # ------------------------------------------------------------------ (M1)
    def _usable(self, m) -> bool:
        p = self._fusion
        return m is not None and m.quality >= p.quality_min and m.range >= p.range_min

    def _measure(self, ctx: StepContext) -> tuple[float, float] | None:
        """(M1): the std of this step's measured offset and heading; None: no marker."""
        mb, d_s = self.bounds_m, self._fusion.d_s
        left = ctx.left if self._usable(ctx.left) else None
        right = ctx.right if self._usable(ctx.right) else None
        nu = self._nu
        if left is not None and right is not None:
            qm = 0.5 * (left.quality + right.quality)
            nu[0] = BETA * nu[0] + (1.0 - BETA) * qm * abs(left.ephi - right.ephi)
            if nu[2] != 0.0:
                nu[1] = BETA * nu[1] + (1.0 - BETA) * qm * abs(ctx.width - ctx.width_prev)
            nu[2] = 1.0
        else:
            nu[2] = 0.0
        if ctx.path is None or (left is None and right is None):
            return None
        n_phi, n_y = K_PHI * nu[0], K_W * nu[1]
        if left is not None and right is not None:
            ly, lp = marker_noise(left.quality, left.range, n_y, n_phi, d_s, mb)
            ry, rp = marker_noise(right.quality, right.range, n_y, n_phi, d_s, mb)
            q_sum = left.quality + right.quality
            mu = left.quality / q_sum if q_sum > 0.0 else 0.5
            nv = 1.0 - mu
            sy = math.sqrt(mu * mu * ly * ly + nv * nv * ry * ry)
            sp = math.sqrt(mu * mu * lp * lp + nv * nv * rp * rp)
        else:
            m = left if left is not None else right
            assert m is not None
            sy, sp = marker_noise(m.quality, m.range, n_y, n_phi, d_s, mb)
        self._s_phi = sp
        return sy + ctx.vx * (self._n_s * self._dt) * sp, sp

    # ------------------------------------------------------------------ (M0)
    def _filter(self, x, noise: tuple[float, float] | None) -> tuple[float, float]:
        """(M0): the filtered (e_y, e_phi); keeps them and their variances."""
        mb, dt = self.bounds_m, self._dt
        f = self._f
        if f is None:                                   # first step: the estimate itself
            py, pp = (0.0, 0.0) if noise is None else (noise[0] * noise[0],
                                                        noise[1] * noise[1])
            self._f = (x[0], x[2], py, pp)
            return x[0], x[2]
        ey, ephi, py, pp = f
        vy_p, vx_p, dphi_p = self._rate_prev
        ey_m = ey + dt * (vy_p + vx_p * ephi)           # the estimator's dead reckoning
        ephi_m = ephi + dt * dphi_p
        sq = math.sqrt(py) + dt * abs(vx_p) * math.sqrt(pp)
        py_m = sq * sq + mb.process_ey * mb.process_ey
        pp_m = pp + mb.process_ephi * mb.process_ephi
        if noise is None:                               # no marker: the prediction
            self._f = (ey_m, ephi_m, py_m, pp_m)
            return ey_m, ephi_m
        ry, rp = noise[0] * noise[0], noise[1] * noise[1]
        if ry == 0.0:
            ey_f, py_f = x[0], 0.0
        else:
            g = py_m / (py_m + ry)
            ey_f, py_f = ey_m + g * (x[0] - ey_m), (1.0 - g) * py_m
        if rp == 0.0:
            ephi_f, pp_f = x[2], 0.0
        else:
            g = pp_m / (pp_m + rp)
            ephi_f, pp_f = ephi_m + g * (x[2] - ephi_m), (1.0 - g) * pp_m
        self._f = (ey_f, ephi_f, py_f, pp_f)
        return ey_f, ephi_f

    # ------------------------------------------------------------------ (M5)
    def _evidence(self, ctx: StepContext) -> tuple[int, ...]:
        W, n_lat, n_s, dt = self.bounds_m.window, self._n_lat, self._n_s, self._dt
        m_k = -ctx.path.ephi if ctx.path is not None else None
        heads, rates = self._heads, self._rates_m
        heads.append(m_k)
        if (n_lat and m_k is not None and len(heads) == W + 1 and heads[0] is not None
                and len(rates) == self._n_keep):
            delta = m_k - heads[0]
            r = list(rates)                      # de_phi of steps k - n_keep .. k - 1
            L = len(r)
            for d in range(n_lat + 1):
                lag = n_s + d
                acc = 0.0
                for i in range(L - W - lag, L - lag):
                    acc += r[i]
                res = delta - dt * acc
                self._J[d] = BETA * self._J[d] + res * res
        rates.append(ctx.x[3])
        if not n_lat:
            return (0,)
        tol = self.bounds_m.latency_tol + 4.0 * self._s_phi
        lim = min(self._J) + tol * tol
        return tuple(d for d in range(n_lat + 1) if d == 0 or self._J[d] <= lim)

    def observe(self, ctx: StepContext) -> None:
        """(M1), (M0) and (M5), then the hypotheses of (R6) the evidence keeps, around the
        filtered estimate."""
        x, vx = ctx.x, ctx.vx
        vy = x[1] - vx * x[2]
        ey_f, ephi_f = self._filter(x, self._measure(ctx))
        k = self.bounds_m.sigmas
        _, _, py, pp = self._f                          # type: ignore[misc]
        sig = self._sig = (k * math.sqrt(py), k * math.sqrt(pp))
        self._rate_prev = (vy, vx, x[3])
        kept = self._evidence(ctx)
        n_before = len(self._hist)
        xf = x if (ey_f == x[0] and ephi_f == x[2]) else (ey_f, vy + vx * ephi_f, ephi_f, x[3])
        super().observe(ctx._replace(x=xf))
        xs = self._xs
        assert xs is not None
        n_lat_rows = 1 + min(self._n_lat, n_before)          # d = 0..min(n_lat, history)
        keep = [i for i in range(n_lat_rows) if i in kept] + list(range(n_lat_rows, len(xs)))
        self._xs = xs[keep]
        self.measured = MeasurementStep(sig[0], sig[1], kept)

    def __call__(self, delta_star: float, ctx: StepContext) -> SafeguardResult:
        s, t = ctx.setup, ctx.tuning
        c = self._c_future if self._c_future is not None else (ctx.c_now,)
        xs = self._xs if self._xs is not None else np.asarray(ctx.x, dtype=float)
        sy, sp = self._sig
        res = supervise_measurement(self.robust, delta_star, xs, ctx.vx, c, ctx.delta_prev,
                                    s.delta_max, s.delta_rate_max, t.e_ym, t.e_phim, t.gamma,
                                    t.epsilon, sy, sp)
        self.last = res                                  # type: ignore[assignment]
        if res.tier == 0:
            ctx.messages.append(f"measurement safeguard: box margin not applied: the estimate "
                                f"certifies {res.delta:.5f} rad, the whole error box "
                                f"(sigma_y={sy:.3f} m, sigma_phi={sp:.4f} rad) does not")
        elif res.tier == 2 and res.active:
            ctx.messages.append(f"measurement safeguard: no command certified for the whole "
                                f"error box (sigma_y={sy:.3f} m, sigma_phi={sp:.4f} rad); "
                                f"{res.delta:.5f} rad certified for {100 * res.scale:.0f} % "
                                f"of it")
        elif res.tier == 3:
            ctx.messages.append(f"measurement safeguard: no admissible command keeps the "
                                f"barrier condition (h={res.h:.4f}); least-violating command "
                                f"{res.delta:.5f} rad (violation {res.violation:.3g})")
        bound = res.delta if res.active else math.inf
        return SafeguardResult(res.h, bound, res.active, res.delta)


def supervise_measurement(barrier: RobustBarrier, delta_star: float, xs, vx: float, c_future,
                          delta_prev: float, delta_max: float, rate_max: float, e_ym: float,
                          e_phim: float, gamma: float, epsilon: float, sig_y: float,
                          sig_phi: float) -> MeasurementResult:
    """(R2), (M3), (M6), (M4) and (R5) on the hypotheses ``xs`` with the error box
    ``(sig_y, sig_phi)``."""
    b = box_rows(barrier, xs, vx, c_future, e_ym, e_phim, gamma, epsilon, sig_y, sig_phi)
    lo, hi, d_lim = admissible(delta_star, delta_prev, delta_max, rate_max, barrier.dt)

    def result(ok, lower, upper, tier, scale):
        d = upper if d_lim > upper else (lower if d_lim < lower else d_lim)
        return MeasurementResult(d, b.h, lower, upper, True, d != d_lim, 0.0, tier, scale)

    exact = sig_y == 0.0 and sig_phi == 0.0
    ok1, low1, up1 = (False, lo, hi) if exact else interval(b.alpha, b.beta, kappa_box(b, 1.0),
                                                            lo, hi)
    if ok1 and low1 <= d_lim <= up1:             # (M3): the whole box certifies delta*
        return result(ok1, low1, up1, 1, 1.0)
    ok, lower, upper = interval(b.alpha, b.beta, b.kappa0, lo, hi)     # (R4) on the estimate
    if ok and exact:
        return result(ok, lower, upper, 1, 1.0)
    if ok and lower <= d_lim <= upper and h_far(b) >= 0.0:
        return result(ok, lower, upper, 0, 0.0)  # (M6): the estimate certifies delta*, and
        #                                          the whole present box is in the ellipse
    if ok1:                                      # (M3): delta* clipped into the whole box's
        return result(ok1, low1, up1, 1, 1.0)
    if ok:                       # (M4): the largest share of the box still certified
        idx = restrictive(b, lo, hi)
        al, be = b.alpha[idx], b.beta[idx]
        s_ok, s_bad = 0.0, 1.0
        for _ in range(BISECT):
            mid = 0.5 * (s_ok + s_bad)
            ok_m, lo_m, up_m = interval(al, be, kappa_box(b, mid)[idx], lo, hi)
            if ok_m:
                s_ok, lower, upper = mid, lo_m, up_m
            else:
                s_bad = mid
        return result(True, lower, upper, 2, s_ok)
    d, v = barrier._least_violating(b.alpha, b.beta, b.kappa0, lo, hi, d_lim)
    return MeasurementResult(d, b.h, math.nan, math.nan, False, d != d_lim, v, 3, 0.0)
