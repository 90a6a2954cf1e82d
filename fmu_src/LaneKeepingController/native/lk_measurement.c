/*
 * lk_measurement.c - see lk_measurement.h. Each function follows its library counterpart
 * in lanekeep.control.measurement_safeguard in its order of floating-point operations.
 */
#include "lk_measurement.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

#define LK_MEAS_BETA 0.95
#define LK_MEAS_Q_FLOOR 0.05
#define LK_MEAS_BISECT 52
#define LK_MEAS_PI 3.14159265358979323846
/* room for any double in %.5f (309 integer digits at most) */
#define LK_MEAS_NUM 330

int lk_meas_bounds_check(const lk_meas_bounds *b, char *err, size_t errlen)
{
    return lk_meas_bounds_ranges(b, err, errlen);     /* generated: MeasurementBounds' ranges */
}

int lk_meas_size_check(const lk_meas_bounds *b, int n_s, int n_lat, char *err, size_t errlen)
{
    char msg[300];
    int n;
    if (!b) return LK_EARG;
    n = b->window + n_s + n_lat;
    if (n > LK_MEAS_HIST_MAX) {
        snprintf(msg, sizeof msg, "measurement safeguard: measurement_window + sensor_latency / "
                 "dt + robust_latency / dt gives %d steps of history; at most %d", n,
                 LK_MEAS_HIST_MAX);
        lk_copy_text(err, errlen, msg);
        return LK_ERANGE;
    }
    return LK_OK;
}

void lk_meas_memory_reset(lk_meas_memory *m, int n_lat, int n_s, int window)
{
    if (!m) return;
    memset(m, 0, sizeof *m);
    m->n_lat = n_lat < 0 ? 0 : (n_lat > LK_ROBUST_LAT_MAX ? LK_ROBUST_LAT_MAX : n_lat);
    m->n_s = n_s < 0 ? 0 : n_s;
    m->n_keep = window + m->n_s + m->n_lat;
    if (m->n_keep > LK_MEAS_HIST_MAX) m->n_keep = LK_MEAS_HIST_MAX;
}

int lk_meas_memory_check(const lk_meas_memory *m, int n_lat, int n_s, int window)
{
    lk_meas_memory ref;                  /* the sizes lk_meas_memory_reset gives */
    int cap = window + 1, k;
    if (!m || window < 1 || window > LK_MEAS_WINDOW_MAX) return 0;
    lk_meas_memory_reset(&ref, n_lat, n_s, window);
    if (m->n_lat != ref.n_lat || m->n_s != ref.n_s || m->n_keep != ref.n_keep
        || (m->has_f != 0 && m->has_f != 1) || m->n_heads < 0 || m->n_heads > cap
        || m->head_h < 0 || m->head_h >= cap || m->n_rates < 0 || m->n_rates > m->n_keep
        || m->head_r < 0 || (m->n_keep > 0 && m->head_r >= m->n_keep))
        return 0;
    if (!(m->f[2] >= 0.0) || !(m->f[3] >= 0.0) || !(m->s_phi >= 0.0) || !(m->nu[0] >= 0.0)
        || !(m->nu[1] >= 0.0))
        return 0;
    for (k = 0; k < 4; ++k) if (!isfinite(m->f[k])) return 0;
    for (k = 0; k < 3; ++k) if (!isfinite(m->rate_prev[k]) || !isfinite(m->nu[k])) return 0;
    for (k = 0; k <= LK_MEAS_WINDOW_MAX; ++k)
        if (!isfinite(m->heads[k]) || (m->head_valid[k] != 0 && m->head_valid[k] != 1)) return 0;
    for (k = 0; k < LK_MEAS_HIST_MAX; ++k) if (!isfinite(m->rates[k])) return 0;
    for (k = 0; k <= LK_ROBUST_LAT_MAX; ++k) if (!(m->J[k] >= 0.0) || !isfinite(m->J[k])) return 0;
    return 1;
}

/* marker_noise: (s_y, s_phi) of one marker, (M1). */
static void lk_marker_noise(double quality, double rng, double n_y, double n_phi, double d_s,
                            const lk_meas_bounds *mb, double *sy, double *sp)
{
    double q = quality > LK_MEAS_Q_FLOOR ? quality : LK_MEAS_Q_FLOOR;
    double fade = 1.0 - q, a_phi = mb->noise_ephi * fade, a_y = mb->noise_ey * fade;
    double shrt = rng > 0.0 ? mb->range_ref / rng : 1.0, s_phi, y;
    s_phi = (n_phi > a_phi ? n_phi : a_phi) / q * (shrt > 1.0 ? shrt : 1.0);
    y = (n_y > a_y ? n_y : a_y) / q;
    *sy = sqrt(y * y + d_s * d_s * s_phi * s_phi);
    *sp = s_phi;
}

/* MeasurementSafeguard._measure: 1 and (s_y, s_phi), or 0 with no usable marker. */
static int lk_measure(lk_meas_memory *m, const lk_meas_bounds *mb, double dt, double d_s,
                      const lk_meas_marker *left, const lk_meas_marker *right, double width,
                      double width_prev, const double *path, double vx, double out[2])
{
    double *nu = m->nu, n_phi, n_y, sy, sp;
    if (left && right) {
        double qm = 0.5 * (left->quality + right->quality);
        nu[0] = LK_MEAS_BETA * nu[0] + (1.0 - LK_MEAS_BETA) * qm * fabs(left->ephi - right->ephi);
        if (nu[2] != 0.0)
            nu[1] = LK_MEAS_BETA * nu[1] + (1.0 - LK_MEAS_BETA) * qm * fabs(width - width_prev);
        nu[2] = 1.0;
    } else {
        nu[2] = 0.0;
    }
    if (!path || (!left && !right)) return 0;
    n_phi = (0.5 * sqrt(LK_MEAS_PI)) * nu[0];
    n_y = (0.5 * sqrt(0.5 * LK_MEAS_PI)) * nu[1];
    if (left && right) {
        double ly, lp, ry, rp, q_sum = left->quality + right->quality, mu, nv;
        lk_marker_noise(left->quality, left->range, n_y, n_phi, d_s, mb, &ly, &lp);
        lk_marker_noise(right->quality, right->range, n_y, n_phi, d_s, mb, &ry, &rp);
        mu = q_sum > 0.0 ? left->quality / q_sum : 0.5;
        nv = 1.0 - mu;
        sy = sqrt(mu * mu * ly * ly + nv * nv * ry * ry);
        sp = sqrt(mu * mu * lp * lp + nv * nv * rp * rp);
    } else {
        const lk_meas_marker *k = left ? left : right;
        lk_marker_noise(k->quality, k->range, n_y, n_phi, d_s, mb, &sy, &sp);
    }
    m->s_phi = sp;
    out[0] = sy + vx * ((double)m->n_s * dt) * sp;
    out[1] = sp;
    return 1;
}

/* MeasurementSafeguard._filter, (M0): the filtered (e_y, e_phi) into out. */
static void lk_filter(lk_meas_memory *m, const lk_meas_bounds *mb, double dt, const double x[4],
                      const double *noise, double out[2])
{
    double ey, ephi, py, pp, ey_m, ephi_m, sq, py_m, pp_m, ry, rp;
    if (!m->has_f) {
        m->f[0] = x[0];
        m->f[1] = x[2];
        m->f[2] = noise ? noise[0] * noise[0] : 0.0;
        m->f[3] = noise ? noise[1] * noise[1] : 0.0;
        m->has_f = 1;
        out[0] = x[0];
        out[1] = x[2];
        return;
    }
    ey = m->f[0];
    ephi = m->f[1];
    py = m->f[2];
    pp = m->f[3];
    ey_m = ey + dt * (m->rate_prev[0] + m->rate_prev[1] * ephi);
    ephi_m = ephi + dt * m->rate_prev[2];
    sq = sqrt(py) + dt * fabs(m->rate_prev[1]) * sqrt(pp);
    py_m = sq * sq + mb->process_ey * mb->process_ey;
    pp_m = pp + mb->process_ephi * mb->process_ephi;
    if (!noise) {
        m->f[0] = ey_m;
        m->f[1] = ephi_m;
        m->f[2] = py_m;
        m->f[3] = pp_m;
    } else {
        ry = noise[0] * noise[0];
        rp = noise[1] * noise[1];
        if (ry == 0.0) {
            m->f[0] = x[0];
            m->f[2] = 0.0;
        } else {
            double g = py_m / (py_m + ry);
            m->f[0] = ey_m + g * (x[0] - ey_m);
            m->f[2] = (1.0 - g) * py_m;
        }
        if (rp == 0.0) {
            m->f[1] = x[2];
            m->f[3] = 0.0;
        } else {
            double g = pp_m / (pp_m + rp);
            m->f[1] = ephi_m + g * (x[2] - ephi_m);
            m->f[3] = (1.0 - g) * pp_m;
        }
    }
    out[0] = m->f[0];
    out[1] = m->f[1];
}

/* MeasurementSafeguard._evidence, (M5): the kept hypotheses d (0 first) into kept. */
static int lk_evidence(lk_meas_memory *m, const lk_meas_bounds *mb, double dt,
                       const double *path, double de_phi, int kept[LK_ROBUST_LAT_MAX + 1])
{
    int W = mb->window, n_lat = m->n_lat, n_s = m->n_s, cap = W + 1, d, i, n = 0, slot;
    double tol, lim, jmin;
    /* heads.append(m_k): the ring of W + 1 */
    if (m->n_heads < cap) {
        slot = (m->head_h + m->n_heads) % cap;
        ++m->n_heads;
    } else {
        slot = m->head_h;
        m->head_h = (m->head_h + 1) % cap;
    }
    m->head_valid[slot] = path != NULL;
    m->heads[slot] = path ? -path[1] : 0.0;
    if (n_lat && path && m->n_heads == cap && m->head_valid[m->head_h]
        && m->n_rates == m->n_keep) {
        double delta = -path[1] - m->heads[m->head_h];
        int L = m->n_rates;
        for (d = 0; d <= n_lat; ++d) {
            int lag = n_s + d;
            double acc = 0.0, res;
            for (i = L - W - lag; i < L - lag; ++i) acc += m->rates[(m->head_r + i) % m->n_keep];
            res = delta - dt * acc;
            m->J[d] = LK_MEAS_BETA * m->J[d] + res * res;
        }
    }
    /* rates.append(de_phi): the ring of n_keep */
    if (m->n_keep > 0) {
        if (m->n_rates < m->n_keep) {
            slot = (m->head_r + m->n_rates) % m->n_keep;
            ++m->n_rates;
        } else {
            slot = m->head_r;
            m->head_r = (m->head_r + 1) % m->n_keep;
        }
        m->rates[slot] = de_phi;
    }
    kept[n++] = 0;
    if (!n_lat) return n;
    tol = mb->latency_tol + 4.0 * m->s_phi;
    jmin = m->J[0];
    for (d = 1; d <= n_lat; ++d)
        if (m->J[d] < jmin) jmin = m->J[d];
    lim = jmin + tol * tol;
    for (d = 1; d <= n_lat; ++d)
        if (m->J[d] <= lim) kept[n++] = d;
    return n;
}

int lk_meas_observe(lk_meas_memory *m, lk_robust_memory *rmem, const lk_meas_bounds *mb,
                    const lk_robust_bounds *rb, int H, double dt, double d_s,
                    double quality_min, double range_min, const lk_meas_marker *left,
                    const lk_meas_marker *right, double width, double width_prev,
                    const double *path, const double x[4], double vx, const double *samples,
                    int n_samples, double lost_time, double c_now, lk_robust_step *ws,
                    lk_meas_step *ms)
{
    double noise[2], filt[2], vy, k, xf[4];
    int has_noise, kept[LK_ROBUST_LAT_MAX + 1], n_kept, n_before, n_lat_rows, i, j, n_out, rc;
    if (!m || !rmem || !mb || !rb || !x || !ws || !ms) return LK_EARG;
    if (left && !(left->quality >= quality_min && left->range >= range_min)) left = NULL;
    if (right && !(right->quality >= quality_min && right->range >= range_min)) right = NULL;
    vy = x[1] - vx * x[2];
    has_noise = lk_measure(m, mb, dt, d_s, left, right, width, width_prev, path, vx, noise);
    lk_filter(m, mb, dt, x, has_noise ? noise : NULL, filt);
    k = mb->sigmas;
    ms->sig[0] = k * sqrt(m->f[2]);
    ms->sig[1] = k * sqrt(m->f[3]);
    m->rate_prev[0] = vy;
    m->rate_prev[1] = vx;
    m->rate_prev[2] = x[3];
    n_kept = lk_evidence(m, mb, dt, path, x[3], kept);
    n_before = rmem->n_hist;
    if (filt[0] == x[0] && filt[1] == x[2]) {
        memcpy(xf, x, sizeof xf);
    } else {
        xf[0] = filt[0];
        xf[1] = vy + vx * filt[1];
        xf[2] = filt[1];
        xf[3] = x[3];
    }
    rc = lk_robust_observe(rmem, rb, H, dt, d_s, xf, vx, samples, n_samples,
                           path ? &path[2] : NULL, lost_time, (double)m->n_s * dt, c_now, ws);
    if (rc) return rc;
    /* keep the latency rows d in kept (rows 0 .. min(n_lat, history)), then the rest */
    n_lat_rows = 1 + (m->n_lat < n_before ? m->n_lat : n_before);
    n_out = 0;
    for (i = 0; i < ws->n_x; ++i) {
        int keep = i >= n_lat_rows;
        for (j = 0; j < n_kept && !keep; ++j) keep = kept[j] == i;
        if (!keep) continue;
        if (n_out != i) memcpy(ws->x[n_out], ws->x[i], sizeof ws->x[0]);
        ++n_out;
    }
    ws->n_x = n_out;
    ms->n_kept = n_kept;
    return LK_OK;
}

/* sqrt((1 - t_j)_+) of (M3) for every step j and hypothesis k (sh[j n_x + k]), the box
 * scaled to (sy, sp): t_j = eps + lambda^j (h_max - eps), h_max of h_extremes. */
static void lk_sh_table(const lk_robust_step *ws, int H, double sy, double sp, double wy,
                        double wp, const double *lamj, double epsilon, double *sh)
{
    int k, j, n_x = ws->n_x;
    for (k = 0; k < n_x; ++k) {
        double ay = fabs(ws->x[k][0]) - sy, ap = fabs(ws->x[k][2]) - sp;
        double ny = ay > 0.0 ? ay : 0.0, npp = ap > 0.0 ? ap : 0.0;
        double h_hi = 1.0 - wy * ny * ny - wp * npp * npp;
        for (j = 0; j < H; ++j) {
            double v = 1.0 - (epsilon + lamj[j] * (h_hi - epsilon));
            sh[j * n_x + k] = sqrt(v > 0.0 ? v : 0.0);
        }
    }
}

/* kappa+ of (M3) of a row whose q0 (w_y a_y^2 + w_phi a_phi^2) is q0, rr being
 * sqrt((1 - t_j)_+) - s rho of its step, hypothesis and model. */
static double lk_kappa_box(double q0, double rr)
{
    return q0 - (rr > 0.0 ? 1.0 : (rr < 0.0 ? -1.0 : 0.0)) * rr * rr;
}

/* One row al u^2 + 2 be u + ka <= 0 met into the running [*lmax, *umin] of (R4): -1 when
 * its interval is empty, else 1 when the interval does not contain [lo, hi] (the row
 * restricts), 0 when it does (a u-independent row that holds: an unbounded interval). */
static int lk_take_row(double al, double be, double ka, double lo, double hi, double *lmax,
                       double *umin)
{
    double disc, sq, a, b;
    if (!(al > 1e-18)) return ka <= 0.0 ? 0 : -1;
    disc = be * be - al * ka;
    if (disc < 0.0) return -1;
    sq = sqrt(disc);
    a = (-be - sq) / al;
    b = (-be + sq) / al;
    if (a > *lmax) *lmax = a;
    if (b < *umin) *umin = b;
    return a > lo || b < hi;
}

/* [lo, hi] clipped to the rows' [lmax, umin]: 1 and [*lower, *upper] when not empty. */
static int lk_clip(double lo, double hi, double lmax, double umin, double *lower,
                   double *upper)
{
    *lower = lo > lmax ? lo : lmax;
    *upper = hi < umin ? hi : umin;
    return *lower <= *upper;
}

/* (M3)'s interval on [lo, hi] for the whole box scaled by s over all n = 2 M H n_x rows
 * (row ((sign M + m) H + j) n_x + k: step j, model m, hypothesis k, q0 in t->hinge): 1 and
 * [*lower, *upper], or 0. Every row is visited and the rows whose interval does not
 * contain [lo, hi] are marked in flags. */
static int lk_box_interval(const lk_robust_rows *t, int n_x, int H, int n_models, double s,
                           const double *rho, const double *sh, double lo, double hi,
                           unsigned char *flags, double *lower, double *upper)
{
    double lmax = -INFINITY, umin = INFINITY;
    int sign, m, j, k, i = 0, ok = 1;
    for (sign = 0; sign < 2; ++sign) {
        for (m = 0; m < n_models; ++m) {
            for (j = 0; j < H; ++j) {
                const double *sh_j = sh + j * n_x;
                double s_rho = s * rho[m * H + j];
                for (k = 0; k < n_x; ++k, ++i) {
                    double ka = lk_kappa_box(t->hinge[i], sh_j[k] - s_rho);
                    int r = lk_take_row(t->alpha[i], t->beta[i], ka, lo, hi, &lmax, &umin);
                    if (r) flags[i >> 3] |= (unsigned char)(1u << (i & 7));
                    if (r < 0) ok = 0;
                }
            }
        }
    }
    return ok && lk_clip(lo, hi, lmax, umin, lower, upper);
}

/* (M3)'s interval as lk_box_interval over the n rows lk_compact kept (row i being step row
 * rows[i]), without flags: 1 and [*lower, *upper], or 0. */
static int lk_kept_interval(const lk_robust_rows *t, int n, const double *rows, int n_x, int H,
                            int n_models, double s, const double *rho, const double *sh,
                            double lo, double hi, double *lower, double *upper)
{
    double lmax = -INFINITY, umin = INFINITY;
    int i;
    for (i = 0; i < n; ++i) {
        int r = (int)rows[i], k = r % n_x, j = (r / n_x) % H, m = (r / (n_x * H)) % n_models;
        double ka = lk_kappa_box(t->hinge[i], sh[j * n_x + k] - s * rho[m * H + j]);
        if (lk_take_row(t->alpha[i], t->beta[i], ka, lo, hi, &lmax, &umin) < 0) return 0;
    }
    return lk_clip(lo, hi, lmax, umin, lower, upper);
}

/* Moves the flagged rows to the front of t->alpha, beta, hinge (q0), their step row numbers
 * (exact as doubles) into t->kappa (R4's rows are not needed once R4 is known feasible);
 * returns their count. */
static int lk_compact(lk_robust_rows *t, int n, const unsigned char *flags)
{
    int r, n_sub = 0;
    for (r = 0; r < n; ++r) {
        if (!(flags[r >> 3] & (1u << (r & 7)))) continue;
        t->alpha[n_sub] = t->alpha[r];
        t->beta[n_sub] = t->beta[r];
        t->hinge[n_sub] = t->hinge[r];
        t->kappa[n_sub] = (double)r;
        ++n_sub;
    }
    return n_sub;
}

/* rho of (M2) of every step j of model m (prediction rows X) into rho[j] for the box
 * (sy, sp). */
static void lk_meas_rho(const double *X, int H, double vx, double sy, double sp, double wy,
                        double wp, double *rho)
{
    int j, cols = 4 + H;
    for (j = 0; j < H; ++j) {
        const double *Xy = X + (2 * j) * cols, *Xp = X + (2 * j + 1) * cols;
        double A = Xy[0] * sy, B = (Xy[1] * vx + Xy[2]) * sp;
        double C = Xp[0] * sy, D = (Xp[1] * vx + Xp[2]) * sp;
        rho[j] = sqrt(wy * (A * A + B * B) + wp * (C * C + D * D)
                      + 2.0 * fabs(wy * A * B + wp * C * D));
    }
}

/* (M4): the largest share s of the box (bisection) for which the n_sub rows lk_compact
 * kept certify a command; [*lower, *upper] that share's interval (left as they are when
 * no share is). sh: lk_sh_table's work space. */
static double lk_meas_share(lk_robust_rows *t, const lk_robust_step *ws, const lk_meas_step *ms,
                            const lk_robust_terms *q, double epsilon, const double *rho,
                            int n_sub, double lo, double hi, double *sh, double *lower,
                            double *upper)
{
    double s_ok = 0.0, s_bad = 1.0;
    int it, H = t->H;
    for (it = 0; it < LK_MEAS_BISECT; ++it) {
        double mid = 0.5 * (s_ok + s_bad), l_m, u_m;
        lk_sh_table(ws, H, mid * ms->sig[0], mid * ms->sig[1], q->wy, q->wp, q->lamj, epsilon,
                    sh);
        if (lk_kept_interval(t, n_sub, t->kappa, ws->n_x, H, t->n_models, mid, rho, sh, lo, hi,
                             &l_m, &u_m)) {
            s_ok = mid;
            *lower = l_m;
            *upper = u_m;
        } else {
            s_bad = mid;
        }
    }
    return s_ok;
}

/* h_far of (M6): h at the present point of the whole error box around the estimate (the
 * first hypothesis) farthest from the centre. */
static double lk_meas_h_far(const lk_robust_step *ws, const lk_meas_step *ms,
                            const lk_robust_terms *q)
{
    double fy = fabs(ws->x[0][0]) + ms->sig[0], fp = fabs(ws->x[0][2]) + ms->sig[1];
    return 1.0 - q->wy * fy * fy - q->wp * fp * fp;
}

/* The interval on [lo, hi] of the n rows (lk_meas_rows) into which d_lim (delta* after R2)
 * is clipped: (M3) for the whole box when it holds d_lim (tier 1); else (R4) on the estimate
 * when it holds d_lim and h_far >= 0 (tier 0, M6: the box margin not applied; tier 1 when
 * the box is a point); else (M3) for the whole box (tier 1); else (R4) with (M4) the largest share of
 * the box certified (tier 2): 1 and [*lower, *upper] with res->tier and res->scale, or 0. */
static int lk_meas_interval(lk_robust_rows *t, const lk_robust_step *ws, const lk_meas_step *ms,
                            const lk_robust_terms *q, double epsilon, const double *rho, int n,
                            double lo, double hi, double d_lim, double *lower, double *upper,
                            lk_meas_result *res)
{
    double sh[LK_ROBUST_H_MAX * LK_ROBUST_HYP_MAX], low1 = lo, up1 = hi;
    unsigned char flags[LK_ROBUST_Q_MAX / 8 + 1];     /* rows restricting for the whole box */
    int H = t->H, n_x = ws->n_x, M = t->n_models, ok, ok1 = 0;
    int exact = ms->sig[0] == 0.0 && ms->sig[1] == 0.0;
    res->tier = 1;
    res->scale = 1.0;
    if (!exact) {                        /* (M3) for the whole box; flags: restricting rows */
        memset(flags, 0, (size_t)(n / 8 + 1));
        lk_sh_table(ws, H, ms->sig[0], ms->sig[1], q->wy, q->wp, q->lamj, epsilon, sh);
        ok1 = lk_box_interval(t, n_x, H, M, 1.0, rho, sh, lo, hi, flags, &low1, &up1);
        if (ok1 && low1 <= d_lim && d_lim <= up1) {
            *lower = low1;
            *upper = up1;
            return 1;
        }
    }
    ok = lk_robust_interval(t, n, lo, hi, lower, upper);   /* (R4) on the estimate */
    if (ok && exact) return 1;
    if (ok && *lower <= d_lim && d_lim <= *upper        /* (M6): the estimate certifies it */
        && lk_meas_h_far(ws, ms, q) >= 0.0) {           /* and the whole box is inside */
        res->tier = 0;
        res->scale = 0.0;
        return 1;
    }
    if (ok1) {                           /* (M3): d_lim clipped into the whole box's */
        *lower = low1;
        *upper = up1;
        return 1;
    }
    if (ok) {                            /* (M4): the largest share of the box certified */
        res->scale = lk_meas_share(t, ws, ms, q, epsilon, rho, lk_compact(t, n, flags), lo, hi,
                                   sh, lower, upper);
        res->tier = 2;
    }
    return ok;
}

int lk_meas_supervise(lk_robust_rows *t, const lk_robust_step *ws, const lk_meas_step *ms,
                      double delta_star, double vx, double delta_prev, double delta_max,
                      double rate_max, double e_ym, double e_phim, double gamma,
                      double epsilon, lk_meas_result *res)
{
    lk_robust_terms q;
    double lo, hi, d_lim, lower = 0.0, upper = 0.0;
    double rho[LK_ROBUST_MODELS * LK_ROBUST_H_MAX];
    int m, n;
    if (!t || !ws || !ms || !res || t->magic != LK_ROBUST_MAGIC) return LK_EARG;
    if (lk_robust_terms_of(t, ws, e_ym, e_phim, gamma, &q) != LK_OK) return LK_EARG;
    /* the rows of (R4) (as lk_robust_supervise), q0 into t->hinge, rho of (M2) */
    n = 2 * t->n_models * t->H * ws->n_x;
    for (m = 0; m < t->n_models; ++m) {
        const double *X = lk_robust_rows_at(t, vx, m);
        if (!X) return LK_ERANGE;
        lk_meas_rho(X, t->H, vx, ms->sig[0], ms->sig[1], q.wy, q.wp, rho + m * t->H);
        lk_robust_model_rows(t, X, m, ws, &q, epsilon, t->hinge);
    }
    /* (R2) */
    lk_robust_admissible(delta_star, delta_prev, delta_max, rate_max, t->dt, &lo, &hi,
                         &d_lim);
    res->h = q.h0;
    res->violation = 0.0;
    res->feasible = 1;
    if (lk_meas_interval(t, ws, ms, &q, epsilon, rho, n, lo, hi, d_lim, &lower, &upper,
                         res)) {
        double d = d_lim > upper ? upper : (d_lim < lower ? lower : d_lim);
        res->delta = d;
        res->lower = lower;
        res->upper = upper;
        res->active = d != d_lim;
        return LK_OK;
    }
    lk_robust_least_violating(t, n, lo, hi, d_lim, &res->delta, &res->violation);
    res->lower = res->upper = NAN;
    res->feasible = 0;
    res->active = res->delta != d_lim;
    res->tier = 3;
    res->scale = 0.0;
    return LK_OK;
}

int lk_meas_message(const lk_meas_result *r, const lk_meas_step *ms, char *buf, size_t n)
{
    char t1[LK_MEAS_NUM], t2[LK_MEAS_NUM], t3[LK_MEAS_NUM], t4[LK_MEAS_NUM];
    if (!r || !ms || !buf || n == 0) return 0;
    if (r->tier == 0) {
        snprintf(buf, n, "measurement safeguard: box margin not applied: the estimate certifies "
                 "%s rad, the whole error box (sigma_y=%s m, sigma_phi=%s rad) does not",
                 lk_fmt_f(t1, sizeof t1, 5, r->delta), lk_fmt_f(t2, sizeof t2, 3, ms->sig[0]),
                 lk_fmt_f(t3, sizeof t3, 4, ms->sig[1]));
        return 1;
    }
    if (r->tier == 2 && r->active) {
        snprintf(buf, n, "measurement safeguard: no command certified for the whole error box "
                 "(sigma_y=%s m, sigma_phi=%s rad); %s rad certified for %s %% of it",
                 lk_fmt_f(t1, sizeof t1, 3, ms->sig[0]), lk_fmt_f(t2, sizeof t2, 4, ms->sig[1]),
                 lk_fmt_f(t3, sizeof t3, 5, r->delta), lk_fmt_f(t4, sizeof t4, 0, 100.0 * r->scale));
        return 1;
    }
    if (r->tier == 3) {
        snprintf(buf, n, "measurement safeguard: no admissible command keeps the barrier "
                 "condition (h=%s); least-violating command %s rad (violation %.3g)",
                 lk_fmt_f(t1, sizeof t1, 4, r->h), lk_fmt_f(t2, sizeof t2, 5, r->delta),
                 r->violation);
        return 1;
    }
    return 0;
}

size_t lk_meas_struct_size(int which)
{
    switch (which) {
    case 0: return sizeof(lk_meas_memory);
    case 1: return sizeof(lk_meas_bounds);
    case 2: return sizeof(lk_meas_result);
    default: return 0;
    }
}
