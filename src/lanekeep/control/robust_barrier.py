r"""A robust safeguard: a discrete-time, rate-aware, disturbance-robust barrier.

The paper's safeguard (:mod:`lanekeep.control.barrier`, Eq. 25-35) keeps the ellipse
:math:`h(x) = 1 - e_y^2/e_{ym}^2 - e_\varphi^2/e_{\varphi m}^2 \ge 0` for the model it is
derived on, with exact measurements and an actuator that follows any command. This
module keeps the same safe set and the same tunables (:math:`e_{ym}, e_{\varphi m},
\gamma, \varepsilon`) and changes the condition, so that it accounts for what the
paper's ignores.

1. The sampled condition
------------------------
Eq. (33) enforces :math:`\dot h + \tfrac{\Delta\tau}{2}\ddot h \ge -\gamma(h-\varepsilon)`,
i.e. :math:`\ddot h + \tfrac{2}{\Delta\tau}\dot h + \tfrac{2\gamma}{\Delta\tau}(h-\varepsilon)
\ge 0`: its characteristic roots are near :math:`-\gamma` and :math:`-2/\Delta\tau`
(-50 1/s). Pressed continuously, a loop with a root that fast cannot tolerate a sample
of delay. Here the condition is the discrete-time CBF condition on the *prediction*
of the sampled model (Eq. 8) over a horizon of :math:`H` steps
(:math:`H\Delta\tau = T_p`, default 0.5 s):

.. math::
    h(\hat x_{k+j}) - \varepsilon \ge \lambda^j\,(h(x_k) - \varepsilon),\qquad
    \lambda = 1 - \gamma\Delta\tau,\qquad j = 1, \dots, H,                    \qquad (R1)

where :math:`\hat x_{k+j}` is the state reached when the candidate command
:math:`u = \delta_k` is applied and then *held* (:math:`\delta_{k+j} = u`). For
:math:`j = 1` this is the standard discrete CBF condition
:math:`h(x_{k+1}) - \varepsilon \ge (1-\gamma\Delta\tau)(h(x_k) - \varepsilon)`; the later
steps ask that the held command keeps doing so. Because :math:`h` has relative degree
two in :math:`\delta`, a one-step condition alone is myopic (the command moves
:math:`e_y(k+1)` by :math:`\approx \tfrac12\Delta\tau^2\, 2C_{\alpha f}/m` = 6 cm/rad);
over :math:`T_p` the command's effect is :math:`\approx T_p^2/\Delta\tau^2` times larger, so
the correction the condition demands per unit of predicted violation is that much
smaller — the gain is of order :math:`1/T_p^2` rather than :math:`1/\Delta\tau^2`.

2. The actuator
---------------
The steering angle is a state and its rate the decision: the admissible commands at
step :math:`k` are

.. math::
    \mathcal U_k = [\max(-\delta_{max}, \delta_{k-1} - \dot\delta_{max}\Delta\tau),\;
                    \min(\delta_{max}, \delta_{k-1} + \dot\delta_{max}\Delta\tau)],
                    \qquad (R2)

so the safeguard never asks for what the actuator cannot do, and the limits stage of the
controller leaves its command unchanged. The continuation "hold :math:`u`" has zero
rate, so it is admissible whatever the rate limit: (R1) is a condition on a trajectory
the actuator can really fly. A state from which no admissible :math:`u` satisfies (R1)
lies outside the *effective* safe set — the part of the ellipse the rate-limited
actuator can still hold over the horizon; since (R1) looks :math:`T_p` ahead, the
safeguard starts correcting while there is still time to do so at the rate limit.

3. Latency and the estimate
---------------------------
The camera's *known* latency (``Setup.sensor_latency``) is compensated by the estimator
(:class:`~lanekeep.control.controller.LaneKeepingController`): the markers are carried forward
over the last :math:`n = \mathrm{round}(\tau_s/\Delta\tau)` samples with the measured,
current rates :math:`\dot e_y = v_y + v_x e_\varphi`, :math:`\dot e_\varphi = r - v_x c_R`,
so :math:`x_k` is the predicted present state. A latency the estimator does not know
(declared bound :math:`\bar\tau`, default 0.2 s, the sweep's range) makes :math:`x_k` the
state of up to :math:`\bar n = \mathrm{round}(\bar\tau/\Delta\tau)` samples ago. The
safeguard then imposes (R1) for every hypothesis :math:`d = 0, \dots, \bar n`: the
present state if the markers are :math:`d` samples older than assumed,

.. math::
    e_\varphi^{(d)} = e_\varphi + \Delta\tau\sum_{i=k-d}^{k-1}\dot e_{\varphi,i},\quad
    e_y^{(d)} = e_y + \Delta\tau\sum_{i=k-d}^{k-1}\big(v_{y,i} + v_{x,i}e_{\varphi,i}\big),\quad
    \dot e_y^{(d)} = v_y + v_x e_\varphi^{(d)}                              \qquad (R6)

(the estimator's own carry-forward, over the rates of the last :math:`d` samples). The
true present state is one of them (to the sample), so the safeguard acts as if it knew
it, conservatively. Two heading hypotheses are added: the marker heading a camera
reports is the path's at the lens, :math:`d_s` ahead of the c.g., which differs from the
c.g.'s by :math:`d_s c_R` (0.016 rad in a 25 m turn, where Eq. 3 moves the offset but
not the heading); and a declared bound :math:`\pm\bar e_\varphi` (default 0). While the
lane is lost (dead reckoning for :math:`T` s) a heading error :math:`g` has moved the offset
by :math:`v_x T g`, so the hypothesis is :math:`x + (v_x T g,\ v_x g,\ g,\ 0)`.

4. Model mismatch and lateral force
-----------------------------------
The prediction is affine in the command and the force for a given model:

.. math::
    \hat x_{k+j} = A^j x_k + S_j B\,u + \sum_{l=0}^{j-1} A^{j-1-l} D\, c_R(k+l)
                   + S_j E\, F,\qquad S_j = \sum_{l=0}^{j-1} A^l,             \qquad (R3)

with :math:`(A, B, D)` the ZOH model of Eq. (8), :math:`E` the ZOH column of a lateral
force at the c.g. (continuous :math:`[0, 1/m, 0, 0]^T`) and :math:`c_R(k+l)` the previewed
curvature samples (the current curvature held when there are none). The plant's
cornering stiffness and mass are declared to lie in
:math:`C_{\alpha f,r} \in C^0_{\alpha f,r}[c_-, c_+]`, :math:`(m, I_z) \in (m^0, I_z^0)[m_-,
m_+]` and the force in :math:`|F| \le \bar F` (defaults: the sweep's ranges, ±30 %,
±20 %, 1500 N). (R1) is imposed for every model of the set
:math:`\mathcal M = \{\text{nominal}\} \cup \{c_-, c_+\}\times\{m_-, m_+\}` and for
:math:`F = \pm\bar F`. Since :math:`h` is concave in :math:`x` and :math:`\hat x` is affine in
:math:`F`, the worst :math:`F \in [-\bar F, \bar F]` is one of the two ends: the force is
covered exactly. The parameters enter :math:`A, B` non-linearly; their vertices (and the
nominal model) are a sampled cover of the box, not a proof — measured on the sweep's
draws in ``bench/robust_findings.py``.

5. Closed form
--------------
For one row :math:`r` = (model, force sign, step :math:`j`) the predicted errors are
:math:`e_y = a_y + g_y u`, :math:`e_\varphi = a_\varphi + g_\varphi u`, so (R1) reads

.. math::
    \alpha_r u^2 + 2\beta_r u + \kappa_r \le 0,\quad
    \alpha_r = \frac{g_y^2}{e_{ym}^2} + \frac{g_\varphi^2}{e_{\varphi m}^2},\;
    \beta_r = \frac{a_y g_y}{e_{ym}^2} + \frac{a_\varphi g_\varphi}{e_{\varphi m}^2},\;
    \kappa_r = \frac{a_y^2}{e_{ym}^2} + \frac{a_\varphi^2}{e_{\varphi m}^2} - 1 + t_j,
    \qquad (R4)

:math:`t_j = \varepsilon + \lambda^j(h(x_k) - \varepsilon)`: a convex quadratic, true on the
interval :math:`[(-\beta_r - \sqrt{\Delta_r})/\alpha_r, (-\beta_r + \sqrt{\Delta_r})/\alpha_r]`,
:math:`\Delta_r = \beta_r^2 - \alpha_r\kappa_r` (empty if :math:`\Delta_r < 0`; for
:math:`\alpha_r = 0` the row does not depend on :math:`u` and holds or fails for every
:math:`u`). The admissible safe commands are the intersection :math:`[u_-, u_+]` of all
rows' intervals with :math:`\mathcal U_k` (R2), and the supervised command is the exact
solution of :math:`\min (u - \delta^*)^2` over it: :math:`\mathrm{clip}(\delta^*, u_-, u_+)`.

6. Do no harm
-------------
If :math:`[u_-, u_+]` is empty, no admissible command keeps (R1) for every model. The
safeguard then applies the least-violating admissible command,

.. math::
    u = \arg\min_{u\in\mathcal U_k} V(u),\quad
    V(u) = \sum_r \max\bigl(0,\ \alpha_r u^2 + 2\beta_r u + \kappa_r\bigr),          \qquad (R5)

a convex function of one variable (a sum of hinges of convex quadratics), minimised on a
grid of ``grid`` points over :math:`\mathcal U_k` refined once around the best point
(resolution :math:`2|\mathcal U_k|/(\text{grid}-1)^2`, 0.2 mrad at the defaults); ties,
e.g. when no row depends on :math:`u`, go to the command nearest :math:`\delta^*`. The step
reports it (:attr:`RobustResult.feasible` False and a message). Rows that no admissible
command can satisfy add the same constant to every :math:`V(u)`, so they do not steer the
choice: the command does what it still can for the rows it can fix.

Costs: the prediction rows (R3) of every model are computed at construction for a grid
of speeds (``v_step``, over the setup's speed range) and interpolated linearly in
:math:`v_x`, like the gain table; a step is one small matrix product over the
hypotheses and the interval arithmetic of (R4), in NumPy.

Where it lives: the bounds are :class:`~lanekeep.control.robust_bounds.RobustBounds`
(``Setup.robust``), the computation :mod:`lanekeep.control.robust_safeguard`; both are
re-exported here. ``LaneKeepingController(Setup(safeguard_mode="robust"))`` runs this
safeguard: ``Setup.safeguard_mode`` is the one way to choose it (as the
measurement-robust one, :mod:`lanekeep.control.measurement_safeguard`). Both FMU flavors
select it with the fixed parameter ``safeguard_mode`` = 1 (``robust_*`` parameters: the
bounds), the native one in C (``lk_robust.c``, the same algorithm).
"""

from __future__ import annotations

from lanekeep.control.robust_bounds import RobustBounds
from lanekeep.control.robust_safeguard import (
    RobustBarrier,
    RobustResult,
    RobustSafeguard,
    _prediction_rows,
    cached_robust_barrier,
)

__all__ = ["RobustBounds", "RobustResult", "RobustBarrier", "RobustSafeguard",
           "_prediction_rows", "cached_robust_barrier"]
