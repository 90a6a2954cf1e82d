r"""The robust safeguard's computation: prediction rows (R3), the closed form (R4) with the
admissible set (R2), the least-violating command (R5) and the state hypotheses (R6).

The derivation (R1)-(R6) is the docstring of :mod:`lanekeep.control.robust_barrier`, which
re-exports everything here; this module holds the computation without the controller, so
that :class:`~lanekeep.control.controller.LaneKeepingController` can build the robust
pipeline itself (``Setup(safeguard_mode="robust")``) with no import cycle. The C mirror is
``fmu_src/LaneKeepingController/native/lk_robust.c`` (same algorithm, same order).
"""

from __future__ import annotations

import functools
import math
from collections import deque
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from lanekeep.control.robust_bounds import RobustBounds
from lanekeep.control.stages import SafeguardResult, StepContext
from lanekeep.control.vehicle import VehicleParams, continuous_error_model
from lanekeep.errors import ParameterError, check_range

if TYPE_CHECKING:                              # no import cycle at run time
    from lanekeep.control.controller import Setup


class RobustResult(NamedTuple):
    """Outcome of one robust supervision step (immutable).

    Attributes
    ----------
    delta : float
        Supervised command, rad, inside the admissible interval (R2).
    h : float
        :math:`h(x_k)`.
    lower, upper : float
        The admissible safe interval :math:`[u_-, u_+]` (NaN when empty).
    feasible : bool
        False when no admissible command satisfies (R1) for every model: ``delta`` is
        then the least-violating one (R5).
    active : bool
        True when the safeguard changed the command beyond what the limits would
        (:math:`\\delta \\ne \\mathrm{clip}(\\delta^*, \\mathcal U_k)`).
    violation : float
        :math:`V(\\delta)` of (R5): 0 when feasible.
    """

    delta: float
    h: float
    lower: float
    upper: float
    feasible: bool
    active: bool
    violation: float


def _prediction_rows(vehicle: VehicleParams, vx: float, dt: float, H: int
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of (R3) for one model: e_y and e_phi at j = 1..H, as

    ``X`` (2H, 4 + H): on ``[x_k, c_0..c_{H-1}]``; ``g`` (2H,): on u; ``e`` (2H,): on F.
    Row ``2(j-1)`` is e_y(k+j), row ``2(j-1)+1`` is e_phi(k+j).
    """
    import scipy.linalg  # here: importing lanekeep.control stays light

    Ao, Bo, Do = continuous_error_model(vehicle, vx)
    M = np.zeros((7, 7))
    M[:4, :4], M[:4, 4], M[:4, 5] = Ao, Bo, Do
    M[1, 6] = 1.0 / vehicle.m
    Ed = scipy.linalg.expm(M * dt)
    A, B, D, E = Ed[:4, :4], Ed[:4, 4], Ed[:4, 5], Ed[:4, 6]
    X = np.zeros((2 * H, 4 + H))
    g = np.zeros(2 * H)
    e = np.zeros(2 * H)
    Phi = np.eye(4)
    S = np.zeros((4, 4))
    W = np.zeros((4, H))
    for j in range(1, H + 1):
        S = A @ S + np.eye(4)          # S_j = sum_{l<j} A^l
        Phi = A @ Phi                  # A^j
        W = A @ W
        W[:, j - 1] = D                # column l holds A^{j-1-l} D
        for r, i in ((0, 0), (1, 2)):
            X[2 * (j - 1) + r, :4] = Phi[i]
            X[2 * (j - 1) + r, 4:] = W[i]
            g[2 * (j - 1) + r] = S[i] @ B
            e[2 * (j - 1) + r] = S[i] @ E
    return X, g, e


def admissible(delta_star: float, delta_prev: float, delta_max: float, rate_max: float,
               dt: float) -> tuple[float, float, float]:
    """(R2): the admissible interval ``[lo, hi]`` and ``delta_star`` clipped into it."""
    step = rate_max * dt
    lo = max(-delta_max, delta_prev - step)
    hi = min(delta_max, delta_prev + step)
    if lo > hi:                          # previous command outside the angle limit
        lo = hi = max(-delta_max, min(delta_max, delta_prev))
    d_star = float(delta_star)
    return lo, hi, (hi if d_star > hi else (lo if d_star < lo else d_star))


def interval(alpha: np.ndarray, beta: np.ndarray, kappa: np.ndarray, lo: float, hi: float
             ) -> tuple[bool, float, float]:
    """(R4): ``(nonempty, lower, upper)``, the intersection of every row's interval
    :math:`\\alpha u^2 + 2\\beta u + \\kappa \\le 0` with ``[lo, hi]`` (a row with
    :math:`\\alpha = 0` holds for every u or none)."""
    dep = alpha > 1e-18
    lower, upper = lo, hi
    ok = bool(np.all(kappa[~dep] <= 0.0))
    if ok and dep.any():
        al, be, ka = alpha[dep], beta[dep], kappa[dep]
        disc = be * be - al * ka
        if disc.min() < 0.0:
            ok = False
        else:
            sq = np.sqrt(disc)
            lower = max(lo, float(((-be - sq) / al).max()))
            upper = min(hi, float(((-be + sq) / al).min()))
            ok = lower <= upper
    return ok, lower, upper


class RobustBarrier:
    """The robust safeguard of this module, for one nominal vehicle and sample time.

    Parameters
    ----------
    vehicle : VehicleParams
        The design (nominal) vehicle.
    dt : float
        Sample time, s.
    bounds : RobustBounds
    """

    def __init__(self, vehicle: VehicleParams, dt: float,
                 bounds: RobustBounds = RobustBounds()) -> None:
        self.vehicle = vehicle
        self.dt = check_range("dt", dt, 1e-4, 1.0)
        self.bounds = bounds
        self.H = bounds.horizon_steps(dt)
        self.models = bounds.models(vehicle)
        self._rows: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._last: tuple[float | None, Any] = (None, None)
        H = self.H
        self._pow = np.arange(1, H + 1, dtype=float)          # j of each step
        self._lam: tuple[float | None, Any] = (None, None)    # (lambda, lambda^j)

    # ------------------------------------------------------------------ rows
    def prepare(self, v_low: float, v_high: float) -> None:
        """Compute the rows of every grid speed in [v_low, v_high] now (about 11 ms
        each), so that no step pays for them."""
        for i in self.bounds.grid_indices(v_low, v_high):
            self._rows_at_index(i)

    def _rows_at_index(self, i: int):
        hit = self._rows.get(i)
        if hit is None:
            vx = i * self.bounds.v_step
            Xs, gs, es = zip(*(_prediction_rows(m, vx, self.dt, self.H) for m in self.models))
            F = self.bounds.lateral_force
            X, g, e = np.vstack(Xs), np.concatenate(gs), np.concatenate(es)
            # both force signs: (model, sign, step, e_y/e_phi)
            hit = self._rows[i] = (np.vstack([X, X]), np.concatenate([g, g]),
                                   np.concatenate([e * F, -e * F]))
        return hit

    def rows(self, vx: float):
        """``(X, g, f)`` of all rows at ``vx``: predicted errors are ``X @ [x, c] + g u + f``
        (``f`` the force term), linearly interpolated between grid speeds."""
        if vx == self._last[0]:
            return self._last[1]
        if not vx > 0.0 or not math.isfinite(vx):
            raise ParameterError(f"vx must lie in (0, inf), got {vx!r}")
        q = vx / self.bounds.v_step
        i = max(int(math.floor(q)), 1)
        w = q - i
        a = self._rows_at_index(i)
        if w == 0.0:
            out = a
        else:
            b = self._rows_at_index(i + 1)
            out = tuple((1.0 - w) * p + w * r for p, r in zip(a, b))
        self._last = (vx, out)
        return out

    # ------------------------------------------------------------------ step
    def predicted(self, x, vx: float, c_future):
        """``(xs, a, X, g)``: the hypotheses as (n, 4), the predicted errors with u = 0
        (R3; rows, n), and the rows' X and g at ``vx``."""
        H = self.H
        c = np.asarray(c_future, dtype=float).ravel()
        if c.size == 0:
            raise ParameterError("c_future must hold at least one curvature sample")
        if c.size < H:
            c = np.concatenate([c, np.full(H - c.size, c[-1])])
        xs = np.asarray(x, dtype=float)
        xs = xs.reshape(1, -1) if xs.ndim == 1 else xs
        if xs.ndim != 2 or xs.shape[1] != 4:
            raise ParameterError(f"x must have 4 entries per hypothesis, got shape {xs.shape}")
        Z = np.empty((4 + H, xs.shape[0]))
        Z[:4] = xs.T
        Z[4:] = c[:H, None]
        X, g, f = self.rows(vx)
        return xs, X @ Z + f[:, None], X, g

    def quadratics(self, x, vx: float, c_future, e_ym: float, e_phim: float, gamma: float,
                   epsilon: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Coefficients ``(alpha, beta, kappa)`` of (R4) for every row, and ``h(x_k)``.

        ``x`` is one state (4,) or several hypotheses of it (n, 4) (the rows of every
        hypothesis are imposed; the returned ``h`` is the first one's). ``c_future`` holds
        the curvature samples c_R(k), c_R(k+1), ...; fewer than H are extended with the
        last one.
        """
        H = self.H
        xs, a, X, g = self.predicted(x, vx, c_future)
        n = xs.shape[0]
        ay, ap = a[0::2], a[1::2]
        gy, gp = g[0::2, None], g[1::2, None]
        wy, wp = 1.0 / e_ym ** 2, 1.0 / e_phim ** 2
        h = 1.0 - wy * xs[:, 0] ** 2 - wp * xs[:, 2] ** 2          # (n,)
        lam = 1.0 - gamma * self.dt
        if self._lam[0] != lam:
            self._lam = (lam, np.sign(lam) * np.abs(lam) ** self._pow)
        t = epsilon + self._lam[1][:, None] * (h - epsilon)             # (H, n)
        blocks = ay.shape[0] // H
        alpha = np.broadcast_to(wy * gy * gy + wp * gp * gp, ay.shape).ravel()
        beta = (wy * ay * gy + wp * ap * gp).ravel()
        kappa = ((wy * ay * ay + wp * ap * ap - 1.0).reshape(blocks, H, n) + t).ravel()
        return alpha, beta, kappa, float(h[0])

    def supervise(self, delta_star: float, x, vx: float, c_future, delta_prev: float,
                  delta_max: float, rate_max: float, e_ym: float, e_phim: float,
                  gamma: float, epsilon: float = 0.0) -> RobustResult:
        """Supervise ``delta_star``: (R2)-(R5) of the module docstring.

        Parameters
        ----------
        delta_star : float
            Nominal command, rad.
        x : (4,) or (n, 4) array_like
            State estimate (e_y, de_y, e_phi, de_phi) at step k, or hypotheses of it
            (R6); (R1) is imposed for each.
        vx : float
            Speed, m/s, > 0.
        c_future : array_like
            Curvature samples c_R(k), c_R(k+1), ... (at least one), 1/m.
        delta_prev : float
            The previous command (the actuator's state), rad.
        delta_max, rate_max : float
            Steering angle (rad) and rate (rad/s) limits.
        e_ym, e_phim, gamma, epsilon : float
            The safe set and decay rate (the tuning's barrier parameters).
        """
        alpha, beta, kappa, h = self.quadratics(x, vx, c_future, e_ym, e_phim, gamma, epsilon)
        lo, hi, d_lim = admissible(delta_star, delta_prev, delta_max, rate_max, self.dt)
        ok, lower, upper = interval(alpha, beta, kappa, lo, hi)             # (R4)
        if ok:
            d = upper if d_lim > upper else (lower if d_lim < lower else d_lim)
            return RobustResult(d, h, lower, upper, True, d != d_lim, 0.0)
        d, v = self._least_violating(alpha, beta, kappa, lo, hi, d_lim)
        return RobustResult(d, h, math.nan, math.nan, False, d != d_lim, v)

    def _least_violating(self, alpha, beta, kappa, lo, hi, d_lim) -> tuple[float, float]:
        """(R5) on a grid over [lo, hi], refined once; ties go to the point nearest d_lim."""
        n = self.bounds.grid
        best_u, best_v = d_lim, self._violation(alpha, beta, kappa, np.array([d_lim]))[0]
        a, b = lo, hi
        for _ in range(2):
            u = np.linspace(a, b, n)
            v = self._violation(alpha, beta, kappa, u)
            i = int(np.argmin(v + 1e-12 * np.abs(u - d_lim)))
            if v[i] < best_v - 1e-12 or (abs(v[i] - best_v) <= 1e-12
                                         and abs(u[i] - d_lim) < abs(best_u - d_lim)):
                best_u, best_v = float(u[i]), float(v[i])
            w = (b - a) / (n - 1)
            a, b = max(lo, best_u - w), min(hi, best_u + w)
            if b <= a:
                break
        return best_u, float(best_v)

    @staticmethod
    def _violation(alpha, beta, kappa, u: np.ndarray) -> np.ndarray:
        q = alpha[:, None] * u[None, :] ** 2 + 2.0 * beta[:, None] * u[None, :] + kappa[:, None]
        return np.maximum(q, 0.0).sum(axis=0)


@functools.lru_cache(maxsize=8)
def cached_robust_barrier(vehicle: VehicleParams, dt: float, bounds: RobustBounds,
                          v_low: float, v_high: float) -> RobustBarrier:
    """A :class:`RobustBarrier` prepared over [v_low, v_high], shared per process (as
    :func:`~lanekeep.control.preview.cached_gain_table`): its rows depend on these
    arguments only and cost about 11 ms per grid speed, the bulk of a controller's
    construction in robust mode. Its caches (the rows, the last speed's interpolation)
    are pure functions of their keys, so controllers may share it."""
    barrier = RobustBarrier(vehicle, dt, bounds)
    barrier.prepare(v_low, v_high)
    return barrier


# ---------------------------------------------------------------------- safeguard
class RobustSafeguard:
    r"""The robust safeguard as a :class:`~lanekeep.control.stages.Safeguard` plug-in.

    It sees every computed step (:meth:`observe`, before the law) and supervises when the
    barrier is enabled (:meth:`__call__`). The hypotheses (R6) of the present state are
    formed from a history of the last rates (part of the controller's ``get_state`` under
    ``"safeguard"``, :meth:`get_state`); the tuning's ``e_ym, e_phim, gamma, epsilon`` and
    ``barrier_enabled`` mean what they mean for the paper's barrier. The previewed
    curvature samples (when valid; else the camera's polynomial, else the current
    curvature) feed the prediction (R3), for the PD law as well.

    Attributes
    ----------
    robust : RobustBarrier
        The condition, prepared over the speed range (one may serve many controllers).
    last : RobustResult or None
        The last supervision step's outcome.
    """

    safeguard_mode = "robust"

    def __init__(self, setup: Setup, bounds: RobustBounds = RobustBounds(),
                 barrier: RobustBarrier | None = None) -> None:
        if barrier is not None and (barrier.vehicle != setup.vehicle or barrier.dt != setup.dt
                                    or barrier.bounds != bounds):
            raise ParameterError("barrier was built for another vehicle, dt or bounds")
        if barrier is None:
            barrier = cached_robust_barrier(setup.vehicle, setup.dt, bounds, setup.v_min,
                                            setup.v_max)
        self.robust = barrier
        self._dt, self._d_s = setup.dt, setup.fusion.d_s
        # the estimator's carry-forward of a compensated latency integrates the heading into
        # the offset over that time, as dead reckoning does over a loss (R6)
        self._t_comp = setup.latency_steps * setup.dt
        self.reset()

    def reset(self) -> None:
        n = self.robust.bounds.latency_steps(self._dt)
        self._hist: deque = deque(maxlen=max(n, 1))
        self._n_lat = n
        self._c_future: np.ndarray | None = None
        self._xs: np.ndarray | None = None
        self.last: RobustResult | None = None

    def get_state(self) -> dict:
        """The memory a step depends on: the rate history of (R6), oldest first (as plain
        lists, for FMU states; the controller's ``get_state`` includes it)."""
        return {"history": [list(r) for r in self._hist]}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state` (at most the last ``round(latency / dt)`` entries)."""
        hist = [tuple(float(v) for v in r) for r in state.get("history", [])]
        if any(len(r) != 3 or not all(math.isfinite(v) for v in r) for r in hist):
            raise ParameterError("robust safeguard history entries must be 3 finite floats")
        self._hist.clear()
        self._hist.extend(hist[-self._n_lat:] if self._n_lat else [])

    def _hypotheses(self, x, vx: float) -> np.ndarray:
        r"""The present state if the markers are d = 0..n samples older than the estimator
        assumed: offset and heading carried forward over the last d samples' rates (oldest
        first, as the estimator does), :math:`\dot e_y = v_y + v_x e_\varphi` re-formed."""
        dt = self._dt
        vy = x[1] - vx * x[2]
        out = [x]
        if not self._n_lat:
            return np.array(out, dtype=float)
        hist = list(self._hist)
        for d in range(1, min(self._n_lat, len(hist)) + 1):
            e_y, e_phi = x[0], x[2]
            for vy_j, vx_j, dphi_j in hist[-d:]:
                e_y += dt * (vy_j + vx_j * e_phi)
                e_phi += dt * dphi_j
            out.append((e_y, vy + vx * e_phi, e_phi, x[3]))
        self._hist.append((vy, vx, x[3]))
        return np.array(out)

    def observe(self, ctx: StepContext) -> None:
        """Every computed step: the previewed curvature and the state hypotheses."""
        H = self.robust.H
        x, vx, samples, path = ctx.x, ctx.vx, ctx.samples, ctx.path
        if samples is not None:
            self._c_future = samples[:H]
        elif path is not None:       # Eq. (2): the camera's curvature, linear in distance
            self._c_future = path.c + path.dc * vx * self._dt * np.arange(H)
        else:
            self._c_future = None
        xs = self._hypotheses(x, vx)
        c0 = self._c_future[0] if self._c_future is not None else ctx.c_now
        # heading hypotheses: the camera's geometry (the marker's heading is the path's at
        # d_s ahead, d_s c_R off the c.g.'s) and a declared +-bound; dead reckoning
        # integrates a heading error into the offset over the time the lane is lost
        e = self.robust.bounds.heading_error
        shifts = [self._d_s * c0] + ([e, -e] if e > 0.0 else [])
        T = (ctx.lost_time if path is None else 0.0) + self._t_comp
        x0 = xs[0]
        extra = [x0 + np.array([vx * T * g, vx * g, g, 0.0]) for g in shifts if g != 0.0]
        if extra:
            xs = np.vstack([xs, extra])
        self._xs = xs

    def __call__(self, delta_star: float, ctx: StepContext) -> SafeguardResult:
        s, t = ctx.setup, ctx.tuning
        c = self._c_future if self._c_future is not None else (ctx.c_now,)
        xs = self._xs if self._xs is not None else ctx.x     # (hypotheses: see observe)
        res = self.last = self.robust.supervise(delta_star, xs, ctx.vx, c, ctx.delta_prev,
                                                s.delta_max, s.delta_rate_max, t.e_ym,
                                                t.e_phim, t.gamma, t.epsilon)
        if not res.feasible:
            ctx.messages.append(f"robust safeguard: no admissible command keeps the barrier "
                                f"condition (h={res.h:.4f}); least-violating command "
                                f"{res.delta:.5f} rad (violation {res.violation:.3g})")
        bound = res.delta if res.active else math.inf
        return SafeguardResult(res.h, bound, res.active, res.delta)
