/*
 * lk_stages.h - the stages of one controller step, inside the controller core (not an
 * interface for bindings), as lanekeep.control.stages and LaneKeepingController.step:
 *
 *   1. checks    (lk_step.c)      non-finite inputs group by group, the gains at vx;
 *   2. fusion    (lk_step.c)      LaneFusion.fuse_finite, Eq. (1)-(5), the current curvature;
 *   3. estimate  (lk_step.c)      the kinematics behind Eq. (6), latency carried forward;
 *   4. law       (lk_step.c)      PaperLaw: Eq. (20) / (22), PD Eq. (24);
 *   5. safeguard (below; the modes in lk_safeguard.c) the seam of control.stages.Safeguard:
 *                                 observe on every computed step, supervise while
 *                                 barrier_enabled and the lane is not lost beyond
 *                                 lost_timeout (the measurement mode: after it too); a
 *                                 switch on safeguard_mode with one case a mode (paper
 *                                 Eq. 33-35, robust R1-R6, measurement M0-M6);
 *   6. limit     (lk_step.c)      saturation at delta_max, then the rate limit.
 *
 * A stage reads the step's context (StepContext) and says its messages through one
 * helper, LK_SAY: formatted only when somebody listens, counted either way.
 */
#ifndef LK_STAGES_H
#define LK_STAGES_H

#include <stdio.h>

#include "lk_controller.h"

/* room for any double in %.5f (309 integer digits at most) */
#define LK_NUM_MAX 330

/* A step's messages: the listener (log NULL: nobody), the count (Command.messages' length)
 * and the scratch the formatting uses. */
typedef struct {
    lk_log_fn log;
    void *env;
    int count;
    char text[LK_MSG_MAX];
    char num[4][LK_NUM_MAX];      /* numbers formatted for the message: LK_NUM(m, i) */
} lk_msgs;

/* LK_SAY(m, level, format, ...): one message of the step, level 0 info, 1 warning, 2 error.
 * The arguments (LK_NUM buffers filled by lk_repr, lk_fmt_g, lk_fmt_f) are evaluated only
 * when somebody listens. */
#define LK_SAY(m, level, ...)                                                  \
    do {                                                                       \
        if ((m)->log) {                                                        \
            snprintf((m)->text, sizeof (m)->text, __VA_ARGS__);                \
            (m)->log((m)->env, (level), (m)->text);                            \
        }                                                                      \
        ++(m)->count;                                                          \
    } while (0)
/* the i-th number buffer of m, as (buffer, size) arguments */
#define LK_NUM(m, i) (m)->num[i], LK_NUM_MAX

/** What the law and the safeguard see of one step (control.stages.StepContext). */
typedef struct {
    const lk_setup *setup;
    const lk_tuning *tuning;
    const lk_gain_cache *gains;   /* K_b, K_f, K_c, K_cd at vx (within the table) */
    double vx, r, vy;
    int status;                   /* the status so far (LK_STATUS_*) */
    const lk_marker *left, *right;  /* the checked markers, NULL when absent or rejected */
    const double *samples;        /* the checked c_R(k) .. c_R(k+N), NULL without */
    double ff_samples;            /* sum_j K_f,j c_R(k+j) over samples (0 without) */
    double path[4];               /* the fused path (ey, ephi, c, dc) when sides > 0 */
    double width_prev;            /* the fusion's lane width before this step's markers */
    int sides;                    /* usable marker sides, 0: no path */
    double c_now;                 /* the current curvature */
    const double *x;              /* the estimate (the controller's memory) */
    int lost_long;                /* lost longer than lost_timeout */
    double lost_time;
    double delta_prev;            /* the previous command */
    lk_msgs *msgs;
} lk_step_ctx;

/** What a safeguard hands the safeguard stage within one step (transient, on the step's
 *  stack): each mode's own part. */
typedef struct {
    lk_robust_step robust;        /* robust and measurement mode: the hypotheses */
    lk_meas_step meas;            /* measurement mode: the error box */
} lk_safeguard_work;

/** control.stages.SafeguardResult. */
typedef struct {
    double h, delta_bar, delta;   /* delta_bar INFINITY: no bound */
    int active;
} lk_safeguard_result;

/** The modes' Safeguard.__call__ (lk_safeguard.c): ClosedFormBarrier (Eq. 33-35),
 *  RobustSafeguard ((R1)-(R6) of lk_robust.c on what observe made of the step) and
 *  MeasurementSafeguard ((M0)-(M6) of lk_measurement.c, the same). */
void lk_safeguard_paper(double delta_star, const lk_step_ctx *ctx, lk_safeguard_result *res);
int lk_safeguard_robust(lk_robust_rows *rows, const lk_robust_step *ws, double delta_star,
                        const lk_step_ctx *ctx, lk_safeguard_result *res);
int lk_safeguard_measurement(lk_robust_rows *rows, const lk_safeguard_work *w,
                             double delta_star, const lk_step_ctx *ctx,
                             lk_safeguard_result *res);
/** MeasurementSafeguard.observe: (M1), (M0), (M5), then the robust observe. */
void lk_safeguard_measurement_observe(lk_controller *c, const lk_robust_rows *rows,
                                      const lk_step_ctx *ctx, lk_safeguard_work *w);

/* The seam: a switch on safeguard_mode, one case a mode (a new safeguard is one more case
 * in each, and its part of lk_safeguard_work and lk_memory). Inline: the step's hot path. */

/** Has the safeguard of c's mode what it needs to step (the robust and measurement ones:
 *  the prediction rows for this setup)? 1 yes, 0 no. */
static inline int lk_safeguard_ready(const lk_controller *c, const lk_robust_rows *rows)
{
    const lk_setup *s = &c->setup;
    switch (s->safeguard_mode) {
    case LK_SAFEGUARD_ROBUST:
    case LK_SAFEGUARD_MEASUREMENT:
        return lk_robust_ready(rows, &s->vehicle, s->dt, &s->robust, s->v_min, s->v_max);
    default:
        return 1;
    }
}

/** Safeguard.observe: on every computed step, after the estimate, before the law. */
static inline void lk_safeguard_observe(lk_controller *c, const lk_robust_rows *rows,
                                        const lk_step_ctx *ctx, lk_safeguard_work *w)
{
    const lk_setup *s = ctx->setup;
    switch (s->safeguard_mode) {
    case LK_SAFEGUARD_ROBUST:                /* RobustSafeguard.observe */
        lk_robust_observe(&c->mem.sg.robust, &s->robust, rows->H, s->dt, s->fusion.d_s, ctx->x,
                          ctx->vx, ctx->samples, ctx->samples ? ctx->tuning->N + 1 : 0,
                          ctx->sides ? &ctx->path[2] : NULL, ctx->lost_time,
                          (double)c->lag * s->dt, ctx->c_now, &w->robust);
        break;
    case LK_SAFEGUARD_MEASUREMENT:           /* MeasurementSafeguard.observe */
        lk_safeguard_measurement_observe(c, rows, ctx, w);
        break;
    default:                                 /* the paper's barrier is memoryless */
        break;
    }
}

/** Does the safeguard supervise after lost_timeout too (Safeguard.supervises_lost: the
 *  measurement one, which bounds the dead-reckoned estimate's error, M4)? 1 yes, 0 no. */
static inline int lk_safeguard_supervises_lost(const lk_setup *s)
{
    switch (s->safeguard_mode) {
    case LK_SAFEGUARD_MEASUREMENT:
        return 1;
    default:
        return 0;
    }
}

/** Safeguard.__call__ on delta_star: LK_OK and *res, or an error (its message said). */
static inline int lk_safeguard_supervise(lk_robust_rows *rows, const lk_safeguard_work *w,
                                         double delta_star, const lk_step_ctx *ctx,
                                         lk_safeguard_result *res)
{
    switch (ctx->setup->safeguard_mode) {
    case LK_SAFEGUARD_ROBUST:
        return lk_safeguard_robust(rows, &w->robust, delta_star, ctx, res);
    case LK_SAFEGUARD_MEASUREMENT:
        return lk_safeguard_measurement(rows, w, delta_star, ctx, res);
    default:
        lk_safeguard_paper(delta_star, ctx, res);
        return LK_OK;
    }
}

#endif
