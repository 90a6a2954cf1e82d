/*
 * lk_robust.c - see lk_robust.h. Each function follows its library counterpart in
 * lanekeep.control.robust_safeguard line by line, in its order of operations (NumPy's
 * matrix products are BLAS sums here written in index order: the same to rounding).
 */
#include "lk_robust.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

/* Python's round(x) for a float: half to even. */
static double lk_r_round(double x)
{
    double r = round(x);
    if (fabs(x - r) == 0.5) r = 2.0 * round(x / 2.0);
    return r;
}

int lk_robust_bounds_check(const lk_robust_bounds *b, char *err, size_t errlen)
{
    return lk_robust_bounds_ranges(b, err, errlen);   /* generated: RobustBounds' ranges */
}

int lk_robust_horizon_steps(const lk_robust_bounds *b, double dt)
{
    double H;
    if (!b || !(dt > 0.0)) return -1;
    H = lk_r_round(b->horizon / dt);
    return H < 1.0 ? 1 : (H > 1e6 ? 1000000 : (int)H);
}

int lk_robust_latency_steps(const lk_robust_bounds *b, double dt)
{
    double n;
    if (!b || !(dt > 0.0)) return -1;
    n = lk_r_round(b->latency / dt);
    return n > 1e6 ? 1000000 : (int)n;
}

int lk_robust_models(const lk_vehicle_params *v, const lk_robust_bounds *b,
                     lk_vehicle_params out[LK_ROBUST_MODELS])
{
    int n = 0, i, j;
    if (!v || !b || !out) return -1;
    out[n++] = *v;
    for (i = 0; i < 2; ++i)
        for (j = 0; j < 2; ++j) {
            double c = b->stiffness[i], m = b->mass[j];
            lk_vehicle_params w = *v;
            if (c == 1.0 && m == 1.0) continue;
            w.Caf = v->Caf * c;
            w.Car = v->Car * c;
            w.m = v->m * m;
            w.Iz = v->Iz * m;
            out[n++] = w;
        }
    return n;
}

/* Grid indices of prepare(v_low, v_high): i_lo .. i_lo + n - 1. */
static void lk_grid_indices(double v_step, double v_low, double v_high, int *i_lo, int *n)
{
    double lo = floor(v_low / v_step), hi = floor(v_high / v_step) + 1.0;
    if (lo < 1.0) lo = 1.0;
    *i_lo = (int)lo;
    *n = hi >= lo ? (int)(hi - lo) + 1 : 0;
}

int lk_robust_size_check(const lk_vehicle_params *v, double dt, const lk_robust_bounds *b,
                         double v_low, double v_high, char *err, size_t errlen)
{
    char msg[400];
    lk_vehicle_params models[LK_ROBUST_MODELS];
    int H, n_lat, n_models, i_lo, n_grid;
    double need;
    if (!v || !b) return LK_EARG;
    if (!(dt > 0.0) || !(v_low > 0.0) || !(v_high >= v_low) || !isfinite(v_high)) {
        lk_copy_text(err, errlen, "robust safeguard: dt and the speed range must be positive");
        return LK_ERANGE;
    }
    H = lk_robust_horizon_steps(b, dt);
    n_lat = lk_robust_latency_steps(b, dt);
    if (H > LK_ROBUST_H_MAX) {
        snprintf(msg, sizeof msg, "robust safeguard: robust_horizon / dt gives %d prediction "
                 "steps; this build holds at most %d (LK_ROBUST_H_MAX)", H, LK_ROBUST_H_MAX);
        lk_copy_text(err, errlen, msg);
        return LK_ERANGE;
    }
    if (n_lat > LK_ROBUST_LAT_MAX) {
        snprintf(msg, sizeof msg, "robust safeguard: robust_latency / dt gives %d latency "
                 "hypotheses; this build holds at most %d (LK_ROBUST_LAT_MAX)", n_lat,
                 LK_ROBUST_LAT_MAX);
        lk_copy_text(err, errlen, msg);
        return LK_ERANGE;
    }
    n_models = lk_robust_models(v, b, models);
    lk_grid_indices(b->v_step, v_low, v_high, &i_lo, &n_grid);
    need = ((double)n_grid + 3.0) * (double)n_models
           * (2.0 * H * (4.0 + H) + 4.0 * H);
    if (need > (double)LK_ROBUST_ROWS_MAX) {
        snprintf(msg, sizeof msg, "robust safeguard: the prediction rows need %.0f doubles "
                 "(%d grid speeds + 3 spare, %d models, %d steps); this build holds at most %ld "
                 "(LK_ROBUST_ROWS_MAX): shorten robust_horizon or narrow v_min..v_max", need,
                 n_grid, n_models, H, (long)LK_ROBUST_ROWS_MAX);
        lk_copy_text(err, errlen, msg);
        return LK_ERANGE;
    }
    return LK_OK;
}

/* C = A B for 4 x 4 A and 4 x n B (row-major, n columns). */
static void lk_mul4n(const double *A, const double *B, int n, double *C)
{
    int i, j, k;
    for (i = 0; i < 4; ++i)
        for (j = 0; j < n; ++j) {
            double s = 0.0;
            for (k = 0; k < 4; ++k) s += A[i * 4 + k] * B[k * n + j];
            C[i * n + j] = s;
        }
}

int lk_robust_prediction_rows(const lk_vehicle_params *v, double vx, double dt, int H,
                              double *X, double *g, double *e)
{
    double Ao[16], Bo[4], Do[4], M[49], Ed[49], A[16], B[4], D[4], E[4];
    double Phi[16], S[16], T[16], W[4 * LK_ROBUST_H_MAX], TW[4 * LK_ROBUST_H_MAX];
    int i, j, k, r, cols = 4 + H;
    if (!v || !X || !g || !e || H < 1 || H > LK_ROBUST_H_MAX) return LK_EARG;
    if (lk_continuous_model(v, vx, Ao, Bo, Do, NULL, 0)) return LK_ERANGE;
    memset(M, 0, sizeof M);
    for (i = 0; i < 4; ++i) {
        for (j = 0; j < 4; ++j) M[i * 7 + j] = Ao[i * 4 + j] * dt;
        M[i * 7 + 4] = Bo[i] * dt;
        M[i * 7 + 5] = Do[i] * dt;
    }
    M[1 * 7 + 6] = (1.0 / v->m) * dt;             /* the force column, [0, 1/m, 0, 0] */
    if (lk_expm(7, M, Ed)) return LK_EDESIGN;
    for (i = 0; i < 4; ++i) {
        for (j = 0; j < 4; ++j) A[i * 4 + j] = Ed[i * 7 + j];
        B[i] = Ed[i * 7 + 4];
        D[i] = Ed[i * 7 + 5];
        E[i] = Ed[i * 7 + 6];
    }
    memset(X, 0, sizeof(double) * (size_t)(2 * H * cols));
    lk_mat_identity(4, Phi);
    memset(S, 0, sizeof S);
    memset(W, 0, sizeof(double) * (size_t)(4 * H));
    for (j = 1; j <= H; ++j) {
        lk_mat_mul(4, A, S, T);                     /* S_j = A S_{j-1} + I */
        for (k = 0; k < 16; ++k) S[k] = T[k];
        for (k = 0; k < 4; ++k) S[k * 4 + k] += 1.0;
        lk_mat_mul(4, A, Phi, T);                   /* A^j */
        memcpy(Phi, T, sizeof Phi);
        lk_mul4n(A, W, H, TW);                      /* column l: A^(j-1-l) D */
        memcpy(W, TW, sizeof(double) * (size_t)(4 * H));
        for (k = 0; k < 4; ++k) W[k * H + (j - 1)] = D[k];
        for (r = 0; r < 2; ++r) {
            int row = 2 * (j - 1) + r, si = r == 0 ? 0 : 2;
            double sb = 0.0, se = 0.0;
            for (k = 0; k < 4; ++k) X[row * cols + k] = Phi[si * 4 + k];
            for (k = 0; k < H; ++k) X[row * cols + 4 + k] = W[si * H + k];
            for (k = 0; k < 4; ++k) sb += S[si * 4 + k] * B[k];
            for (k = 0; k < 4; ++k) se += S[si * 4 + k] * E[k];
            g[row] = sb;
            e[row] = se;
        }
    }
    return LK_OK;
}

static double *lk_slot(lk_robust_rows *t, int slot, int model)
{
    return t->data + ((size_t)slot * (size_t)t->n_models + (size_t)model) * (size_t)t->stride;
}

/* The rows of grid index i (vx = i v_step) into slot: each model's X, g and f = e F. */
static int lk_fill_slot(lk_robust_rows *t, int slot, int i)
{
    int m, k, H = t->H, rc;
    double vx = (double)i * t->bounds.v_step, F = t->bounds.lateral_force;
    for (m = 0; m < t->n_models; ++m) {
        double *X = lk_slot(t, slot, m), *g = X + 2 * H * (4 + H), *f = g + 2 * H;
        if ((rc = lk_robust_prediction_rows(&t->models[m], vx, t->dt, H, X, g, f))) return rc;
        for (k = 0; k < 2 * H; ++k) f[k] = f[k] * F;
    }
    return LK_OK;
}

int lk_robust_prepare(lk_robust_rows *t, const lk_vehicle_params *v, double dt,
                      const lk_robust_bounds *b, double v_low, double v_high, char *err,
                      size_t errlen)
{
    int rc, s;
    if (!t || !v || !b) return LK_EARG;
    t->magic = 0;
    if ((rc = lk_vehicle_check(v, err, errlen))) return rc;
    if ((rc = lk_robust_bounds_check(b, err, errlen))) return rc;
    if ((rc = lk_robust_size_check(v, dt, b, v_low, v_high, err, errlen))) return rc;
    t->vehicle = *v;
    t->dt = dt;
    t->v_low = v_low;
    t->v_high = v_high;
    t->bounds = *b;
    t->H = lk_robust_horizon_steps(b, dt);
    t->n_models = lk_robust_models(v, b, t->models);
    lk_grid_indices(b->v_step, v_low, v_high, &t->i_lo, &t->n_grid);
    t->stride = 2 * t->H * (4 + t->H) + 4 * t->H;
    t->spare_index[0] = t->spare_index[1] = -1;
    t->spare_next = 0;
    t->interp_valid = 0;
    for (s = 0; s < t->n_grid; ++s)
        if ((rc = lk_fill_slot(t, s, t->i_lo + s))) {
            lk_copy_text(err, errlen, "robust safeguard: the prediction rows failed (matrix "
                                      "exponential)");
            return LK_EDESIGN;
        }
    t->magic = LK_ROBUST_MAGIC;
    return LK_OK;
}

static int lk_same_vehicle(const lk_vehicle_params *a, const lk_vehicle_params *b)
{
    return a->m == b->m && a->Iz == b->Iz && a->lf == b->lf && a->lr == b->lr
        && a->Caf == b->Caf && a->Car == b->Car && a->steering_ratio == b->steering_ratio;
}

int lk_robust_ready(const lk_robust_rows *t, const lk_vehicle_params *v, double dt,
                    const lk_robust_bounds *b, double v_low, double v_high)
{
    const lk_robust_bounds *a;
    if (!t || !v || !b || t->magic != LK_ROBUST_MAGIC) return 0;
    a = &t->bounds;
    return lk_same_vehicle(&t->vehicle, v) && t->dt == dt && t->v_low == v_low
        && t->v_high == v_high && a->stiffness[0] == b->stiffness[0]
        && a->stiffness[1] == b->stiffness[1] && a->mass[0] == b->mass[0]
        && a->mass[1] == b->mass[1] && a->lateral_force == b->lateral_force
        && a->horizon == b->horizon && a->latency == b->latency
        && a->heading_error == b->heading_error && a->v_step == b->v_step
        && a->grid == b->grid;
}

/* The slot of grid index i: the table's, else a spare one (computed now, as the library's
 * _rows_at_index computes an index it has not seen). -1 on failure. */
static int lk_slot_of_index(lk_robust_rows *t, int i)
{
    int s;
    if (i >= t->i_lo && i < t->i_lo + t->n_grid) return i - t->i_lo;
    for (s = 0; s < 2; ++s)
        if (t->spare_index[s] == i) return t->n_grid + s;
    s = t->spare_next;
    t->spare_next = 1 - s;
    t->spare_index[s] = -1;
    if (lk_fill_slot(t, t->n_grid + s, i)) return -1;
    t->spare_index[s] = i;
    return t->n_grid + s;
}

/* RobustBarrier.rows(vx): the slot of the rows at vx (interpolated into the last slot). */
static int lk_rows_at(lk_robust_rows *t, double vx)
{
    double q, w, fl;
    int i, a, b, m, k, n_in = t->n_grid + 2;
    if (t->interp_valid && t->interp_vx == vx) return n_in;
    if (!(vx > 0.0) || !isfinite(vx)) return -1;
    q = vx / t->bounds.v_step;
    fl = floor(q);
    i = fl < 1.0 ? 1 : (int)fl;
    w = q - (double)i;
    a = lk_slot_of_index(t, i);
    if (a < 0) return -1;
    t->interp_valid = 0;
    if (w == 0.0) {
        for (m = 0; m < t->n_models; ++m)
            memcpy(lk_slot(t, n_in, m), lk_slot(t, a, m), sizeof(double) * (size_t)t->stride);
    } else {
        b = lk_slot_of_index(t, i + 1);
        if (b < 0) return -1;
        if (a >= t->n_grid && t->spare_index[a - t->n_grid] != i) {   /* a was reused */
            a = lk_slot_of_index(t, i);
            if (a < 0) return -1;
        }
        for (m = 0; m < t->n_models; ++m) {
            const double *p = lk_slot(t, a, m), *r = lk_slot(t, b, m);
            double *o = lk_slot(t, n_in, m);
            for (k = 0; k < t->stride; ++k) o[k] = (1.0 - w) * p[k] + w * r[k];
        }
    }
    t->interp_vx = vx;
    t->interp_valid = 1;
    return n_in;
}

void lk_robust_memory_reset(lk_robust_memory *m, int n_lat)
{
    if (!m) return;
    memset(m, 0, sizeof *m);
    m->n_lat = n_lat < 0 ? 0 : (n_lat > LK_ROBUST_LAT_MAX ? LK_ROBUST_LAT_MAX : n_lat);
}

int lk_robust_observe(lk_robust_memory *mem, const lk_robust_bounds *b, int H, double dt,
                      double d_s, const double x[4], double vx, const double *samples,
                      int n_samples, const double *path, double lost_time, double t_comp,
                      double c_now, lk_robust_step *ws)
{
    double vy, c0, e, shifts[3], T;
    int n_shift = 0, d, k, j, n;
    if (!mem || !b || !x || !ws || H < 1 || H > LK_ROBUST_H_MAX) return LK_EARG;
    /* the curvature samples */
    if (samples && n_samples > 0) {
        ws->n_c = n_samples < H ? n_samples : H;
        for (k = 0; k < ws->n_c; ++k) ws->c[k] = samples[k];
    } else if (path) {                     /* Eq. (2): the camera's curvature */
        double slope = path[1] * vx * dt;
        ws->n_c = H;
        for (k = 0; k < H; ++k) ws->c[k] = path[0] + slope * (double)k;
    } else {
        ws->n_c = 1;
        ws->c[0] = c_now;
    }
    c0 = ws->c[0];                         /* c_future[0], or c_now without samples */
    /* _hypotheses: d = 0 .. min(n_lat, history) */
    vy = x[1] - vx * x[2];
    memcpy(ws->x[0], x, sizeof ws->x[0]);
    ws->n_x = 1;
    if (mem->n_lat) {
        n = mem->n_lat < mem->n_hist ? mem->n_lat : mem->n_hist;
        for (d = 1; d <= n; ++d) {
            double e_y = x[0], e_phi = x[2];
            for (j = mem->n_hist - d; j < mem->n_hist; ++j) {     /* oldest first */
                const double *h = mem->hist[(mem->head + j) % mem->n_lat];
                e_y += dt * (h[0] + h[1] * e_phi);
                e_phi += dt * h[2];
            }
            ws->x[ws->n_x][0] = e_y;
            ws->x[ws->n_x][1] = vy + vx * e_phi;
            ws->x[ws->n_x][2] = e_phi;
            ws->x[ws->n_x][3] = x[3];
            ++ws->n_x;
        }
        {
            double *slot;
            if (mem->n_hist < mem->n_lat) {
                slot = mem->hist[(mem->head + mem->n_hist) % mem->n_lat];
                ++mem->n_hist;
            } else {
                slot = mem->hist[mem->head];
                mem->head = (mem->head + 1) % mem->n_lat;
            }
            slot[0] = vy;
            slot[1] = vx;
            slot[2] = x[3];
        }
    }
    /* heading hypotheses: the camera geometry and the declared bound */
    e = b->heading_error;
    shifts[n_shift++] = d_s * c0;
    if (e > 0.0) {
        shifts[n_shift++] = e;
        shifts[n_shift++] = -e;
    }
    T = (path ? 0.0 : lost_time) + t_comp;
    for (k = 0; k < n_shift; ++k) {
        double gk = shifts[k];
        if (gk == 0.0) continue;
        ws->x[ws->n_x][0] = x[0] + vx * T * gk;
        ws->x[ws->n_x][1] = x[1] + vx * gk;
        ws->x[ws->n_x][2] = x[2] + gk;
        ws->x[ws->n_x][3] = x[3] + 0.0;
        ++ws->n_x;
    }
    return LK_OK;
}

/* V(u) of (R5) over the n quadratics, rows added in order (the library's grid of points:
 * a (rows, grid) array summed over its rows). */
static double lk_violation(const double *al, const double *be, const double *ka, int n,
                           double u)
{
    double s = 0.0, u2 = u * u;
    int r;
    for (r = 0; r < n; ++r) {
        double q = al[r] * u2 + 2.0 * be[r] * u + ka[r];
        s += q > 0.0 ? q : 0.0;
    }
    return s;
}

/* NumPy's pairwise summation (what np.sum does along a contiguous axis): blocks of at
 * most 128 summed with 8 accumulators, longer arrays split in halves (a multiple of 8). */
static double lk_pairwise_sum(const double *a, long n)
{
    if (n < 8) {
        double res = 0.0;
        long i;
        for (i = 0; i < n; ++i) res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8], res;
        long i;
        int j;
        for (j = 0; j < 8; ++j) r[j] = a[j];
        for (i = 8; i < n - (n % 8); i += 8)
            for (j = 0; j < 8; ++j) r[j] += a[i + j];
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; ++i) res += a[i];
        return res;
    } else {
        long n2 = n / 2;
        n2 -= n2 % 8;
        return lk_pairwise_sum(a, n2) + lk_pairwise_sum(a + n2, n - n2);
    }
}

/* V(u) at one point as the library evaluates it there (a (rows, 1) array summed over its
 * rows: NumPy sums that contiguous axis pairwise; on a grid it adds row by row). */
static double lk_violation_at(lk_robust_rows *t, int n, double u)
{
    double u2 = u * u;
    int r;
    for (r = 0; r < n; ++r) {
        double q = t->alpha[r] * u2 + 2.0 * t->beta[r] * u + t->kappa[r];
        t->hinge[r] = q > 0.0 ? q : 0.0;
    }
    return lk_pairwise_sum(t->hinge, n);
}

/* numpy.linspace(a, b, n), n >= 2. */
static void lk_linspace(double a, double b, int n, double *y)
{
    double div = (double)(n - 1), delta = b - a, step = delta / div;
    int i;
    if (step == 0.0)
        for (i = 0; i < n; ++i) y[i] = (double)i / div * delta + a;
    else
        for (i = 0; i < n; ++i) y[i] = (double)i * step + a;
    y[n - 1] = b;
}

/* _least_violating: (R5) on a grid over [lo, hi], refined once; ties to the point nearest
 * d_lim. */
static void lk_least_violating(lk_robust_rows *t, int n, double lo, double hi,
                               double d_lim, double *u_out, double *v_out)
{
    double u[1001], best_u = d_lim, best_v, a = lo, b = hi;
    int pass, k, n_g = t->bounds.grid;
    best_v = lk_violation_at(t, n, d_lim);
    for (pass = 0; pass < 2; ++pass) {
        double best_key = 0.0, vi = 0.0, w;
        int i = -1;
        lk_linspace(a, b, n_g, u);
        for (k = 0; k < n_g; ++k) {
            double vk = lk_violation(t->alpha, t->beta, t->kappa, n, u[k]);
            double key = vk + 1e-12 * fabs(u[k] - d_lim);
            if (i < 0 || key < best_key) {          /* argmin: the first smallest */
                i = k;
                best_key = key;
                vi = vk;
            }
        }
        if (vi < best_v - 1e-12 || (fabs(vi - best_v) <= 1e-12
                                    && fabs(u[i] - d_lim) < fabs(best_u - d_lim))) {
            best_u = u[i];
            best_v = vi;
        }
        w = (b - a) / (double)(n_g - 1);
        a = best_u - w > lo ? best_u - w : lo;
        b = best_u + w < hi ? best_u + w : hi;
        if (b <= a) break;
    }
    *u_out = best_u;
    *v_out = best_v;
}

int lk_robust_terms_of(const lk_robust_rows *t, const lk_robust_step *ws, double e_ym,
                       double e_phim, double gamma, lk_robust_terms *q)
{
    double lam;
    int H = t->H, n_x = ws->n_x, j, k;
    if (n_x < 1 || n_x > LK_ROBUST_HYP_MAX || ws->n_c < 1 || ws->n_c > LK_ROBUST_H_MAX)
        return LK_EARG;
    /* quadratics: the samples extended with the last to H */
    for (k = 0; k < H; ++k) q->cz[k] = k < ws->n_c ? ws->c[k] : ws->c[ws->n_c - 1];
    q->wy = 1.0 / pow(e_ym, 2.0);
    q->wp = 1.0 / pow(e_phim, 2.0);
    for (k = 0; k < n_x; ++k)
        q->hk[k] = 1.0 - q->wy * (ws->x[k][0] * ws->x[k][0])
                   - q->wp * (ws->x[k][2] * ws->x[k][2]);
    q->h0 = q->hk[0];
    lam = 1.0 - gamma * t->dt;
    for (j = 0; j < H; ++j) {
        double sg = lam > 0.0 ? 1.0 : (lam < 0.0 ? -1.0 : 0.0);
        q->lamj[j] = sg * pow(fabs(lam), (double)(j + 1));
    }
    return LK_OK;
}

/* rows in the library's order: sign, model, step, hypothesis. a = X [x; c] + f: the
 * curvature part is the same for every hypothesis and the state part for both force
 * signs, so each is summed once (the library's BLAS product sums them in its own
 * order: the same to rounding) */
void lk_robust_model_rows(lk_robust_rows *t, const double *X, int m, const lk_robust_step *ws,
                          const lk_robust_terms *q, double epsilon, double *hinge)
{
    int H = t->H, n_x = ws->n_x, cols = 4 + H, j, k, sign;
    const double *g = X + 2 * H * cols, *f = g + 2 * H;
    double wy = q->wy, wp = q->wp;
    for (j = 0; j < H; ++j) {
        const double *Xy = X + (2 * j) * cols, *Xp = X + (2 * j + 1) * cols;
        double gy = g[2 * j], gp = g[2 * j + 1], fy = f[2 * j], fp = f[2 * j + 1];
        double al = wy * gy * gy + wp * gp * gp, cy = 0.0, cp = 0.0;
        int c, i0 = (m * H + j) * n_x, i1 = ((t->n_models + m) * H + j) * n_x;
        for (c = 0; c < H; ++c) { cy += Xy[4 + c] * q->cz[c]; cp += Xp[4 + c] * q->cz[c]; }
        for (k = 0; k < n_x; ++k) {
            const double *x = ws->x[k];
            double sy = Xy[0] * x[0] + Xy[1] * x[1] + Xy[2] * x[2] + Xy[3] * x[3] + cy;
            double sp = Xp[0] * x[0] + Xp[1] * x[1] + Xp[2] * x[2] + Xp[3] * x[3] + cp;
            double tj = epsilon + q->lamj[j] * (q->hk[k] - epsilon);
            for (sign = 0; sign < 2; ++sign) {
                double ay = sign ? sy + -fy : sy + fy, ap = sign ? sp + -fp : sp + fp;
                double q0 = wy * ay * ay + wp * ap * ap;
                int i = (sign ? i1 : i0) + k;
                t->alpha[i] = al;
                t->beta[i] = wy * ay * gy + wp * ap * gp;
                if (hinge) hinge[i] = q0;
                t->kappa[i] = (q0 - 1.0) + tj;
            }
        }
    }
}

void lk_robust_admissible(double delta_star, double delta_prev, double delta_max,
                          double rate_max, double dt, double *lo, double *hi, double *d_lim)
{
    double step = rate_max * dt;
    *lo = -delta_max > delta_prev - step ? -delta_max : delta_prev - step;
    *hi = delta_max < delta_prev + step ? delta_max : delta_prev + step;
    if (*lo > *hi) {
        double c = delta_prev < delta_max ? delta_prev : delta_max;
        *lo = *hi = -delta_max > c ? -delta_max : c;
    }
    *d_lim = delta_star > *hi ? *hi : (delta_star < *lo ? *lo : delta_star);
}

int lk_robust_interval(const lk_robust_rows *t, int n, double lo, double hi, double *lower,
                       double *upper)
{
    double lmax = -INFINITY, umin = INFINITY;
    int k, ok = 1, dep_any = 0;
    *lower = lo;
    *upper = hi;
    for (k = 0; k < n; ++k) {
        if (t->alpha[k] > 1e-18) dep_any = 1;
        else if (!(t->kappa[k] <= 0.0)) ok = 0;
    }
    if (!ok || !dep_any) return ok;
    for (k = 0; k < n; ++k) {
        double al = t->alpha[k], be = t->beta[k], disc, sq, a, b;
        if (!(al > 1e-18)) continue;
        disc = be * be - al * t->kappa[k];
        if (disc < 0.0) return 0;
        sq = sqrt(disc);
        a = (-be - sq) / al;
        b = (-be + sq) / al;
        if (a > lmax) lmax = a;
        if (b < umin) umin = b;
    }
    *lower = lo > lmax ? lo : lmax;
    *upper = hi < umin ? hi : umin;
    return *lower <= *upper;
}

int lk_robust_supervise(lk_robust_rows *t, const lk_robust_step *ws, double delta_star,
                        double vx, double delta_prev, double delta_max, double rate_max,
                        double e_ym, double e_phim, double gamma, double epsilon,
                        lk_robust_result *res)
{
    lk_robust_terms q;
    double lo, hi, d_lim, lower, upper;
    int slot, m, n;
    if (!t || !ws || !res || t->magic != LK_ROBUST_MAGIC) return LK_EARG;
    if (lk_robust_terms_of(t, ws, e_ym, e_phim, gamma, &q) != LK_OK) return LK_EARG;
    slot = lk_rows_at(t, vx);
    if (slot < 0) return LK_ERANGE;
    n = 2 * t->n_models * t->H * ws->n_x;
    for (m = 0; m < t->n_models; ++m)
        lk_robust_model_rows(t, lk_slot(t, slot, m), m, ws, &q, epsilon, NULL);
    /* (R2) */
    lk_robust_admissible(delta_star, delta_prev, delta_max, rate_max, t->dt, &lo, &hi,
                         &d_lim);
    res->h = q.h0;
    /* (R4) */
    if (lk_robust_interval(t, n, lo, hi, &lower, &upper)) {
        double d = d_lim > upper ? upper : (d_lim < lower ? lower : d_lim);
        res->delta = d;
        res->lower = lower;
        res->upper = upper;
        res->feasible = 1;
        res->active = d != d_lim;
        res->violation = 0.0;
        return LK_OK;
    }
    lk_least_violating(t, n, lo, hi, d_lim, &res->delta, &res->violation);
    res->lower = res->upper = NAN;
    res->feasible = 0;
    res->active = res->delta != d_lim;
    return LK_OK;
}

/* For the measurement-robust safeguard (lk_measurement.c), which builds its own rows on
 * these prediction rows. */
const double *lk_robust_rows_at(lk_robust_rows *t, double vx, int model)
{
    int slot;
    if (!t || t->magic != LK_ROBUST_MAGIC || model < 0 || model >= t->n_models) return NULL;
    slot = lk_rows_at(t, vx);
    return slot < 0 ? NULL : lk_slot(t, slot, model);
}

void lk_robust_least_violating(lk_robust_rows *t, int n, double lo, double hi, double d_lim,
                               double *u, double *v)
{
    lk_least_violating(t, n, lo, hi, d_lim, u, v);
}

size_t lk_robust_struct_size(int which)
{
    switch (which) {
    case 0: return sizeof(lk_robust_rows);
    case 1: return sizeof(lk_robust_memory);
    case 2: return sizeof(lk_robust_bounds);
    case 3: return sizeof(lk_robust_step);
    case 4: return sizeof(lk_robust_result);
    default: return 0;
    }
}
