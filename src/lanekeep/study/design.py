r"""Design report of a tuning over the speed grid (``lanekeep design``), with python-control.

For each design speed :math:`v_x` the report gives the feedback gain :math:`K_b`, the
static feedforward gain :math:`K_c = \sum_j K_{f,j}` (Eq. 22), and three properties of the
discrete loop of Eq. (8) closed by :math:`\delta = -K_b x`:

* the closed-loop poles :math:`\mathrm{eig}(A - B K_b)`, their natural frequency and
  damping (``control.damp``): the slowest pole and the least damped one;
* the stability margins of the loop broken at the steering input,
  :math:`L(z) = K_b (zI - A)^{-1} B` (``control.stability_margins``): gain margin, phase
  margin and the stability margin :math:`\min_\omega |1 + L(e^{j\omega\Delta\tau})|`. The
  open-loop error model has a double pole at :math:`z = 1` (e_y and e_φ integrate), so the
  gain margin python-control reports is a *gain-reduction* margin (below 1), found at a
  phase crossover of the lowest frequencies (about 7e-4 rad/s at 10 m/s) and so tiny;
  the report names it so and adds the *gain-increase* margin, the factor above 1 at
  which a pole of :math:`A - k B K_b` leaves the unit circle (:func:`gain_increase_margin`);
* the reference design ``control.dlqr(A, B, Q, R)``: :math:`\|K_{dlqr} - K_b\|_\infty` is
  printed as a check of lanekeep's gain formula (python-control calls the same SciPy DARE
  solver here, so it checks the formula, not the solver; the solver is checked against the
  augmented Riccati equation in the tests).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lanekeep.control.controller import Setup, Tuning
from lanekeep.control.preview import design_preview
from lanekeep.control.vehicle import discrete_error_model

#: what the two gain margin columns mean (printed under the table)
GAIN_REDUCTION_NOTE = (
    "Gain margins of the loop broken at the steering input, as factors on K_b. "
    "Gain-reduction margin (python-control's gain margin): the factor below 1 at the "
    "phase crossover; e_y and e_phi integrate (a double pole at z = 1), so the crossover "
    "sits at the lowest frequencies and the factor is tiny: the loop stays stable down to "
    "that fraction of its gain (and, by the eigenvalues, below it too). Gain-increase "
    "margin: the factor above 1 at which a pole of A - k B K_b first leaves the unit "
    "circle (eigenvalues, bisection).")


@dataclass(frozen=True)
class DesignPoint:
    """The design at one speed."""

    vx: float
    Kb: tuple[float, ...]
    Kc: float
    poles: tuple[complex, ...]
    slowest_pole_abs: float        # the largest |z| of the closed loop (1 = marginal)
    min_damping: float
    gain_margin: float              # python-control's: a gain-reduction margin (below 1)
    phase_margin_deg: float
    stability_margin: float
    dlqr_difference: float
    gain_increase_margin: float = float("inf")   # first k > 1 with a pole outside |z| = 1


def gain_increase_margin(A: np.ndarray, B: np.ndarray, Kb: np.ndarray,
                         k_max: float = 1e4) -> float:
    """The smallest factor :math:`k > 1` at which :math:`A - k B K_b` has a pole on or
    outside the unit circle (``inf`` if none up to ``k_max``): scanned on a log grid,
    then bisected to 1e-9 relative."""
    def unstable(k: float) -> bool:
        return bool(np.max(np.abs(np.linalg.eigvals(A - k * B @ Kb))) >= 1.0)

    ks = np.geomspace(1.0, k_max, 400)
    hit = next((i for i, k in enumerate(ks) if unstable(float(k))), None)
    if hit is None:
        return float("inf")
    if hit == 0:
        return 1.0
    lo, hi = float(ks[hit - 1]), float(ks[hit])
    while hi - lo > 1e-9 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return hi


def design_point(setup: Setup, tuning: Tuning, vx: float) -> DesignPoint:
    """The design, poles, margins and the ``control.dlqr`` check at ``vx``."""
    import control

    Q = np.diag(tuning.q)
    g = design_preview(setup.vehicle, vx, Q, tuning.R, tuning.N, setup.dt)
    A, B, _ = discrete_error_model(setup.vehicle, vx, setup.dt)
    B = B.reshape(4, 1)
    Kb = g.Kb.reshape(1, 4)
    K_ref, _, _ = control.dlqr(A, B, Q, tuning.R)
    closed = control.ss(A - B @ Kb, B, np.eye(4), np.zeros((4, 1)), setup.dt)
    _, zeta, poles = control.damp(closed, doprint=False)
    loop = control.ss(A, B, Kb, 0.0, setup.dt)
    gm, pm, sm, *_ = control.stability_margins(loop, returnall=False)
    return DesignPoint(vx=float(vx), Kb=tuple(float(k) for k in g.Kb), Kc=float(g.Kc),
                       poles=tuple(complex(p) for p in poles),
                       slowest_pole_abs=float(np.max(np.abs(poles))),
                       min_damping=float(np.min(zeta)), gain_margin=float(gm),
                       phase_margin_deg=float(pm), stability_margin=float(sm),
                       dlqr_difference=float(np.max(np.abs(K_ref.ravel() - g.Kb))),
                       gain_increase_margin=gain_increase_margin(A, B, Kb))


def design_report(setup: Setup = Setup(), tuning: Tuning = Tuning(),
                  speeds: list[float] | None = None) -> list[DesignPoint]:
    """:func:`design_point` at ``speeds`` (default: every 5 m/s of the gain table's range)."""
    if speeds is None:
        speeds = [float(v) for v in np.arange(5.0, setup.v_max + 1e-9, 5.0)]
    return [design_point(setup, tuning, v) for v in speeds]


def markdown(points: list[DesignPoint], tuning: Tuning) -> str:
    """The report as a markdown table."""
    lines = [f"Q = diag{tuple(tuning.q)}, R = {tuning.R:g}, N = {tuning.N}",
             "",
             "| vx [m/s] | K_b (e_y, de_y, e_phi, de_phi) | K_c | max abs pole | min damping | "
             "gain-reduction margin | gain-increase margin | phase margin [deg] | "
             "stability margin | abs(K_dlqr - K_b) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for p in points:
        kb = ", ".join(f"{k:.4g}" for k in p.Kb)
        lines.append(f"| {p.vx:g} | {kb} | {p.Kc:.4g} | {p.slowest_pole_abs:.4f} | "
                     f"{p.min_damping:.3f} | {p.gain_margin:.3g} | "
                     f"{p.gain_increase_margin:.4g} | {p.phase_margin_deg:.1f} | "
                     f"{p.stability_margin:.3f} | {p.dlqr_difference:.1e} |")
    return "\n".join(lines + ["", GAIN_REDUCTION_NOTE]) + "\n"


def plot(points: list[DesignPoint], path: Path) -> Path:
    """Poles in the z-plane and the margins over speed, written to ``path``."""
    import matplotlib.pyplot as plt

    fig = figure(points)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure(points: list[DesignPoint]):
    """The figure of :func:`plot`: closed-loop poles in the z-plane (unit circle dotted),
    and the stability margin, least damping and phase margin over speed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    th = np.linspace(0, 2 * np.pi, 400)
    ax1.plot(np.cos(th), np.sin(th), "k:", lw=0.8)
    for p in points:
        z = np.array(p.poles)
        ax1.plot(z.real, z.imag, "x", label=f"{p.vx:g} m/s")
    ax1.set_aspect("equal")
    ax1.set_xlim(0.4, 1.05)
    ax1.set_ylim(-0.3, 0.3)
    ax1.set_title("closed-loop poles, A - B K_b")
    ax1.set_xlabel("Re z")
    ax1.set_ylabel("Im z")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=7, ncol=2)
    v = [p.vx for p in points]
    ax2.plot(v, [p.stability_margin for p in points], "o-", label="stability margin")
    ax2.plot(v, [p.min_damping for p in points], "s-", label="min damping")
    ax2.plot(v, [p.phase_margin_deg / 90.0 for p in points], "^-", label="phase margin / 90 deg")
    ax2.set_xlabel("vx [m/s]")
    ax2.set_ylabel("margin, damping (1)")
    ax2.set_title("margins and damping over speed")
    ax2.legend()
    ax2.grid(True)
    fig.tight_layout()
    return fig
