/*
 * lk_safeguard.c - stage 5 of the step: the safeguards behind the seam of lk_stages.h (a
 * switch on setup.safeguard_mode), the paper's closed-form barrier
 * (lanekeep.control.stages.ClosedFormBarrier on SafetyBarrier, Eq. 25-35), the robust
 * safeguard's stage (its maths are lk_robust.c) and the measurement-robust safeguard's
 * (its maths are lk_measurement.c).
 */
#include "lk_stages.h"

#include <math.h>

double lk_barrier_h(const lk_tuning *t, const double x[4])
{
    if (!t || !x) return NAN;
    return 1.0 - pow(x[0] / t->e_ym, 2.0) - pow(x[2] / t->e_phim, 2.0);
}

/* ClosedFormBarrier: SafetyBarrier.supervise, Eq. (33)-(35), in its order of operations. */
void lk_safeguard_paper(double d_star, const lk_step_ctx *ctx, lk_safeguard_result *res)
{
    const lk_setup *s = ctx->setup;
    const lk_tuning *tun = ctx->tuning;
    const lk_vehicle_params *veh = &s->vehicle;
    const double *x = ctx->x;
    double vx = ctx->vx, sg[3], m = veh->m, Iz = veh->Iz, dt = s->dt;
    double a1, a2, a3, c1, c2, c3, b1, b3, d1, d3, ay, ap, a1x, a3x, xwex, qdot, phi_hat, b;
    double h, d_bar, d_sup;
    lk_vehicle_sigma(veh, sg);
    a1 = -sg[0] / (m * vx); a2 = sg[0] / m; a3 = sg[1] / (m * vx);
    c1 = sg[1] / (Iz * vx); c2 = -sg[1] / Iz; c3 = sg[2] / (Iz * vx);
    b1 = 2.0 * veh->Caf / m; b3 = 2.0 * veh->lf * veh->Caf / Iz;
    d1 = sg[1] / m - vx * vx; d3 = sg[2] / Iz;
    ay = 1.0 / pow(tun->e_ym, 2.0);
    ap = 1.0 / pow(tun->e_phim, 2.0);
    a1x = a1 * x[1] + a2 * x[2] + a3 * x[3];                 /* (A_o x)_2 */
    a3x = c1 * x[1] + c2 * x[2] + c3 * x[3];                 /* (A_o x)_4 */
    h = 1.0 - ay * x[0] * x[0] - ap * x[2] * x[2];
    xwex = ay * x[0] * x[1] + ap * x[2] * x[3];              /* x' w_e x */
    qdot = ay * x[1] * x[1] + ap * x[3] * x[3];              /* xdot' w xdot */
    phi_hat = ((tun->gamma * (h - tun->epsilon) - 2.0 * xwex) / dt
               - (ay * x[0] * a1x + ap * x[2] * a3x)
               - (ay * x[0] * d1 + ap * x[2] * d3) * ctx->c_now - qdot);    /* Eq. (33) */
    b = ay * x[0] * b1 + ap * x[2] * b3;
    res->h = h;
    if (b == 0.0) {
        res->delta = d_star;
        res->delta_bar = INFINITY;
        res->active = 0;
        return;
    }
    d_bar = phi_hat / b;                                     /* Eq. (34) */
    if (b > 0.0) d_sup = d_bar < d_star ? d_bar : d_star;    /* Eq. (35) */
    else d_sup = d_bar > d_star ? d_bar : d_star;
    res->delta = d_sup;
    res->delta_bar = d_bar;
    res->active = d_sup != d_star;
}

/* RobustSafeguard.__call__: (R1)-(R6) of lk_robust.c on the hypotheses observe made. */
int lk_safeguard_robust(lk_robust_rows *rows, const lk_robust_step *ws, double d_star,
                        const lk_step_ctx *ctx, lk_safeguard_result *res)
{
    const lk_setup *s = ctx->setup;
    const lk_tuning *tun = ctx->tuning;
    lk_msgs *msgs = ctx->msgs;
    lk_robust_result rr;
    if (lk_robust_supervise(rows, ws, d_star, ctx->vx, ctx->delta_prev, s->delta_max,
                            s->delta_rate_max, tun->e_ym, tun->e_phim, tun->gamma,
                            tun->epsilon, &rr)) {
        LK_SAY(msgs, 2, "robust safeguard: the prediction rows failed");
        return LK_ERANGE;
    }
    if (!rr.feasible)
        LK_SAY(msgs, 1, "robust safeguard: no admissible command keeps the barrier condition "
               "(h=%s); least-violating command %s rad (violation %.3g)",
               lk_fmt_f(LK_NUM(msgs, 0), 4, rr.h), lk_fmt_f(LK_NUM(msgs, 1), 5, rr.delta),
               rr.violation);
    res->h = rr.h;
    res->active = rr.active;
    res->delta = rr.delta;
    res->delta_bar = rr.active ? rr.delta : INFINITY;
    return LK_OK;
}

/* MeasurementSafeguard.observe: the checked markers' heading, quality and range, the
 * fusion's widths, the path, the estimate; (M1), (M0), (M5), then lk_robust_observe. */
void lk_safeguard_measurement_observe(lk_controller *c, const lk_robust_rows *rows,
                                      const lk_step_ctx *ctx, lk_safeguard_work *w)
{
    const lk_setup *s = ctx->setup;
    const lk_marker *left = ctx->left, *right = ctx->right;
    lk_meas_marker ml, mr;
    if (left) { ml.ephi = left->ephi; ml.quality = left->quality; ml.range = left->range; }
    if (right) { mr.ephi = right->ephi; mr.quality = right->quality; mr.range = right->range; }
    lk_meas_observe(&c->mem.sg.meas, &c->mem.sg.robust, &s->measurement, &s->robust, rows->H,
                    s->dt, s->fusion.d_s, s->fusion.quality_min, s->fusion.range_min,
                    left ? &ml : NULL, right ? &mr : NULL, c->mem.step.width, ctx->width_prev,
                    ctx->sides ? ctx->path : NULL, ctx->x, ctx->vx, ctx->samples,
                    ctx->samples ? ctx->tuning->N + 1 : 0, ctx->lost_time, ctx->c_now,
                    &w->robust, &w->meas);
}

/* MeasurementSafeguard.__call__: (R2), (M3), (M4), (R5) of lk_measurement.c on the
 * hypotheses and the error box observe made; its message (a share of the box certified,
 * or none: the least-violating command). */
int lk_safeguard_measurement(lk_robust_rows *rows, const lk_safeguard_work *w, double d_star,
                             const lk_step_ctx *ctx, lk_safeguard_result *res)
{
    const lk_setup *s = ctx->setup;
    const lk_tuning *tun = ctx->tuning;
    lk_msgs *msgs = ctx->msgs;
    lk_meas_result mr;
    if (lk_meas_supervise(rows, &w->robust, &w->meas, d_star, ctx->vx, ctx->delta_prev,
                          s->delta_max, s->delta_rate_max, tun->e_ym, tun->e_phim, tun->gamma,
                          tun->epsilon, &mr)) {
        LK_SAY(msgs, 2, "robust safeguard: the prediction rows failed");
        return LK_ERANGE;
    }
    if (lk_meas_message(&mr, &w->meas, msgs->text, sizeof msgs->text)) {
        if (msgs->log) msgs->log(msgs->env, 1, msgs->text);
        ++msgs->count;
    }
    res->h = mr.h;
    res->active = mr.active;
    res->delta = mr.delta;
    res->delta_bar = mr.active ? mr.delta : INFINITY;
    return LK_OK;
}
