/*
 * lk_expm.h - the matrix exponential of both model cores and the small dense kernels it
 * rests on (row-major n x n, n <= LKX_N_MAX: element (i, j) of M is M[i * n + j]).
 *
 * Header only, as lk_repr.h: every function is static inline, so the file adds no external
 * name (two FMUs' sources link into one library). No allocation, no globals.
 *
 * Two algorithms, each the one its core has always used: they differ in the last bits, and
 * each core's outputs are fixed bit for bit (reference CSVs, the flavors' equality tests),
 * so neither replaces the other here:
 *   lkx_expm_pade    scaling and squaring with a diagonal Pade approximant r_3..r_13
 *                    (Higham, SIAM J. Matrix Anal. Appl. 26(4), 2005), the algorithm of
 *                    scipy.linalg.expm the library designs with: the controller core's
 *                    ZOH of Eq. (6)-(8) and the robust rows (R3) (lk_expm, lk_linalg.h);
 *   lkx_expm_taylor  scaling by 2^-s to a 1-norm <= 1/2, the Taylor polynomial of degree 18
 *                    by Horner, s squarings: the plant core's ZOH (bp_plant.c).
 *
 * Floating-point contraction must stay off (-ffp-contract=off; GCC contracts nothing in ISO
 * C mode, clang honours the pragma below), so sums are evaluated in the order written.
 */
#ifndef LK_EXPM_H
#define LK_EXPM_H

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

#include <math.h>
#include <string.h>

/** Largest order handled. */
#define LKX_N_MAX 8

/** Return codes (the controller core's LK_OK, LK_EARG, LK_ESINGULAR). */
#define LKX_OK 0
#define LKX_EARG (-1)        /* a size out of range or a non-finite matrix */
#define LKX_ESINGULAR (-2)   /* a zero or non-finite pivot */

/* C = A B; C aliases neither. */
static inline void lkx_mat_mul(int n, const double *A, const double *B, double *C)
{
    int i, j, k;
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            double s = 0.0;
            for (k = 0; k < n; ++k) s += A[i * n + k] * B[k * n + j];
            C[i * n + j] = s;
        }
    }
}

/* M = I. */
static inline void lkx_mat_identity(int n, double *M)
{
    int i;
    memset(M, 0, sizeof(double) * (size_t)(n * n));
    for (i = 0; i < n; ++i) M[i * n + i] = 1.0;
}

/* The 1-norm (largest absolute column sum); a NaN is carried through. */
static inline double lkx_mat_norm1(int n, const double *M)
{
    int i, j;
    double best = 0.0;
    for (j = 0; j < n; ++j) {
        double s = 0.0;
        for (i = 0; i < n; ++i) s += fabs(M[i * n + j]);
        if (!(s <= best)) best = s;
    }
    return best;
}

/* LU with partial pivoting in place, P M = L U (L unit lower); piv[k] the row swapped with
 * row k at step k. LKX_ESINGULAR for a zero or non-finite pivot. */
static inline int lkx_lu_factor(int n, double *LU, int *piv)
{
    int i, j, k;
    for (k = 0; k < n; ++k) {
        int p = k;
        double big = fabs(LU[k * n + k]);
        for (i = k + 1; i < n; ++i) {
            double a = fabs(LU[i * n + k]);
            if (a > big) { big = a; p = i; }
        }
        piv[k] = p;
        if (!(big > 0.0) || !isfinite(big)) return LKX_ESINGULAR;
        if (p != k) {
            for (j = 0; j < n; ++j) {
                double t = LU[k * n + j];
                LU[k * n + j] = LU[p * n + j];
                LU[p * n + j] = t;
            }
        }
        for (i = k + 1; i < n; ++i) {
            double l = LU[i * n + k] / LU[k * n + k];
            LU[i * n + k] = l;
            for (j = k + 1; j < n; ++j) LU[i * n + j] -= l * LU[k * n + j];
        }
    }
    return LKX_OK;
}

/* (P^T L U) X = B in place of B (n x nrhs row-major); piv as lkx_lu_factor made it. */
static inline void lkx_lu_solve(int n, const double *LU, const int *piv, double *B, int nrhs)
{
    int i, k, c;
    for (k = 0; k < n; ++k) {
        int p = piv[k];
        if (p != k) {
            for (c = 0; c < nrhs; ++c) {
                double t = B[k * nrhs + c];
                B[k * nrhs + c] = B[p * nrhs + c];
                B[p * nrhs + c] = t;
            }
        }
    }
    for (c = 0; c < nrhs; ++c) {
        for (i = 1; i < n; ++i) {                    /* L y = b */
            double s = B[i * nrhs + c];
            for (k = 0; k < i; ++k) s -= LU[i * n + k] * B[k * nrhs + c];
            B[i * nrhs + c] = s;
        }
        for (i = n - 1; i >= 0; --i) {               /* U x = y */
            double s = B[i * nrhs + c];
            for (k = i + 1; k < n; ++k) s -= LU[i * n + k] * B[k * nrhs + c];
            B[i * nrhs + c] = s / LU[i * n + i];
        }
    }
}

/* ------------------------------------------------------------------ Pade (Higham 2005) */

/* U, V of r_m for m in {3, 5, 7, 9} with the numerator coefficients b (b_m = 1, Higham's
 * Table 10.4 of "Functions of Matrices"): V = sum_even b_k A^k, U = A sum_odd b_k A^(k-1). */
static inline void lkx_pade_low(int n, const double *A, const double *b, int m, double *U,
                                double *V)
{
    double pw[LKX_N_MAX * LKX_N_MAX];      /* A^(2i) */
    double tmp[LKX_N_MAX * LKX_N_MAX];
    double odd[LKX_N_MAX * LKX_N_MAX];     /* sum_odd b_k A^(k-1) */
    double A2[LKX_N_MAX * LKX_N_MAX];
    int nn = n * n, i, k;
    lkx_mat_mul(n, A, A, A2);
    lkx_mat_identity(n, pw);
    for (i = 0; i < nn; ++i) { V[i] = b[0] * pw[i]; odd[i] = b[1] * pw[i]; }
    for (k = 2; k <= m; k += 2) {
        lkx_mat_mul(n, pw, A2, tmp);
        memcpy(pw, tmp, sizeof(double) * (size_t)nn);
        for (i = 0; i < nn; ++i) { V[i] += b[k] * pw[i]; odd[i] += b[k + 1] * pw[i]; }
    }
    lkx_mat_mul(n, A, odd, U);
}

/* U, V of r_13 with Higham's evaluation scheme (6 matrix products). */
static inline void lkx_pade13(int n, const double *A, double *U, double *V)
{
    static const double b[14] = {
        64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
        129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
        40840800.0, 960960.0, 16380.0, 182.0, 1.0};
    double A2[LKX_N_MAX * LKX_N_MAX], A4[LKX_N_MAX * LKX_N_MAX], A6[LKX_N_MAX * LKX_N_MAX];
    double W1[LKX_N_MAX * LKX_N_MAX], W2[LKX_N_MAX * LKX_N_MAX], Z[LKX_N_MAX * LKX_N_MAX];
    int nn = n * n, i;
    lkx_mat_mul(n, A, A, A2);
    lkx_mat_mul(n, A2, A2, A4);
    lkx_mat_mul(n, A4, A2, A6);
    for (i = 0; i < nn; ++i) W1[i] = b[13] * A6[i] + b[11] * A4[i] + b[9] * A2[i];
    lkx_mat_mul(n, A6, W1, Z);
    for (i = 0; i < nn; ++i) Z[i] += b[7] * A6[i] + b[5] * A4[i] + b[3] * A2[i];
    for (i = 0; i < n; ++i) Z[i * n + i] += b[1];
    lkx_mat_mul(n, A, Z, U);
    for (i = 0; i < nn; ++i) W2[i] = b[12] * A6[i] + b[10] * A4[i] + b[8] * A2[i];
    lkx_mat_mul(n, A6, W2, V);
    for (i = 0; i < nn; ++i) V[i] += b[6] * A6[i] + b[4] * A4[i] + b[2] * A2[i];
    for (i = 0; i < n; ++i) V[i * n + i] += b[0];
}

/*
 * E = exp(A) by scaling and squaring: with theta_m the largest 1-norm for which r_m has a
 * backward error below 2^-53 (Higham 2005, Table 2.3), E = r_m(A) for the first m in
 * {3, 5, 7, 9} with ||A||_1 <= theta_m, else E = r_13(A / 2^s)^(2^s) with
 * s = max(0, ceil(log2(||A||_1 / theta_13))); r_m(A) = (V - U)^-1 (V + U).
 * 1 <= n <= LKX_N_MAX, E aliases not A; LKX_EARG for a non-finite A.
 */
static inline int lkx_expm_pade(int n, const double *A, double *E)
{
    static const double b3[4] = {120.0, 60.0, 12.0, 1.0};
    static const double b5[6] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
    static const double b7[8] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0,
                                 56.0, 1.0};
    static const double b9[10] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0,
                                  30270240.0, 2162160.0, 110880.0, 3960.0, 90.0, 1.0};
    static const double theta[5] = {1.495585217958292e-2, 2.539398330063230e-1,
                                    9.504178996162932e-1, 2.097847961257068e0,
                                    5.371920351148152e0};
    double As[LKX_N_MAX * LKX_N_MAX], U[LKX_N_MAX * LKX_N_MAX], V[LKX_N_MAX * LKX_N_MAX];
    double Den[LKX_N_MAX * LKX_N_MAX], tmp[LKX_N_MAX * LKX_N_MAX], norm;
    int nn = n * n, i, s = 0, piv[LKX_N_MAX], rc;
    if (n < 1 || n > LKX_N_MAX) return LKX_EARG;
    for (i = 0; i < nn; ++i)
        if (!isfinite(A[i])) return LKX_EARG;
    norm = lkx_mat_norm1(n, A);
    memcpy(As, A, sizeof(double) * (size_t)nn);
    if (norm <= theta[0]) lkx_pade_low(n, As, b3, 3, U, V);
    else if (norm <= theta[1]) lkx_pade_low(n, As, b5, 5, U, V);
    else if (norm <= theta[2]) lkx_pade_low(n, As, b7, 7, U, V);
    else if (norm <= theta[3]) lkx_pade_low(n, As, b9, 9, U, V);
    else {
        if (norm > theta[4]) {
            s = (int)ceil(log2(norm / theta[4]));
            if (s < 0) s = 0;
            if (s > 1000) return LKX_EARG;
            for (i = 0; i < nn; ++i) As[i] = ldexp(A[i], -s);   /* exact scaling by 2^-s */
        }
        lkx_pade13(n, As, U, V);
    }
    for (i = 0; i < nn; ++i) { Den[i] = V[i] - U[i]; E[i] = V[i] + U[i]; }
    if ((rc = lkx_lu_factor(n, Den, piv)) != LKX_OK) return rc;
    lkx_lu_solve(n, Den, piv, E, n);
    for (; s > 0; --s) {
        lkx_mat_mul(n, E, E, tmp);
        memcpy(E, tmp, sizeof(double) * (size_t)nn);
    }
    return LKX_OK;
}

/* ------------------------------------------------------------------ Taylor */

/*
 * out = exp(M): M scaled by 2^-s to a 1-norm <= 1/2, P = I + (A / k) P for k = 18 .. 1
 * (Horner; truncation below 0.5^19 / 19!), then s squarings. 1 <= n <= LKX_N_MAX;
 * LKX_EARG for a size out of range or a non-finite 1-norm.
 */
static inline int lkx_expm_taylor(const double *M, int n, double *out)
{
    double A[LKX_N_MAX * LKX_N_MAX], P[LKX_N_MAX * LKX_N_MAX], T[LKX_N_MAX * LKX_N_MAX];
    double norm = 0.0;
    int i, j, l, k, s = 0;
    if (n < 1 || n > LKX_N_MAX) return LKX_EARG;
    for (j = 0; j < n; j++) {
        double col = 0.0;
        for (i = 0; i < n; i++) col += fabs(M[i * n + j]);
        norm = col > norm ? col : norm;
    }
    if (!isfinite(norm)) return LKX_EARG;
    while (norm > 0.5 && s < 1000) {
        norm *= 0.5;
        s++;
    }
    for (i = 0; i < n * n; i++) A[i] = ldexp(M[i], -s);
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) P[i * n + j] = i == j ? 1.0 : 0.0;
    for (k = 18; k >= 1; k--) {
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) {
                double acc = 0.0;
                for (l = 0; l < n; l++) acc += A[i * n + l] * P[l * n + j];
                T[i * n + j] = (i == j ? 1.0 : 0.0) + acc / (double)k;
            }
        }
        memcpy(P, T, sizeof(double) * (size_t)(n * n));
    }
    for (k = 0; k < s; k++) {
        lkx_mat_mul(n, P, P, T);                     /* the same sum in index order */
        memcpy(P, T, sizeof(double) * (size_t)(n * n));
    }
    memcpy(out, P, sizeof(double) * (size_t)(n * n));
    return LKX_OK;
}

#endif
