/*
 * Glue of the native controller FMU: the framework's model hooks (fmu_src/framework/model.h)
 * on the controller core (lk_controller.h), as lanekeep.fmi.controller_slave.ControllerSlave binds
 * the library's LaneKeepingController:
 *
 * - fmi2ExitInitializationMode: Setup and Tuning from the variables, lk_controller_init (the
 *   checks and the gain-table design); the initial outputs of build_model;
 * - tunables written in step mode: lk_controller_retune before the next sample; a refused
 *   tuning keeps the last valid one, puts its values back and warns (as apply_tuning);
 * - each model step: the inputs as an lk_inputs (both markers, the 101 preview samples), one
 *   lk_controller_step, the outputs published (delta_bar reported within +-10 rad); a change
 *   of status or a newly active barrier is logged as "t = ... s: status k (text): messages";
 * - an FMU state is the whole lk_controller: checked with lk_controller_validate and against
 *   the fixed parameters of the restored values;
 * - safeguard_mode 1 (robust, lk_robust.h): the prediction rows are computed at
 *   initialisation into the instance's scratch (derived from fixed parameters, not part of an
 *   FMU state; recomputed before the next step if a restored state finds them missing).
 */
#include "model.h"

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#define BOUND_REPORT 10.0

static const char *status_text(int s)
{
    switch (s) {
    case LK_STATUS_OK: return "ok";
    case LK_STATUS_ONE_SIDE: return "one lane side";
    case LK_STATUS_LANE_LOST: return "lane lost";
    case LK_STATUS_LOW_SPEED: return "below v_min";
    default: return "input rejected";
    }
}

static void setup_from(const FwValues *v, lk_setup *s)
{
    lk_setup_defaults(s);
    s->vehicle.m = v->r[FW_R_m];
    s->vehicle.Iz = v->r[FW_R_Iz];
    s->vehicle.lf = v->r[FW_R_lf];
    s->vehicle.lr = v->r[FW_R_lr];
    s->vehicle.Caf = v->r[FW_R_Caf];
    s->vehicle.Car = v->r[FW_R_Car];
    s->vehicle.steering_ratio = v->r[FW_R_steering_ratio];
    s->dt = v->r[FW_R_dt];
    s->fusion.d_s = v->r[FW_R_d_s];
    s->fusion.d_o = v->r[FW_R_d_o];
    s->fusion.lane_width = v->r[FW_R_lane_width];
    s->delta_max = v->r[FW_R_delta_max];
    s->delta_rate_max = v->r[FW_R_delta_rate_max];
    s->v_min = v->r[FW_R_v_min];
    s->v_max = v->r[FW_R_v_max];
    s->N_max = v->i[FW_I_N_max];
    s->lost_timeout = v->r[FW_R_lost_timeout];
    s->sensor_latency = v->r[FW_R_sensor_latency];
    s->safeguard_mode = v->i[FW_I_safeguard_mode];
    s->robust.latency = v->r[FW_R_robust_latency];
    s->robust.horizon = v->r[FW_R_robust_horizon];
    s->robust.lateral_force = v->r[FW_R_robust_lateral_force];
    s->robust.stiffness[0] = v->r[FW_R_robust_stiffness_min];
    s->robust.stiffness[1] = v->r[FW_R_robust_stiffness_max];
    s->robust.mass[0] = v->r[FW_R_robust_mass_min];
    s->robust.mass[1] = v->r[FW_R_robust_mass_max];
    s->robust.heading_error = v->r[FW_R_robust_heading_error];
    /* >>> measurement-safeguard (hand-written until the table generates it) */
    s->measurement.noise_ey = v->r[FW_R_measurement_noise_ey];
    s->measurement.noise_ephi = v->r[FW_R_measurement_noise_ephi];
    s->measurement.sigmas = v->r[FW_R_measurement_sigmas];
    s->measurement.range_ref = v->r[FW_R_measurement_range_ref];
    s->measurement.process_ey = v->r[FW_R_measurement_process_ey];
    s->measurement.process_ephi = v->r[FW_R_measurement_process_ephi];
    s->measurement.window = v->i[FW_I_measurement_window];
    s->measurement.latency_tol = v->r[FW_R_measurement_latency_tol];
    /* <<< measurement-safeguard */
}

/* The robust safeguard's rows for the controller's setup, computed if missing. */
static int robust_rows(FwInstance *inst, char *why, size_t n)
{
    const lk_setup *s = &inst->state.ctrl.setup;
    if (s->safeguard_mode == LK_SAFEGUARD_PAPER           /* measurement-safeguard: == PAPER */
        || lk_robust_ready(&inst->scratch.robust, &s->vehicle, s->dt, &s->robust, s->v_min,
                           s->v_max))
        return 0;
    return lk_robust_prepare(&inst->scratch.robust, &s->vehicle, s->dt, &s->robust, s->v_min,
                             s->v_max, why, n);
}

static void tuning_from(const FwValues *v, lk_tuning *t)
{
    lk_tuning_defaults(t);
    t->q[0] = v->r[FW_R_q_ey];
    t->q[1] = v->r[FW_R_q_dey];
    t->q[2] = v->r[FW_R_q_ephi];
    t->q[3] = v->r[FW_R_q_dephi];
    t->R = v->r[FW_R_R];
    t->N = v->i[FW_I_N];
    t->e_ym = v->r[FW_R_e_ym];
    t->e_phim = v->r[FW_R_e_phim];
    t->gamma = v->r[FW_R_gamma];
    t->epsilon = v->r[FW_R_epsilon];
    t->preview_enabled = v->b[FW_B_preview_enabled] ? 1 : 0;
    t->barrier_enabled = v->b[FW_B_barrier_enabled] ? 1 : 0;
    t->preview_source = v->i[FW_I_preview_source];
    t->tracking = v->b[FW_B_tracking] ? 1 : 0;
}

static void tuning_to(FwValues *v, const lk_tuning *t)
{
    v->r[FW_R_q_ey] = t->q[0];
    v->r[FW_R_q_dey] = t->q[1];
    v->r[FW_R_q_ephi] = t->q[2];
    v->r[FW_R_q_dephi] = t->q[3];
    v->r[FW_R_R] = t->R;
    v->i[FW_I_N] = t->N;
    v->r[FW_R_e_ym] = t->e_ym;
    v->r[FW_R_e_phim] = t->e_phim;
    v->r[FW_R_gamma] = t->gamma;
    v->r[FW_R_epsilon] = t->epsilon;
    v->b[FW_B_preview_enabled] = t->preview_enabled ? fmi2True : fmi2False;
    v->b[FW_B_barrier_enabled] = t->barrier_enabled ? fmi2True : fmi2False;
    v->i[FW_I_preview_source] = t->preview_source;
    v->b[FW_B_tracking] = t->tracking ? fmi2True : fmi2False;
}

double model_dt(const FwInstance *inst)
{
    return inst->v.r[FW_R_dt];
}

void model_reset(FwInstance *inst)
{
    memset(&inst->state, 0, sizeof inst->state);   /* no controller until initialisation */
}

fmi2Status model_setup(FwInstance *inst, char *why, size_t n)
{
    lk_setup s;
    lk_tuning t;
    FwValues *v = &inst->v;
    ModelScratch *sc = &inst->scratch;
    setup_from(v, &s);
    tuning_from(v, &t);
    if (sc->designed_valid
        && lk_design_inputs_equal(&s, &t, &sc->designed_setup, &sc->designed_tuning)) {
        if (lk_controller_init_with_table(&inst->state.ctrl, &s, &t, &sc->designed, why, n))
            return fmi2Error;
        fw_log(inst, FW_LOG_INFO, "gain table of the last initialisation reused (the same "
                                  "vehicle, dt, speed grid, Q, R, N and design)");
    } else {
        sc->designed_valid = 0;
        if (lk_controller_init(&inst->state.ctrl, &s, &t, why, n) != 0)
            return fmi2Error;
        memcpy(&sc->designed, &inst->state.ctrl.table, sizeof sc->designed);
        sc->designed_setup = s;
        sc->designed_tuning = t;
        sc->designed_valid = 1;
    }
    if (robust_rows(inst, why, n) != 0) {
        inst->state.ctrl.magic = 0;          /* no controller without its safeguard */
        return fmi2Error;
    }
    v->r[FW_R_delta] = v->r[FW_R_steering_wheel_angle] = v->r[FW_R_delta_star] = 0.0;
    v->r[FW_R_delta_feedback] = v->r[FW_R_delta_feedforward] = 0.0;
    v->r[FW_R_e_y] = v->r[FW_R_de_y] = v->r[FW_R_e_phi] = v->r[FW_R_de_phi] = 0.0;
    v->r[FW_R_delta_bar] = BOUND_REPORT;
    v->r[FW_R_h] = 1.0;
    v->i[FW_I_status] = LK_STATUS_OK;
    v->b[FW_B_barrier_active] = v->b[FW_B_saturated] = fmi2False;
    inst->state.last_status = LK_STATUS_OK;
    inst->state.last_active = 0;
    return fmi2OK;
}

fmi2Status model_tunables_changed(FwInstance *inst, char *why, size_t n)
{
    lk_tuning t;
    char err[FW_MSG_MAX], q[4][32];
    tuning_from(&inst->v, &t);
    if (lk_controller_retune(&inst->state.ctrl, &t, &inst->scratch.work, err, sizeof err)) {
        tuning_to(&inst->v, &inst->state.ctrl.tuning);
#ifdef FW_I_last_set_refused
        inst->v.i[FW_I_last_set_refused] = 1;
#endif
        snprintf(why, n, "new tuning refused (%s); running on the last valid tuning", err);
        return fmi2Warning;
    }
    {
        char msg[FW_MSG_MAX], r[48];
        snprintf(msg, sizeof msg, "gains redesigned: Q = diag(%s, %s, %s, %s), R = %s, N = %d, "
                 "preview %s, barrier %s", lk_repr(q[0], sizeof q[0], t.q[0]),
                 lk_repr(q[1], sizeof q[1], t.q[1]), lk_repr(q[2], sizeof q[2], t.q[2]),
                 lk_repr(q[3], sizeof q[3], t.q[3]), lk_fmt_g(r, sizeof r, t.R), t.N,
                 t.preview_enabled ? "on" : "off", t.barrier_enabled ? "on" : "off");
        fw_log(inst, FW_LOG_INFO, msg);
    }
    return fmi2OK;
}

typedef struct {
    char text[2048];
    size_t len;
} Messages;

static void collect(void *env, int level, const char *msg)
{
    Messages *m = (Messages *)env;
    size_t k = strlen(msg);
    (void)level;
    if (m->len > 0 && m->len + 2 < sizeof m->text) {
        memcpy(m->text + m->len, "; ", 2);
        m->len += 2;
    }
    if (m->len + k >= sizeof m->text)
        k = sizeof m->text - 1 - m->len;
    memcpy(m->text + m->len, msg, k);
    m->len += k;
    m->text[m->len] = '\0';
}

/* A step's memory: what lk_controller_step changes (lk_controller from delta_prev to the
 * gain table, of the rate ring only the lag entries in use, and the robust safeguard's
 * history). */
typedef struct {
    unsigned char head[offsetof(lk_controller, rates) - offsetof(lk_controller, delta_prev)];
    double rates[LK_LAG_MAX][3];
    unsigned char cache[offsetof(lk_controller, table) - offsetof(lk_controller, cache_valid)];
    lk_robust_memory robust_mem;
    lk_meas_memory meas_mem;                  /* measurement-safeguard */
} StepMemory;

static size_t rates_in_use(const lk_controller *c)
{
    int lag = c->lag < 0 ? 0 : c->lag > LK_LAG_MAX ? LK_LAG_MAX : c->lag;
    return (size_t)lag * sizeof c->rates[0];
}

static void memory_save(const lk_controller *c, StepMemory *m)
{
    memcpy(m->head, &c->delta_prev, sizeof m->head);
    memcpy(m->rates, c->rates, rates_in_use(c));
    memcpy(m->cache, &c->cache_valid, sizeof m->cache);
    m->robust_mem = c->robust_mem;
    m->meas_mem = c->meas_mem;                /* measurement-safeguard */
}

static void memory_restore(lk_controller *c, const StepMemory *m)
{
    memcpy(&c->delta_prev, m->head, sizeof m->head);
    memcpy(c->rates, m->rates, rates_in_use(c));
    memcpy(&c->cache_valid, m->cache, sizeof m->cache);
    c->robust_mem = m->robust_mem;
    c->meas_mem = m->meas_mem;                /* measurement-safeguard */
}

/* The step runs without its messages' text (the core formats nothing then: in degraded
 * modes or behind an active barrier that was most of a step's time), and again from the
 * same memory with them when they are to be logged (a change of status, the barrier
 * switching on, a failure): the same inputs and memory give the same numbers. */
fmi2Status model_step(FwInstance *inst, char *why, size_t n)
{
    FwValues *v = &inst->v;
    lk_controller *c = &inst->state.ctrl;
    lk_inputs in;
    lk_outputs out;
    Messages msgs;
    StepMemory saved;
    int rc;
    msgs.len = 0;
    msgs.text[0] = '\0';
    in.has_left = in.has_right = 1;
    in.left.ey = v->r[FW_R_left_ey];
    in.left.ephi = v->r[FW_R_left_ephi];
    in.left.c = v->r[FW_R_left_c];
    in.left.dc = v->r[FW_R_left_dc];
    in.left.quality = v->r[FW_R_left_quality];
    in.left.range = v->r[FW_R_left_range];
    in.right.ey = v->r[FW_R_right_ey];
    in.right.ephi = v->r[FW_R_right_ephi];
    in.right.c = v->r[FW_R_right_c];
    in.right.dc = v->r[FW_R_right_dc];
    in.right.quality = v->r[FW_R_right_quality];
    in.right.range = v->r[FW_R_right_range];
    in.c_preview = &v->r[FW_R_c_preview];
    in.n_preview = FW_LEN_c_preview;
    in.vx = v->r[FW_R_vx];
    in.yaw_rate = v->r[FW_R_yaw_rate];
    in.vy = v->r[FW_R_vy];
    if (robust_rows(inst, why, n) != 0)
        return fmi2Error;
    memory_save(c, &saved);
    rc = lk_controller_step_rows(c, &inst->scratch.robust, &in, &out, NULL, NULL);
    if (rc != 0 || out.status != inst->state.last_status
        || (out.barrier_active && !inst->state.last_active)) {
        memory_restore(c, &saved);
        rc = lk_controller_step_rows(c, &inst->scratch.robust, &in, &out, collect, &msgs);
    }
    if (rc != 0) {
        snprintf(why, n, "controller step failed (code %d)%s%s", rc, msgs.len ? ": " : "",
                 msgs.text);
        return fmi2Error;
    }
    v->r[FW_R_delta] = out.delta;
    v->r[FW_R_steering_wheel_angle] = c->setup.vehicle.steering_ratio * out.delta;
    v->r[FW_R_delta_star] = out.delta_star;
    v->r[FW_R_delta_feedback] = out.delta_feedback;
    v->r[FW_R_delta_feedforward] = out.delta_feedforward;
    v->r[FW_R_delta_bar] = out.delta_bar > BOUND_REPORT ? BOUND_REPORT
                         : out.delta_bar < -BOUND_REPORT ? -BOUND_REPORT : out.delta_bar;
    v->r[FW_R_h] = out.h;
    v->b[FW_B_barrier_active] = out.barrier_active ? fmi2True : fmi2False;
    v->b[FW_B_saturated] = out.saturated ? fmi2True : fmi2False;
    v->i[FW_I_status] = out.status;
    v->r[FW_R_e_y] = out.x[0];
    v->r[FW_R_de_y] = out.x[1];
    v->r[FW_R_e_phi] = out.x[2];
    v->r[FW_R_de_phi] = out.x[3];
    if (out.status != inst->state.last_status
        || (out.barrier_active && !inst->state.last_active)) {
        char msg[FW_MSG_MAX + 2048];
        snprintf(msg, sizeof msg, "t = %.3f s: status %d (%s): %s",
                 fw_time(inst) + inst->clock.dt, out.status, status_text(out.status),
                 msgs.len ? msgs.text : "normal operation");
        fw_log(inst, out.status == LK_STATUS_OK ? FW_LOG_INFO : FW_LOG_WARNING, msg);
    }
    inst->state.last_status = out.status;
    inst->state.last_active = out.barrier_active ? 1 : 0;
    return fmi2OK;
}

int model_check_write(const FwInstance *inst, fmi2ValueReference vr, const void *value,
                      char *why, size_t n)
{
    (void)inst;
    (void)vr;
    (void)value;
    (void)why;
    (void)n;
    return 0;                           /* the table's ranges are the controller's */
}

static int same_setup(const lk_setup *a, const lk_setup *b)
{
    return a->vehicle.m == b->vehicle.m && a->vehicle.Iz == b->vehicle.Iz
        && a->vehicle.lf == b->vehicle.lf && a->vehicle.lr == b->vehicle.lr
        && a->vehicle.Caf == b->vehicle.Caf && a->vehicle.Car == b->vehicle.Car
        && a->vehicle.steering_ratio == b->vehicle.steering_ratio && a->dt == b->dt
        && a->fusion.d_s == b->fusion.d_s && a->fusion.d_o == b->fusion.d_o
        && a->fusion.lane_width == b->fusion.lane_width && a->delta_max == b->delta_max
        && a->delta_rate_max == b->delta_rate_max && a->v_min == b->v_min
        && a->v_max == b->v_max && a->N_max == b->N_max && a->lost_timeout == b->lost_timeout
        && a->sensor_latency == b->sensor_latency && a->safeguard_mode == b->safeguard_mode
        && a->robust.latency == b->robust.latency && a->robust.horizon == b->robust.horizon
        && a->robust.lateral_force == b->robust.lateral_force
        && a->robust.stiffness[0] == b->robust.stiffness[0]
        && a->robust.stiffness[1] == b->robust.stiffness[1]
        && a->robust.mass[0] == b->robust.mass[0] && a->robust.mass[1] == b->robust.mass[1]
        && a->robust.heading_error == b->robust.heading_error
        /* >>> measurement-safeguard */
        && a->measurement.noise_ey == b->measurement.noise_ey
        && a->measurement.noise_ephi == b->measurement.noise_ephi
        && a->measurement.sigmas == b->measurement.sigmas
        && a->measurement.range_ref == b->measurement.range_ref
        && a->measurement.process_ey == b->measurement.process_ey
        && a->measurement.process_ephi == b->measurement.process_ephi
        && a->measurement.window == b->measurement.window
        && a->measurement.latency_tol == b->measurement.latency_tol;
        /* <<< measurement-safeguard */
}

int model_check_state(FwInstance *inst, const FwClock *clock, const FwValues *values,
                      const ModelState *state, char *why, size_t n)
{
    lk_setup s;
    if (clock->mode == FW_MODE_INSTANTIATED || clock->mode == FW_MODE_INIT) {
        if (state->ctrl.magic != 0) {
            snprintf(why, n, "a controller before initialisation");
            return 1;
        }
        return 0;
    }
    if (clock->mode == FW_MODE_ERROR && state->ctrl.magic != LK_CONTROLLER_MAGIC)
        return 0;                        /* initialisation failed: nothing to continue */
    if (lk_controller_validate(&state->ctrl, why, n) != 0)
        return 1;
    setup_from(values, &s);
    if (!same_setup(&s, &state->ctrl.setup)) {
        snprintf(why, n, "the controller's setup differs from the state's fixed parameters");
        return 1;
    }
    if (lk_tuning_check(&state->ctrl.tuning, state->ctrl.setup.N_max, why, n) != 0)
        return 1;
    if (lk_controller_check_table(&state->ctrl, &inst->scratch.work, why, n) != 0)
        return 1;
    if (state->last_status < LK_STATUS_OK || state->last_status > LK_STATUS_REJECTED
        || (state->last_active != 0 && state->last_active != 1)) {
        snprintf(why, n, "last status %d / barrier flag %d out of range", state->last_status,
                 state->last_active);
        return 1;
    }
    return 0;
}
