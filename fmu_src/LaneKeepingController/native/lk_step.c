/*
 * lk_step.c - one controller step (lk_controller_step_rows) as the pipeline of
 * LaneKeepingController.step, stage by stage (lk_stages.h), each in the library's order
 * of floating-point operations; the safeguard stage is lk_safeguard.c.
 */
#include "lk_stages.h"

#include <math.h>
#include <string.h>

/* A stage's "go on": any other value ends the step with that return code. */
#define LK_GO 1

static void lk_marker_text(char *buf, size_t size, const lk_marker *mk)
{
    char a[6][40];
    snprintf(buf, size, "MarkerObservation(ey=%s, ephi=%s, c=%s, dc=%s, quality=%s, range=%s)",
             lk_repr(a[0], 40, mk->ey), lk_repr(a[1], 40, mk->ephi), lk_repr(a[2], 40, mk->c),
             lk_repr(a[3], 40, mk->dc), lk_repr(a[4], 40, mk->quality),
             lk_repr(a[5], 40, mk->range));
}

static double lk_marker_sum(const lk_marker *mk)
{
    double s = 0.0;                  /* Python's sum(): 0 + ey + ephi + c + dc + q + range */
    s = s + mk->ey;
    s = s + mk->ephi;
    s = s + mk->c;
    s = s + mk->dc;
    s = s + mk->quality;
    s = s + mk->range;
    return s;
}

/* LaneKeepingController._hold: the last command, held, with the status. */
static void lk_hold(const lk_controller *c, int status, lk_outputs *out)
{
    double d = c->mem.step.delta_prev;
    out->delta = d;
    out->delta_star = d;
    out->delta_feedback = 0.0;
    out->delta_feedforward = 0.0;
    out->delta_bar = INFINITY;
    out->h = lk_barrier_h(&c->tuning, c->mem.step.x);
    out->barrier_active = 0;
    out->saturated = 0;
    out->status = status;
    memcpy(out->x, c->mem.step.x, sizeof out->x);
}

/* ------------------------------------------------------------------ 1. checks */

/* The vehicle inputs: non-finite or below v_min hold the last command; above v_max the
 * design at v_max is used. LK_GO, else the step's end (*out held). */
static int check_vehicle(const lk_controller *c, lk_step_ctx *ctx, lk_outputs *out)
{
    const lk_setup *s = ctx->setup;
    lk_msgs *m = ctx->msgs;
    double vx = ctx->vx, r = ctx->r, vy = ctx->vy;
    if (!isfinite(vx + r + vy)) {
        LK_SAY(m, 1, "rejected vehicle inputs vx=%s, yaw_rate=%s, vy=%s: holding the last "
               "command", lk_repr(LK_NUM(m, 0), vx), lk_repr(LK_NUM(m, 1), r),
               lk_repr(LK_NUM(m, 2), vy));
        lk_hold(c, LK_STATUS_REJECTED, out);
        return LK_OK;
    }
    if (vx < s->v_min) {
        LK_SAY(m, 1, "vx=%s m/s below v_min=%s m/s: holding the last command",
               lk_fmt_g(LK_NUM(m, 0), vx), lk_fmt_g(LK_NUM(m, 1), s->v_min));
        lk_hold(c, LK_STATUS_LOW_SPEED, out);
        return LK_OK;
    }
    if (vx > s->v_max) {
        LK_SAY(m, 1, "vx=%s m/s above v_max=%s m/s of the gain table: using the design at %s "
               "m/s", lk_fmt_g(LK_NUM(m, 0), vx), lk_fmt_g(LK_NUM(m, 1), s->v_max),
               lk_fmt_g(LK_NUM(m, 2), s->v_max));
        ctx->status = LK_STATUS_REJECTED;
    }
    return LK_GO;
}

/* GainTable.at(min(vx, v_max)), cached for the last speed. */
static int gains_at(lk_controller *c, lk_step_ctx *ctx, lk_outputs *out)
{
    lk_gain_cache *g = &c->mem.gains;
    double v_table = ctx->vx <= ctx->setup->v_max ? ctx->vx : ctx->setup->v_max;
    if (!g->valid || !(g->vx == v_table)) {
        if (lk_table_at(&c->table, v_table, g->Kb, g->Kf, &g->Kc, &g->Kcd, NULL, 0)) {
            g->valid = 0;
            lk_hold(c, LK_STATUS_REJECTED, out);
            return LK_EARG;
        }
        g->vx = v_table;
        g->valid = 1;
    }
    ctx->gains = g;
    return LK_GO;
}

/* A marker with a non-finite value is rejected: its side is treated as lost (NULL). */
static const lk_marker *reject_marker(const lk_marker *mk, const char *side, lk_step_ctx *ctx)
{
    lk_msgs *m = ctx->msgs;
    if (m->log) lk_marker_text(m->num[0], sizeof m->num[0], mk);
    LK_SAY(m, 1, "rejected non-finite %s marker %s: side treated as lost", side, m->num[0]);
    ctx->status = LK_STATUS_REJECTED;
    return NULL;
}

/* The preview samples: too few are ignored; Eq. (20)'s sum K_f . samples is also the
 * check (non-finite: the feedforward comes from the camera). */
static void check_preview(const lk_inputs *in, lk_step_ctx *ctx)
{
    lk_msgs *m = ctx->msgs;
    int need = ctx->tuning->N + 1, k;
    double ff;
    if (!in->c_preview || in->n_preview < 0) return;
    if (in->n_preview < need) {
        LK_SAY(m, 1, "c_preview holds %d samples, N+1=%d needed: ignored", in->n_preview, need);
        ctx->status = LK_STATUS_REJECTED;
        return;
    }
    ff = 0.0;                                                  /* Eq. (20): K_f . samples */
    for (k = 0; k < need; ++k) ff += ctx->gains->Kf[k] * in->c_preview[k];
    if (!isfinite(ff)) {
        LK_SAY(m, 1, "rejected non-finite c_preview samples: feedforward from the camera");
        ctx->status = LK_STATUS_REJECTED;
        return;
    }
    ctx->samples = in->c_preview;
    ctx->ff_samples = ff;
}

/* Stage 1 (LaneKeepingController._check_inputs): LK_GO, else the step's end. */
static int stage_checks(lk_controller *c, const lk_inputs *in, lk_step_ctx *ctx,
                        lk_outputs *out)
{
    int rc;
    ctx->vx = in->vx;
    ctx->r = in->yaw_rate;
    ctx->vy = in->vy;
    if ((rc = check_vehicle(c, ctx, out)) != LK_GO) return rc;
    if ((rc = gains_at(c, ctx, out)) != LK_GO) return rc;
    ctx->left = in->has_left ? &in->left : NULL;
    if (ctx->left && !isfinite(lk_marker_sum(ctx->left)))
        ctx->left = reject_marker(ctx->left, "left", ctx);
    ctx->right = in->has_right ? &in->right : NULL;
    if (ctx->right && !isfinite(lk_marker_sum(ctx->right)))
        ctx->right = reject_marker(ctx->right, "right", ctx);
    check_preview(in, ctx);
    return LK_GO;
}

/* ------------------------------------------------------------------ 2. fusion */

/* LaneFusion.fuse_finite: the path (ey, ephi, c, dc) and its sides; 0 when none. */
static int lk_fuse(lk_controller *c, const lk_marker *left, const lk_marker *right, double path[4])
{
    const lk_fusion_params *p = &c->setup.fusion;
    double q_min = p->quality_min, r_min = p->range_min, half, ey, ephi, cc, dc;
    int use_l = left && left->quality >= q_min && left->range >= r_min;
    int use_r = right && right->quality >= q_min && right->range >= r_min;
    int sides;
    if (use_l && use_r) {
        double width = left->ey - right->ey;
        if (1.0 <= width && width <= 10.0) c->mem.step.width = width;
    }
    half = 0.5 * c->mem.step.width;
    if (use_l && use_r) {
        double q_sum = left->quality + right->quality;
        double mu = q_sum > 0.0 ? left->quality / q_sum : 0.5;  /* both 0 (quality_min = 0) */
        double nu = 1.0 - mu;
        ey = mu * (left->ey - p->d_s * left->ephi - half)
             + nu * (right->ey - p->d_s * right->ephi + half);                /* Eq. (5) */
        ephi = mu * left->ephi + nu * right->ephi;
        cc = mu * left->c + nu * right->c;
        dc = mu * left->dc + nu * right->dc;
        sides = 2;
    } else if (use_l) {
        ey = left->ey - p->d_s * left->ephi - half;                           /* Eq. (4) */
        ephi = left->ephi; cc = left->c; dc = left->dc;
        sides = 1;
    } else if (use_r) {
        ey = right->ey - p->d_s * right->ephi + half;
        ephi = right->ephi; cc = right->c; dc = right->dc;
        sides = 1;
    } else {
        return 0;
    }
    path[0] = ey + p->d_o;
    path[1] = ephi;
    path[2] = cc;
    path[3] = dc;
    return sides;
}

/* Stage 2: the fused path, then the curvature the kinematics and the barrier use
 * (LaneKeepingController._current_curvature). */
static void stage_fusion(lk_controller *c, lk_step_ctx *ctx)
{
    const double *samples = ctx->samples;
    ctx->width_prev = c->mem.step.width;
    ctx->sides = lk_fuse(c, ctx->left, ctx->right, ctx->path);
    if (ctx->tuning->preview_source == LK_PREVIEW_SAMPLES && samples) ctx->c_now = samples[0];
    else if (ctx->sides) ctx->c_now = ctx->path[2];
    else if (samples) ctx->c_now = samples[0];
    else ctx->c_now = c->mem.step.c_last;
    c->mem.step.c_last = ctx->c_now;
}

/* ------------------------------------------------------------------ 3. estimate */

/* The rate ring: (vy, vx, de_phi) of this step, the oldest dropped once lag are held. */
static void push_rates(lk_controller *c, double vy, double vx, double de_phi)
{
    lk_memory *mem = &c->mem;
    double *slot;
    if (!c->lag) return;
    if (mem->step.n_rates < c->lag) {
        slot = c->rates[(mem->step.rate_head + mem->step.n_rates) % c->lag];
        ++mem->step.n_rates;
    } else {
        slot = c->rates[mem->step.rate_head];
        mem->step.rate_head = (mem->step.rate_head + 1) % c->lag;
    }
    slot[0] = vy;
    slot[1] = vx;
    slot[2] = de_phi;
}

/* Stage 3 (LaneKeepingController._estimate): the markers carried forward over the lag
 * (their latency), or dead reckoning without them; the status it implies. */
static void stage_estimate(lk_controller *c, lk_step_ctx *ctx)
{
    lk_memory *mem = &c->mem;
    double dt = ctx->setup->dt, vx = ctx->vx, e_y, e_phi, de_y, de_phi;
    int k;
    if (ctx->sides) {
        e_y = -ctx->path[0];
        e_phi = -ctx->path[1];
        for (k = 0; c->lag && k < mem->step.n_rates; ++k) {   /* the markers are lag samples old */
            const double *rt = c->rates[(mem->step.rate_head + k) % c->lag];
            e_y += dt * (rt[0] + rt[1] * e_phi);
            e_phi += dt * rt[2];
        }
        mem->step.lost_time = 0.0;
        if (ctx->sides == 1) {
            if (ctx->status < LK_STATUS_ONE_SIDE) ctx->status = LK_STATUS_ONE_SIDE;
            LK_SAY(ctx->msgs, 1, "one marker side usable: reference from Eq. (4)");
        }
    } else {
        if (ctx->status < LK_STATUS_LANE_LOST) ctx->status = LK_STATUS_LANE_LOST;
        e_phi = mem->step.x[2] + dt * mem->step.x[3];     /* dead reckoning from the last rates */
        e_y = mem->step.x[0] + dt * mem->step.x[1];
        mem->step.lost_time += dt;
        LK_SAY(ctx->msgs, 1, "no usable lane marker for %s s: dead reckoning",
               lk_fmt_f(LK_NUM(ctx->msgs, 0), 2, mem->step.lost_time));
    }
    de_y = ctx->vy + vx * e_phi;
    de_phi = ctx->r - vx * ctx->c_now;
    mem->step.x[0] = e_y;
    mem->step.x[1] = de_y;
    mem->step.x[2] = e_phi;
    mem->step.x[3] = de_phi;
    push_rates(c, ctx->vy, vx, de_phi);
    ctx->x = mem->step.x;
    ctx->lost_time = mem->step.lost_time;
    ctx->lost_long = !ctx->sides && mem->step.lost_time > ctx->setup->lost_timeout;
}

/* ------------------------------------------------------------------ 4. law */

/* Stage 4, PaperLaw: feedback -K_b x (none once lost long), feedforward Eq. (20) from the
 * samples or Eq. (22) from the camera polynomial; PD Eq. (24) with preview off. */
static void stage_law(const lk_step_ctx *ctx, double *d_fb, double *d_ff)
{
    const lk_gain_cache *g = ctx->gains;
    const lk_tuning *tun = ctx->tuning;
    const double *Kb = g->Kb, *x = ctx->x;
    *d_fb = ctx->lost_long ? 0.0 : -(Kb[0] * x[0] + Kb[1] * x[1] + Kb[2] * x[2] + Kb[3] * x[3]);
    *d_ff = 0.0;
    if (tun->preview_enabled) {
        if (ctx->samples && (tun->preview_source == LK_PREVIEW_SAMPLES || !ctx->sides))
            *d_ff = ctx->ff_samples;
        else if (ctx->sides)
            *d_ff = g->Kc * ctx->path[2] + g->Kcd * ctx->path[3];
    }
    if (ctx->lost_long)
        LK_SAY(ctx->msgs, 1, "lane lost beyond lost_timeout: feedback off, feedforward only; "
               "hand over");
}

/* ------------------------------------------------------------------ 6. limit */

/* Stage 6 (LaneKeepingController._limit): saturation at delta_max, then the rate limit;
 * the command becomes the memory's delta_prev. */
static double stage_limit(lk_controller *c, lk_step_ctx *ctx, double d_sup, int *saturated)
{
    const lk_setup *s = ctx->setup;
    lk_msgs *m = ctx->msgs;
    double d_max = s->delta_max, step_max = s->delta_rate_max * s->dt;
    double d_prev = c->mem.step.delta_prev, d_cmd, move, d;
    d_cmd = d_sup > d_max ? d_max : (d_sup < -d_max ? -d_max : d_sup);
    move = d_cmd - d_prev;
    if (move > step_max) d = d_prev + step_max;
    else if (move < -step_max) d = d_prev - step_max;
    else d = d_cmd;                       /* within the rate limit: the command itself */
    if (!isfinite(d)) {
        /* C only: absurd finite inputs (|value| ~ 1e308) can overflow the law or the barrier
         * to inf - inf; the library raises OverflowError there. Never command a NaN/inf. */
        LK_SAY(m, 1, "non-finite command from out-of-range inputs: holding the last command");
        ctx->status = LK_STATUS_REJECTED;
        d = d_prev;
    }
    *saturated = d != d_sup;
    if (*saturated)
        LK_SAY(m, 0, "steering limited: requested %s rad, commanded %s rad",
               lk_fmt_f(LK_NUM(m, 0), 5, d_sup), lk_fmt_f(LK_NUM(m, 1), 5, d));
    c->mem.step.delta_prev = d;
    return d;
}

/* ------------------------------------------------------------------ the step */

int lk_controller_step(lk_controller *c, const lk_inputs *in, lk_outputs *out, lk_log_fn log,
                       void *env)
{
    return lk_controller_step_rows(c, NULL, in, out, log, env);
}

/* Stage 5 around the seam: supervise while it applies (barrier_enabled; lost beyond
 * lost_timeout only for a safeguard that supervises then), the barrier's message. */
static int stage_safeguard(lk_robust_rows *rows, const lk_safeguard_work *w, double d_star,
                           const lk_step_ctx *ctx, lk_safeguard_result *res)
{
    lk_msgs *m = ctx->msgs;
    int rc;
    if (!ctx->tuning->barrier_enabled
        || (ctx->lost_long && !lk_safeguard_supervises_lost(ctx->setup))) {
        res->h = lk_barrier_h(ctx->tuning, ctx->x);
        res->delta_bar = INFINITY;
        res->active = 0;
        res->delta = d_star;
        return LK_OK;
    }
    if ((rc = lk_safeguard_supervise(rows, w, d_star, ctx, res)) != LK_OK) return rc;
    if (res->active)                      /* every safeguard: the same message */
        LK_SAY(m, 0, "barrier intervened: h=%s, delta*=%s -> %s rad",
               lk_fmt_f(LK_NUM(m, 0), 4, res->h), lk_fmt_f(LK_NUM(m, 1), 5, d_star),
               lk_fmt_f(LK_NUM(m, 2), 5, res->delta));
    return LK_OK;
}

int lk_controller_step_rows(lk_controller *c, lk_robust_rows *rows, const lk_inputs *in,
                            lk_outputs *out, lk_log_fn log, void *env)
{
    lk_msgs msgs;
    lk_step_ctx ctx;
    lk_safeguard_work work;
    lk_safeguard_result sg;
    double d_fb, d_ff, d_star;
    int rc;
    if (!c || !in || !out || c->magic != LK_CONTROLLER_MAGIC) return LK_EARG;
    if (!lk_safeguard_ready(c, rows)) return LK_EARG;   /* e.g. robust mode without its rows */
    msgs.log = log;
    msgs.env = env;
    msgs.count = 0;
    ctx.setup = &c->setup;
    ctx.tuning = &c->tuning;
    ctx.status = LK_STATUS_OK;
    ctx.samples = NULL;                      /* the rest is set by the stage that owns it */
    ctx.ff_samples = 0.0;
    ctx.msgs = &msgs;
    ctx.delta_prev = c->mem.step.delta_prev;
    memset(out, 0, sizeof *out);
    rc = stage_checks(c, in, &ctx, out);                         /* 1. checks */
    if (rc == LK_GO) {
        stage_fusion(c, &ctx);                                   /* 2. fusion, Eq. 1-5 */
        stage_estimate(c, &ctx);                                 /* 3. estimate */
        lk_safeguard_observe(c, rows, &ctx, &work);
        stage_law(&ctx, &d_fb, &d_ff);                           /* 4. law */
        d_star = d_fb + d_ff;
        rc = stage_safeguard(rows, &work, d_star, &ctx, &sg); /* 5. safeguard */
        if (rc != LK_OK) {
            lk_hold(c, LK_STATUS_REJECTED, out);
        } else {
            out->delta = stage_limit(c, &ctx, sg.delta, &out->saturated);   /* 6. limits */
            out->delta_star = d_star;
            out->delta_feedback = d_fb;
            out->delta_feedforward = d_ff;
            out->delta_bar = sg.delta_bar;
            out->h = sg.h;
            out->barrier_active = sg.active;
            out->status = ctx.status;
            memcpy(out->x, c->mem.step.x, sizeof out->x);
        }
    }
    out->n_messages = msgs.count;
    return rc;
}

/* The ring entry the next push_rates writes, -1 without a ring. */
static int next_rate_slot(const lk_controller *c)
{
    const lk_memory *mem = &c->mem;
    if (c->lag <= 0 || c->lag > LK_LAG_MAX) return -1;
    return mem->step.n_rates < c->lag ? (mem->step.rate_head + mem->step.n_rates) % c->lag
                                      : mem->step.rate_head;
}

/* Copy what a step of c may change of lk_memory from `from` to `to`. */
static void copy_step_memory(const lk_controller *c, lk_memory *to, const lk_memory *from)
{
    to->step = from->step;
    if (c->setup.safeguard_mode != LK_SAFEGUARD_PAPER)
        to->sg = from->sg;
}

void lk_step_save(const lk_controller *c, lk_step_memory *m)
{
    copy_step_memory(c, &m->mem, &c->mem);
    m->slot = next_rate_slot(c);
    if (m->slot >= 0) memcpy(m->rate, c->rates[m->slot], sizeof m->rate);
}

void lk_step_restore(lk_controller *c, const lk_step_memory *m)
{
    copy_step_memory(c, &c->mem, &m->mem);
    if (m->slot >= 0) memcpy(c->rates[m->slot], m->rate, sizeof m->rate);
}
