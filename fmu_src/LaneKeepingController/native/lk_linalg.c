/*
 * lk_linalg.c - see lk_linalg.h.
 */
#include "lk_linalg.h"
#include "lk_expm.h"

#include <math.h>
#include <string.h>

#define LK_N_OK(n) ((n) >= 1 && (n) <= LK_LA_MAX)

/* the shared kernels hold every order this core uses */
typedef char lk_la_fits[(LK_LA_MAX <= LKX_N_MAX) ? 1 : -1];

int lk_mat_mul(int n, const double *A, const double *B, double *C)
{
    if (!LK_N_OK(n) || !A || !B || !C || C == A || C == B) return LK_EARG;
    lkx_mat_mul(n, A, B, C);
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
    if (!LK_N_OK(n) || !M) return LK_EARG;
    lkx_mat_identity(n, M);
    return LK_OK;
}

double lk_mat_norm1(int n, const double *M)
{
    if (!LK_N_OK(n) || !M) return NAN;
    return lkx_mat_norm1(n, M);
}

int lk_lu_factor(int n, double *LU, int *piv)
{
    if (!LK_N_OK(n) || !LU || !piv) return LK_EARG;
    return lkx_lu_factor(n, LU, piv);
}

int lk_lu_solve(int n, const double *LU, const int *piv, double *B, int nrhs)
{
    int k;
    if (!LK_N_OK(n) || !LU || !piv || !B || nrhs < 1) return LK_EARG;
    for (k = 0; k < n; ++k)
        if (piv[k] < k || piv[k] >= n) return LK_EARG;
    lkx_lu_solve(n, LU, piv, B, nrhs);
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

/* Higham 2005's scaling and squaring with Pade approximants (lk_expm.h, fmu_src/common). */
int lk_expm(int n, const double *A, double *E)
{
    if (!LK_N_OK(n) || !A || !E || A == E) return LK_EARG;
    return lkx_expm_pade(n, A, E);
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
