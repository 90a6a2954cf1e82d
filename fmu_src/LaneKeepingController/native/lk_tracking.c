/*
 * lk_tracking.c - see lk_tracking.h. The formulas are evaluated in the order
 * lanekeep.control.tracking_design writes them (left to right for chained products), so
 * the gains agree with the library's to rounding.
 */
#include "lk_tracking.h"

#include <math.h>
#include <string.h>

static double lk_dot4t(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
}

int lk_steady_arc(const lk_vehicle_params *v, double vx, double *b, double s[4], char *err,
                  size_t errlen)
{
    double Ao[16], Bo[4], Do[4], M[4], rhs[2];
    int rc;
    if (!v || !b || !s) return LK_EARG;
    rc = lk_continuous_model(v, vx, Ao, Bo, Do, err, errlen);
    if (rc) return rc;
    /* rows 2 and 4 of Eq. (6) at e_y = de_y = de_phi = 0: unknowns (phi_ss, b) (T1) */
    M[0] = Ao[1 * 4 + 2];
    M[1] = Bo[1];
    M[2] = Ao[3 * 4 + 2];
    M[3] = Bo[3];
    rhs[0] = -Do[1];
    rhs[1] = -Do[3];
    if (lk_mat_solve(2, M, rhs, 1)) {
        lk_copy_text(err, errlen, "the steady-arc equations (T1) are singular");
        return LK_EDESIGN;
    }
    *b = rhs[1];
    s[0] = 0.0;
    s[1] = 0.0;
    s[2] = rhs[0];
    s[3] = 0.0;
    return LK_OK;
}

int lk_design_tracking(const lk_vehicle_params *v, double vx, const double q[4], double R,
                       int N, double dt, lk_gains *out, char *err, size_t errlen)
{
    lk_gains g0;
    double A[16], B[4], D[4], s[4], negs[4], vv[4], tmp4[4], bp[4], row[4], row2[4];
    double I_z[16], inv1[16], zN[16], IzN[16], Kt[LK_N_MAX];
    double b, gg, kbs;
    int i, j, rc;
    if (!v || !q || !out) return LK_EARG;
    /* the paper's P, K_b, zeta (and its checks of q, R, vx, dt, in the library's order) */
    rc = lk_design_preview(v, vx, q, R, 0, dt, &g0, err, errlen);
    if (rc) return rc;
    rc = lk_check_int("N", N, 0, 1, LK_N_MAX, err, errlen);
    if (rc) return rc;
    rc = lk_discrete_model(v, vx, dt, A, B, D, err, errlen);
    if (rc) return rc;
    rc = lk_steady_arc(v, vx, &b, s, err, errlen);
    if (rc) return rc;
    lk_vec_mat(4, B, g0.P, bp);                    /* gg = R + B P B */
    gg = R + lk_dot4t(bp, B);
    for (i = 0; i < 4; ++i) negs[i] = -s[i];       /* D~ = -s (T3) */
    lk_mat_vec(4, g0.P, negs, vv);                 /* v = P D~; Kt_j = -(B v) / gg; v = zeta v */
    for (j = 0; j < N; ++j) {
        Kt[j] = -lk_dot4t(B, vv) / gg;             /* (T4) */
        lk_mat_vec(4, g0.zeta, vv, tmp4);
        memcpy(vv, tmp4, sizeof vv);
    }
    kbs = lk_dot4t(g0.Kb, s);
    memset(out->Kf, 0, sizeof out->Kf);           /* (T5), telescoped increments */
    out->Kf[0] = kbs + b;
    if (N > 0) {
        out->Kf[0] -= Kt[0];
        for (j = 1; j < N; ++j) out->Kf[j] = Kt[j - 1] - Kt[j];
        out->Kf[N] = Kt[N - 1];
    }
    for (i = 0; i < 16; ++i) I_z[i] = ((i % 5) == 0 ? 1.0 : 0.0) - g0.zeta[i];
    if (lk_mat_inverse(4, I_z, inv1)) {
        lk_copy_text(err, errlen, "I - zeta is singular in the tracking design");
        return LK_EDESIGN;
    }
    out->Kc = kbs + b;                             /* K_c = sum_j K_f,j = K_b s + b */
    out->Kc_inf = out->Kc;
    /* K_cd = -(B inv1 (I - zeta^N) P D~) / gg * dt * vx */
    lk_matrix_power(g0.zeta, N, zN);
    for (i = 0; i < 16; ++i) IzN[i] = ((i % 5) == 0 ? 1.0 : 0.0) - zN[i];
    lk_vec_mat(4, B, inv1, row);
    lk_vec_mat(4, row, IzN, row2);
    lk_vec_mat(4, row2, g0.P, tmp4);
    out->Kcd = -lk_dot4t(tmp4, negs) / gg * dt * vx;
    /* K_cd,inf = -(B inv1 P D~) / gg * dt * vx */
    lk_vec_mat(4, row, g0.P, tmp4);
    out->Kcd_inf = -lk_dot4t(tmp4, negs) / gg * dt * vx;
    out->vx = vx;
    out->dt = dt;
    out->N = N;
    memcpy(out->Kb, g0.Kb, sizeof out->Kb);
    memcpy(out->P, g0.P, sizeof out->P);
    memcpy(out->zeta, g0.zeta, sizeof out->zeta);
    return LK_OK;
}
