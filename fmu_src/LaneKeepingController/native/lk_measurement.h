/*
 * lk_measurement.h - the measurement-robust safeguard in C (safeguard_mode 2), mirroring
 * lanekeep.control.measurement_safeguard (MeasurementBounds, MeasurementSafeguard,
 * supervise_measurement); the derivation (M0)-(M6) is that module's docstring.
 *
 *   (M1) the std of the step's measured offset and heading from the markers' quality and
 *        range, the disagreement of the two markers (running means) and the declared
 *        faded-marker noise; the compensated latency's carry-forward;
 *   (M0) a scalar Kalman step of offset and heading against their dead-reckoned
 *        prediction; the error box k_sigma sqrt(P);
 *   (M2)-(M3) the margin: each row of (R4) tightened by the box's radius rho_r in the
 *        ellipse's norm, and its right-hand side taken where h is largest in the box;
 *   (M6) the do-no-harm gate: delta* passes unchanged when (R4) on the estimate admits it
 *        and the box's farthest present point is inside the ellipse (h_far >= 0);
 *   (M4) no command certified for the whole box: the largest share of it (bisection);
 *        (R4) empty: the least-violating command (R5);
 *   (M5) latency hypotheses (R6) kept while the camera's heading history agrees.
 *
 * It uses the robust safeguard's prediction rows (lk_robust_rows, prepared for
 * Setup.robust) and its hypotheses (lk_robust_observe); its own memory is lk_meas_memory
 * (part of the controller). The step allocates nothing.
 */
#ifndef LK_MEASUREMENT_H
#define LK_MEASUREMENT_H

#include <stddef.h>

#include "lk_robust.h"

#define LK_SAFEGUARD_MEASUREMENT 2

/** Longest rate history of (M5): window + compensated latency + latency bound, steps. */
#define LK_MEAS_HIST_MAX 128
/** Longest window W of (M5): MeasurementBounds.window's range (generated, lk_params.h). */
#define LK_MEAS_WINDOW_MAX LK_MEAS_BOUNDS_WINDOW_HIGH

/* lk_meas_bounds (lanekeep.control.measurement_safeguard.MeasurementBounds) and
 * lk_meas_bounds_defaults: lk_params.h, generated from the dataclass. */

/** The safeguard's memory (MeasurementSafeguard's beyond RobustSafeguard's). */
typedef struct {
    int n_lat, n_s, n_keep;            /* latency hypotheses, compensated lag, history */
    int has_f;
    double f[4];                       /* filtered e_y, e_phi and their variances */
    double rate_prev[3];               /* (vy, vx, de_phi) of the last step */
    double nu[3];                      /* disagreement levels, both sides seen last step */
    double s_phi;                      /* last measured heading std (M5's tolerance) */
    int n_heads, head_h;               /* ring of W + 1 fused headings, oldest at head_h */
    int head_valid[LK_MEAS_WINDOW_MAX + 1];
    double heads[LK_MEAS_WINDOW_MAX + 1];
    int n_rates, head_r;               /* ring of n_keep de_phi, oldest at head_r */
    double rates[LK_MEAS_HIST_MAX];
    double J[LK_ROBUST_LAT_MAX + 1];
} lk_meas_memory;

/** What lk_meas_observe measured in a step (transient). */
typedef struct {
    double sig[2];                     /* the error box (sigma_y, sigma_phi) */
    int n_kept;                        /* latency hypotheses kept, d = 0 first */
} lk_meas_step;

/** MeasurementResult. */
typedef struct {
    double delta, h, lower, upper;     /* lower, upper NaN when infeasible */
    int feasible, active;
    double violation;
    int tier;                          /* 0 the estimate (M6), 1 the whole box, 2 a share
                                          of it, 3 (R5) */
    double scale;                      /* the share certified */
} lk_meas_result;

/** A marker as the safeguard sees it: heading, quality, range (NULL: not reported). */
typedef struct {
    double ephi, quality, range;
} lk_meas_marker;

/** MeasurementBounds.__post_init__: the fields' ranges (lk_meas_bounds_ranges, generated). */
int lk_meas_bounds_check(const lk_meas_bounds *b, char *err, size_t errlen);
/** The history cap: window + n_s + n_lat <= LK_MEAS_HIST_MAX, else LK_ERANGE and why. */
int lk_meas_size_check(const lk_meas_bounds *b, int n_s, int n_lat, char *err, size_t errlen);
/** 1 when m is a consistent memory for these sizes (ring indices in range, finite values,
 *  variances >= 0), else 0: what a restored controller state must hold. */
int lk_meas_memory_check(const lk_meas_memory *m, int n_lat, int n_s, int window);
/** MeasurementSafeguard.reset (the robust memory is reset by lk_robust_memory_reset). */
void lk_meas_memory_reset(lk_meas_memory *m, int n_lat, int n_s, int window);

/**
 * MeasurementSafeguard.observe: (M1), (M0), (M5), then lk_robust_observe on the filtered
 * estimate and the hypotheses the evidence keeps in ws. left / right: the markers after the
 * input checks (NULL: none), usable by (quality_min, range_min); path: the fused path
 * (ey, ephi, c, dc) or NULL; width, width_prev: the fusion's lane width after and before.
 */
int lk_meas_observe(lk_meas_memory *m, lk_robust_memory *rmem, const lk_meas_bounds *mb,
                    const lk_robust_bounds *rb, int H, double dt, double d_s,
                    double quality_min, double range_min, const lk_meas_marker *left,
                    const lk_meas_marker *right, double width, double width_prev,
                    const double *path, const double x[4], double vx, const double *samples,
                    int n_samples, double lost_time, double c_now, lk_robust_step *ws,
                    lk_meas_step *ms);

/** supervise_measurement: (R2), (M3), (M6), (M4), (R5) on ws's hypotheses with ms's box. */
int lk_meas_supervise(lk_robust_rows *t, const lk_robust_step *ws, const lk_meas_step *ms,
                      double delta_star, double vx, double delta_prev, double delta_max,
                      double rate_max, double e_ym, double e_phim, double gamma,
                      double epsilon, lk_meas_result *res);

/** The step's message of MeasurementSafeguard.__call__ (tier 0, tier 2 when active, tier 3) into
 *  buf: 1, or 0 with none. */
int lk_meas_message(const lk_meas_result *r, const lk_meas_step *ms, char *buf, size_t n);

/** sizeof(lk_meas_memory), (lk_meas_bounds), (lk_meas_result) for which = 0, 1, 2. */
size_t lk_meas_struct_size(int which);

#endif
