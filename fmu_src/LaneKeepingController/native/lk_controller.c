/*
 * lk_controller.c - see lk_controller.h. The step follows
 * LaneKeepingController.step line by line, in its order of floating-point operations.
 */
#include "lk_controller.h"
#include "lk_tracking.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define LK_PI 3.14159265358979323846
/* room for any double in %.5f (309 integer digits at most) */
#define LK_NUM_MAX 330

/* ------------------------------------------------------------------ defaults, checks */

void lk_setup_defaults(lk_setup *s)
{
    if (!s) return;
    memset(s, 0, sizeof *s);
    lk_vehicle_defaults(&s->vehicle);
    s->dt = 0.04;
    s->fusion.d_s = 0.4;
    s->fusion.d_o = 0.0;
    s->fusion.lane_width = 3.6;
    s->fusion.quality_min = 0.3;
    s->fusion.range_min = 5.0;
    s->delta_max = 0.5;
    s->delta_rate_max = 0.5;
    s->v_min = 2.0;
    s->v_max = 45.0;
    s->v_step = 0.5;
    s->N_max = 100;
    s->lost_timeout = 2.0;
    s->sensor_latency = 0.0;
    s->safeguard_mode = LK_SAFEGUARD_PAPER;
    lk_robust_bounds_defaults(&s->robust);
    lk_meas_bounds_defaults(&s->measurement);          /* measurement-safeguard */
}

void lk_tuning_defaults(lk_tuning *t)
{
    if (!t) return;
    memset(t, 0, sizeof *t);
    t->q[0] = 1.0; t->q[1] = 0.0; t->q[2] = 1.0; t->q[3] = 0.0;
    t->R = 1000.0;
    t->N = 50;
    t->e_ym = 0.3;
    t->e_phim = 15.0 * (LK_PI / 180.0);           /* math.radians(15.0) */
    t->gamma = 4.0;
    t->epsilon = 0.0;
    t->preview_enabled = 1;
    t->barrier_enabled = 1;
    t->preview_source = LK_PREVIEW_SAMPLES;
}

/* Python's round(x) for a float: half to even. */
static double lk_round_half_even(double x)
{
    double r = round(x);
    if (fabs(x - r) == 0.5) r = 2.0 * round(x / 2.0);
    return r;
}

static int lk_latency_steps(const lk_setup *s)
{
    return (int)lk_round_half_even(s->sensor_latency / s->dt);
}

int lk_setup_check(const lk_setup *s, char *err, size_t errlen)
{
    const lk_fusion_params *f;
    double grid[LK_GRID_MAX];
    int rc, n, lag;
    if (!s) return LK_EARG;
    f = &s->fusion;
    if ((rc = lk_vehicle_check(&s->vehicle, err, errlen))) return rc;
    if ((rc = lk_check_range("d_s", f->d_s, 1, -5.0, 1, 5.0, 0, 0, err, errlen))) return rc;
    if ((rc = lk_check_range("d_o", f->d_o, 1, -2.0, 1, 2.0, 0, 0, err, errlen))) return rc;
    if ((rc = lk_check_range("lane_width", f->lane_width, 1, 1.0, 1, 10.0, 0, 0, err, errlen)))
        return rc;
    if ((rc = lk_check_range("quality_min", f->quality_min, 1, 0.0, 1, 1.0, 0, 0, err, errlen)))
        return rc;
    if ((rc = lk_check_range("range_min", f->range_min, 1, 0.0, 0, 0.0, 0, 0, err, errlen)))
        return rc;
    if ((rc = lk_check_range("dt", s->dt, 1, 1e-4, 1, 1.0, 0, 0, err, errlen))) return rc;
    if ((rc = lk_check_range("delta_max", s->delta_max, 1, 0.0, 1, LK_PI / 2, 1, 0, err,
                             errlen)))
        return rc;
    if ((rc = lk_check_range("delta_rate_max", s->delta_rate_max, 1, 0.0, 1, 100.0, 1, 0, err,
                             errlen)))
        return rc;
    if ((rc = lk_check_range("v_min", s->v_min, 1, 0.1, 1, 100.0, 0, 0, err, errlen))) return rc;
    if ((rc = lk_check_range("v_max", s->v_max, 1, s->v_min, 1, 100.0, 1, 0, err, errlen)))
        return rc;
    if ((rc = lk_check_range("v_step", s->v_step, 1, 0.01, 1, s->v_max - s->v_min, 0, 0, err,
                             errlen)))
        return rc;
    if ((rc = lk_check_int("N_max", s->N_max, 0, 1, 1000, err, errlen))) return rc;
    if ((rc = lk_check_range("lost_timeout", s->lost_timeout, 1, 0.0, 1, 60.0, 0, 0, err,
                             errlen)))
        return rc;
    if ((rc = lk_check_range("sensor_latency", s->sensor_latency, 1, 0.0, 1, 1.0, 0, 0, err,
                             errlen)))
        return rc;
    if ((rc = lk_robust_bounds_check(&s->robust, err, errlen))) return rc;
    if ((rc = lk_meas_bounds_check(&s->measurement, err, errlen))) return rc; /* measurement-safeguard */
    if (s->safeguard_mode != LK_SAFEGUARD_PAPER && s->safeguard_mode != LK_SAFEGUARD_ROBUST
        && s->safeguard_mode != LK_SAFEGUARD_MEASUREMENT) {     /* measurement-safeguard */
        char msg[160];
        snprintf(msg, sizeof msg, "safeguard_mode must be one of ('paper', 'robust', "
                 "'measurement') or 0/1/2, got %d", s->safeguard_mode);
        lk_copy_text(err, errlen, msg);
        return LK_ERANGE;
    }
    /* this build's fixed sizes */
    if (s->N_max > LK_N_MAX) {
        char msg[160];
        snprintf(msg, sizeof msg, "N_max must be an integer in [0, %d] in this build "
                 "(LK_N_MAX), got %d", LK_N_MAX, s->N_max);
        lk_copy_text(err, errlen, msg);
        return LK_ERANGE;
    }
    if ((rc = lk_speed_grid(s->v_min, s->v_max, s->v_step, grid, LK_GRID_MAX, &n, err, errlen)))
        return rc;
    lag = lk_latency_steps(s);
    if (lag > LK_LAG_MAX) {
        char msg[200];
        snprintf(msg, sizeof msg, "sensor_latency / dt gives %d samples; this build holds at "
                 "most %d (LK_LAG_MAX)", lag, LK_LAG_MAX);
        lk_copy_text(err, errlen, msg);
        return LK_ERANGE;
    }
    if (s->safeguard_mode != LK_SAFEGUARD_PAPER            /* measurement-safeguard: != */
        && (rc = lk_robust_size_check(&s->vehicle, s->dt, &s->robust, s->v_min, s->v_max, err,
                                      errlen)))
        return rc;
    if (s->safeguard_mode == LK_SAFEGUARD_MEASUREMENT     /* measurement-safeguard */
        && (rc = lk_meas_size_check(&s->measurement, lag,
                                    lk_robust_latency_steps(&s->robust, s->dt), err, errlen)))
        return rc;
    return LK_OK;
}

int lk_tuning_check(const lk_tuning *t, int N_max, char *err, size_t errlen)
{
    static const char *names[4] = {"q_ey", "q_dey", "q_ephi", "q_dephi"};
    int i, rc;
    if (!t) return LK_EARG;
    for (i = 0; i < 4; ++i)
        if ((rc = lk_check_range(names[i], t->q[i], 1, 0.0, 1, 1e12, 0, 0, err, errlen)))
            return rc;
    if ((rc = lk_check_range("R", t->R, 1, 0.0, 0, 0.0, 1, 0, err, errlen))) return rc;
    if ((rc = lk_check_int("N", t->N, 0, 1, N_max, err, errlen))) return rc;
    if ((rc = lk_check_range("gamma", t->gamma, 1, 0.0, 0, 0.0, 1, 0, err, errlen))) return rc;
    if ((rc = lk_check_range("e_ym", t->e_ym, 1, 0.0, 0, 0.0, 1, 0, err, errlen))) return rc;
    if ((rc = lk_check_range("e_phim", t->e_phim, 1, 0.0, 1, LK_PI / 2, 1, 1, err, errlen)))
        return rc;
    if ((rc = lk_check_range("epsilon", t->epsilon, 1, 0.0, 1, 1.0, 0, 1, err, errlen)))
        return rc;
    if ((rc = lk_check_int("preview_source", t->preview_source, 0, 1, 1, err, errlen)))
        return rc;
    if (t->preview_enabled != 0 && t->preview_enabled != 1) {
        lk_copy_text(err, errlen, "preview_enabled must be 0 or 1");
        return LK_ERANGE;
    }
    if (t->barrier_enabled != 0 && t->barrier_enabled != 1) {
        lk_copy_text(err, errlen, "barrier_enabled must be 0 or 1");
        return LK_ERANGE;
    }
    if (t->tracking != 0 && t->tracking != 1) {
        lk_copy_text(err, errlen, "tracking must be 0 or 1");
        return LK_ERANGE;
    }
    return LK_OK;
}

int lk_controller_check_params(const lk_setup *s, const lk_tuning *t, char *err, size_t errlen)
{
    int rc;
    if (!s || !t) return LK_EARG;
    if ((rc = lk_setup_check(s, err, errlen))) return rc;
    return lk_tuning_check(t, s->N_max, err, errlen);
}

int lk_tuning_needs_redesign(const lk_tuning *a, const lk_tuning *b)
{
    int i;
    if (!a || !b) return 1;
    for (i = 0; i < 4; ++i)
        if (!(a->q[i] == b->q[i])) return 1;
    return !(a->R == b->R) || a->N != b->N || a->tracking != b->tracking;
}

/* ------------------------------------------------------------------ instance */

static int lk_design_for(const lk_setup *s, const lk_tuning *t, lk_gain_table *table, char *err,
                         size_t errlen)
{
    double grid[LK_GRID_MAX];
    int n, rc;
    rc = lk_speed_grid(s->v_min, s->v_max, s->v_step, grid, LK_GRID_MAX, &n, err, errlen);
    if (rc) return rc;
    return lk_table_design_with(table, t->tracking ? lk_design_tracking : lk_design_preview,
                                &s->vehicle, t->q, t->R, t->N, s->dt, grid, n, err, errlen);
}

int lk_controller_reset(lk_controller *c)
{
    if (!c || c->magic != LK_CONTROLLER_MAGIC) return LK_EARG;
    c->width = c->setup.fusion.lane_width;
    c->delta_prev = 0.0;
    c->x[0] = c->x[1] = c->x[2] = c->x[3] = 0.0;
    c->c_last = 0.0;
    c->lost_time = 0.0;
    c->lag = lk_latency_steps(&c->setup);
    c->n_rates = 0;
    c->rate_head = 0;
    memset(c->rates, 0, sizeof c->rates);
    c->cache_valid = 0;
    lk_robust_memory_reset(&c->robust_mem, c->setup.safeguard_mode != LK_SAFEGUARD_PAPER
                           ? lk_robust_latency_steps(&c->setup.robust, c->setup.dt) : 0);
    lk_meas_memory_reset(&c->meas_mem, lk_robust_latency_steps(&c->setup.robust, c->setup.dt),
                         c->lag, c->setup.measurement.window);   /* measurement-safeguard */
    return LK_OK;
}

static int same_doubles(const double *a, const double *b, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (memcmp(&a[i], &b[i], sizeof a[i]) != 0) return 0;
    return 1;
}

int lk_design_inputs_equal(const lk_setup *sa, const lk_tuning *ta, const lk_setup *sb,
                           const lk_tuning *tb)
{
    if (!sa || !ta || !sb || !tb) return 0;
    return memcmp(&sa->vehicle, &sb->vehicle, sizeof sa->vehicle) == 0
        && same_doubles(&sa->dt, &sb->dt, 1) && same_doubles(&sa->v_min, &sb->v_min, 1)
        && same_doubles(&sa->v_max, &sb->v_max, 1) && same_doubles(&sa->v_step, &sb->v_step, 1)
        && !lk_tuning_needs_redesign(ta, tb);
}

/* lk_controller_init, with the gain table copied from `table` when it is not NULL, else
 * designed. */
static int lk_controller_init_from(lk_controller *c, const lk_setup *s, const lk_tuning *t,
                                   const lk_gain_table *table, char *err, size_t errlen)
{
    int rc;
    c->magic = 0;
    if ((rc = lk_controller_check_params(s, t, err, errlen))) return rc;
    if (table) memcpy(&c->table, table, sizeof c->table);
    else if ((rc = lk_design_for(s, t, &c->table, err, errlen))) return rc;
    c->setup = *s;
    c->tuning = *t;
    c->magic = LK_CONTROLLER_MAGIC;
    return lk_controller_reset(c);
}

int lk_controller_init(lk_controller *c, const lk_setup *s, const lk_tuning *t, char *err,
                       size_t errlen)
{
    if (!c || !s || !t) return LK_EARG;
    return lk_controller_init_from(c, s, t, NULL, err, errlen);
}

int lk_controller_init_with_table(lk_controller *c, const lk_setup *s, const lk_tuning *t,
                                  const lk_gain_table *table, char *err, size_t errlen)
{
    if (!c || !s || !t || !table || table == &c->table) return LK_EARG;
    return lk_controller_init_from(c, s, t, table, err, errlen);
}

static int lk_finite_n(const double *a, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}

int lk_controller_validate(const lk_controller *c, char *err, size_t errlen)
{
    int rc;
    if (!c) return LK_EARG;
    if (c->magic != LK_CONTROLLER_MAGIC) {
        lk_copy_text(err, errlen, "not a controller instance (tag mismatch)");
        return LK_ESTATE;
    }
    if ((rc = lk_setup_check(&c->setup, err, errlen))) return rc;
    if ((rc = lk_tuning_check(&c->tuning, c->setup.N_max, err, errlen))) return rc;
    if (c->lag != lk_latency_steps(&c->setup) || c->n_rates < 0 || c->n_rates > c->lag
        || c->rate_head < 0 || (c->lag > 0 && c->rate_head >= c->lag)
        || (c->lag == 0 && c->rate_head != 0) || c->table.N != c->tuning.N
        || c->table.n_speeds < 2 || c->table.n_speeds > LK_GRID_MAX) {
        lk_copy_text(err, errlen, "controller instance with inconsistent sizes");
        return LK_ESTATE;
    }
    {
        const lk_robust_memory *m = &c->robust_mem;
        int n_lat = c->setup.safeguard_mode != LK_SAFEGUARD_PAPER   /* measurement-safeguard */
                    ? lk_robust_latency_steps(&c->setup.robust, c->setup.dt) : 0;
        if (m->n_lat != n_lat || m->n_hist < 0 || m->n_hist > n_lat || m->head < 0
            || (n_lat > 0 && m->head >= n_lat) || (n_lat == 0 && m->head != 0)
            || !lk_finite_n(&m->hist[0][0], 3 * LK_ROBUST_LAT_MAX)) {
            lk_copy_text(err, errlen, "controller instance with an inconsistent robust "
                                      "safeguard history");
            return LK_ESTATE;
        }
    }
    if (!lk_meas_memory_check(&c->meas_mem,                  /* measurement-safeguard */
                              lk_robust_latency_steps(&c->setup.robust, c->setup.dt), c->lag,
                              c->setup.measurement.window)) {
        lk_copy_text(err, errlen, "controller instance with an inconsistent measurement "
                                  "safeguard memory");
        return LK_ESTATE;
    }
    if (!isfinite(c->delta_prev) || !lk_finite_n(c->x, 4) || !isfinite(c->c_last)
        || !isfinite(c->lost_time) || !isfinite(c->width)
        || !lk_finite_n(&c->rates[0][0], 3 * LK_LAG_MAX)) {
        lk_copy_text(err, errlen, "controller instance with non-finite memory");
        return LK_ESTATE;
    }
    return LK_OK;
}

int lk_controller_check_table(const lk_controller *c, lk_gain_table *work, char *err,
                              size_t errlen)
{
    const lk_gain_table *t;
    int rc, k, n, ok;
    if (!c || !work || work == &c->table || c->magic != LK_CONTROLLER_MAGIC) return LK_EARG;
    if ((rc = lk_design_for(&c->setup, &c->tuning, work, err, errlen))) return rc;
    t = &c->table;
    n = work->n_speeds;
    ok = t->n_speeds == n && t->N == work->N && same_doubles(t->q, work->q, 4)
         && same_doubles(&t->R, &work->R, 1) && same_doubles(&t->dt, &work->dt, 1)
         && memcmp(&t->vehicle, &work->vehicle, sizeof t->vehicle) == 0
         && same_doubles(t->speeds, work->speeds, n) && same_doubles(t->Kc, work->Kc, n)
         && same_doubles(t->Kcd, work->Kcd, n);
    for (k = 0; ok && k < n; ++k)
        ok = same_doubles(t->Kb[k], work->Kb[k], 4)
             && same_doubles(t->Kf[k], work->Kf[k], work->N + 1);
    if (!ok) {
        lk_copy_text(err, errlen, "the gain table is not the design of the controller's "
                                  "setup and tuning (edited?)");
        return LK_ESTATE;
    }
    return LK_OK;
}

int lk_controller_retune(lk_controller *c, const lk_tuning *t, lk_gain_table *work, char *err,
                         size_t errlen)
{
    int rc;
    if (!c || !t || c->magic != LK_CONTROLLER_MAGIC) return LK_EARG;
    if ((rc = lk_tuning_check(t, c->setup.N_max, err, errlen))) return rc;
    if (lk_tuning_needs_redesign(&c->tuning, t)) {
        if (!work || work == &c->table) {
            lk_copy_text(err, errlen, "a redesign needs a scratch gain table");
            return LK_EARG;
        }
        if ((rc = lk_design_for(&c->setup, t, work, err, errlen))) return rc;
        memcpy(&c->table, work, sizeof c->table);
        c->cache_valid = 0;
    }
    c->tuning = *t;
    return LK_OK;
}

int lk_controller_get_state(const lk_controller *c, lk_state *st)
{
    int k;
    if (!c || !st || c->magic != LK_CONTROLLER_MAGIC) return LK_EARG;
    memset(st, 0, sizeof *st);
    st->magic = LK_STATE_MAGIC;
    st->tuning = c->tuning;
    st->delta_prev = c->delta_prev;
    memcpy(st->x, c->x, sizeof st->x);
    st->c_last = c->c_last;
    st->lost_time = c->lost_time;
    st->width = c->width;
    st->n_rates = c->n_rates;
    for (k = 0; k < c->n_rates; ++k)
        memcpy(st->rates[k], c->rates[(c->rate_head + k) % c->lag], sizeof st->rates[k]);
    st->n_hist = c->robust_mem.n_hist;
    for (k = 0; k < c->robust_mem.n_hist; ++k)
        memcpy(st->hist[k], c->robust_mem.hist[(c->robust_mem.head + k) % c->robust_mem.n_lat],
               sizeof st->hist[k]);
    return LK_OK;
}

int lk_controller_set_state(lk_controller *c, const lk_state *st, lk_gain_table *work,
                            char *err, size_t errlen)
{
    int rc, k;
    if (!c || !st || c->magic != LK_CONTROLLER_MAGIC) return LK_EARG;
    if (st->magic != LK_STATE_MAGIC) {
        lk_copy_text(err, errlen, "not a controller state (tag mismatch)");
        return LK_ESTATE;
    }
    if (st->n_rates < 0 || st->n_rates > c->lag) {
        char msg[160];
        snprintf(msg, sizeof msg, "the state holds %d rates, the estimator at most %d",
                 st->n_rates, c->lag);
        lk_copy_text(err, errlen, msg);
        return LK_ESTATE;
    }
    if (st->n_hist < 0 || st->n_hist > c->robust_mem.n_lat) {
        char msg[160];
        snprintf(msg, sizeof msg, "the state holds %d robust safeguard history entries, the "
                 "safeguard at most %d", st->n_hist, c->robust_mem.n_lat);
        lk_copy_text(err, errlen, msg);
        return LK_ESTATE;
    }
    if (!lk_finite_n(&st->hist[0][0], 3 * st->n_hist)) {
        lk_copy_text(err, errlen, "the state holds non-finite values");
        return LK_ESTATE;
    }
    if (!isfinite(st->delta_prev) || !lk_finite_n(st->x, 4) || !isfinite(st->c_last)
        || !isfinite(st->lost_time) || !isfinite(st->width)
        || !lk_finite_n(&st->rates[0][0], 3 * st->n_rates)) {
        lk_copy_text(err, errlen, "the state holds non-finite values");
        return LK_ESTATE;
    }
    if ((rc = lk_controller_retune(c, &st->tuning, work, err, errlen))) return rc;
    c->delta_prev = st->delta_prev;
    memcpy(c->x, st->x, sizeof c->x);
    c->c_last = st->c_last;
    c->lost_time = st->lost_time;
    c->width = st->width;
    memset(c->rates, 0, sizeof c->rates);
    for (k = 0; k < st->n_rates; ++k) memcpy(c->rates[k], st->rates[k], sizeof c->rates[k]);
    c->n_rates = st->n_rates;
    c->rate_head = 0;
    memset(c->robust_mem.hist, 0, sizeof c->robust_mem.hist);
    for (k = 0; k < st->n_hist; ++k)
        memcpy(c->robust_mem.hist[k], st->hist[k], sizeof c->robust_mem.hist[k]);
    c->robust_mem.n_hist = st->n_hist;
    c->robust_mem.head = 0;
    return LK_OK;
}

size_t lk_struct_size(int which)
{
    switch (which) {
    case 0: return sizeof(lk_setup);
    case 1: return sizeof(lk_tuning);
    case 2: return sizeof(lk_inputs);
    case 3: return sizeof(lk_outputs);
    case 4: return sizeof(lk_state);
    case 5: return sizeof(lk_controller);
    case 6: return sizeof(lk_gain_table);
    case 7: return sizeof(lk_gains);
    case 8: return sizeof(lk_robust_rows);
    default: return 0;
    }
}

/* ------------------------------------------------------------------ step */

double lk_barrier_h(const lk_tuning *t, const double x[4])
{
    if (!t || !x) return NAN;
    return 1.0 - pow(x[0] / t->e_ym, 2.0) - pow(x[2] / t->e_phim, 2.0);
}

typedef struct {
    lk_log_fn log;
    void *env;
    int count;
} lk_msgs;

/* A step's messages are formatted only when somebody listens (log set); the count is kept
 * either way (Command.messages' length). */
#define LK_LISTENING(m) ((m)->log != NULL)

static void lk_emit(lk_msgs *m, int level, const char *text)
{
    ++m->count;
    if (m->log) m->log(m->env, level, text);
}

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

static void lk_hold(const lk_controller *c, int status, lk_outputs *out)
{
    double d = c->delta_prev;
    out->delta = d;
    out->delta_star = d;
    out->delta_feedback = 0.0;
    out->delta_feedforward = 0.0;
    out->delta_bar = INFINITY;
    out->h = lk_barrier_h(&c->tuning, c->x);
    out->barrier_active = 0;
    out->saturated = 0;
    out->status = status;
    memcpy(out->x, c->x, sizeof out->x);
}

/* LaneFusion.fuse_finite: the path (ey, ephi, c, dc, sides); 0 when none. */
static int lk_fuse(lk_controller *c, const lk_marker *left, const lk_marker *right, double path[4])
{
    const lk_fusion_params *p = &c->setup.fusion;
    double q_min = p->quality_min, r_min = p->range_min, half, ey, ephi, cc, dc;
    int use_l = left && left->quality >= q_min && left->range >= r_min;
    int use_r = right && right->quality >= q_min && right->range >= r_min;
    int sides;
    if (use_l && use_r) {
        double width = left->ey - right->ey;
        if (1.0 <= width && width <= 10.0) c->width = width;
    }
    half = 0.5 * c->width;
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

int lk_controller_step(lk_controller *c, const lk_inputs *in, lk_outputs *out, lk_log_fn log,
                       void *env)
{
    return lk_controller_step_rows(c, NULL, in, out, log, env);
}

int lk_controller_step_rows(lk_controller *c, lk_robust_rows *rows, const lk_inputs *in,
                            lk_outputs *out, lk_log_fn log, void *env)
{
    lk_robust_step rws;                      /* the robust safeguard's view of the step */
    lk_meas_step mws;                        /* measurement-safeguard: its error box */
    double width_prev;                       /* measurement-safeguard */
    const lk_setup *s;
    const lk_tuning *tun;
    lk_msgs msgs;
    char msg[LK_MSG_MAX], t1[LK_NUM_MAX], t2[LK_NUM_MAX], t3[LK_NUM_MAX], mk[320];
    const lk_marker *left, *right;
    double vx, r, vy, path[4] = {0.0, 0.0, 0.0, 0.0}, c_now, e_y, e_phi, de_y, de_phi;
    double ff = 0.0, d_fb, d_ff, d_star, h, d_bar, d_sup, d_max, step_max, d_prev, d_cmd, move, d;
    const double *samples = NULL;
    int status = LK_STATUS_OK, sides, lost_long, active, k;
    if (!c || !in || !out || c->magic != LK_CONTROLLER_MAGIC) return LK_EARG;
    if (c->setup.safeguard_mode != LK_SAFEGUARD_PAPER     /* measurement-safeguard: != */
        && !lk_robust_ready(rows, &c->setup.vehicle, c->setup.dt, &c->setup.robust,
                            c->setup.v_min, c->setup.v_max))
        return LK_EARG;                      /* robust mode without its prediction rows */
    s = &c->setup;
    tun = &c->tuning;
    msgs.log = log;
    msgs.env = env;
    msgs.count = 0;
    memset(out, 0, sizeof *out);
    vx = in->vx;
    r = in->yaw_rate;
    vy = in->vy;
    if (!isfinite(vx + r + vy)) {
        if (LK_LISTENING(&msgs)) {        /* formatted only for a listener */
            snprintf(msg, sizeof msg, "rejected vehicle inputs vx=%s, yaw_rate=%s, vy=%s: holding "
                     "the last command", lk_repr(t1, sizeof t1, vx), lk_repr(t2, sizeof t2, r),
                     lk_repr(t3, sizeof t3, vy));
            lk_emit(&msgs, 1, msg);
        } else {
            ++msgs.count;
        }
        lk_hold(c, LK_STATUS_REJECTED, out);
        out->n_messages = msgs.count;
        return LK_OK;
    }
    if (vx < s->v_min) {
        if (LK_LISTENING(&msgs)) {        /* formatted only for a listener */
            snprintf(msg, sizeof msg, "vx=%s m/s below v_min=%s m/s: holding the last command",
                     lk_fmt_g(t1, sizeof t1, vx), lk_fmt_g(t2, sizeof t2, s->v_min));
            lk_emit(&msgs, 1, msg);
        } else {
            ++msgs.count;
        }
        lk_hold(c, LK_STATUS_LOW_SPEED, out);
        out->n_messages = msgs.count;
        return LK_OK;
    }
    if (vx > s->v_max) {
        if (LK_LISTENING(&msgs)) {        /* formatted only for a listener */
            snprintf(msg, sizeof msg, "vx=%s m/s above v_max=%s m/s of the gain table: using the "
                     "design at %s m/s", lk_fmt_g(t1, sizeof t1, vx), lk_fmt_g(t2, sizeof t2, s->v_max),
                     lk_fmt_g(t3, sizeof t3, s->v_max));
            lk_emit(&msgs, 1, msg);
        } else {
            ++msgs.count;
        }
        status = LK_STATUS_REJECTED;
    }
    {
        double v_table = vx <= s->v_max ? vx : s->v_max;
        if (!c->cache_valid || !(c->cache_vx == v_table)) {
            if (lk_table_at(&c->table, v_table, c->cache_Kb, c->cache_Kf, &c->cache_Kc,
                            &c->cache_Kcd, NULL, 0)) {
                c->cache_valid = 0;
                lk_hold(c, LK_STATUS_REJECTED, out);
                out->n_messages = msgs.count;
                return LK_EARG;
            }
            c->cache_vx = v_table;
            c->cache_valid = 1;
        }
    }

    left = in->has_left ? &in->left : NULL;
    right = in->has_right ? &in->right : NULL;
    if (left && !isfinite(lk_marker_sum(left))) {
        if (LK_LISTENING(&msgs)) {        /* formatted only for a listener */
            lk_marker_text(mk, sizeof mk, left);
            snprintf(msg, sizeof msg, "rejected non-finite left marker %s: side treated as lost", mk);
            lk_emit(&msgs, 1, msg);
        } else {
            ++msgs.count;
        }
        status = LK_STATUS_REJECTED;
        left = NULL;
    }
    if (right && !isfinite(lk_marker_sum(right))) {
        if (LK_LISTENING(&msgs)) {        /* formatted only for a listener */
            lk_marker_text(mk, sizeof mk, right);
            snprintf(msg, sizeof msg, "rejected non-finite right marker %s: side treated as lost",
                     mk);
            lk_emit(&msgs, 1, msg);
        } else {
            ++msgs.count;
        }
        status = LK_STATUS_REJECTED;
        right = NULL;
    }
    width_prev = c->width;                   /* measurement-safeguard */
    sides = lk_fuse(c, left, right, path);

    if (in->c_preview && in->n_preview >= 0) {
        int need = tun->N + 1;
        if (in->n_preview < need) {
            if (LK_LISTENING(&msgs)) {        /* formatted only for a listener */
                snprintf(msg, sizeof msg, "c_preview holds %d samples, N+1=%d needed: ignored",
                         in->n_preview, need);
                lk_emit(&msgs, 1, msg);
            } else {
                ++msgs.count;
            }
            status = LK_STATUS_REJECTED;
        } else {
            samples = in->c_preview;
            ff = 0.0;                                          /* Eq. (20): K_f . samples */
            for (k = 0; k < need; ++k) ff += c->cache_Kf[k] * samples[k];
            if (!isfinite(ff)) {
                lk_emit(&msgs, 1, "rejected non-finite c_preview samples: feedforward from the "
                                  "camera");
                status = LK_STATUS_REJECTED;
                samples = NULL;
                ff = 0.0;
            }
        }
    }

    /* current curvature for the kinematics and the barrier */
    if (tun->preview_source == LK_PREVIEW_SAMPLES && samples) c_now = samples[0];
    else if (sides) c_now = path[2];
    else if (samples) c_now = samples[0];
    else c_now = c->c_last;
    c->c_last = c_now;

    /* state estimate */
    if (sides) {
        e_y = -path[0];
        e_phi = -path[1];
        if (c->lag) {                           /* the markers are lag samples old */
            for (k = 0; k < c->n_rates; ++k) {
                const double *rt = c->rates[(c->rate_head + k) % c->lag];
                e_y += s->dt * (rt[0] + rt[1] * e_phi);
                e_phi += s->dt * rt[2];
            }
        }
        c->lost_time = 0.0;
        if (sides == 1) {
            if (status < LK_STATUS_ONE_SIDE) status = LK_STATUS_ONE_SIDE;
            lk_emit(&msgs, 1, "one marker side usable: reference from Eq. (4)");
        }
    } else {
        double dt = s->dt;
        if (status < LK_STATUS_LANE_LOST) status = LK_STATUS_LANE_LOST;
        e_phi = c->x[2] + dt * c->x[3];         /* dead reckoning from the last rates */
        e_y = c->x[0] + dt * c->x[1];
        c->lost_time += dt;
        if (LK_LISTENING(&msgs)) {        /* formatted only for a listener */
            snprintf(msg, sizeof msg, "no usable lane marker for %s s: dead reckoning",
                     lk_fmt_f(t1, sizeof t1, 2, c->lost_time));
            lk_emit(&msgs, 1, msg);
        } else {
            ++msgs.count;
        }
    }
    de_y = vy + vx * e_phi;
    de_phi = r - vx * c_now;
    c->x[0] = e_y;
    c->x[1] = de_y;
    c->x[2] = e_phi;
    c->x[3] = de_phi;
    if (c->lag) {
        double *slot;
        if (c->n_rates < c->lag) {
            slot = c->rates[(c->rate_head + c->n_rates) % c->lag];
            ++c->n_rates;
        } else {
            slot = c->rates[c->rate_head];
            c->rate_head = (c->rate_head + 1) % c->lag;
        }
        slot[0] = vy;
        slot[1] = vx;
        slot[2] = de_phi;
    }

    /* control law: Eq. (20) / (22), or PD (24) */
    lost_long = !sides && c->lost_time > s->lost_timeout;
    if (s->safeguard_mode == LK_SAFEGUARD_ROBUST)          /* RobustSafeguard.observe */
        lk_robust_observe(&c->robust_mem, &s->robust, rows->H, s->dt, s->fusion.d_s, c->x, vx,
                          samples, samples ? tun->N + 1 : 0, sides ? &path[2] : NULL,
                          c->lost_time, (double)c->lag * s->dt, c_now, &rws);
    /* >>> measurement-safeguard: MeasurementSafeguard.observe (lk_measurement.c) */
    if (s->safeguard_mode == LK_SAFEGUARD_MEASUREMENT) {
        lk_meas_marker ml, mr;
        if (left) { ml.ephi = left->ephi; ml.quality = left->quality; ml.range = left->range; }
        if (right) { mr.ephi = right->ephi; mr.quality = right->quality; mr.range = right->range; }
        lk_meas_observe(&c->meas_mem, &c->robust_mem, &s->measurement, &s->robust, rows->H,
                        s->dt, s->fusion.d_s, s->fusion.quality_min, s->fusion.range_min,
                        left ? &ml : NULL, right ? &mr : NULL, c->width, width_prev,
                        sides ? path : NULL, c->x, vx, samples, samples ? tun->N + 1 : 0,
                        c->lost_time, c_now, &rws, &mws);
    }
    /* <<< measurement-safeguard */
    {
        const double *Kb = c->cache_Kb, *x = c->x;
        d_fb = lost_long ? 0.0 : -(Kb[0] * x[0] + Kb[1] * x[1] + Kb[2] * x[2] + Kb[3] * x[3]);
    }
    d_ff = 0.0;
    if (tun->preview_enabled) {
        if (samples && (tun->preview_source == LK_PREVIEW_SAMPLES || !sides)) d_ff = ff;
        else if (sides) d_ff = c->cache_Kc * path[2] + c->cache_Kcd * path[3];
    }
    if (lost_long)
        lk_emit(&msgs, 1, "lane lost beyond lost_timeout: feedback off, feedforward only; hand "
                          "over");
    d_star = d_fb + d_ff;

    /* safeguard, Eq. (33)-(35) */
    /* >>> measurement-safeguard: (M0)-(M5), supervising after lost_timeout too (M4) */
    if (tun->barrier_enabled && s->safeguard_mode == LK_SAFEGUARD_MEASUREMENT) {
        lk_meas_result mr;
        if (lk_meas_supervise(rows, &rws, &mws, d_star, vx, c->delta_prev, s->delta_max,
                              s->delta_rate_max, tun->e_ym, tun->e_phim, tun->gamma,
                              tun->epsilon, &mr)) {
            lk_emit(&msgs, 2, "robust safeguard: the prediction rows failed");
            lk_hold(c, LK_STATUS_REJECTED, out);
            out->n_messages = msgs.count;
            return LK_ERANGE;
        }
        if (lk_meas_message(&mr, &mws, msg, sizeof msg)) lk_emit(&msgs, 1, msg);
        h = mr.h;
        active = mr.active;
        d_sup = mr.delta;
        d_bar = active ? mr.delta : INFINITY;
    } else /* <<< measurement-safeguard */
    if (tun->barrier_enabled && !lost_long && s->safeguard_mode == LK_SAFEGUARD_ROBUST) {
        lk_robust_result rr;                 /* (R1)-(R6), lk_robust.c */
        if (lk_robust_supervise(rows, &rws, d_star, vx, c->delta_prev, s->delta_max,
                                s->delta_rate_max, tun->e_ym, tun->e_phim, tun->gamma,
                                tun->epsilon, &rr)) {
            lk_emit(&msgs, 2, "robust safeguard: the prediction rows failed");
            lk_hold(c, LK_STATUS_REJECTED, out);
            out->n_messages = msgs.count;
            return LK_ERANGE;
        }
        if (!rr.feasible) {
            char t4[LK_NUM_MAX];
            snprintf(msg, sizeof msg, "robust safeguard: no admissible command keeps the "
                     "barrier condition (h=%s); least-violating command %s rad (violation "
                     "%.3g)", lk_fmt_f(t1, sizeof t1, 4, rr.h),
                     lk_fmt_f(t4, sizeof t4, 5, rr.delta), rr.violation);
            lk_emit(&msgs, 1, msg);
        }
        h = rr.h;
        active = rr.active;
        d_sup = rr.delta;
        d_bar = active ? rr.delta : INFINITY;
    } else if (tun->barrier_enabled && !lost_long) {
        const lk_vehicle_params *veh = &s->vehicle;
        const double *x = c->x;
        double sg[3], m = veh->m, Iz = veh->Iz, dt = s->dt;
        double a1, a2, a3, c1, c2, c3, b1, b3, d1, d3, ay, ap, a1x, a3x, xwex, qdot, phi_hat, b;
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
                   - (ay * x[0] * a1x + ap * x[2] * a3x) - (ay * x[0] * d1 + ap * x[2] * d3) * c_now
                   - qdot);                                      /* Eq. (33) */
        b = ay * x[0] * b1 + ap * x[2] * b3;
        if (b == 0.0) {
            d_sup = d_star; d_bar = INFINITY; active = 0;
        } else {
            d_bar = phi_hat / b;                                 /* Eq. (34) */
            if (b > 0.0) d_sup = d_bar < d_star ? d_bar : d_star;  /* Eq. (35) */
            else d_sup = d_bar > d_star ? d_bar : d_star;
            active = d_sup != d_star;
        }
    } else {
        h = lk_barrier_h(tun, c->x);
        d_bar = INFINITY;
        active = 0;
        d_sup = d_star;
    }
    if (active) {                         /* either safeguard: the same message */
        char t4[LK_NUM_MAX];
        if (LK_LISTENING(&msgs)) {        /* formatted only for a listener */
            snprintf(msg, sizeof msg, "barrier intervened: h=%s, delta*=%s -> %s rad",
                     lk_fmt_f(t1, sizeof t1, 4, h), lk_fmt_f(t2, sizeof t2, 5, d_star),
                     lk_fmt_f(t4, sizeof t4, 5, d_sup));
            lk_emit(&msgs, 0, msg);
        } else {
            ++msgs.count;
        }
    }

    /* limits */
    d_max = s->delta_max;
    step_max = s->delta_rate_max * s->dt;
    d_prev = c->delta_prev;
    d_cmd = d_sup > d_max ? d_max : (d_sup < -d_max ? -d_max : d_sup);
    move = d_cmd - d_prev;
    if (move > step_max) d = d_prev + step_max;
    else if (move < -step_max) d = d_prev - step_max;
    else d = d_cmd;                       /* within the rate limit: the command itself */
    if (!isfinite(d)) {
        /* C only: absurd finite inputs (|value| ~ 1e308) can overflow the law or the barrier
         * to inf - inf; the library raises OverflowError there. Never command a NaN/inf. */
        lk_emit(&msgs, 1, "non-finite command from out-of-range inputs: holding the last "
                          "command");
        status = LK_STATUS_REJECTED;
        d = d_prev;
    }
    out->saturated = d != d_sup;
    if (out->saturated) {
        if (LK_LISTENING(&msgs)) {        /* formatted only for a listener */
            snprintf(msg, sizeof msg, "steering limited: requested %s rad, commanded %s rad",
                     lk_fmt_f(t1, sizeof t1, 5, d_sup), lk_fmt_f(t2, sizeof t2, 5, d));
            lk_emit(&msgs, 0, msg);
        } else {
            ++msgs.count;
        }
    }
    c->delta_prev = d;
    out->delta = d;
    out->delta_star = d_star;
    out->delta_feedback = d_fb;
    out->delta_feedforward = d_ff;
    out->delta_bar = d_bar;
    out->h = h;
    out->barrier_active = active;
    out->status = status;
    memcpy(out->x, c->x, sizeof out->x);
    out->n_messages = msgs.count;
    return LK_OK;
}
