/*
 * lk_controller.h - the lane-keeping controller's run time in C, mirroring
 * lanekeep.control.controller.LaneKeepingController (Setup, Tuning, step, get/set state),
 * lanekeep.control.lane (fusion, Eq. 1-5) and lanekeep.control.barrier (Eq. 25-35).
 *
 * One lk_controller holds a whole instance (setup, tuning, gain table, memory) as
 * plain data with no pointers: the caller owns it (static, stack or its own
 * allocation), may copy it with memcpy, and nothing here allocates.
 *
 * Step pipeline (as LaneKeepingController.step; lk_stages.h, lk_step.c, lk_safeguard.c):
 * input checks (status 4), lane fusion (Eq. 1-5), the estimate with the sensor_latency
 * ring of rates, the law (preview Eq. 20 from the samples, Eq. 22 from the camera
 * polynomial, PD Eq. 24), the safeguard (the paper's barrier Eq. 33-35 or the robust one),
 * saturation and rate limit, the degraded modes (status 0-4); the messages are the
 * library's, passed one by one to the log callback in its order.
 */
#ifndef LK_CONTROLLER_H
#define LK_CONTROLLER_H

#include <stddef.h>

#include "lk_design.h"
#include "lk_measurement.h"
#include "lk_robust.h"
#include "lk_util.h"

/** Longest sensor latency in samples held by the estimator's ring of rates. */
#define LK_LAG_MAX 256
/** Longest message passed to the log callback (including the terminator). */
#define LK_MSG_MAX 1100

#define LK_STATUS_OK 0
#define LK_STATUS_ONE_SIDE 1
#define LK_STATUS_LANE_LOST 2
#define LK_STATUS_LOW_SPEED 3
#define LK_STATUS_REJECTED 4

#define LK_PREVIEW_CAMERA 0
#define LK_PREVIEW_SAMPLES 1

/** Tags telling a valid instance / state from foreign bytes (bump on layout change). */
#define LK_CONTROLLER_MAGIC 0x4C4B4334u   /* "LKC4": the measurement safeguard's setup, memory */
#define LK_STATE_MAGIC 0x4C4B5333u        /* "LKS3": the measurement memory */

/* lk_fusion_params (lanekeep.control.lane.FusionParams), lk_setup
 * (lanekeep.control.controller.Setup, fixed before initialisation) and lk_tuning
 * (lanekeep.control.controller.Tuning, may change between steps) are generated from the
 * dataclasses, field for field in their order, into lk_params.h (included by lk_design.h)
 * with their defaults (lk_setup_defaults, lk_tuning_defaults: Setup() and Tuning()).
 * Booleans are 0 / 1, enumerations their values (safeguard_mode: LK_SAFEGUARD_PAPER /
 * LK_SAFEGUARD_ROBUST of lk_robust.h, LK_SAFEGUARD_MEASUREMENT of lk_measurement.h;
 * tracking: 0 the paper's design, 1 the tracking design of lk_tracking.h). */

/** lanekeep.control.lane.MarkerObservation. */
typedef struct {
    double ey, ephi, c, dc, quality, range;
} lk_marker;

/** lanekeep.control.controller.Measurement; c_preview NULL (or n_preview < 0) means None. */
typedef struct {
    int has_left, has_right;
    lk_marker left, right;
    const double *c_preview;
    int n_preview;
    double vx, yaw_rate, vy;
} lk_inputs;

/** lanekeep.control.controller.Command without the message texts (those go to the log). */
typedef struct {
    double delta, delta_star, delta_feedback, delta_feedforward, delta_bar, h;
    int barrier_active, saturated, status;
    double x[4];
    int n_messages;
} lk_outputs;

/**
 * The memory of an instance (what LaneKeepingController.get_state returns): tuning,
 * previous command, estimate, last curvature, time lost, lane width and the rates
 * (vy, vx, de_phi) of the last min(k, lag) samples, oldest first; the robust safeguard's
 * history and the measurement safeguard's memory (filter, disagreement levels, heading
 * and rate rings, latency evidence).
 */
typedef struct {
    unsigned magic;
    lk_tuning tuning;
    double delta_prev;
    double x[4];
    double c_last, lost_time, width;
    int n_rates;
    double rates[LK_LAG_MAX][3];
    int n_hist;                   /* the robust safeguard's history (R6), oldest first */
    double hist[LK_ROBUST_LAT_MAX][3];
    lk_meas_memory meas;          /* the measurement safeguard's memory, as the controller's */
} lk_state;

/** The interpolated gains at the last speed (GainTable.at's cache). */
typedef struct {
    int valid;
    double vx, Kb[4], Kf[LK_N_MAX + 1], Kc, Kcd;
} lk_gain_cache;

/** What a step changes besides the gain cache and the safeguards' memories: the previous
 *  command, the estimate, the last curvature, the time lost, the lane width and the rate
 *  ring's indices (its storage is lk_controller.rates). */
typedef struct {
    double delta_prev, x[4], c_last, lost_time, width;
    int n_rates, rate_head;       /* ring of rates: n_rates entries, oldest at rate_head */
} lk_step_vars;

/** Every safeguard's memory (the paper's barrier has none). */
typedef struct {
    lk_robust_memory robust;      /* the robust safeguard's history (robust, measurement mode) */
    lk_meas_memory meas;          /* the measurement safeguard's (measurement mode) */
} lk_safeguard_memory;

/**
 * What a step changes, all of it but the rate ring's storage. lk_step_save / lk_step_restore
 * keep `step` whole and, in a mode other than the paper's, `sg` whole; `gains` is a
 * function of the table and the speed that a step run again finds the same. A new piece
 * of step memory belongs in `step`, a safeguard's in `sg`.
 */
typedef struct {
    lk_step_vars step;
    lk_gain_cache gains;
    lk_safeguard_memory sg;
} lk_memory;

/** A whole controller instance. Treat as opaque; plain data. */
typedef struct {
    unsigned magic;
    lk_setup setup;
    lk_tuning tuning;
    int lag;                      /* round(sensor_latency / dt) */
    lk_memory mem;
    double rates[LK_LAG_MAX][3];  /* the ring of rates (vy, vx, de_phi): lag entries used */
    lk_gain_table table;
} lk_controller;

/** A step's memory as lk_step_save took it: of mem what the step may change (not the gain
 *  cache, a function of the table and the speed that a step run again finds the same), of
 *  the ring the one entry the step writes (slot, -1 without a ring). */
typedef struct {
    lk_memory mem;
    int slot;
    double rate[3];
} lk_step_memory;

/** Setup's checks (the generated ranges of vehicle, fusion, robust, then of its own
 *  fields; then v_max > v_min and v_step <= v_max - v_min, as the library), plus
 *  this build's limits: N_max <= LK_N_MAX, the speed grid <= LK_GRID_MAX speeds,
 *  round(sensor_latency / dt) <= LK_LAG_MAX. 0 or an error code with the reason. */
int lk_setup_check(const lk_setup *s, char *err, size_t errlen);
/** Tuning.validate(N_max): the generated ranges (lk_tuning_ranges), then N; the same
 *  messages. */
int lk_tuning_check(const lk_tuning *t, int N_max, char *err, size_t errlen);
/** The native-plan convention's *_check_params: lk_setup_check, then lk_tuning_check
 *  against s->N_max (what LaneKeepingController(setup, tuning) checks before designing). */
int lk_controller_check_params(const lk_setup *s, const lk_tuning *t, char *err, size_t errlen);
/** 1 when going from tuning a to b needs new gains (q, R, N or tracking changed), else 0. */
int lk_tuning_needs_redesign(const lk_tuning *a, const lk_tuning *b);

/** LaneKeepingController(setup, tuning): checks, designs the gain table, resets. */
int lk_controller_init(lk_controller *c, const lk_setup *s, const lk_tuning *t, char *err,
                       size_t errlen);
/** 1 when (sa, ta) and (sb, tb) have the same gain design, bit for bit: the design's
 *  inputs (vehicle, dt, speed grid v_min/v_max/v_step; q, R, N, tracking) are equal. */
int lk_design_inputs_equal(const lk_setup *sa, const lk_tuning *ta, const lk_setup *sb,
                           const lk_tuning *tb);
/** lk_controller_init with the gain table copied from `table` instead of designed; the
 *  caller holds that `table` is the design of (s, t) (lk_design_inputs_equal with the
 *  setup and tuning it was designed for: the design is a deterministic function of them). */
int lk_controller_init_with_table(lk_controller *c, const lk_setup *s, const lk_tuning *t,
                                  const lk_gain_table *table, char *err, size_t errlen);
/** LaneKeepingController.reset: forgets the memory, keeps setup, tuning and gains. */
int lk_controller_reset(lk_controller *c);
/** 0 if c looks like an initialised instance (tag, sizes, finite memory). */
int lk_controller_validate(const lk_controller *c, char *err, size_t errlen);

/* Does c's gain table equal the design of its setup and tuning (lanekeep's GainTable for
 * them), bit for bit over the designed speeds? A state's checksum protects it against
 * corruption, not against an edit with the checksum recomputed: restoring a state checks
 * this too. `work` (not c->table) receives the redesign. LK_OK, else LK_ESTATE with the
 * reason (or the design's error). */
int lk_controller_check_table(const lk_controller *c, lk_gain_table *work, char *err,
                              size_t errlen);

/**
 * LaneKeepingController.retune: checks the tuning and, if q, R or N changed, designs
 * the new gains into *work (caller-owned scratch, may be NULL when no redesign is
 * needed) before taking them over; on any error nothing changes.
 */
int lk_controller_retune(lk_controller *c, const lk_tuning *t, lk_gain_table *work, char *err,
                         size_t errlen);

/** One sample: LaneKeepingController.step. log may be NULL. In robust safeguard mode it
 *  needs the prediction rows: use lk_controller_step_rows (this one then fails, LK_EARG). */
int lk_controller_step(lk_controller *c, const lk_inputs *in, lk_outputs *out, lk_log_fn log,
                       void *env);
/** lk_controller_step with the robust safeguard's rows (lk_robust_prepare for this setup's
 *  vehicle, dt, robust bounds, v_min and v_max); rows may be NULL in paper mode. */
int lk_controller_step_rows(lk_controller *c, lk_robust_rows *rows, const lk_inputs *in,
                            lk_outputs *out, lk_log_fn log, void *env);

/** Saves what the next step changes (its memory) / puts it back, so that a step can be run
 *  again from the same memory (the FMU does, to format a step's messages): the step run
 *  again gives the same outputs and leaves the same memory, bit for bit. A few hundred
 *  bytes in the paper's mode, the safeguard's memory too in the others. */
void lk_step_save(const lk_controller *c, lk_step_memory *m);
void lk_step_restore(lk_controller *c, const lk_step_memory *m);

/** get_state: the memory, rates oldest first. */
int lk_controller_get_state(const lk_controller *c, lk_state *st);
/** set_state: checks the state (tag, tuning, finite values, rates <= lag, a consistent
 *  measurement memory: lk_meas_memory_check), retunes
 *  (redesign into *work if needed) and restores; on any error nothing changes. */
int lk_controller_set_state(lk_controller *c, const lk_state *st, lk_gain_table *work,
                            char *err, size_t errlen);

/** sizeof of the public structs, for bindings that mirror them: which = 0 lk_setup,
 *  1 lk_tuning, 2 lk_inputs, 3 lk_outputs, 4 lk_state, 5 lk_controller, 6 lk_gain_table,
 *  7 lk_gains, 8 lk_robust_rows; 0 for another value. */
size_t lk_struct_size(int which);

/** Barrier value h = 1 - (x0 / e_ym)^2 - (x2 / e_phim)^2 (SafetyBarrier.h). */
double lk_barrier_h(const lk_tuning *t, const double x[4]);

#endif
