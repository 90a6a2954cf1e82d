/* The bicycle plant core (see bp_plant.h; the library: lanekeep.world.plant and
 * lanekeep.fmi.plant_slave): the models, the outputs, setup and steps. The parameters are
 * in bp_params.c, the camera in bp_camera.c. */
#include "bp_plant.h"
#include "lk_expm.h"
#include "lk_repr.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "bp_rng.h"

#define BP_PI 3.141592653589793
#define RK4_HLAMBDA 0.05
#define RK4_MIN_SUBSTEPS 4

/* ------------------------------------------------------------------ outputs' names */
static const char *const MOTION_NAMES[11] = {"vx", "yaw_rate", "vy", "true_e_y", "true_e_phi",
                                             "X", "Y", "psi", "s", "curvature", "a_y"};

const char *bp_output_name(int i)
{
    static const char *const left[6] = {"left_ey", "left_ephi", "left_c", "left_dc",
                                        "left_quality", "left_range"};
    static const char *const right[6] = {"right_ey", "right_ephi", "right_c", "right_dc",
                                         "right_quality", "right_range"};
    static const char *const prev[BP_PREVIEW] = {
#define P10(a) "c_preview[" #a "0]", "c_preview[" #a "1]", "c_preview[" #a "2]", \
    "c_preview[" #a "3]", "c_preview[" #a "4]", "c_preview[" #a "5]", "c_preview[" #a "6]", \
    "c_preview[" #a "7]", "c_preview[" #a "8]", "c_preview[" #a "9]"
        "c_preview[0]", "c_preview[1]", "c_preview[2]", "c_preview[3]", "c_preview[4]",
        "c_preview[5]", "c_preview[6]", "c_preview[7]", "c_preview[8]", "c_preview[9]",
        P10(1), P10(2), P10(3), P10(4), P10(5), P10(6), P10(7), P10(8), P10(9),
        "c_preview[100]"
#undef P10
    };
    if (i < 0 || i >= BP_NOUT) {
        return NULL;
    }
    if (i < BP_OUT_RIGHT) {
        return left[i];
    }
    if (i < BP_OUT_PREVIEW) {
        return right[i - BP_OUT_RIGHT];
    }
    if (i < BP_OUT_VX) {
        return prev[i - BP_OUT_PREVIEW];
    }
    return MOTION_NAMES[i - BP_OUT_VX];
}

/* ------------------------------------------------------------------ RK4 sub-steps */
double bp_rk4_substeps_needed(const bp_params *p, double vx)
{
    double lam = (2.0 * (p->Caf + p->Car) / p->m
                  + 2.0 * (p->lf * p->lf * p->Caf + p->lr * p->lr * p->Car) / p->Iz) / vx;
    return ceil(p->dt * lam / RK4_HLAMBDA);
}

int bp_rk4_substeps(const bp_params *p, double vx)
{
    double q;
    if (p == NULL || !(vx > 0)) {
        return -1;
    }
    q = bp_rk4_substeps_needed(p, vx);
    if (!(q <= BP_RK4_MAX_SUBSTEPS)) {
        return BP_RK4_MAX_SUBSTEPS;
    }
    return q < RK4_MIN_SUBSTEPS ? RK4_MIN_SUBSTEPS : (int)q;
}

/* continuous_error_model: Ao, Bo, Do of Eq. (6) at vx > 0. */
static void error_model(const bp_params *p, double vx, double Ao[4][4], double Bo[4],
                        double Do[4])
{
    double m = p->m, Iz = p->Iz, lf = p->lf;
    double s1 = 2.0 * (p->Caf + p->Car);
    double s2 = 2.0 * (p->lr * p->Car - p->lf * p->Caf);
    double s3 = -2.0 * (p->lf * p->lf * p->Caf + p->lr * p->lr * p->Car);
    memset(Ao, 0, sizeof(double) * 16);
    Ao[0][1] = 1.0;
    Ao[1][1] = -s1 / (m * vx);
    Ao[1][2] = s1 / m;
    Ao[1][3] = s2 / (m * vx);
    Ao[2][3] = 1.0;
    Ao[3][1] = s2 / (Iz * vx);
    Ao[3][2] = -s2 / Iz;
    Ao[3][3] = s3 / (Iz * vx);
    Bo[0] = 0.0;
    Bo[1] = 2.0 * p->Caf / m;
    Bo[2] = 0.0;
    Bo[3] = 2.0 * lf * p->Caf / Iz;
    Do[0] = 0.0;
    Do[1] = s2 / m - vx * vx;
    Do[2] = 0.0;
    Do[3] = s3 / Iz;
}

/* LinearErrorPlant._model: A, B, D of Eq. (8) over the span h by one 6 x 6 exponential, E
 * (lateral force column [0, 1/m, 0, 0]) by a 5 x 5 one, cached by (vx, h). */
static const bp_zoh *zoh(bp_model *m, double vx, double h)
{
    double Ao[4][4], Bo[4], Do[4], M[36], E6[36] = {0.0};
    bp_zoh *z;
    int i, j;
    for (i = 0; i < BP_ZOH_CACHE; i++) {
        if (m->zoh[i].vx == vx && m->zoh[i].h == h) {
            return &m->zoh[i];
        }
    }
    if (m->zoh_next < 0 || m->zoh_next >= BP_ZOH_CACHE) {
        m->zoh_next = 0;
    }
    z = &m->zoh[m->zoh_next];
    m->zoh_next = (m->zoh_next + 1) % BP_ZOH_CACHE;
    error_model(&m->p, vx, Ao, Bo, Do);
    memset(M, 0, sizeof M);
    for (i = 0; i < 4; i++) {
        for (j = 0; j < 4; j++) {
            M[i * 6 + j] = Ao[i][j] * h;
        }
        M[i * 6 + 4] = Bo[i] * h;
        M[i * 6 + 5] = Do[i] * h;
    }
    lkx_expm_taylor(M, 6, E6);
    for (i = 0; i < 4; i++) {
        for (j = 0; j < 4; j++) {
            z->A[i][j] = E6[i * 6 + j];
        }
        z->B[i] = E6[i * 6 + 4];
        z->D[i] = E6[i * 6 + 5];
        z->E[i] = 0.0;
    }
    if (m->p.lateral_force != 0.0) {
        double M5[25], E5[25];
        memset(M5, 0, sizeof M5);
        memset(E5, 0, sizeof E5);
        for (i = 0; i < 4; i++) {
            for (j = 0; j < 4; j++) {
                M5[i * 5 + j] = Ao[i][j] * h;
            }
        }
        M5[1 * 5 + 4] = 1.0 / m->p.m * h;
        lkx_expm_taylor(M5, 5, E5);
        for (i = 0; i < 4; i++) {
            z->E[i] = E5[i * 5 + 4];
        }
    }
    z->vx = vx;
    z->h = h;
    return z;
}

/* model 0 over the span h from st->x: x = A x + B delta + D c (+ E F) */
static void zoh_step(bp_model *m, bp_state *st, double vx, double h, double delta, double c)
{
    const bp_zoh *z = zoh(m, vx, h);
    double x[4];
    int i, j;
    for (i = 0; i < 4; i++) {
        double acc = 0.0;
        for (j = 0; j < 4; j++) {
            acc += z->A[i][j] * st->x[j];
        }
        x[i] = acc + z->B[i] * delta + z->D[i] * c;
        if (m->p.lateral_force != 0.0) {
            x[i] = x[i] + z->E[i] * m->p.lateral_force;
        }
    }
    memcpy(st->x, x, sizeof x);
}

/* ------------------------------------------------------------------ model 1 */
/* cd = cos(delta), computed once per step by the caller (delta is held over the step) */
static void rhs(const bp_params *p, const double z[5], double delta, double cd, double vx,
                double f[5])
{
    double vy = z[3], r = z[4], psi = z[2];
    double Fyf = 2.0 * p->Caf * (delta - (vy + p->lf * r) / vx);
    double Fyr = -2.0 * p->Car * (vy - p->lr * r) / vx;
    f[0] = vx * cos(psi) - vy * sin(psi);
    f[1] = vx * sin(psi) + vy * cos(psi);
    f[2] = r;
    f[3] = (Fyf * cd + Fyr + p->lateral_force) / p->m - vx * r;
    f[4] = (p->lf * Fyf * cd - p->lr * Fyr) / p->Iz;
}

/* n classical RK4 sub-steps of h */
static void rk4_steps(const bp_params *p, double z[5], double delta, double vx, int n, double h)
{
    int it, i;
    double h2 = 0.5 * h, h6 = h / 6.0;
    double k1[5], k2[5], k3[5], k4[5], w[5];
    const double cd = cos(delta);
    for (it = 0; it < n; it++) {
        rhs(p, z, delta, cd, vx, k1);
        for (i = 0; i < 5; i++) {
            w[i] = z[i] + h2 * k1[i];
        }
        rhs(p, w, delta, cd, vx, k2);
        for (i = 0; i < 5; i++) {
            w[i] = z[i] + h2 * k2[i];
        }
        rhs(p, w, delta, cd, vx, k3);
        for (i = 0; i < 5; i++) {
            w[i] = z[i] + h * k3[i];
        }
        rhs(p, w, delta, cd, vx, k4);
        for (i = 0; i < 5; i++) {
            z[i] = z[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}

/* over dt: bp_rk4_substeps sub-steps of dt / n */
static void rk4(const bp_params *p, double z[5], double delta, double vx)
{
    int n = bp_rk4_substeps(p, vx);
    rk4_steps(p, z, delta, vx, n, p->dt / (double)n);
}

/* over a span len <= dt: equal sub-steps no longer than those of a whole dt (dt / n) */
static void rk4_span(const bp_params *p, double z[5], double delta, double vx, double len)
{
    int n = bp_rk4_substeps(p, vx);
    double q = ceil(len * (double)n / p->dt - 1e-9);
    int k = q < 1.0 ? 1 : q > (double)n ? n : (int)q;
    rk4_steps(p, z, delta, vx, k, len / (double)k);
}

static void update_projection(const bp_model *m, bp_state *st)
{
    double th;
    bp_road_project(&m->road, st->z[0], st->z[1], st->s, &st->s, &st->e_y, &th);
    st->e_phi = remainder(st->z[2] - th, 2.0 * BP_PI);
}

/* ------------------------------------------------------------------ plant */
int bp_reset(const bp_model *m, bp_state *st)
{
    if (m == NULL || st == NULL) {
        return BP_EARG;
    }
    memset(st, 0, sizeof *st);
    st->k = 0;
    st->s = 0.0;
    st->delta = 0.0;
    st->delta_hold = 0.0;
    if (m->p.model == 0) {
        st->x[0] = m->p.ey0;
        st->x[2] = m->p.ephi0;
    } else {
        double X, Y, th, vx = bp_speed_at(&m->speed, 0.0, 0.0);
        bp_road_point(&m->road, 0.0, &X, &Y, &th);
        st->z[0] = X - m->p.ey0 * sin(th);
        st->z[1] = Y + m->p.ey0 * cos(th);
        st->z[2] = th + m->p.ephi0;
        st->z[3] = 0.0;
        st->z[4] = vx * bp_road_curvature(&m->road, 0.0);
        update_projection(m, st);
    }
    st->cam_count = 0;
    st->buf_len = 0;
    st->buf_head = 0;
    st->phase = 0.0;
    st->s0 = st->s;             /* the first sample instant */
    return BP_OK;
}

/* The plant over a part of interval k: from st->phase to `to` over len (whole: the whole
 * interval, today's operations), vx and model 0's curvature held at their values of k dt. */
static int plant_span(bp_model *m, bp_state *st, double delta, double to, double len, int ends,
                      int whole)
{
    double t, vx, span = whole ? m->p.dt : len;
    t = (double)st->k * m->p.dt;
    vx = bp_speed_at(&m->speed, t, st->s0);
    if (m->p.model == 0) {
        double c = bp_road_curvature(&m->road, st->s0);
        if (vx > BP_V_MOVING) {
            zoh_step(m, st, vx, span, delta, c);
        }
        st->s = st->s0 + vx * (ends ? m->p.dt : to);
    } else {
        if (vx > 0.5) {
            if (whole) {
                rk4(&m->p, st->z, delta, vx);
            } else {
                rk4_span(&m->p, st->z, delta, vx, span);
            }
        } else if (vx > 0) {    /* creeping: kinematic, no tyre slip model (singular at 0) */
            double psi = st->z[2];
            st->z[0] = st->z[0] + vx * span * cos(psi);
            st->z[1] = st->z[1] + vx * span * sin(psi);
            st->z[3] = 0.0;
            st->z[4] = 0.0;
        } else {
            st->z[3] = 0.0;
            st->z[4] = 0.0;
        }
    }
    st->delta = delta;
    if (ends) {
        st->k += 1;
        st->phase = 0.0;
    } else {
        st->phase = to;
    }
    if (m->p.model == 1) {
        update_projection(m, st);
    }
    if (ends) {
        st->s0 = st->s;         /* the next interval's sample instant */
    }
    return BP_OK;
}

int bp_plant_step(bp_model *m, bp_state *st, double delta)
{
    if (m == NULL || st == NULL) {
        return BP_EARG;
    }
    return plant_span(m, st, delta, m->p.dt, m->p.dt, 1, 1);
}

int bp_plant_advance(bp_model *m, bp_state *st, double delta, double to, double len, int ends)
{
    if (m == NULL || st == NULL || !(len > 0.0) || !(to > st->phase) || !(to <= m->p.dt)) {
        return BP_EARG;
    }
    return plant_span(m, st, delta, ends ? m->p.dt : to, len, ends, 0);
}

int bp_plant_outputs(const bp_model *m, const bp_state *st, bp_truth *po)
{
    double t, vx;
    if (m == NULL || st == NULL || po == NULL) {
        return BP_EARG;
    }
    /* vx and model 0's curvature: held from the sample instant k dt (at it, s0 == s) */
    t = (double)st->k * m->p.dt;
    vx = bp_speed_at(&m->speed, t, st->s0);
    po->t = t + st->phase;
    po->s = st->s;
    po->vx = vx;
    if (m->p.model == 0) {
        double c = bp_road_curvature(&m->road, st->s0);
        double e_y = st->x[0], de_y = st->x[1], e_phi = st->x[2], de_phi = st->x[3];
        double a_y = 0.0, X, Y, th, sp;
        if (vx > BP_V_MOVING) {
            double Ao[4][4], Bo[4], Do[4], acc = 0.0;
            int j;
            error_model(&m->p, vx, Ao, Bo, Do);
            for (j = 0; j < 4; j++) {
                acc += Ao[1][j] * st->x[j];
            }
            a_y = (acc + Bo[1] * st->delta + Do[1] * c) + vx * vx * c
                + m->p.lateral_force / m->p.m;
        }
        sp = st->s < m->road.length ? st->s : m->road.length;
        if (bp_road_point(&m->road, sp, &X, &Y, &th) != BP_OK) {
            return BP_ERANGE;
        }
        po->psi = th + e_phi;
        po->X = X - e_y * sin(th);
        po->Y = Y + e_y * cos(th);
        po->e_y = e_y;
        po->e_phi = e_phi;
        po->vy = de_y - vx * e_phi;
        po->yaw_rate = de_phi + vx * c;
        po->curvature = c;
        po->a_y = a_y;
    } else {
        double f[5];
        po->a_y = 0.0;
        if (vx > 0.5) {
            rhs(&m->p, st->z, st->delta, cos(st->delta), vx, f);
            po->a_y = f[3] + vx * st->z[4];
        }
        po->e_y = st->e_y;
        po->e_phi = st->e_phi;
        po->vy = st->z[3];
        po->yaw_rate = st->z[4];
        po->X = st->z[0];
        po->Y = st->z[1];
        po->psi = st->z[2];
        po->curvature = bp_road_curvature(&m->road, st->s);
    }
    return BP_OK;
}

int bp_curvature_preview(const bp_model *m, const bp_truth *po, int n, double *c)
{
    int j;
    double step;
    if (m == NULL || po == NULL || c == NULL || n < 0) {
        return BP_EARG;
    }
    step = po->vx * m->p.dt;
    for (j = 0; j < n; j++) {
        c[j] = bp_road_curvature(&m->road, po->s + step * (double)j);
    }
    return BP_OK;
}

/* ------------------------------------------------------------------ the FMU's step */
/* The outputs now; measure: the camera measures (at a sample instant), else its outputs are
 * the last measurement's (the entry of the latency ring it reported). */
static int publish(bp_model *m, bp_state *st, bp_outputs *out, int measure)
{
    bp_truth po;
    bp_marker mk[2];
    int rc = bp_plant_outputs(m, st, &po), side, f;
    if (rc) {
        return rc;
    }
    if (measure) {
        bp_camera_measure(m, st, &po, &mk[0], &mk[1]);
    } else {
        mk[0] = st->buf[st->buf_head][0];
        mk[1] = st->buf[st->buf_head][1];
    }
    for (side = 0; side < 2; side++) {
        double *o = out->v + (side == 0 ? BP_OUT_LEFT : BP_OUT_RIGHT);
        double vals[6];
        vals[0] = mk[side].ey;
        vals[1] = mk[side].ephi;
        vals[2] = mk[side].c;
        vals[3] = mk[side].dc;
        vals[4] = mk[side].quality;
        vals[5] = mk[side].range;
        for (f = 0; f < 6; f++) {
            o[f] = mk[side].valid ? vals[f] : 0.0;
        }
    }
    bp_curvature_preview(m, &po, BP_PREVIEW, out->v + BP_OUT_PREVIEW);
    out->v[BP_OUT_VX + 0] = po.vx;
    out->v[BP_OUT_VX + 1] = po.yaw_rate;
    out->v[BP_OUT_VX + 2] = po.vy;
    out->v[BP_OUT_VX + 3] = po.e_y;
    out->v[BP_OUT_VX + 4] = po.e_phi;
    out->v[BP_OUT_VX + 5] = po.X;
    out->v[BP_OUT_VX + 6] = po.Y;
    out->v[BP_OUT_VX + 7] = po.psi;
    out->v[BP_OUT_VX + 8] = po.s;
    out->v[BP_OUT_VX + 9] = po.curvature;
    out->v[BP_OUT_VX + 10] = po.a_y;
    return BP_OK;
}

int bp_setup(bp_model *m, bp_state *st, bp_outputs *out, const bp_params *p, char *why,
             size_t nwhy)
{
    int rc;
    if (m == NULL || st == NULL || out == NULL || p == NULL) {
        bp_say(why, nwhy, "bp_setup: NULL argument");
        return BP_EARG;
    }
    rc = bp_check_params(p, why, nwhy);
    if (rc) {
        return rc;
    }
    m->p = *p;
    {
        double L = p->road_length, k = p->curvature_scale;
        if (p->road_type == 0) {
            rc = bp_road_straight_then_arc(&m->road, p->road_s0, p->road_radius / k,
                                           p->road_direction, L, why, nwhy);
        } else if (p->road_type == 1) {
            rc = bp_road_clothoid(&m->road, p->road_s0, p->clothoid_length, p->road_radius / k,
                                  p->road_direction, L, why, nwhy);
        } else {
            double kap[BP_TABLE_MAX];
            int i;
            for (i = 0; i < p->road_n; i++) {
                kap[i] = p->road_kappa[i] * k;
            }
            rc = bp_road_init(&m->road, p->road_s, kap, p->road_n, L, why, nwhy);
        }
        if (rc) {
            return rc;
        }
    }
    rc = bp_speed_init(&m->speed, p->vx0, p->speed_scale, p->speed_over_distance, p->speed_x,
                       p->speed_v, p->speed_n, why, nwhy);
    if (rc) {
        return rc;
    }
    m->noise_key = bp_stream_key((uint64_t)p->seed, BP_STREAM_NOISE);
    m->drop_key = bp_stream_key((uint64_t)p->seed, BP_STREAM_DROPOUT);
    m->latency_n = (int)nearbyint(p->latency / p->dt);
    m->fov_tan = tan(25.0 * (BP_PI / 180.0));
    for (rc = 0; rc < BP_ZOH_CACHE; rc++) {
        m->zoh[rc].vx = NAN;
        m->zoh[rc].h = NAN;
    }
    m->zoh_next = 0;
    bp_reset(m, st);
    return publish(m, st, out, 1);
}

/* delta as the plant takes it: a non-finite one keeps the last finite one (said) */
static void hold_delta(bp_state *st, double delta, bp_log_fn log, void *env)
{
    if (!isfinite(delta)) {
        if (log != NULL) {
            char a[40], b[40], msg[160];
            bp_repr(delta, a, sizeof a);
            bp_repr(st->delta_hold, b, sizeof b);
            snprintf(msg, sizeof msg, "input delta = %s is not finite: holding the last valid "
                     "%s rad", a, b);
            log(env, 1, msg);
        }
    } else {
        st->delta_hold = delta;
    }
}

int bp_do_step(bp_model *m, bp_state *st, double delta, int n, bp_outputs *out, bp_log_fn log,
               void *env)
{
    int i;
    if (m == NULL || st == NULL || out == NULL || n < 1) {
        return BP_EARG;
    }
    hold_delta(st, delta, log, env);
    for (i = 0; i < n; i++) {
        int rc = bp_plant_step(m, st, st->delta_hold);
        if (rc) {
            return rc;
        }
        if (i < n - 1) {        /* the camera ticks every plant sample */
            bp_truth po;
            bp_marker l, r;
            rc = bp_plant_outputs(m, st, &po);
            if (rc) {
                return rc;
            }
            bp_camera_measure(m, st, &po, &l, &r);
        }
    }
    return publish(m, st, out, 1);
}

int bp_advance(bp_model *m, bp_state *st, double delta, double to, double len, int ends,
               bp_outputs *out, bp_log_fn log, void *env)
{
    int rc;
    if (m == NULL || st == NULL || out == NULL) {
        return BP_EARG;
    }
    hold_delta(st, delta, log, env);
    rc = bp_plant_advance(m, st, st->delta_hold, to, len, ends);
    if (rc) {
        return rc;
    }
    return publish(m, st, out, ends);
}

int bp_check_state(const bp_model *m, const bp_state *st, char *why, size_t nwhy)
{
    int i, j, cap;
    if (m == NULL || st == NULL) {
        bp_say(why, nwhy, "bp_check_state: NULL argument");
        return BP_EARG;
    }
    cap = m->latency_n + 1;
    if (st->k < 0 || st->cam_count < 0) {
        bp_say(why, nwhy, "negative sample or measurement count");
        return BP_ETABLE;
    }
    if (st->buf_len < 0 || st->buf_len > cap || st->buf_head < 0 || st->buf_head >= cap) {
        bp_say(why, nwhy, "latency buffer indices do not fit this latency");
        return BP_ETABLE;
    }
    for (i = 0; i < 4; i++) {
        if (!isfinite(st->x[i])) {
            bp_say(why, nwhy, "non-finite error state");
            return BP_ETABLE;
        }
    }
    for (i = 0; i < 5; i++) {
        if (!isfinite(st->z[i])) {
            bp_say(why, nwhy, "non-finite vehicle state");
            return BP_ETABLE;
        }
    }
    if (!(st->phase >= 0.0 && st->phase < m->p.dt) || !isfinite(st->s0)) {
        bp_say(why, nwhy, "the time in the sample interval or its start distance is out of range");
        return BP_ETABLE;
    }
    if (!isfinite(st->s) || !isfinite(st->delta) || !isfinite(st->delta_hold)
        || !isfinite(st->e_y) || !isfinite(st->e_phi)) {
        bp_say(why, nwhy, "non-finite distance, input or projection");
        return BP_ETABLE;
    }
    for (i = 0; i < cap; i++) {
        for (j = 0; j < 2; j++) {
            if (st->buf[i][j].valid != 0 && st->buf[i][j].valid != 1) {
                bp_say(why, nwhy, "latency buffer entry neither seen nor lost");
                return BP_ETABLE;
            }
        }
    }
    return BP_OK;
}

size_t bp_sizeof_params(void) { return sizeof(bp_params); }
size_t bp_sizeof_model(void) { return sizeof(bp_model); }
size_t bp_sizeof_state(void) { return sizeof(bp_state); }
size_t bp_sizeof_outputs(void) { return sizeof(bp_outputs); }
