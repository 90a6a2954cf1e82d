/*
 * lk_linalg.h - small dense linear algebra for the lane-keeping controller core.
 *
 * Square matrices of order n <= LK_LA_MAX (4, 5, 6 or 7 here) are stored row-major in
 * plain double arrays: element (i, j) of an n x n matrix M is M[i * n + j]. No
 * allocation, no globals; every function works on caller-owned storage.
 *
 * Floating-point contraction (fused multiply-add) is switched off so that the sums
 * are evaluated in the order written, as the Python library evaluates them: GCC
 * contracts nothing in ISO C mode (-std=c99), clang honours the pragma below.
 */
#ifndef LK_LINALG_H
#define LK_LINALG_H

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

/** Largest matrix order handled (the 7 x 7 zero-order-hold matrix of lk_robust.c). */
#define LK_LA_MAX 7

/** Error codes shared by the core (0 is success). */
#define LK_OK 0
#define LK_EARG (-1)      /* a NULL pointer or a size out of range */
#define LK_ESINGULAR (-2) /* a singular matrix in a solve */
#define LK_ERANGE (-3)    /* a parameter outside its range */
#define LK_EDESIGN (-4)   /* no acceptable gain design */
#define LK_ESTATE (-5)    /* a malformed or foreign state */

/** C = A B (n x n); C must not alias A or B. */
int lk_mat_mul(int n, const double *A, const double *B, double *C);
/** y = M x (n x n times n); y must not alias x. */
int lk_mat_vec(int n, const double *M, const double *x, double *y);
/** y = x^T M (row vector times matrix), evaluated as numpy's x @ M. */
int lk_vec_mat(int n, const double *x, const double *M, double *y);
/** T = M^T; T must not alias M. */
int lk_mat_transpose(int n, const double *M, double *T);
/** M = I. */
int lk_mat_identity(int n, double *M);
/** Matrix 1-norm (largest absolute column sum). */
double lk_mat_norm1(int n, const double *M);

/**
 * LU factorisation with partial pivoting, in place: P M = L U, L unit lower.
 * piv[k] is the row swapped with row k at step k. Returns LK_ESINGULAR when a
 * pivot is exactly zero or not finite.
 */
int lk_lu_factor(int n, double *LU, int *piv);
/** Solve (P^T L U) X = B for nrhs right-hand sides; B is n x nrhs row-major, in place. */
int lk_lu_solve(int n, const double *LU, const int *piv, double *B, int nrhs);
/** Ainv = A^-1 by LU with partial pivoting (Ainv may alias nothing). */
int lk_mat_inverse(int n, const double *A, double *Ainv);
/** Solve A X = B in place of B (n x nrhs); A is left unchanged. nrhs <= LK_LA_MAX^2. */
int lk_mat_solve(int n, const double *A, double *B, int nrhs);

/**
 * Solve M x = b for a dense n x n system, n <= 16 (the 16-unknown Stein equation of
 * the Riccati refinement), by Gaussian elimination with partial pivoting; M and b
 * are overwritten (b by x). Returns LK_ESINGULAR for a zero or non-finite pivot.
 */
int lk_dense_solve(int n, double *M, double *b);

/**
 * Matrix exponential E = exp(A), n <= LK_LA_MAX.
 *
 * Scaling and squaring with a diagonal Pade approximant (Higham, "The scaling and
 * squaring method for the matrix exponential revisited", SIAM J. Matrix Anal. Appl.
 * 26(4), 2005): with theta_m the largest 1-norm for which the [m/m] Pade approximant
 * r_m has a backward error below the unit roundoff 2^-53,
 *   - if ||A||_1 <= theta_m for m in {3, 5, 7, 9}, E = r_m(A);
 *   - else A is scaled by 2^-s with s = max(0, ceil(log2(||A||_1 / theta_13))) and
 *     E = r_13(A / 2^s)^(2^s) by s squarings.
 * r_m(A) = (V - U)^-1 (V + U) with U the odd and V the even part of the numerator
 * polynomial sum_k b_k A^k. Returns LK_EARG for a non-finite A. The algorithm is
 * lkx_expm_pade of fmu_src/common/lk_expm.h (with the kernels above).
 */
int lk_expm(int n, const double *A, double *E);

/**
 * Spectral radius of a real 4 x 4 matrix: the characteristic polynomial by the
 * Faddeev-LeVerrier recursion, its four roots by the Weierstrass (Durand-Kerner)
 * iteration, then max |lambda|. Accurate to about sqrt(eps) for a double eigenvalue,
 * plenty for a stability test with a margin; *rho is NaN if A is not finite.
 */
int lk_spectral_radius4(const double *A, double *rho);

#endif
