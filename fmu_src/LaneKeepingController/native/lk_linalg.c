/*
 * lk_linalg.c - see lk_linalg.h.
 */
#include "lk_linalg.h"

#include <math.h>
#include <string.h>

#define LK_N_OK(n) ((n) >= 1 && (n) <= LK_LA_MAX)

int lk_mat_mul(int n, const double *A, const double *B, double *C)
{
    int i, j, k;
    if (!LK_N_OK(n) || !A || !B || !C || C == A || C == B) return LK_EARG;
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            double s = 0.0;
            for (k = 0; k < n; ++k) s += A[i * n + k] * B[k * n + j];
            C[i * n + j] = s;
        }
    }
    return LK_OK;
}

int lk_mat_vec(int n, const double *M, const double *x, double *y)
{
    int i, k;
    if (!LK_N_OK(n) || !M || !x || !y || y == x) return LK_EARG;
    for (i = 0; i < n; ++i) {
        double s = 0.0;
        for (k = 0; k < n; ++k) s += M[i * n + k] * x[k];
        y[i] = s;
    }
    return LK_OK;
}

int lk_vec_mat(int n, const double *x, const double *M, double *y)
{
    int j, k;
    if (!LK_N_OK(n) || !M || !x || !y || y == x) return LK_EARG;
    for (j = 0; j < n; ++j) {
        double s = 0.0;
        for (k = 0; k < n; ++k) s += x[k] * M[k * n + j];
        y[j] = s;
    }
    return LK_OK;
}

int lk_mat_transpose(int n, const double *M, double *T)
{
    int i, j;
    if (!LK_N_OK(n) || !M || !T || M == T) return LK_EARG;
    for (i = 0; i < n; ++i)
        for (j = 0; j < n; ++j) T[j * n + i] = M[i * n + j];
    return LK_OK;
}

int lk_mat_identity(int n, double *M)
{
    int i;
    if (!LK_N_OK(n) || !M) return LK_EARG;
    memset(M, 0, sizeof(double) * (size_t)(n * n));
    for (i = 0; i < n; ++i) M[i * n + i] = 1.0;
    return LK_OK;
}

double lk_mat_norm1(int n, const double *M)
{
    int i, j;
    double best = 0.0;
    if (!LK_N_OK(n) || !M) return NAN;
    for (j = 0; j < n; ++j) {
        double s = 0.0;
        for (i = 0; i < n; ++i) s += fabs(M[i * n + j]);
        if (!(s <= best)) best = s;           /* also carries a NaN through */
    }
    return best;
}

int lk_lu_factor(int n, double *LU, int *piv)
{
    int i, j, k;
    if (!LK_N_OK(n) || !LU || !piv) return LK_EARG;
    for (k = 0; k < n; ++k) {
        int p = k;
        double big = fabs(LU[k * n + k]);
        for (i = k + 1; i < n; ++i) {
            double a = fabs(LU[i * n + k]);
            if (a > big) { big = a; p = i; }
        }
        piv[k] = p;
        if (!(big > 0.0) || !isfinite(big)) return LK_ESINGULAR;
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
    return LK_OK;
}

int lk_lu_solve(int n, const double *LU, const int *piv, double *B, int nrhs)
{
    int i, k, c;
    if (!LK_N_OK(n) || !LU || !piv || !B || nrhs < 1) return LK_EARG;
    for (k = 0; k < n; ++k) {
        int p = piv[k];
        if (p < k || p >= n) return LK_EARG;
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
    return LK_OK;
}

int lk_mat_solve(int n, const double *A, double *B, int nrhs)
{
    double LU[LK_LA_MAX * LK_LA_MAX];
    int piv[LK_LA_MAX], rc;
    if (!LK_N_OK(n) || !A || !B || nrhs < 1 || nrhs > LK_LA_MAX * LK_LA_MAX) return LK_EARG;
    memcpy(LU, A, sizeof(double) * (size_t)(n * n));
    rc = lk_lu_factor(n, LU, piv);
    if (rc != LK_OK) return rc;
    return lk_lu_solve(n, LU, piv, B, nrhs);
}

int lk_mat_inverse(int n, const double *A, double *Ainv)
{
    if (!LK_N_OK(n) || !A || !Ainv || A == Ainv) return LK_EARG;
    lk_mat_identity(n, Ainv);
    return lk_mat_solve(n, A, Ainv, n);
}

int lk_dense_solve(int n, double *M, double *b)
{
    int i, j, k;
    if (n < 1 || n > 16 || !M || !b) return LK_EARG;
    for (k = 0; k < n; ++k) {
        int p = k;
        double big = fabs(M[k * n + k]);
        for (i = k + 1; i < n; ++i)
            if (fabs(M[i * n + k]) > big) { big = fabs(M[i * n + k]); p = i; }
        if (!(big > 0.0) || !isfinite(big)) return LK_ESINGULAR;
        if (p != k) {
            double t;
            for (j = 0; j < n; ++j) {
                t = M[k * n + j]; M[k * n + j] = M[p * n + j]; M[p * n + j] = t;
            }
            t = b[k]; b[k] = b[p]; b[p] = t;
        }
        for (i = k + 1; i < n; ++i) {
            double l = M[i * n + k] / M[k * n + k];
            for (j = k + 1; j < n; ++j) M[i * n + j] -= l * M[k * n + j];
            b[i] -= l * b[k];
        }
    }
    for (i = n - 1; i >= 0; --i) {
        double s = b[i];
        for (j = i + 1; j < n; ++j) s -= M[i * n + j] * b[j];
        b[i] = s / M[i * n + i];
    }
    return LK_OK;
}

/* ------------------------------------------------------------------ expm */

/* Pade numerator coefficients b_k of r_m (Higham 2005, Table 10.4 of "Functions of
 * Matrices"), b_k = (2m - k)! m! / ((2m)! k! (m - k)!) scaled so that b_m = 1. */
static const double lk_b3[4] = {120.0, 60.0, 12.0, 1.0};
static const double lk_b5[6] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
static const double lk_b7[8] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0,
                                56.0, 1.0};
static const double lk_b9[10] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0,
                                 30270240.0, 2162160.0, 110880.0, 3960.0, 90.0, 1.0};
static const double lk_b13[14] = {
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
    129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
    40840800.0, 960960.0, 16380.0, 182.0, 1.0};
/* theta_m of Higham 2005, Table 2.3 (unit roundoff 2^-53). */
static const double lk_theta[5] = {1.495585217958292e-2, 2.539398330063230e-1,
                                   9.504178996162932e-1, 2.097847961257068e0,
                                   5.371920351148152e0};

/* U, V of r_m for m in {3, 5, 7, 9}: V = sum_even b_k A^k, U = A sum_odd b_k A^(k-1). */
static void lk_pade_low(int n, const double *A, const double *b, int m, double *U, double *V)
{
    double pw[LK_LA_MAX * LK_LA_MAX];      /* A^(2i) */
    double tmp[LK_LA_MAX * LK_LA_MAX];
    double odd[LK_LA_MAX * LK_LA_MAX];     /* sum_odd b_k A^(k-1) */
    double A2[LK_LA_MAX * LK_LA_MAX];
    int nn = n * n, i, k;
    lk_mat_mul(n, A, A, A2);
    lk_mat_identity(n, pw);
    for (i = 0; i < nn; ++i) { V[i] = b[0] * pw[i]; odd[i] = b[1] * pw[i]; }
    for (k = 2; k <= m; k += 2) {
        lk_mat_mul(n, pw, A2, tmp);
        memcpy(pw, tmp, sizeof(double) * (size_t)nn);
        for (i = 0; i < nn; ++i) { V[i] += b[k] * pw[i]; odd[i] += b[k + 1] * pw[i]; }
    }
    lk_mat_mul(n, A, odd, U);
}

/* U, V of r_13 with Higham's evaluation scheme (6 matrix products). */
static void lk_pade13(int n, const double *A, double *U, double *V)
{
    const double *b = lk_b13;
    double A2[LK_LA_MAX * LK_LA_MAX], A4[LK_LA_MAX * LK_LA_MAX], A6[LK_LA_MAX * LK_LA_MAX];
    double W1[LK_LA_MAX * LK_LA_MAX], W2[LK_LA_MAX * LK_LA_MAX], Z[LK_LA_MAX * LK_LA_MAX];
    int nn = n * n, i;
    lk_mat_mul(n, A, A, A2);
    lk_mat_mul(n, A2, A2, A4);
    lk_mat_mul(n, A4, A2, A6);
    for (i = 0; i < nn; ++i) W1[i] = b[13] * A6[i] + b[11] * A4[i] + b[9] * A2[i];
    lk_mat_mul(n, A6, W1, Z);
    for (i = 0; i < nn; ++i) Z[i] += b[7] * A6[i] + b[5] * A4[i] + b[3] * A2[i];
    for (i = 0; i < n; ++i) Z[i * n + i] += b[1];
    lk_mat_mul(n, A, Z, U);
    for (i = 0; i < nn; ++i) W2[i] = b[12] * A6[i] + b[10] * A4[i] + b[8] * A2[i];
    lk_mat_mul(n, A6, W2, V);
    for (i = 0; i < nn; ++i) V[i] += b[6] * A6[i] + b[4] * A4[i] + b[2] * A2[i];
    for (i = 0; i < n; ++i) V[i * n + i] += b[0];
}

int lk_expm(int n, const double *A, double *E)
{
    double As[LK_LA_MAX * LK_LA_MAX], U[LK_LA_MAX * LK_LA_MAX], V[LK_LA_MAX * LK_LA_MAX];
    double Den[LK_LA_MAX * LK_LA_MAX], tmp[LK_LA_MAX * LK_LA_MAX];
    double norm;
    int nn, i, s = 0, rc;
    if (!LK_N_OK(n) || !A || !E || A == E) return LK_EARG;
    nn = n * n;
    for (i = 0; i < nn; ++i)
        if (!isfinite(A[i])) return LK_EARG;
    norm = lk_mat_norm1(n, A);
    memcpy(As, A, sizeof(double) * (size_t)nn);
    if (norm <= lk_theta[0]) lk_pade_low(n, As, lk_b3, 3, U, V);
    else if (norm <= lk_theta[1]) lk_pade_low(n, As, lk_b5, 5, U, V);
    else if (norm <= lk_theta[2]) lk_pade_low(n, As, lk_b7, 7, U, V);
    else if (norm <= lk_theta[3]) lk_pade_low(n, As, lk_b9, 9, U, V);
    else {
        if (norm > lk_theta[4]) {
            s = (int)ceil(log2(norm / lk_theta[4]));
            if (s < 0) s = 0;
            if (s > 1000) return LK_EARG;
            for (i = 0; i < nn; ++i) As[i] = ldexp(A[i], -s);   /* exact scaling by 2^-s */
        }
        lk_pade13(n, As, U, V);
    }
    for (i = 0; i < nn; ++i) { Den[i] = V[i] - U[i]; E[i] = V[i] + U[i]; }
    rc = lk_mat_solve(n, Den, E, n);
    if (rc != LK_OK) return rc;
    for (; s > 0; --s) {
        lk_mat_mul(n, E, E, tmp);
        memcpy(E, tmp, sizeof(double) * (size_t)nn);
    }
    return LK_OK;
}

/* ------------------------------------------------------------------ eigenvalues */

typedef struct { double re, im; } lk_cplx;

static lk_cplx lk_cmul(lk_cplx a, lk_cplx b)
{
    lk_cplx r;
    r.re = a.re * b.re - a.im * b.im;
    r.im = a.re * b.im + a.im * b.re;
    return r;
}

static lk_cplx lk_cdiv(lk_cplx a, lk_cplx b)
{
    lk_cplx r;
    double d = b.re * b.re + b.im * b.im;
    r.re = (a.re * b.re + a.im * b.im) / d;
    r.im = (a.im * b.re - a.re * b.im) / d;
    return r;
}

int lk_spectral_radius4(const double *A, double *rho)
{
    /* char. polynomial p(z) = z^4 + c[3] z^3 + c[2] z^2 + c[1] z + c[0] */
    double M[16], AM[16], c[4], bound = 1.0;
    lk_cplx z[4], seed = {0.4, 0.9};
    int i, k, it;
    if (!A || !rho) return LK_EARG;
    *rho = NAN;
    for (i = 0; i < 16; ++i)
        if (!isfinite(A[i])) return LK_EARG;
    memset(M, 0, sizeof M);                          /* M_0 = 0 */
    for (k = 1; k <= 4; ++k) {                       /* M_k = A M_(k-1) + c_(4-k+1) I */
        double tr = 0.0;
        lk_mat_mul(4, A, M, AM);
        if (k > 1)
            for (i = 0; i < 4; ++i) AM[i * 4 + i] += c[4 - k + 1];
        else
            for (i = 0; i < 4; ++i) AM[i * 4 + i] += 1.0;
        memcpy(M, AM, sizeof M);
        lk_mat_mul(4, A, M, AM);
        for (i = 0; i < 4; ++i) tr += AM[i * 4 + i];
        c[4 - k] = -tr / k;
    }
    for (i = 0; i < 4; ++i)
        if (fabs(c[i]) + 1.0 > bound) bound = fabs(c[i]) + 1.0;  /* Cauchy bound on |roots| */
    z[0].re = bound * 0.5; z[0].im = 0.0;
    z[0] = lk_cmul(z[0], seed);
    for (i = 1; i < 4; ++i) z[i] = lk_cmul(z[i - 1], seed);
    for (it = 0; it < 500; ++it) {
        double change = 0.0;
        for (i = 0; i < 4; ++i) {
            lk_cplx p = {1.0, 0.0}, q = {1.0, 0.0}, d;
            for (k = 3; k >= 0; --k) {               /* Horner */
                p = lk_cmul(p, z[i]);
                p.re += c[k];
            }
            for (k = 0; k < 4; ++k) {
                if (k == i) continue;
                d.re = z[i].re - z[k].re;
                d.im = z[i].im - z[k].im;
                q = lk_cmul(q, d);
            }
            if (q.re == 0.0 && q.im == 0.0) { q.re = 1e-300; }
            d = lk_cdiv(p, q);
            z[i].re -= d.re;
            z[i].im -= d.im;
            change += fabs(d.re) + fabs(d.im);
        }
        if (change <= 1e-12 * bound) break;   /* rho to ~1e-12: enough for rho < 1 */
    }
    *rho = 0.0;
    for (i = 0; i < 4; ++i) {
        double r = hypot(z[i].re, z[i].im);
        if (!(r <= *rho)) *rho = r;
    }
    return isfinite(*rho) ? LK_OK : LK_EARG;
}
