/*
 * lk_design.c - see lk_design.h. Every formula is evaluated in the order the Python
 * library writes it (left to right for chained products), so that the gains agree to
 * rounding; the linear algebra kernels (LAPACK/BLAS in numpy and scipy) differ in
 * summation order only.
 */
#include "lk_design.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

int lk_vehicle_check(const lk_vehicle_params *v, char *err, size_t errlen)
{
    return lk_vehicle_ranges(v, err, errlen);      /* generated: VehicleParams' ranges */
}

int lk_vehicle_sigma(const lk_vehicle_params *v, double s[3])
{
    if (!v || !s) return LK_EARG;
    s[0] = 2.0 * (v->Caf + v->Car);
    s[1] = 2.0 * (v->lr * v->Car - v->lf * v->Caf);
    s[2] = -2.0 * (pow(v->lf, 2.0) * v->Caf + pow(v->lr, 2.0) * v->Car);
    return LK_OK;
}

int lk_continuous_model(const lk_vehicle_params *v, double vx, double Ao[16], double Bo[4],
                        double Do[4], char *err, size_t errlen)
{
    double s[3], m, Iz, lf;
    int rc;
    if (!v || !Ao || !Bo || !Do) return LK_EARG;
    rc = lk_check_range("vx", vx, 1, 0.0, 0, 0.0, 1, 0, err, errlen);
    if (rc) return rc;
    lk_vehicle_sigma(v, s);
    m = v->m; Iz = v->Iz; lf = v->lf;
    memset(Ao, 0, 16 * sizeof(double));
    Ao[0 * 4 + 1] = 1.0;
    Ao[1 * 4 + 1] = -s[0] / (m * vx);
    Ao[1 * 4 + 2] = s[0] / m;
    Ao[1 * 4 + 3] = s[1] / (m * vx);
    Ao[2 * 4 + 3] = 1.0;
    Ao[3 * 4 + 1] = s[1] / (Iz * vx);
    Ao[3 * 4 + 2] = -s[1] / Iz;
    Ao[3 * 4 + 3] = s[2] / (Iz * vx);
    Bo[0] = 0.0; Bo[1] = 2.0 * v->Caf / m; Bo[2] = 0.0; Bo[3] = 2.0 * lf * v->Caf / Iz;
    Do[0] = 0.0; Do[1] = s[1] / m - pow(vx, 2.0); Do[2] = 0.0; Do[3] = s[2] / Iz;
    return LK_OK;
}

int lk_discrete_model(const lk_vehicle_params *v, double vx, double dt, double A[16],
                      double B[4], double D[4], char *err, size_t errlen)
{
    double Ao[16], Bo[4], Do[4], M[36], E[36];
    int i, j, rc;
    if (!v || !A || !B || !D) return LK_EARG;
    rc = lk_check_range("dt", dt, 1, 0.0, 0, 0.0, 1, 0, err, errlen);
    if (rc) return rc;
    rc = lk_continuous_model(v, vx, Ao, Bo, Do, err, errlen);
    if (rc) return rc;
    memset(M, 0, sizeof M);
    for (i = 0; i < 4; ++i) {
        for (j = 0; j < 4; ++j) M[i * 6 + j] = Ao[i * 4 + j] * dt;
        M[i * 6 + 4] = Bo[i] * dt;
        M[i * 6 + 5] = Do[i] * dt;
    }
    rc = lk_expm(6, M, E);
    if (rc) {
        lk_copy_text(err, errlen, "the matrix exponential of the error model failed");
        return LK_EDESIGN;
    }
    for (i = 0; i < 4; ++i) {
        for (j = 0; j < 4; ++j) A[i * 4 + j] = E[i * 6 + j];
        B[i] = E[i * 6 + 4];
        D[i] = E[i * 6 + 5];
    }
    return LK_OK;
}

/* ------------------------------------------------------------------ Riccati */

static int lk_all_finite(const double *a, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}

static void lk_symmetrise(double P[16])
{
    int i, j;
    for (i = 0; i < 4; ++i)
        for (j = i + 1; j < 4; ++j) {
            double s = 0.5 * (P[i * 4 + j] + P[j * 4 + i]);
            P[i * 4 + j] = s;
            P[j * 4 + i] = s;
        }
}

int lk_dare_residual(const double A[16], const double B[4], const double Q[16], double R,
                     const double P[16], double Res[16])
{
    double PA[16], AtPA[16], At[16], PB[4], bPA[4], g = R;
    int i, j;
    if (!A || !B || !Q || !P || !Res) return LK_EARG;
    lk_mat_mul(4, P, A, PA);
    lk_mat_transpose(4, A, At);
    lk_mat_mul(4, At, PA, AtPA);
    lk_mat_vec(4, P, B, PB);
    for (i = 0; i < 4; ++i) g += B[i] * PB[i];
    lk_vec_mat(4, B, PA, bPA);                    /* B^T P A */
    for (i = 0; i < 4; ++i)
        for (j = 0; j < 4; ++j)
            Res[i * 4 + j] = Q[i * 4 + j] + AtPA[i * 4 + j] - bPA[i] * bPA[j] / g - P[i * 4 + j];
    return LK_OK;
}

/* The structured doubling iteration for the DARE: H_k -> P (Hk holds it); 1 when it
 * converged (||A_k||_1 <= 1e-8 and the last change of H below 1e-15 relative), else 0. */
static int lk_dare_doubling(const double A[16], const double B[4], const double Q[16], double R,
                            double Hk[16])
{
    double Ak[16], Gk[16], W[16], WA[16], WG[16], T1[16], T2[16], Akt[16];
    int i, j, it;
    memcpy(Ak, A, sizeof Ak);
    memcpy(Hk, Q, 16 * sizeof(double));
    for (i = 0; i < 4; ++i)
        for (j = 0; j < 4; ++j) Gk[i * 4 + j] = B[i] * B[j] / R;
    for (it = 0; it < 64; ++it) {
        double dH = 0.0, nH, nA;
        lk_mat_mul(4, Gk, Hk, W);
        for (i = 0; i < 4; ++i) W[i * 4 + i] += 1.0;
        memcpy(WA, Ak, sizeof WA);
        memcpy(WG, Gk, sizeof WG);
        if (lk_mat_solve(4, W, WA, 4) || lk_mat_solve(4, W, WG, 4)) return 0;
        lk_mat_transpose(4, Ak, Akt);
        lk_mat_mul(4, Ak, WG, T1);                /* G += A W^-1 G A^T */
        lk_mat_mul(4, T1, Akt, T2);
        for (i = 0; i < 16; ++i) Gk[i] += T2[i];
        lk_mat_mul(4, Akt, Hk, T1);               /* H += A^T H W^-1 A */
        lk_mat_mul(4, T1, WA, T2);
        for (i = 0; i < 16; ++i) { Hk[i] += T2[i]; dH += fabs(T2[i]); }
        lk_mat_mul(4, Ak, WA, T1);                /* A = A W^-1 A */
        memcpy(Ak, T1, sizeof Ak);
        lk_symmetrise(Gk);
        lk_symmetrise(Hk);
        if (!lk_all_finite(Hk, 16) || !lk_all_finite(Ak, 16) || !lk_all_finite(Gk, 16)) return 0;
        nH = 0.0;
        for (i = 0; i < 16; ++i) nH += fabs(Hk[i]);
        nA = lk_mat_norm1(4, Ak);
        if (dH <= 1e-15 * nH && nA <= 1e-8) return 1;
    }
    return 0;
}

/* Two Newton steps on P in correction form: E - Acl^T E Acl = Res(P), P += E. */
static void lk_dare_newton(const double A[16], const double B[4], const double Q[16], double R,
                           double P[16])
{
    double Res[16], PA[16], S[256], e[16];
    int i, j, k, l, it;
    for (it = 0; it < 2; ++it) {
        double PB[4], g = R, K[4], Acl[16];
        lk_mat_vec(4, P, B, PB);
        for (i = 0; i < 4; ++i) g += B[i] * PB[i];
        lk_mat_mul(4, P, A, PA);
        lk_vec_mat(4, B, PA, K);
        for (i = 0; i < 4; ++i) K[i] /= g;
        for (i = 0; i < 4; ++i)
            for (j = 0; j < 4; ++j) Acl[i * 4 + j] = A[i * 4 + j] - B[i] * K[j];
        lk_dare_residual(A, B, Q, R, P, Res);
        /* E - Acl^T E Acl = Res: row (i, j), column (k, l) of the 16 x 16 system */
        for (i = 0; i < 4; ++i)
            for (j = 0; j < 4; ++j)
                for (k = 0; k < 4; ++k)
                    for (l = 0; l < 4; ++l)
                        S[(i * 4 + j) * 16 + k * 4 + l] =
                            ((i == k && j == l) ? 1.0 : 0.0) - Acl[k * 4 + i] * Acl[l * 4 + j];
        memcpy(e, Res, sizeof e);
        if (lk_dense_solve(16, S, e)) break;
        for (i = 0; i < 16; ++i) P[i] += e[i];
        lk_symmetrise(P);
    }
}

int lk_dare(const double A[16], const double B[4], const double Q[16], double R, double P[16],
            double *residual, char *err, size_t errlen)
{
    double Hk[16], Res[16], PA[16], At[16], AtPA[16], rel;
    if (!A || !B || !Q || !P) return LK_EARG;
    if (!(R > 0.0) || !isfinite(R) || !lk_all_finite(A, 16) || !lk_all_finite(B, 4)
        || !lk_all_finite(Q, 16)) {
        lk_copy_text(err, errlen, "the DARE needs finite A, B, Q and R > 0");
        return LK_EARG;
    }
    if (!lk_dare_doubling(A, B, Q, R, Hk)) {
        lk_copy_text(err, errlen, "the structured doubling iteration did not converge "
                                  "(no stabilising solution: an unstable or unit-circle mode "
                                  "is not weighted by Q or cannot be steered)");
        return LK_EDESIGN;
    }
    memcpy(P, Hk, 16 * sizeof(double));
    lk_dare_newton(A, B, Q, R, P);
    lk_dare_residual(A, B, Q, R, P, Res);
    lk_mat_mul(4, P, A, PA);
    lk_mat_transpose(4, A, At);
    lk_mat_mul(4, At, PA, AtPA);
    rel = lk_mat_norm1(4, Res)
          / (lk_mat_norm1(4, P) + lk_mat_norm1(4, Q) + lk_mat_norm1(4, AtPA) + 1e-300);
    if (residual) *residual = rel;
    if (!lk_all_finite(P, 16) || !(rel <= 1e-10)) {
        char msg[200];
        snprintf(msg, sizeof msg, "the Riccati residual is %.3g relative (> 1e-10)", rel);
        lk_copy_text(err, errlen, msg);
        return LK_EDESIGN;
    }
    return LK_OK;
}

/* ------------------------------------------------------------------ preview gains */

/* numpy.linalg.matrix_power for n >= 0, in its order of products (see lk_design.h). */
void lk_matrix_power(const double a[16], int n, double out[16])
{
    double z[16], result[16], tmp[16];
    int have_z = 0, have_r = 0;
    if (!a || !out || n < 0) return;
    if (n == 0) { lk_mat_identity(4, out); return; }
    if (n == 1) { memcpy(out, a, 16 * sizeof(double)); return; }
    if (n == 2) { lk_mat_mul(4, a, a, out); return; }
    if (n == 3) { lk_mat_mul(4, a, a, tmp); lk_mat_mul(4, tmp, a, out); return; }
    while (n > 0) {
        int bit;
        if (!have_z) { memcpy(z, a, sizeof z); have_z = 1; }
        else { lk_mat_mul(4, z, z, tmp); memcpy(z, tmp, sizeof z); }
        bit = n % 2;
        n /= 2;
        if (bit) {
            if (!have_r) { memcpy(result, z, sizeof result); have_r = 1; }
            else { lk_mat_mul(4, result, z, tmp); memcpy(result, tmp, sizeof result); }
        }
    }
    memcpy(out, result, 16 * sizeof(double));
}

static double lk_dot4(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
}

static void lk_q_text(char *buf, size_t size, const double q[4])
{
    char num[40];
    size_t used;
    int i, j;
    lk_copy_text(buf, size, "[");
    for (i = 0; i < 4; ++i) {
        used = strlen(buf);
        snprintf(buf + used, size - used, "%s[", i ? ", " : "");
        for (j = 0; j < 4; ++j) {
            used = strlen(buf);
            snprintf(buf + used, size - used, "%s%s", j ? ", " : "",
                     lk_repr(num, sizeof num, i == j ? q[i] : 0.0));
        }
        used = strlen(buf);
        snprintf(buf + used, size - used, "]");
    }
    used = strlen(buf);
    snprintf(buf + used, size - used, "]");
}

/* the texts of a refusal, formatted only when one is written */
/* Eq. (20)'s K_f,j = -(B zeta^j P D) / g, j = 0..N (v = P D, then v = zeta v). */
static void lk_preview_gains(const double B[4], const double D[4], const double P[16],
                             const double zeta[16], double g, int N, lk_gains *out)
{
    double vv[4], tmp4[4];
    int j;
    lk_mat_vec(4, P, D, vv);                       /* v = P D; K_f,j = -(B v) / g; v = zeta v */
    memset(out->Kf, 0, sizeof out->Kf);
    for (j = 0; j <= N; ++j) {
        out->Kf[j] = -lk_dot4(B, vv) / g;
        lk_mat_vec(4, zeta, vv, tmp4);
        memcpy(vv, tmp4, sizeof vv);
    }
}

/* Eq. (22)-(23)'s K_c, K_cd over the horizon N and their limits N -> inf, from
 * inv1 = (I - zeta)^-1 and zN1 = zeta^(N+1). */
static void lk_curvature_gains(const double B[4], const double D[4], const double P[16],
                               const double zeta[16], const double zN1[16],
                               const double inv1[16], double g, int N, double dt, double vx,
                               lk_gains *out)
{
    double PD[4], Iz1[16], row[4], row2[4], M1[16], M2[16], sub[16], tmp4[4];
    int i;
    lk_mat_vec(4, P, D, PD);
    /* K_c = -(B inv1 (I - zeta^(N+1)) P D) / g */
    for (i = 0; i < 16; ++i) Iz1[i] = ((i % 5) == 0 ? 1.0 : 0.0) - zN1[i];
    lk_vec_mat(4, B, inv1, row);
    lk_vec_mat(4, row, Iz1, row2);
    out->Kc = -lk_dot4(row2, PD) / g;
    /* K_cd = -(B (inv1 inv1 (zeta - zN1) - N inv1 zN1) P D) / g * dt * vx */
    lk_mat_mul(4, inv1, inv1, M1);
    for (i = 0; i < 16; ++i) sub[i] = zeta[i] - zN1[i];
    lk_mat_mul(4, M1, sub, M2);                    /* (inv1 inv1)(zeta - zN1) */
    for (i = 0; i < 16; ++i) sub[i] = (double)N * inv1[i];
    lk_mat_mul(4, sub, zN1, M1);                   /* (N inv1) zN1 */
    for (i = 0; i < 16; ++i) M2[i] = M2[i] - M1[i];
    lk_vec_mat(4, B, M2, row2);
    out->Kcd = -lk_dot4(row2, PD) / g * dt * vx;
    /* K_c,inf = -(B inv1 P D) / g ; K_cd,inf = -(B inv1 inv1 zeta P D) / g * dt * vx */
    out->Kc_inf = -lk_dot4(row, PD) / g;
    lk_vec_mat(4, row, inv1, row2);
    lk_vec_mat(4, row2, zeta, tmp4);
    out->Kcd_inf = -lk_dot4(tmp4, PD) / g * dt * vx;
}

#define LK_DESIGN_TEXTS()                                                                     \
    do {                                                                                      \
        lk_q_text(qtext, sizeof qtext, q);                                                    \
        lk_fmt_g(gtxt, sizeof gtxt, R);                                                       \
        lk_fmt_g(vtxt, sizeof vtxt, vx);                                                      \
    } while (0)

int lk_design_preview(const lk_vehicle_params *v, double vx, const double q[4], double R, int N,
                      double dt, lk_gains *out, char *err, size_t errlen)
{
    static const char *qnames[4] = {"q_ey", "q_dey", "q_ephi", "q_dephi"};
    double A[16], B[4], D[4], Q[16], P[16], bp[4], kbt[4], Acl[16], zeta[16];
    double zN1[16], I_z[16], inv1[16], g, rho, sub[16];
    char qtext[400], gtxt[40], vtxt[40], msg[900], why[300];
    int i, j, rc;
    if (!v || !q || !out) return LK_EARG;
    for (i = 0; i < 4; ++i) {
        rc = lk_check_range(qnames[i], q[i], 1, 0.0, 0, 0.0, 0, 0, err, errlen);
        if (rc) return rc;
    }
    rc = lk_check_range("R", R, 1, 0.0, 0, 0.0, 1, 0, err, errlen);
    if (rc) return rc;
    rc = lk_check_int("N", N, 0, 1, LK_N_MAX, err, errlen);
    if (rc) return rc;
    rc = lk_check_range("vx", vx, 1, 0.0, 0, 0.0, 1, 0, err, errlen);
    if (rc) return rc;
    rc = lk_discrete_model(v, vx, dt, A, B, D, err, errlen);
    if (rc) return rc;
    memset(Q, 0, sizeof Q);
    for (i = 0; i < 4; ++i) Q[i * 4 + i] = q[i];
    rc = lk_dare(A, B, Q, R, P, NULL, why, sizeof why);
    if (rc) {
        LK_DESIGN_TEXTS();
        snprintf(msg, sizeof msg, "the DARE has no stabilising solution for Q = %s, R = %s at "
                 "vx = %s m/s: %s", qtext, gtxt, vtxt, why);
        lk_copy_text(err, errlen, msg);
        return LK_EDESIGN;
    }
    for (i = 0; i < 16; ++i) sub[i] = P[i];       /* P = 0.5 (P + P^T) */
    for (i = 0; i < 4; ++i)
        for (j = 0; j < 4; ++j) P[i * 4 + j] = 0.5 * (sub[i * 4 + j] + sub[j * 4 + i]);
    lk_vec_mat(4, B, P, bp);                       /* g = R + B P B */
    g = R + lk_dot4(bp, B);
    lk_vec_mat(4, bp, A, kbt);                     /* K_b = (B P A) / g */
    for (i = 0; i < 4; ++i) out->Kb[i] = kbt[i] / g;
    for (i = 0; i < 4; ++i)
        for (j = 0; j < 4; ++j) Acl[i * 4 + j] = A[i * 4 + j] - B[i] * out->Kb[j];
    rc = lk_spectral_radius4(Acl, &rho);
    if (rc || !(rho < 1.0)) {
        char rtxt[40];
        LK_DESIGN_TEXTS();
        if (isfinite(rho)) snprintf(rtxt, sizeof rtxt, "%.6g", rho);
        else lk_copy_text(rtxt, sizeof rtxt, "nan");
        snprintf(msg, sizeof msg, "the design does not stabilise the loop (spectral radius %s "
                 ">= 1) for Q = %s, R = %s, vx = %s m/s; Q must weigh e_y or e_phi", rtxt,
                 qtext, gtxt, vtxt);
        lk_copy_text(err, errlen, msg);
        return LK_EDESIGN;
    }
    lk_mat_transpose(4, Acl, zeta);
    lk_preview_gains(B, D, P, zeta, g, N, out);
    lk_matrix_power(zeta, N + 1, zN1);
    for (i = 0; i < 16; ++i) I_z[i] = ((i % 5) == 0 ? 1.0 : 0.0) - zeta[i];
    if (lk_mat_inverse(4, I_z, inv1)) {
        LK_DESIGN_TEXTS();
        snprintf(msg, sizeof msg, "I - zeta is singular for Q = %s, R = %s, vx = %s m/s", qtext,
                 gtxt, vtxt);
        lk_copy_text(err, errlen, msg);
        return LK_EDESIGN;
    }
    lk_curvature_gains(B, D, P, zeta, zN1, inv1, g, N, dt, vx, out);
    out->vx = vx;
    out->dt = dt;
    out->N = N;
    memcpy(out->P, P, sizeof out->P);
    memcpy(out->zeta, zeta, sizeof out->zeta);
    return LK_OK;
}

/* ------------------------------------------------------------------ gain table */

int lk_speed_grid(double v_min, double v_max, double v_step, double *speeds, int max_speeds,
                  int *n_speeds, char *err, size_t errlen)
{
    double n_f, stop, step;
    int n, i;
    if (!speeds || !n_speeds || max_speeds < 2) return LK_EARG;
    if (!isfinite(v_min) || !isfinite(v_max) || !(v_step > 0.0) || !isfinite(v_step)) {
        lk_copy_text(err, errlen, "the speed grid needs finite v_min, v_max and v_step > 0");
        return LK_ERANGE;
    }
    n_f = ceil((v_max - v_min) / v_step - 1e-9);
    if (!(n_f >= 1.0) || n_f + 1.0 > (double)max_speeds) {
        char msg[200];
        snprintf(msg, sizeof msg, "the speed grid from v_min, v_max and v_step holds %.0f "
                 "speeds; this build holds 2 to %d (LK_GRID_MAX)", n_f + 1.0, max_speeds);
        lk_copy_text(err, errlen, msg);
        return LK_ERANGE;
    }
    n = (int)n_f;
    stop = v_min + (double)n * v_step;
    step = (stop - v_min) / (double)n;
    for (i = 0; i <= n; ++i) speeds[i] = (double)i * step + v_min;
    speeds[n] = stop;
    *n_speeds = n + 1;
    return LK_OK;
}

int lk_table_design(lk_gain_table *t, const lk_vehicle_params *v, const double q[4], double R,
                    int N, double dt, const double *speeds, int n_speeds, char *err,
                    size_t errlen)
{
    return lk_table_design_with(t, lk_design_preview, v, q, R, N, dt, speeds, n_speeds, err,
                                errlen);
}

int lk_table_design_with(lk_gain_table *t, lk_design_fn design, const lk_vehicle_params *v,
                         const double q[4], double R, int N, double dt, const double *speeds,
                         int n_speeds, char *err, size_t errlen)
{
    lk_gains gk;
    int i, rc;
    if (!t || !design || !v || !q || !speeds) return LK_EARG;
    if (n_speeds < 2 || n_speeds > LK_GRID_MAX || !(speeds[0] > 0.0)) {
        lk_copy_text(err, errlen, "speeds must be a strictly increasing 1-D grid of at least "
                                  "two positive speeds");
        return LK_ERANGE;
    }
    for (i = 1; i < n_speeds; ++i)
        if (!(speeds[i] > speeds[i - 1]) || !isfinite(speeds[i])) {
            lk_copy_text(err, errlen, "speeds must be a strictly increasing 1-D grid of at "
                                      "least two positive speeds");
            return LK_ERANGE;
        }
    t->n_speeds = 0;
    for (i = 0; i < n_speeds; ++i) {
        rc = design(v, speeds[i], q, R, N, dt, &gk, err, errlen);
        if (rc) return rc;
        t->speeds[i] = speeds[i];
        memcpy(t->Kb[i], gk.Kb, sizeof t->Kb[i]);
        memcpy(t->Kf[i], gk.Kf, sizeof t->Kf[i]);
        t->Kc[i] = gk.Kc;
        t->Kcd[i] = gk.Kcd;
    }
    for (i = n_speeds; i < LK_GRID_MAX; ++i) {
        t->speeds[i] = 0.0;
        memset(t->Kb[i], 0, sizeof t->Kb[i]);
        memset(t->Kf[i], 0, sizeof t->Kf[i]);
        t->Kc[i] = t->Kcd[i] = 0.0;
    }
    t->N = N;
    memcpy(t->q, q, sizeof t->q);
    t->R = R;
    t->dt = dt;
    t->vehicle = *v;
    t->n_speeds = n_speeds;
    return LK_OK;
}

int lk_table_at(const lk_gain_table *t, double vx, double Kb[4], double *Kf, double *Kc,
                double *Kcd, char *err, size_t errlen)
{
    int lo, hi, i, j, n;
    double w, a;
    if (!t || !Kb || !Kf || !Kc || !Kcd || t->n_speeds < 2 || t->n_speeds > LK_GRID_MAX
        || t->N < 0 || t->N > LK_N_MAX)
        return LK_EARG;
    n = t->n_speeds;
    if (!(t->speeds[0] <= vx && vx <= t->speeds[n - 1]))
        return lk_check_range("vx", vx, 1, t->speeds[0], 1, t->speeds[n - 1], 0, 0, err, errlen);
    lo = 0;                                   /* bisect_right: first index with sp > vx */
    hi = n;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (vx < t->speeds[mid]) hi = mid; else lo = mid + 1;
    }
    i = lo - 1;
    if (i < 0) i = 0;
    if (i > n - 2) i = n - 2;
    w = (vx - t->speeds[i]) / (t->speeds[i + 1] - t->speeds[i]);
    if (w == 0.0 || w == 1.0) {
        int k = (w == 0.0) ? i : i + 1;
        memcpy(Kb, t->Kb[k], 4 * sizeof(double));
        memcpy(Kf, t->Kf[k], (size_t)(t->N + 1) * sizeof(double));
        *Kc = t->Kc[k];
        *Kcd = t->Kcd[k];
        return LK_OK;
    }
    a = 1.0 - w;
    for (j = 0; j < 4; ++j) Kb[j] = a * t->Kb[i][j] + w * t->Kb[i + 1][j];
    for (j = 0; j <= t->N; ++j) Kf[j] = a * t->Kf[i][j] + w * t->Kf[i + 1][j];
    *Kc = a * t->Kc[i] + w * t->Kc[i + 1];
    *Kcd = a * t->Kcd[i] + w * t->Kcd[i + 1];
    return LK_OK;
}
