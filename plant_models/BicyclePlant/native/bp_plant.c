/* The bicycle plant core (see bp_plant.h; the library: src/lanekeep/plant.py, fmi_plant.py). */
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
#define MIN_FIT_POINTS 8
#define MIN_FIT_SPAN 5.0

static void say(char *why, size_t n, const char *msg)
{
    if (why != NULL && n > 0) {
        snprintf(why, n, "%s", msg);
    }
}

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

/* ------------------------------------------------------------------ parameters */
void bp_params_default(bp_params *p)
{
    if (p == NULL) {
        return;
    }
    memset(p, 0, sizeof *p);
    p->m = 1800.0;
    p->Iz = 3270.0;
    p->lf = 1.20;
    p->lr = 1.65;
    p->Caf = 70000.0;
    p->Car = 60000.0;
    p->steering_ratio = 16.0;
    p->model = 0;
    p->dt = 0.04;
    p->vx0 = 20.0;
    p->speed_scale = 1.0;
    p->road_type = 0;
    p->road_s0 = 100.0;
    p->road_radius = 200.0;
    p->road_direction = 1;
    p->clothoid_length = 50.0;
    p->curvature_scale = 1.0;
    p->road_length = 3000.0;
    p->lane_width = 3.6;
    p->d_s = 0.4;
    p->camera_range = 40.0;
    p->seed = 0;
}

typedef struct {
    const char *name;
    size_t offset;
    int kind;           /* 0 double, 1 int, 2 int64 */
} param_slot;

#define SLOT_D(f) {#f, offsetof(bp_params, f), 0}
#define SLOT_I(f) {#f, offsetof(bp_params, f), 1}
static const param_slot SLOTS[] = {
    SLOT_D(m), SLOT_D(Iz), SLOT_D(lf), SLOT_D(lr), SLOT_D(Caf), SLOT_D(Car),
    SLOT_D(steering_ratio), SLOT_I(model), SLOT_D(dt), SLOT_D(vx0), SLOT_D(speed_scale),
    SLOT_I(road_type), SLOT_D(road_s0), SLOT_D(road_radius), SLOT_I(road_direction),
    SLOT_D(clothoid_length), SLOT_D(curvature_scale), SLOT_D(road_length), SLOT_D(lane_width),
    SLOT_D(ey0), SLOT_D(ephi0), SLOT_D(lateral_force), SLOT_D(d_s), SLOT_D(camera_range),
    SLOT_D(noise_ey), SLOT_D(noise_ephi), SLOT_D(noise_c), SLOT_D(latency), SLOT_D(dropout),
    {"seed", offsetof(bp_params, seed), 2},
};

int bp_params_set(bp_params *p, const char *name, double value, char *why, size_t nwhy)
{
    size_t i;
    if (p == NULL || name == NULL) {
        say(why, nwhy, "bp_params_set: NULL argument");
        return BP_EARG;
    }
    for (i = 0; i < sizeof SLOTS / sizeof SLOTS[0]; i++) {
        if (strcmp(SLOTS[i].name, name) == 0) {
            char *base = (char *)p + SLOTS[i].offset;
            if (SLOTS[i].kind == 0) {
                memcpy(base, &value, sizeof value);
                return BP_OK;
            }
            if (!(value == floor(value)) || fabs(value) > 9.0e15) {
                if (why != NULL && nwhy > 0) {
                    char v[40];
                    bp_repr(value, v, sizeof v);
                    snprintf(why, nwhy, "%s must be an integer, got %s", name, v);
                }
                return BP_EARG;
            }
            if (SLOTS[i].kind == 1) {
                int iv;
                if (fabs(value) > 2147483647.0) {
                    if (why != NULL && nwhy > 0) {
                        snprintf(why, nwhy, "%s must be a 32-bit integer, got %s", name,
                                 LK_REPR(value));
                    }
                    return BP_EARG;
                }
                iv = (int)value;
                memcpy(base, &iv, sizeof iv);
            } else {
                int64_t iv = (int64_t)value;
                memcpy(base, &iv, sizeof iv);
            }
            return BP_OK;
        }
    }
    if (why != NULL && nwhy > 0) {
        snprintf(why, nwhy, "the plant has no parameter %s", name);
    }
    return BP_EARG;
}

int bp_params_set_table(bp_params *p, int which, const double *c0, const double *c1,
                        const double *c2, int n, int over_distance, char *why, size_t nwhy)
{
    int i;
    if (p == NULL || (n > 0 && (c0 == NULL || c1 == NULL
                                || (which == BP_TABLE_OUTAGES && c2 == NULL)))) {
        say(why, nwhy, "bp_params_set_table: NULL argument");
        return BP_EARG;
    }
    if (n < 0 || n > BP_TABLE_MAX) {
        if (why != NULL && nwhy > 0) {
            snprintf(why, nwhy, "a table holds 0 to %d rows in this build, got %d",
                     BP_TABLE_MAX, n);
        }
        return BP_ECAP;
    }
    for (i = 0; i < n; i++) {
        if (!isfinite(c0[i]) || !isfinite(c1[i])
            || (which == BP_TABLE_OUTAGES && !isfinite(c2[i]))) {
            if (why != NULL && nwhy > 0) {
                snprintf(why, nwhy, "table row %d is not finite", i + 1);
            }
            return BP_ETABLE;
        }
    }
    switch (which) {
    case BP_TABLE_ROAD:
        p->road_n = n;
        for (i = 0; i < n; i++) {
            p->road_s[i] = c0[i];
            p->road_kappa[i] = c1[i];
        }
        return BP_OK;
    case BP_TABLE_SPEED:
        p->speed_n = n;
        p->speed_over_distance = over_distance ? 1 : 0;
        for (i = 0; i < n; i++) {
            p->speed_x[i] = c0[i];
            p->speed_v[i] = c1[i];
        }
        return BP_OK;
    case BP_TABLE_OUTAGES:
        p->outage_n = n;
        for (i = 0; i < n; i++) {
            p->outage_start[i] = c0[i];
            p->outage_end[i] = c1[i];
            p->outage_quality[i] = c2[i];
        }
        return BP_OK;
    default:
        if (why != NULL && nwhy > 0) {
            snprintf(why, nwhy, "no table %d (0 road, 1 speed, 2 outages)", which);
        }
        return BP_EARG;
    }
}

int bp_rk4_substeps(const bp_params *p, double vx)
{
    double lam, q;
    if (p == NULL || !(vx > 0)) {
        return -1;
    }
    lam = (2.0 * (p->Caf + p->Car) / p->m
           + 2.0 * (p->lf * p->lf * p->Caf + p->lr * p->lr * p->Car) / p->Iz) / vx;
    q = ceil(p->dt * lam / RK4_HLAMBDA);
    if (!(q <= BP_RK4_MAX_SUBSTEPS)) {
        return BP_RK4_MAX_SUBSTEPS;
    }
    return q < RK4_MIN_SUBSTEPS ? RK4_MIN_SUBSTEPS : (int)q;
}

static int check_int(const char *name, long v, long lo, long hi, char *why, size_t nwhy)
{
    if (v < lo || v > hi) {
        if (why != NULL && nwhy > 0) {
            snprintf(why, nwhy, "%s must be an integer in [%ld, %ld], got %ld", name, lo, hi, v);
        }
        return BP_ERANGE;
    }
    return BP_OK;
}

int bp_check_params(const bp_params *p, char *why, size_t nwhy)
{
    /* name, value, low, high of the FMU's variable table (lanekeep.fmi.variables) */
    struct { const char *name; double v, lo, hi; } r[] = {
        {"m", 0, 100.0, 1e5}, {"Iz", 0, 10.0, 1e6}, {"lf", 0, 0.1, 10.0}, {"lr", 0, 0.1, 10.0},
        {"Caf", 0, 1e3, 1e6}, {"Car", 0, 1e3, 1e6}, {"steering_ratio", 0, 1.0, 50.0},
        {"dt", 0, 0.001, 1.0}, {"vx0", 0, 0.0, 100.0}, {"speed_scale", 0, 0.1, 3.0},
        {"road_s0", 0, 0.0, 1e5}, {"road_radius", 0, 1.0, 1e6},
        {"clothoid_length", 0, 0.1, 1e4}, {"curvature_scale", 0, 0.1, 3.0},
        {"road_length", 0, 10.0, 1e5}, {"lane_width", 0, 1.0, 10.0}, {"ey0", 0, -5.0, 5.0},
        {"ephi0", 0, -1.0, 1.0}, {"lateral_force", 0, -1e5, 1e5}, {"d_s", 0, -5.0, 5.0},
        {"camera_range", 0, 5.0, 200.0}, {"noise_ey", 0, 0.0, 1.0},
        {"noise_ephi", 0, 0.0, 1.0}, {"noise_c", 0, 0.0, 1.0}, {"latency", 0, 0.0, 1.0},
        {"dropout", 0, 0.0, 1.0},
    };
    size_t i;
    int rc, lat;
    if (p == NULL) {
        say(why, nwhy, "bp_check_params: NULL argument");
        return BP_EARG;
    }
    r[0].v = p->m; r[1].v = p->Iz; r[2].v = p->lf; r[3].v = p->lr; r[4].v = p->Caf;
    r[5].v = p->Car; r[6].v = p->steering_ratio; r[7].v = p->dt; r[8].v = p->vx0;
    r[9].v = p->speed_scale; r[10].v = p->road_s0; r[11].v = p->road_radius;
    r[12].v = p->clothoid_length; r[13].v = p->curvature_scale; r[14].v = p->road_length;
    r[15].v = p->lane_width; r[16].v = p->ey0; r[17].v = p->ephi0; r[18].v = p->lateral_force;
    r[19].v = p->d_s; r[20].v = p->camera_range; r[21].v = p->noise_ey;
    r[22].v = p->noise_ephi; r[23].v = p->noise_c; r[24].v = p->latency; r[25].v = p->dropout;
    for (i = 0; i < sizeof r / sizeof r[0]; i++) {
        rc = bp_check_range(r[i].name, r[i].v, r[i].lo, r[i].hi, 0, 0, why, nwhy);
        if (rc) {
            return rc;
        }
    }
    if ((rc = check_int("model", p->model, 0, 1, why, nwhy))
        || (rc = check_int("road_type", p->road_type, 0, 2, why, nwhy))
        || (rc = check_int("road_direction", p->road_direction, -1, 1, why, nwhy))) {
        return rc;
    }
    if (p->seed < 0 || p->seed > 2147483647) {
        if (why != NULL && nwhy > 0) {
            snprintf(why, nwhy, "seed must be an integer in [0, 2147483647], got %lld",
                     (long long)p->seed);
        }
        return BP_ERANGE;
    }
    if (p->road_type == 2 && p->road_n < 1) {
        say(why, nwhy, "road_type 2 needs road_table, the name of a CSV (s, curvature)");
        return BP_ETABLE;
    }
    if (p->road_n < 0 || p->road_n > BP_TABLE_MAX || p->speed_n < 0
        || p->speed_n > BP_TABLE_MAX || p->outage_n < 0 || p->outage_n > BP_TABLE_MAX) {
        say(why, nwhy, "a table's row count is outside [0, BP_TABLE_MAX]");
        return BP_ECAP;
    }
    lat = (int)nearbyint(p->latency / p->dt);
    if (lat > BP_LATENCY_MAX) {
        if (why != NULL && nwhy > 0) {
            snprintf(why, nwhy, "latency %g s is %d samples of dt %g s, more than the %d of "
                     "this build", p->latency, lat, p->dt, BP_LATENCY_MAX);
        }
        return BP_ECAP;
    }
    if (p->model == 1) {
        double lam = (2.0 * (p->Caf + p->Car) / p->m
                      + 2.0 * (p->lf * p->lf * p->Caf + p->lr * p->lr * p->Car) / p->Iz) / 0.5;
        if (!(ceil(p->dt * lam / RK4_HLAMBDA) <= BP_RK4_MAX_SUBSTEPS)) {
            if (why != NULL && nwhy > 0) {
                snprintf(why, nwhy, "model 1 with these tyres and dt %g s needs %.0f RK4 "
                         "sub-steps per dt at 0.5 m/s, more than the %d of this build", p->dt,
                         ceil(p->dt * lam / RK4_HLAMBDA), BP_RK4_MAX_SUBSTEPS);
            }
            return BP_ECAP;
        }
    }
    return BP_OK;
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

/* ------------------------------------------------------------------ camera */
/* lanekeep.world.lsq.line_fit: (a1, a0) of the least-squares line, sums in index order. */
static void line_fit(const double *x, const double *y, int n, double *a1, double *a0)
{
    double sx = 0.0, sy = 0.0, mx, my, sxx = 0.0, sxy = 0.0;
    int i;
    for (i = 0; i < n; i++) {
        sx += x[i];
        sy += y[i];
    }
    mx = sx / (double)n;
    my = sy / (double)n;
    for (i = 0; i < n; i++) {
        double dx = x[i] - mx;
        sxx += dx * dx;
        sxy += dx * (y[i] - my);
    }
    *a1 = sxy / sxx;
    *a0 = my - *a1 * mx;
}

/* lanekeep.world.lsq.cubic_terms: (a2, a3) of r ~ a2 x^2 + a3 x^3, Cramer's rule. */
static void cubic_terms(const double *x, const double *r, int n, double *a2, double *a3)
{
    double s4 = 0.0, s5 = 0.0, s6 = 0.0, t2 = 0.0, t3 = 0.0, det;
    int i;
    for (i = 0; i < n; i++) {
        double x2 = x[i] * x[i];
        double x3 = x2 * x[i];
        s4 += x2 * x2;
        s5 += x2 * x3;
        s6 += x3 * x3;
        t2 += x2 * r[i];
        t3 += x3 * r[i];
    }
    det = s4 * s6 - s5 * s5;
    *a2 = (t2 * s6 - s5 * t3) / det;
    *a3 = (s4 * t3 - s5 * t2) / det;
}

/* Camera._ideal: the marker polynomials before noise (valid 0: not in view). */
static void ideal(const bp_model *m, const bp_truth *po, bp_marker out[2])
{
    const bp_params *p = &m->p;
    double half = 0.5 * p->lane_width;
    int side;
    if (p->model == 0) {
        double xs[BP_CAM_MAX], kap[BP_CAM_MAX], c, dc, base, s0 = po->s + p->d_s;
        int n = (int)ceil((p->camera_range + 1e-9 - 0.0) / 0.5), i;
        if (n > BP_CAM_MAX) {
            n = BP_CAM_MAX;     /* not reached: camera_range <= 200 m gives 401 */
        }
        for (i = 0; i < n; i++) {
            xs[i] = (double)i * 0.5;
            kap[i] = bp_road_curvature(&m->road, s0 + xs[i]);
        }
        line_fit(xs, kap, n, &dc, &c);
        base = -po->e_y - p->d_s * po->e_phi;
        for (side = 0; side < 2; side++) {
            out[side].valid = 1;
            out[side].ey = base + (side == 0 ? half : -half);
            out[side].ephi = -po->e_phi;
            out[side].c = c;
            out[side].dc = dc;
        }
        return;
    }
    {
        double cpsi = cos(po->psi), spsi = sin(po->psi);
        double cx = po->X + p->d_s * cpsi, cy = po->Y + p->d_s * spsi;
        double X[BP_CAM_MAX], Y[BP_CAM_MAX], sth[BP_CAM_MAX], cth[BP_CAM_MAX];
        int n = (int)ceil(((p->camera_range + 5.0) - (-2.0)) / 0.5), i;
        if (n > BP_CAM_MAX) {
            n = BP_CAM_MAX;     /* not reached: camera_range <= 200 m gives 414 */
        }
        for (i = 0; i < n; i++) {
            double th;
            bp_road_point_clipped(&m->road, po->s + (-2.0 + (double)i * 0.5), &X[i], &Y[i], &th);
            sth[i] = sin(th);
            cth[i] = cos(th);
        }
        for (side = 0; side < 2; side++) {
            double sh = side == 0 ? half : -half;
            double kx[BP_CAM_MAX], ky[BP_CAM_MAX], nx[BP_CAM_MAX], ny[BP_CAM_MAX];
            double lo = INFINITY, hi = -INFINITY, nmax = 0.0, a0, a1, a2, a3;
            int nk = 0, nn = 0;
            for (i = 0; i < n; i++) {
                double mx = X[i] - sh * sth[i], my = Y[i] + sh * cth[i];
                double lx = (mx - cx) * cpsi + (my - cy) * spsi;
                double ly = -(mx - cx) * spsi + (my - cy) * cpsi;
                if (lx >= 0.0 && lx <= p->camera_range && fabs(ly) <= m->fov_tan * lx + 2.5) {
                    kx[nk] = lx;
                    ky[nk] = ly;
                    nk++;
                    lo = lx < lo ? lx : lo;
                    hi = lx > hi ? lx : hi;
                }
                if (fabs(lx) <= 1.0) {
                    nx[nn] = lx;
                    ny[nn] = ly;
                    nn++;
                    nmax = fabs(ly) > nmax ? fabs(ly) : nmax;
                }
            }
            if (nk < MIN_FIT_POINTS || hi - lo < MIN_FIT_SPAN || nn < 3 || nmax > 10.0) {
                out[side].valid = 0;
                out[side].ey = out[side].ephi = out[side].c = out[side].dc = 0.0;
                continue;
            }
            line_fit(nx, ny, nn, &a1, &a0);
            for (i = 0; i < nk; i++) {
                ky[i] = ky[i] - a0 - a1 * kx[i];
            }
            cubic_terms(kx, ky, nk, &a2, &a3);
            out[side].valid = 1;
            out[side].ey = a0;
            out[side].ephi = a1;
            out[side].c = 2.0 * a2;
            out[side].dc = 6.0 * a3;
        }
    }
}

int bp_camera_measure(const bp_model *m, bp_state *st, const bp_truth *po,
                      bp_marker *left, bp_marker *right)
{
    const bp_params *p;
    bp_marker seen[2], got[2];
    double quality = 1.0, p_drop, gain;
    uint64_t mc;
    int i, side, cap;
    if (m == NULL || st == NULL || po == NULL || left == NULL || right == NULL) {
        return BP_EARG;
    }
    p = &m->p;
    for (i = 0; i < p->outage_n; i++) {
        if (p->outage_start[i] <= po->s && po->s <= p->outage_end[i]
            && p->outage_quality[i] < quality) {
            quality = p->outage_quality[i];
        }
    }
    p_drop = 1.0 - (1.0 - p->dropout) * quality;
    gain = quality > 0.0 ? 1.0 / quality : 0.0;
    ideal(m, po, seen);
    mc = (uint64_t)st->cam_count;
    st->cam_count += 1;
    for (side = 0; side < 2; side++) {
        double n0 = bp_normal(m->noise_key, 6u * mc + 3u * (uint64_t)side + 0u);
        double n1 = bp_normal(m->noise_key, 6u * mc + 3u * (uint64_t)side + 1u);
        double n2 = bp_normal(m->noise_key, 6u * mc + 3u * (uint64_t)side + 2u);
        int drop = bp_uniform(m->drop_key, 2u * mc + (uint64_t)side) < p_drop;
        memset(&got[side], 0, sizeof got[side]);
        if (!seen[side].valid || drop || quality <= 0.0) {
            continue;
        }
        got[side].valid = 1;
        got[side].ey = seen[side].ey + gain * p->noise_ey * n0;
        got[side].ephi = seen[side].ephi + gain * p->noise_ephi * n1;
        got[side].c = seen[side].c + gain * p->noise_c * n2;
        got[side].dc = seen[side].dc;
        got[side].quality = quality;
        got[side].range = p->camera_range;
    }
    /* deque(maxlen = latency_n + 1): append, report the oldest */
    cap = m->latency_n + 1;
    if (st->buf_len < cap) {
        int at = (st->buf_head + st->buf_len) % cap;
        st->buf[at][0] = got[0];
        st->buf[at][1] = got[1];
        st->buf_len += 1;
    } else {
        st->buf[st->buf_head][0] = got[0];
        st->buf[st->buf_head][1] = got[1];
        st->buf_head = (st->buf_head + 1) % cap;
    }
    *left = st->buf[st->buf_head][0];
    *right = st->buf[st->buf_head][1];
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
        say(why, nwhy, "bp_setup: NULL argument");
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
        say(why, nwhy, "bp_check_state: NULL argument");
        return BP_EARG;
    }
    cap = m->latency_n + 1;
    if (st->k < 0 || st->cam_count < 0) {
        say(why, nwhy, "negative sample or measurement count");
        return BP_ETABLE;
    }
    if (st->buf_len < 0 || st->buf_len > cap || st->buf_head < 0 || st->buf_head >= cap) {
        say(why, nwhy, "latency buffer indices do not fit this latency");
        return BP_ETABLE;
    }
    for (i = 0; i < 4; i++) {
        if (!isfinite(st->x[i])) {
            say(why, nwhy, "non-finite error state");
            return BP_ETABLE;
        }
    }
    for (i = 0; i < 5; i++) {
        if (!isfinite(st->z[i])) {
            say(why, nwhy, "non-finite vehicle state");
            return BP_ETABLE;
        }
    }
    if (!(st->phase >= 0.0 && st->phase < m->p.dt) || !isfinite(st->s0)) {
        say(why, nwhy, "the time in the sample interval or its start distance is out of range");
        return BP_ETABLE;
    }
    if (!isfinite(st->s) || !isfinite(st->delta) || !isfinite(st->delta_hold)
        || !isfinite(st->e_y) || !isfinite(st->e_phi)) {
        say(why, nwhy, "non-finite distance, input or projection");
        return BP_ETABLE;
    }
    for (i = 0; i < cap; i++) {
        for (j = 0; j < 2; j++) {
            if (st->buf[i][j].valid != 0 && st->buf[i][j].valid != 1) {
                say(why, nwhy, "latency buffer entry neither seen nor lost");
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
