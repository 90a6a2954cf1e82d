/*
 * lk_controller.c - see lk_controller.h. The step follows
 * LaneKeepingController.step line by line, in its order of floating-point operations.
 */
#include "lk_controller.h"
#include "lk_tracking.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* room for any double in %.5f (309 integer digits at most) */
#define LK_NUM_MAX 330

/* ------------------------------------------------------------------ defaults, checks */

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
    double grid[LK_GRID_MAX];
    int rc, n, lag;
    if (!s) return LK_EARG;
    /* the fields' ranges (generated, lk_params.c: the nested dataclasses are built first,
       then Setup's own) */
    if ((rc = lk_vehicle_check(&s->vehicle, err, errlen))) return rc;
    if ((rc = lk_fusion_ranges(&s->fusion, err, errlen))) return rc;
    if ((rc = lk_robust_bounds_check(&s->robust, err, errlen))) return rc;
    if ((rc = lk_meas_bounds_check(&s->measurement, err, errlen))) return rc;
    if ((rc = lk_setup_ranges(s, err, errlen))) return rc;
    /* between fields, as Setup.__post_init__ */
    if ((rc = lk_check_range("v_max", s->v_max, 1, s->v_min, 1, LK_SETUP_V_MAX_HIGH, 1, 0, err,
                             errlen)))
        return rc;
    if ((rc = lk_check_range("v_step", s->v_step, 1, LK_SETUP_V_STEP_LOW, 1, s->v_max - s->v_min,
                             0, 0, err, errlen)))
        return rc;
    if (s->safeguard_mode != LK_SAFEGUARD_PAPER && s->safeguard_mode != LK_SAFEGUARD_ROBUST
        && s->safeguard_mode != LK_SAFEGUARD_MEASUREMENT) {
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
    if (s->safeguard_mode != LK_SAFEGUARD_PAPER            /* robust, measurement: the rows */
        && (rc = lk_robust_size_check(&s->vehicle, s->dt, &s->robust, s->v_min, s->v_max, err,
                                      errlen)))
        return rc;
    if (s->safeguard_mode == LK_SAFEGUARD_MEASUREMENT
        && (rc = lk_meas_size_check(&s->measurement, lag,
                                    lk_robust_latency_steps(&s->robust, s->dt), err, errlen)))
        return rc;
    return LK_OK;
}

int lk_tuning_check(const lk_tuning *t, int N_max, char *err, size_t errlen)
{
    int rc;
    if (!t) return LK_EARG;
    /* the fields' ranges (generated, lk_params.c), then N against N_max: Tuning.validate */
    if ((rc = lk_tuning_ranges(t, err, errlen))) return rc;
    if ((rc = lk_check_int("N", t->N, 0, 1, N_max, err, errlen))) return rc;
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
    c->mem.step.width = c->setup.fusion.lane_width;
    c->mem.step.delta_prev = 0.0;
    c->mem.step.x[0] = c->mem.step.x[1] = c->mem.step.x[2] = c->mem.step.x[3] = 0.0;
    c->mem.step.c_last = 0.0;
    c->mem.step.lost_time = 0.0;
    c->lag = lk_latency_steps(&c->setup);
    c->mem.step.n_rates = 0;
    c->mem.step.rate_head = 0;
    memset(c->rates, 0, sizeof c->rates);
    c->mem.gains.valid = 0;
    lk_robust_memory_reset(&c->mem.sg.robust, c->setup.safeguard_mode != LK_SAFEGUARD_PAPER
                           ? lk_robust_latency_steps(&c->setup.robust, c->setup.dt) : 0);
    lk_meas_memory_reset(&c->mem.sg.meas, lk_robust_latency_steps(&c->setup.robust, c->setup.dt),
                         c->lag, c->setup.measurement.window);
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
    if (c->lag != lk_latency_steps(&c->setup) || c->mem.step.n_rates < 0
        || c->mem.step.n_rates > c->lag
        || c->mem.step.rate_head < 0 || (c->lag > 0 && c->mem.step.rate_head >= c->lag)
        || (c->lag == 0 && c->mem.step.rate_head != 0) || c->table.N != c->tuning.N
        || c->table.n_speeds < 2 || c->table.n_speeds > LK_GRID_MAX) {
        lk_copy_text(err, errlen, "controller instance with inconsistent sizes");
        return LK_ESTATE;
    }
    {
        const lk_robust_memory *m = &c->mem.sg.robust;
        int n_lat = c->setup.safeguard_mode != LK_SAFEGUARD_PAPER
                    ? lk_robust_latency_steps(&c->setup.robust, c->setup.dt) : 0;
        if (m->n_lat != n_lat || m->n_hist < 0 || m->n_hist > n_lat || m->head < 0
            || (n_lat > 0 && m->head >= n_lat) || (n_lat == 0 && m->head != 0)
            || !lk_finite_n(&m->hist[0][0], 3 * LK_ROBUST_LAT_MAX)) {
            lk_copy_text(err, errlen, "controller instance with an inconsistent robust "
                                      "safeguard history");
            return LK_ESTATE;
        }
    }
    if (!lk_meas_memory_check(&c->mem.sg.meas,
                              lk_robust_latency_steps(&c->setup.robust, c->setup.dt), c->lag,
                              c->setup.measurement.window)) {
        lk_copy_text(err, errlen, "controller instance with an inconsistent measurement "
                                  "safeguard memory");
        return LK_ESTATE;
    }
    if (!isfinite(c->mem.step.delta_prev) || !lk_finite_n(c->mem.step.x, 4)
        || !isfinite(c->mem.step.c_last)
        || !isfinite(c->mem.step.lost_time) || !isfinite(c->mem.step.width)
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
        c->mem.gains.valid = 0;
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
    st->delta_prev = c->mem.step.delta_prev;
    memcpy(st->x, c->mem.step.x, sizeof st->x);
    st->c_last = c->mem.step.c_last;
    st->lost_time = c->mem.step.lost_time;
    st->width = c->mem.step.width;
    st->n_rates = c->mem.step.n_rates;
    for (k = 0; k < c->mem.step.n_rates; ++k)
        memcpy(st->rates[k], c->rates[(c->mem.step.rate_head + k) % c->lag], sizeof st->rates[k]);
    st->n_hist = c->mem.sg.robust.n_hist;
    for (k = 0; k < c->mem.sg.robust.n_hist; ++k)
        memcpy(st->hist[k],
               c->mem.sg.robust.hist[(c->mem.sg.robust.head + k) % c->mem.sg.robust.n_lat],
               sizeof st->hist[k]);
    st->meas = c->mem.sg.meas;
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
    if (st->n_hist < 0 || st->n_hist > c->mem.sg.robust.n_lat) {
        char msg[160];
        snprintf(msg, sizeof msg, "the state holds %d robust safeguard history entries, the "
                 "safeguard at most %d", st->n_hist, c->mem.sg.robust.n_lat);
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
    if (!lk_meas_memory_check(&st->meas, lk_robust_latency_steps(&c->setup.robust, c->setup.dt),
                              c->lag, c->setup.measurement.window)) {
        lk_copy_text(err, errlen, "the state holds an inconsistent measurement safeguard "
                                  "memory");
        return LK_ESTATE;
    }
    if ((rc = lk_controller_retune(c, &st->tuning, work, err, errlen))) return rc;
    c->mem.sg.meas = st->meas;
    c->mem.step.delta_prev = st->delta_prev;
    memcpy(c->mem.step.x, st->x, sizeof c->mem.step.x);
    c->mem.step.c_last = st->c_last;
    c->mem.step.lost_time = st->lost_time;
    c->mem.step.width = st->width;
    memset(c->rates, 0, sizeof c->rates);
    for (k = 0; k < st->n_rates; ++k) memcpy(c->rates[k], st->rates[k], sizeof c->rates[k]);
    c->mem.step.n_rates = st->n_rates;
    c->mem.step.rate_head = 0;
    memset(c->mem.sg.robust.hist, 0, sizeof c->mem.sg.robust.hist);
    for (k = 0; k < st->n_hist; ++k)
        memcpy(c->mem.sg.robust.hist[k], st->hist[k], sizeof c->mem.sg.robust.hist[k]);
    c->mem.sg.robust.n_hist = st->n_hist;
    c->mem.sg.robust.head = 0;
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
