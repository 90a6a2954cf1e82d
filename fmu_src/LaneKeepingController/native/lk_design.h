/*
 * lk_design.h - preview LQR design of the lane-keeping controller in C, mirroring
 * lanekeep.control.vehicle (Eq. 6-8), lanekeep.control.preview (Eq. 18-23) and its GainTable.
 *
 * State x = [e_y, de_y, e_phi, de_phi]^T, input delta (front wheel, rad),
 * disturbance c_R (1/m). All matrices are 4 x 4 row-major (see lk_linalg.h).
 */
#ifndef LK_DESIGN_H
#define LK_DESIGN_H

#include <stddef.h>

#include "lk_linalg.h"
#include "lk_params.h"     /* generated: the parameter structs and their defaults */
#include "lk_util.h"

/** Longest preview window: K_f holds N + 1 <= LK_N_MAX + 1 gains. */
#define LK_N_MAX 100
/** Most speeds in a gain table's grid (the library's default grid has 87). */
#define LK_GRID_MAX 256

/* lk_vehicle_params (lanekeep.control.vehicle.VehicleParams) and lk_vehicle_defaults:
 * lk_params.h, generated from the dataclass. */

/** Preview gains at one speed: lanekeep.control.preview.PreviewGains. */
typedef struct {
    double vx, dt;
    int N;
    double Kb[4];
    double Kf[LK_N_MAX + 1];     /* K_f,0 ... K_f,N; entries past N are 0 */
    double Kc, Kcd, Kc_inf, Kcd_inf;
    double P[16], zeta[16];
} lk_gains;

/**
 * lanekeep.control.preview.GainTable: gains designed over a strictly increasing speed grid,
 * linearly interpolated in vx. Plain data (no pointers): copy it with memcpy.
 */
typedef struct {
    int n_speeds;                /* 0: nothing designed */
    int N;
    double q[4], R, dt;
    lk_vehicle_params vehicle;
    double speeds[LK_GRID_MAX];
    double Kb[LK_GRID_MAX][4];
    double Kf[LK_GRID_MAX][LK_N_MAX + 1];
    double Kc[LK_GRID_MAX], Kcd[LK_GRID_MAX];
} lk_gain_table;

/** VehicleParams.__post_init__: the fields' ranges (lk_vehicle_ranges, generated). */
int lk_vehicle_check(const lk_vehicle_params *v, char *err, size_t errlen);
/** sigma_1..3 of Eq. (7). */
int lk_vehicle_sigma(const lk_vehicle_params *v, double s[3]);

/** Eq. (6): A_o (4x4), B_o, D_o at speed vx > 0. */
int lk_continuous_model(const lk_vehicle_params *v, double vx, double Ao[16], double Bo[4],
                        double Do[4], char *err, size_t errlen);
/** Eq. (8): exact ZOH of (A_o, [B_o D_o]) at dt via the 6 x 6 matrix exponential. */
int lk_discrete_model(const lk_vehicle_params *v, double vx, double dt, double A[16],
                      double B[4], double D[4], char *err, size_t errlen);

/**
 * Stabilising solution P of the discrete algebraic Riccati equation
 *   P = Q + A^T P A - A^T P B (R + B^T P B)^-1 B^T P A
 * for one input B (4-vector) and R > 0.
 *
 * Structured doubling (Chu, Fan, Lin, Wang, J. Phys. A 2004): with A_0 = A,
 * G_0 = B R^-1 B^T, H_0 = Q and W_k = I + G_k H_k,
 *   A_{k+1} = A_k W_k^-1 A_k,  G_{k+1} = G_k + A_k W_k^-1 G_k A_k^T,
 *   H_{k+1} = H_k + A_k^T H_k W_k^-1 A_k,
 * H_k -> P quadratically (A_k -> 0 like (A - B K)^(2^k)) when the stabilising
 * solution exists. It is then refined by two Newton (Kleinman) steps in correction
 * form, E - A_cl^T E A_cl = Res(P), P += E (a 16-unknown Stein equation), and
 * checked: ||Res(P)||_1 <= 1e-10 (||P||_1 + ||Q||_1 + ||A^T P A||_1) with P
 * finite, else LK_EDESIGN with the reason in err. *residual (may be NULL) gets that
 * relative residual. P is returned symmetrised.
 */
int lk_dare(const double A[16], const double B[4], const double Q[16], double R, double P[16],
            double *residual, char *err, size_t errlen);

/** The Riccati residual Q + A^T P A - A^T P B g^-1 B^T P A - P, g = R + B^T P B. */
int lk_dare_residual(const double A[16], const double B[4], const double Q[16], double R,
                     const double P[16], double Res[16]);

/**
 * lanekeep.control.preview.design_preview with Q = diag(q): K_b, K_f,j (j = 0..N), K_c, K_cd
 * (Eq. 22), their N -> inf limits (Eq. 23), P and zeta = (A - B K_b)^T. Refuses
 * (LK_ERANGE / LK_EDESIGN with the library's message) a parameter out of range, a
 * DARE without stabilising solution, or a closed loop with spectral radius >= 1.
 * (The library's PBH stabilisability pre-test is not repeated: with every vehicle
 * parameter > 0 a non-stabilisable pair shows up as a DARE failure.)
 */
int lk_design_preview(const lk_vehicle_params *v, double vx, const double q[4], double R, int N,
                      double dt, lk_gains *out, char *err, size_t errlen);

/**
 * Setup.speed_grid: n = ceil((v_max - v_min) / v_step - 1e-9), then numpy's
 * linspace(v_min, v_min + n v_step, n + 1) (y_i = i * step + v_min, last = stop).
 * Fails with LK_ERANGE when n + 1 > max_speeds.
 */
int lk_speed_grid(double v_min, double v_max, double v_step, double *speeds, int max_speeds,
                  int *n_speeds, char *err, size_t errlen);

/** GainTable(vehicle, diag(q), R, N, dt, speeds): one design per grid speed. */
int lk_table_design(lk_gain_table *t, const lk_vehicle_params *v, const double q[4], double R,
                    int N, double dt, const double *speeds, int n_speeds, char *err,
                    size_t errlen);

/** A design at one speed with lk_design_preview's signature (e.g. lk_design_tracking of
 *  lk_tracking.h: TrackingGainTable's design). */
typedef int (*lk_design_fn)(const lk_vehicle_params *v, double vx, const double q[4], double R,
                            int N, double dt, lk_gains *out, char *err, size_t errlen);

/** lk_table_design with another design per grid speed (GainTable.design). */
int lk_table_design_with(lk_gain_table *t, lk_design_fn design, const lk_vehicle_params *v,
                         const double q[4], double R, int N, double dt, const double *speeds,
                         int n_speeds, char *err, size_t errlen);

/** numpy.linalg.matrix_power(a, n) of a 4 x 4, n >= 0, in numpy's order of products
 *  (out untouched for a NULL pointer or n < 0). */
void lk_matrix_power(const double a[16], int n, double out[16]);

/**
 * GainTable.at(vx): interpolated (K_b, K_f[0..N], K_c, K_cd); no extrapolation
 * (LK_ERANGE outside [speeds[0], speeds[n-1]] or NaN). Kf must hold t->N + 1.
 */
int lk_table_at(const lk_gain_table *t, double vx, double Kb[4], double *Kf, double *Kc,
                double *Kcd, char *err, size_t errlen);

#endif
