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
#include "fw_params.h"    /* generated: fw_setup_from, fw_tuning_from, fw_tuning_to, ... */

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

/* The robust safeguard's rows for the controller's setup, computed if missing. */
static int robust_rows(FwInstance *inst, char *why, size_t n)
{
    const lk_setup *s = &inst->state.ctrl.setup;
    if (s->safeguard_mode == LK_SAFEGUARD_PAPER      /* robust, measurement: need the rows */
        || lk_robust_ready(&inst->scratch.robust, &s->vehicle, s->dt, &s->robust, s->v_min,
                           s->v_max))
        return 0;
    return lk_robust_prepare(&inst->scratch.robust, &s->vehicle, s->dt, &s->robust, s->v_min,
                             s->v_max, why, n);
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
    fw_setup_from(v, &s);
    fw_tuning_from(v, &t);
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
    fw_tuning_from(&inst->v, &t);
    if (lk_controller_retune(&inst->state.ctrl, &t, &inst->scratch.work, err, sizeof err)) {
        fw_tuning_to(&inst->v, &inst->state.ctrl.tuning);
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
    lk_step_memory saved;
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
    lk_step_save(c, &saved);
    rc = lk_controller_step_rows(c, &inst->scratch.robust, &in, &out, NULL, NULL);
    if (rc != 0 || out.status != inst->state.last_status
        || (out.barrier_active && !inst->state.last_active)) {
        lk_step_restore(c, &saved);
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
    fw_setup_from(values, &s);
    if (!fw_setup_same(&s, &state->ctrl.setup)) {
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
