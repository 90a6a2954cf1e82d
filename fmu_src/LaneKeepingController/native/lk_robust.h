/*
 * lk_robust.h - the robust safeguard in C, mirroring lanekeep.control.robust_safeguard
 * (RobustBarrier, RobustSafeguard) and lanekeep.control.robust_bounds (RobustBounds);
 * the derivation (R1)-(R6) is the docstring of lanekeep.control.robust_barrier.
 *
 *   (R1) h(x_{k+j}) - eps >= lambda^j (h(x_k) - eps), lambda = 1 - gamma dt, j = 1..H,
 *        for the command u applied and held, H = round(horizon / dt);
 *   (R2) U_k = [max(-delta_max, delta_prev - rate dt), min(delta_max, delta_prev + rate dt)];
 *   (R3) x_{k+j} = A^j x_k + S_j B u + sum_l A^(j-1-l) D c_R(k+l) + S_j E F for every model
 *        (nominal + 4 stiffness x mass vertices) and F = +-lateral_force, (A, B, D, E) the
 *        ZOH of the 7 x 7 augmented matrix [A_o B_o D_o e_F; 0] (lk_expm);
 *   (R4) each row: alpha u^2 + 2 beta u + kappa <= 0, an interval in u; their intersection
 *        with U_k, and the command clip(delta*, u_-, u_+);
 *   (R5) none: the least-violating u of V(u) = sum max(0, alpha u^2 + 2 beta u + kappa), a
 *        grid of `grid` points over U_k refined once, ties to the point nearest delta*;
 *   (R6) hypotheses of the present state: the markers d = 1..round(latency/dt) samples
 *        older (the rate history), the heading shifted by d_s c_R and +-heading_error.
 *
 * The prediction rows (R3) of every grid speed i * v_step, i = max(floor(v_min / v_step), 1)
 * .. floor(v_max / v_step) + 1, are computed once (lk_robust_prepare) into a caller-owned
 * lk_robust_rows (the FMU keeps it in its scratch: derived from fixed parameters, not part
 * of an FMU state) and interpolated linearly in vx; a speed outside the grid (vx > v_max)
 * has its rows computed into one of two spare slots, as the library computes them lazily.
 * The step allocates nothing. The rate history (R6) is memory (lk_robust_memory, in the
 * controller and its state).
 *
 * Caps (refused by lk_robust_size_check with the reason): H <= LK_ROBUST_H_MAX, latency
 * steps <= LK_ROBUST_LAT_MAX, the rows table <= LK_ROBUST_ROWS_MAX doubles (8 MiB): the
 * defaults (H = 12, 88 grid speeds, 5 models) use 0.2 M doubles (1.6 MB).
 */
#ifndef LK_ROBUST_H
#define LK_ROBUST_H

#include <stddef.h>

#include "lk_design.h"
#include "lk_util.h"

#define LK_SAFEGUARD_PAPER 0
#define LK_SAFEGUARD_ROBUST 1

/** Most prediction steps H = round(horizon / dt). */
#define LK_ROBUST_H_MAX 128
/** Most latency hypotheses round(latency / dt) (the rate history's length). */
#define LK_ROBUST_LAT_MAX 64
/** Models: the nominal and the four (stiffness, mass) vertices. */
#define LK_ROBUST_MODELS 5
/** Most state hypotheses: d = 0..LAT_MAX, the d_s c_R shift, +-heading_error. */
#define LK_ROBUST_HYP_MAX (LK_ROBUST_LAT_MAX + 4)
/** Doubles of the rows table (grid slots, 2 spare slots and the interpolated one). */
#define LK_ROBUST_ROWS_MAX (1L << 20)
/** Most quadratics (R4) of one step: 2 force signs x models x H x hypotheses. */
#define LK_ROBUST_Q_MAX (2 * LK_ROBUST_MODELS * LK_ROBUST_H_MAX * LK_ROBUST_HYP_MAX)

#define LK_ROBUST_MAGIC 0x4C4B5231u   /* "LKR1" */

/* lk_robust_bounds (lanekeep.control.robust_bounds.RobustBounds) and
 * lk_robust_bounds_defaults: lk_params.h, generated from the dataclass. */

/** The rate history of (R6): (vy, vx, de_phi) of the last n_hist <= n_lat computed steps,
 *  oldest at head. Part of the controller's memory and state. */
typedef struct {
    int n_lat, n_hist, head;
    double hist[LK_ROBUST_LAT_MAX][3];
} lk_robust_memory;

/** What observe hands to supervise within one step (transient, on the caller's stack). */
typedef struct {
    int n_x;                                  /* hypotheses, the first the estimate */
    double x[LK_ROBUST_HYP_MAX][4];
    int n_c;                                  /* curvature samples c_R(k).. (>= 1) */
    double c[LK_ROBUST_H_MAX];
} lk_robust_step;

/** RobustResult. */
typedef struct {
    double delta, h, lower, upper;            /* lower, upper NaN when infeasible */
    int feasible, active;
    double violation;
} lk_robust_result;

/** The prediction rows over the speed grid and the step's work space (caller-owned). */
typedef struct {
    unsigned magic;                           /* LK_ROBUST_MAGIC once prepared */
    /* what the rows were computed for */
    lk_vehicle_params vehicle;
    double dt, v_low, v_high;
    lk_robust_bounds bounds;
    int H, n_models, i_lo, n_grid, stride;
    lk_vehicle_params models[LK_ROBUST_MODELS];
    int spare_index[2], spare_next;           /* grid index held by each spare slot (-1) */
    int interp_valid;
    double interp_vx;
    double alpha[LK_ROBUST_Q_MAX], beta[LK_ROBUST_Q_MAX], kappa[LK_ROBUST_Q_MAX];
    double hinge[LK_ROBUST_Q_MAX];            /* V's terms at one point (pairwise sum) */
    /* slot s, model m: X (2H x (4+H)), g (2H), f = e F (2H) at data + (s M + m) stride */
    double data[LK_ROBUST_ROWS_MAX];
} lk_robust_rows;

/** RobustBounds.__post_init__: the fields' ranges (lk_robust_bounds_ranges, generated). */
int lk_robust_bounds_check(const lk_robust_bounds *b, char *err, size_t errlen);
/** H = max(1, round(horizon / dt)) and round(latency / dt) (Python's round). */
int lk_robust_horizon_steps(const lk_robust_bounds *b, double dt);
int lk_robust_latency_steps(const lk_robust_bounds *b, double dt);
/** RobustBounds.models: nominal, then the vertices (c, m) for c in stiffness, m in mass,
 *  the one equal to the nominal left out; returns the count (<= 5), -1 on bad arguments. */
int lk_robust_models(const lk_vehicle_params *v, const lk_robust_bounds *b,
                     lk_vehicle_params out[LK_ROBUST_MODELS]);
/** This build's caps for (vehicle, dt, bounds, speed range): 0 or LK_ERANGE and why. */
int lk_robust_size_check(const lk_vehicle_params *v, double dt, const lk_robust_bounds *b,
                         double v_low, double v_high, char *err, size_t errlen);

/** _prediction_rows of one model at vx: X (2H x (4+H)), g (2H), e (2H) row-major. */
int lk_robust_prediction_rows(const lk_vehicle_params *v, double vx, double dt, int H,
                              double *X, double *g, double *e);

/** RobustBarrier(vehicle, dt, bounds).prepare(v_low, v_high) into *t. */
int lk_robust_prepare(lk_robust_rows *t, const lk_vehicle_params *v, double dt,
                      const lk_robust_bounds *b, double v_low, double v_high, char *err,
                      size_t errlen);
/** 1 when *t holds the rows of exactly these parameters, else 0. */
int lk_robust_ready(const lk_robust_rows *t, const lk_vehicle_params *v, double dt,
                    const lk_robust_bounds *b, double v_low, double v_high);

/** RobustSafeguard.reset: an empty history of n_lat entries. */
void lk_robust_memory_reset(lk_robust_memory *m, int n_lat);

/**
 * RobustSafeguard.observe: the curvature samples (the checked preview samples' first H,
 * else the camera's c + dc vx dt j when path is not NULL (path = {c, dc}), else none:
 * c_now) and the hypotheses (R6); appends (vy, vx, de_phi) to the history. t_comp: the
 * compensated latency round(sensor_latency / dt) dt, over which the estimator integrated
 * the heading into the offset (as over lost_time without markers).
 */
int lk_robust_observe(lk_robust_memory *m, const lk_robust_bounds *b, int H, double dt,
                      double d_s, const double x[4], double vx, const double *samples,
                      int n_samples, const double *path, double lost_time, double t_comp,
                      double c_now, lk_robust_step *ws);

/** RobustBarrier.supervise on the step's hypotheses and samples: (R2)-(R5). */
int lk_robust_supervise(lk_robust_rows *t, const lk_robust_step *ws, double delta_star,
                        double vx, double delta_prev, double delta_max, double rate_max,
                        double e_ym, double e_phim, double gamma, double epsilon,
                        lk_robust_result *res);

/** What a step's quadratics are made of, the same for every model (valid for one step):
 *  the weights 1/e^2, the curvature samples extended with the last to H, h(x) of every
 *  hypothesis (h0 = the first), lambda^j of (R1) for j = 1..H. */
typedef struct {
    double wy, wp, h0;
    double cz[LK_ROBUST_H_MAX], hk[LK_ROBUST_HYP_MAX], lamj[LK_ROBUST_H_MAX];
} lk_robust_terms;

/** For lk_robust_supervise and lk_meas_supervise: q of ws's hypotheses and samples;
 *  LK_EARG on a bad hypothesis or sample count. */
int lk_robust_terms_of(const lk_robust_rows *t, const lk_robust_step *ws, double e_ym,
                       double e_phim, double gamma, lk_robust_terms *q);
/** The rows (R4) of model m from its prediction rows X (lk_robust_rows_at) into t->alpha,
 *  beta, kappa, in the library's order; each row's w_y a_y^2 + w_phi a_phi^2 into
 *  hinge[row] when hinge is not NULL. */
void lk_robust_model_rows(lk_robust_rows *t, const double *X, int m, const lk_robust_step *ws,
                          const lk_robust_terms *q, double epsilon, double *hinge);
/** (R2): U_k = [*lo, *hi] (a point when the rate bound and the range do not meet) and
 *  delta_star clamped to it, *d_lim. */
void lk_robust_admissible(double delta_star, double delta_prev, double delta_max,
                          double rate_max, double dt, double *lo, double *hi, double *d_lim);

/** The rows (X, g, f of one model, RobustBarrier.rows) at vx, interpolated as
 *  lk_robust_supervise does (valid until the next call); NULL on bad arguments. */
const double *lk_robust_rows_at(lk_robust_rows *t, double vx, int model);
/** (R4) on [lo, hi] of the n rows of t->alpha, beta, kappa: 1 and [*lower, *upper], or 0
 *  (a u-independent row that does not hold, a row with no real interval, or an empty
 *  intersection). */
int lk_robust_interval(const lk_robust_rows *t, int n, double lo, double hi, double *lower,
                       double *upper);
/** (R5) over the n quadratics in t->alpha, beta, kappa (uses t->hinge). */
void lk_robust_least_violating(lk_robust_rows *t, int n, double lo, double hi, double d_lim,
                               double *u, double *v);

/** sizeof(lk_robust_rows) and sizeof(lk_robust_memory), for bindings. */
size_t lk_robust_struct_size(int which);

#endif
