/*
 * lk_tracking.h - the tracking option of the preview design in C, mirroring
 * lanekeep.control.tracking_design (the derivation T1-T5 is in its docstring and in the
 * controller FMU's readme, "Tracking design").
 *
 * The paper's cost (Eq. 9) penalises the absolute steering angle, so on a long arc the
 * law under-steers. The tracking design measures the cost from the steady arc of the
 * previewed curvature c: with delta_ss = b c and x_ss = s c (T1-T2, rows 2 and 4 of
 * Eq. 6 at equilibrium), the new variables x~ = x - s c_R(k), u = delta - b c_R(k) obey
 * Eq. (8) with D -> -s and the curvature replaced by its increments (T3), so the same
 * P, K_b and zeta give the gains on the increments (T4), telescoped back to gains on the
 * curvature samples in the form of Eq. (20) (T5): the controller's step is unchanged.
 */
#ifndef LK_TRACKING_H
#define LK_TRACKING_H

#include <stddef.h>

#include "lk_design.h"

/**
 * steady_arc (T1): b and s of delta_ss = b c, x_ss = s c per unit curvature at speed
 * vx > 0, from rows 2 and 4 of Eq. (6) at equilibrium (a 2 x 2 solve, LU with partial
 * pivoting as numpy.linalg.solve). s = (0, 0, phi_ss, 0).
 */
int lk_steady_arc(const lk_vehicle_params *v, double vx, double *b, double s[4], char *err,
                  size_t errlen);

/**
 * design_tracking (T4-T5): the gains of the tracking design in the form of Eq. (20), with
 * the signature of lk_design_preview (an lk_design_fn). P, K_b and zeta are the paper's
 * (lk_design_preview with N = 0, whose checks and messages apply); then
 *   Kt_j = -g^-1 B^T zeta^j P (-s), j = 0..N-1,  g = R + B^T P B,
 *   K_f,0 = K_b s + b - Kt_0,  K_f,j = Kt_(j-1) - Kt_j,  K_f,N = Kt_(N-1),
 *   K_c = K_c,inf = K_b s + b,
 *   K_cd = -g^-1 B^T (I - zeta)^-1 (I - zeta^N) P (-s) vx dt  (K_cd,inf: without zeta^N).
 */
int lk_design_tracking(const lk_vehicle_params *v, double vx, const double q[4], double R,
                       int N, double dt, lk_gains *out, char *err, size_t errlen);

#endif
