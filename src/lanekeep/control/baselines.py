r"""Baselines for the head-to-head: a linear MPC and a CBF-QP safety filter (OSQP).

Both are plug-ins for one stage of
:class:`~lanekeep.control.controller.LaneKeepingController` (:mod:`lanekeep.control.stages`),
so they run in the same closed loop, on the same estimate and limits, as the paper's laws.

* :class:`MPCLaw` replaces the preview law by linear MPC on the same discrete
  error model (Eq. 8): over :math:`H = N+1` steps,

  .. math::
      \min_{\delta_0..\delta_{H-1}} \sum_{k=0}^{H-1} x_k^T Q x_k + R\delta_k^2 + x_H^T P x_H,
      \quad x_{k+1} = A x_k + B\delta_k + D c_R(k+j),

  with :math:`P` the 4-state DARE solution (exact cost-to-go on the straight road the
  paper assumes beyond the window), :math:`|\delta_k| \le \delta_{max}` and
  :math:`|\delta_k - \delta_{k-1}| \le \dot\delta_{max}\Delta\tau` (from the previous
  command). Condensed to a QP in the inputs, solved with OSQP, warm-started. With the
  constraints inactive its first move is the preview law's :math:`\delta^*` (tested).
* :class:`CBFQPSafeguard` replaces the closed-form supervision of Eq. (35) by

  .. math::
      \min_{\delta, s \ge 0} (\delta - \delta^*)^2 + s^2 + \rho s \quad\text{s.t.}\quad
      \frac{b\delta - \hat\Phi}{|b|} \le s,\; |\delta| \le \delta_{max},\;
      |\delta - \delta_{prev}| \le \dot\delta_{max}\Delta\tau

  on the same :math:`b, \hat\Phi` (Eq. 33), the barrier row divided by :math:`|b|` (slack
  in rad), with an exact linear penalty on the slack. Without binding limits it is the closed form
  (tested); when the barrier and the limits conflict the slack keeps it feasible.

A solver that fails (not solved, or non-finite) is reported in the step's messages and
the step falls back to the closed-form law: never an exception, never a NaN.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from lanekeep.control.controller import LaneKeepingController, Setup, Tuning
from lanekeep.control.modes import SafeguardMode
from lanekeep.control.preview import design_preview
from lanekeep.control.stages import ClosedFormBarrier, PaperLaw, SafeguardResult, StepContext
from lanekeep.control.vehicle import discrete_error_model
from lanekeep.errors import ParameterError

#: Linear (exact-penalty) weight of the CBF-QP's slack. The barrier row is divided by |b|,
#: so the slack is in rad and the constraint's multiplier is 2 |delta* - delta_bar| (at
#: most a few); above it the slack is exactly 0 whenever the barrier is feasible within the
#: limits. (A quadratic weight this large would make the QP too ill-conditioned for OSQP.)
RHO = 1e4
#: What the CBF-QP's result may differ from the closed form by, rad (OSQP stops at eps
#: 1e-10 on scaled residuals; the largest gap measured over 300 states was 2.7e-7).
SOLVER_TOL = 1e-6


def _osqp(P, q, A, l, u, eps=1e-10):
    import osqp

    prob = osqp.OSQP()
    prob.setup(sp.csc_matrix(np.triu(P)), q, sp.csc_matrix(A), l, u, eps_abs=eps, eps_rel=eps,
               max_iter=20000, polishing=False, verbose=False, warm_starting=True)
    return prob


def _solved(res) -> bool:
    return bool(res.info.status in ("solved", "solved inaccurate") and
                res.x is not None and np.all(np.isfinite(res.x)))


class MPCLaw:
    """Linear MPC in place of the preview law (a :class:`~lanekeep.control.stages.NominalLaw`).

    With preview off, or the lane lost long, it returns the paper's law (PD as designed);
    when OSQP fails it reports it and returns the preview law.
    """

    def __init__(self) -> None:
        self._qp: dict[tuple, tuple] = {}
        self._paper = PaperLaw()
        self.last_solver = ""

    def reset(self) -> None:
        """The QP cache survives a reset (it depends on the tuning only)."""
        self.last_solver = ""

    def _matrices(self, ctx: StepContext, N: int):
        """Condensed prediction at ``vx``: X = Phi x0 + G u + F c (stacked x_1..x_H)."""
        setup, tun, vx = ctx.setup, ctx.tuning, ctx.vx
        key = (vx, N, tuple(tun.q), tun.R, setup.vehicle, setup.dt)
        hit = self._qp.get(key)
        if hit is not None:
            return hit
        if len(self._qp) > 16:
            self._qp.clear()
        A, B, D = discrete_error_model(setup.vehicle, vx, setup.dt)
        H = N + 1
        n = 4
        Phi = np.zeros((H * n, n))
        G = np.zeros((H * n, H))
        F = np.zeros((H * n, H))
        Ak = np.eye(n)
        powers = [np.eye(n)]
        for k in range(H):
            Ak = A @ Ak
            powers.append(Ak)
            Phi[k * n:(k + 1) * n] = Ak
        for k in range(H):              # x_{k+1} = sum_{i<=k} A^{k-i} (B u_i + D c_i)
            for i in range(k + 1):
                G[k * n:(k + 1) * n, i] = powers[k - i] @ B
                F[k * n:(k + 1) * n, i] = powers[k - i] @ D
        Q = np.diag(tun.q)
        P = design_preview(setup.vehicle, vx, Q, tun.R, 0, setup.dt).P
        W = np.kron(np.eye(H), Q)
        W[-n:, -n:] = P                 # terminal cost on x_H
        Hq = 2.0 * (G.T @ W @ G + tun.R * np.eye(H))
        Dm = np.eye(H) - np.eye(H, k=-1)       # u_k - u_{k-1} (u_{-1} = previous command)
        Acon = np.vstack([np.eye(H), Dm])
        prob = _osqp(Hq, np.zeros(H), Acon, -np.ones(2 * H), np.ones(2 * H))
        hit = self._qp[key] = (Phi, G, F, W, Hq, prob)
        return hit

    def __call__(self, ctx: StepContext) -> tuple[float, float]:
        d_fb, d_ff = self._paper(ctx)
        if ctx.lost_long or not ctx.tuning.preview_enabled:
            return d_fb, d_ff              # PD keeps the paper's law; lost lane as designed
        N = ctx.tuning.N
        path, samples = ctx.path, ctx.samples
        c = samples if samples is not None else \
            np.full(N + 1, path.c if path is not None else 0.0)
        Phi, G, F, W, Hq, prob = self._matrices(ctx, N)
        q = 2.0 * G.T @ W @ (Phi @ np.asarray(ctx.x) + F @ c)
        s, H = ctx.setup, N + 1
        step = s.delta_rate_max * s.dt
        l = np.concatenate([-np.full(H, s.delta_max), [ctx.delta_prev - step],
                            np.full(H - 1, -step)])
        u = np.concatenate([np.full(H, s.delta_max), [ctx.delta_prev + step],
                            np.full(H - 1, step)])
        prob.update(q=q, l=l, u=u)
        res = prob.solve(raise_error=False)
        self.last_solver = res.info.status
        if not _solved(res):
            ctx.messages.append(f"MPC not solved ({res.info.status}): preview law used")
            return d_fb, d_ff
        return float(res.x[0]), 0.0        # one move; no feedback/feedforward split


class CBFQPSafeguard:
    """A CBF-QP in place of the closed-form Eq. (35) (a
    :class:`~lanekeep.control.stages.Safeguard`); the closed form when OSQP fails."""

    def __init__(self) -> None:
        # variables (delta, s); rows: b*delta - s <= Phi, delta, s >= 0
        self._prob = _osqp(np.diag([2.0, 2.0]), np.array([0.0, RHO]),
                           np.array([[1.0, -1.0], [1.0, 0.0], [0.0, 1.0]]),
                           np.array([-np.inf, -1.0, 0.0]), np.array([0.0, 1.0, np.inf]))
        self._closed = ClosedFormBarrier()
        self.last_slack = 0.0

    safeguard_mode = "qp"

    def reset(self) -> None:
        self.last_slack = 0.0

    def observe(self, ctx: StepContext) -> None:
        """Memoryless."""

    def __call__(self, delta_star: float, ctx: StepContext) -> SafeguardResult:
        s = ctx.setup
        b, phi_hat, h = ctx.barrier.constraint(ctx.x, ctx.vx, ctx.c_now, s.vehicle, s.dt)
        step = s.delta_rate_max * s.dt
        lo = max(-s.delta_max, ctx.delta_prev - step)
        hi = min(s.delta_max, ctx.delta_prev + step)
        nb = abs(b) if abs(b) > 1e-9 else 1.0       # the barrier row in rad: b/|b|, Phi/|b|
        # entry 0 of the constraint matrix (row 0, column 0, CSC order) is b/|b|
        self._prob.update(q=np.array([-2.0 * delta_star, RHO]), Ax=np.array([b / nb]),
                          Ax_idx=np.array([0]), l=np.array([-np.inf, lo, 0.0]),
                          u=np.array([phi_hat / nb, hi, np.inf]))
        res = self._prob.solve(raise_error=False)
        if not _solved(res):
            ctx.messages.append(f"CBF-QP not solved ({res.info.status}): closed-form barrier "
                                "used")
            return self._closed(delta_star, ctx)
        d, slack = float(res.x[0]), float(max(res.x[1], 0.0))
        self.last_slack = slack
        if slack > 1e-9:
            ctx.messages.append(f"CBF-QP: barrier and steering limits conflict, slack "
                                f"{slack:.3g}")
        bound = phi_hat / b if b != 0.0 else math.inf
        # an intervention changes the command by more than the solver's tolerance
        active = bool(abs(d - delta_star) > SOLVER_TOL or slack > 1e-9)
        return SafeguardResult(h, bound, active, d if active else delta_star)


LAWS = ("preview", "pd", "mpc")
SAFEGUARDS = ("none", "closed_form", "qp", "robust", "measurement")


def make_controller(law: str = "preview", safeguard: str = "closed_form",
                    setup: Setup = Setup(), tuning: Tuning = Tuning()) -> LaneKeepingController:
    """A controller from a law ("preview", "pd", "mpc") and a safeguard ("none",
    "closed_form", "qp", "robust", "measurement"): the paper's pipeline with those stages
    plugged in; "robust" and "measurement" are modes of the setup
    (``Setup.safeguard_mode``), the QP a plug-in baseline."""
    if law not in LAWS or safeguard not in SAFEGUARDS:
        raise ParameterError(f"law must be one of {LAWS} and safeguard one of {SAFEGUARDS}, "
                             f"got {law!r}, {safeguard!r}")
    tuning = replace(tuning, preview_enabled=law != "pd", barrier_enabled=safeguard != "none")
    if safeguard in ("robust", "measurement"):
        setup = replace(setup, safeguard_mode=SafeguardMode.of(safeguard))
    return LaneKeepingController(setup, tuning, law=MPCLaw() if law == "mpc" else None,
                                 safeguard=CBFQPSafeguard() if safeguard == "qp" else None)
