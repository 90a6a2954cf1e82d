/* The plant's camera (see bp_plant.h): lanekeep.world.camera.Camera, the ideal marker
 * polynomials fitted over camera_range, then noise, dropout, outages and latency. */
#include "bp_plant.h"

#include <math.h>
#include <string.h>

#include "bp_rng.h"

#define MIN_FIT_POINTS 8
#define MIN_FIT_SPAN 5.0

/* lanekeep.world.lsq.line_fit: (a1, a0) of the least-squares line, sums in index order. */
static void line_fit(const double *x, const double *y, int n, double *a1, double *a0)
{
    double sx = 0.0, sy = 0.0, mx, my, sxx = 0.0, sxy = 0.0;
    int i;
    for (i = 0; i < n; i++) {
        sx += x[i];
        sy += y[i];
    }
    mx = sx / (double)n;
    my = sy / (double)n;
    for (i = 0; i < n; i++) {
        double dx = x[i] - mx;
        sxx += dx * dx;
        sxy += dx * (y[i] - my);
    }
    *a1 = sxy / sxx;
    *a0 = my - *a1 * mx;
}

/* lanekeep.world.lsq.cubic_terms: (a2, a3) of r ~ a2 x^2 + a3 x^3, Cramer's rule. */
static void cubic_terms(const double *x, const double *r, int n, double *a2, double *a3)
{
    double s4 = 0.0, s5 = 0.0, s6 = 0.0, t2 = 0.0, t3 = 0.0, det;
    int i;
    for (i = 0; i < n; i++) {
        double x2 = x[i] * x[i];
        double x3 = x2 * x[i];
        s4 += x2 * x2;
        s5 += x2 * x3;
        s6 += x3 * x3;
        t2 += x2 * r[i];
        t3 += x3 * r[i];
    }
    det = s4 * s6 - s5 * s5;
    *a2 = (t2 * s6 - s5 * t3) / det;
    *a3 = (s4 * t3 - s5 * t2) / det;
}

/* Camera._ideal: the marker polynomials before noise (valid 0: not in view). */
static void ideal(const bp_model *m, const bp_truth *po, bp_marker out[2])
{
    const bp_params *p = &m->p;
    double half = 0.5 * p->lane_width;
    int side;
    if (p->model == 0) {
        double xs[BP_CAM_MAX], kap[BP_CAM_MAX], c, dc, base, s0 = po->s + p->d_s;
        int n = (int)ceil((p->camera_range + 1e-9 - 0.0) / 0.5), i;
        if (n > BP_CAM_MAX) {
            n = BP_CAM_MAX;     /* not reached: camera_range <= 200 m gives 401 */
        }
        for (i = 0; i < n; i++) {
            xs[i] = (double)i * 0.5;
            kap[i] = bp_road_curvature(&m->road, s0 + xs[i]);
        }
        line_fit(xs, kap, n, &dc, &c);
        base = -po->e_y - p->d_s * po->e_phi;
        for (side = 0; side < 2; side++) {
            out[side].valid = 1;
            out[side].ey = base + (side == 0 ? half : -half);
            out[side].ephi = -po->e_phi;
            out[side].c = c;
            out[side].dc = dc;
        }
        return;
    }
    {
        double cpsi = cos(po->psi), spsi = sin(po->psi);
        double cx = po->X + p->d_s * cpsi, cy = po->Y + p->d_s * spsi;
        double X[BP_CAM_MAX], Y[BP_CAM_MAX], sth[BP_CAM_MAX], cth[BP_CAM_MAX];
        int n = (int)ceil(((p->camera_range + 5.0) - (-2.0)) / 0.5), i;
        if (n > BP_CAM_MAX) {
            n = BP_CAM_MAX;     /* not reached: camera_range <= 200 m gives 414 */
        }
        for (i = 0; i < n; i++) {
            double th;
            bp_road_point_clipped(&m->road, po->s + (-2.0 + (double)i * 0.5), &X[i], &Y[i], &th);
            sth[i] = sin(th);
            cth[i] = cos(th);
        }
        for (side = 0; side < 2; side++) {
            double sh = side == 0 ? half : -half;
            double kx[BP_CAM_MAX], ky[BP_CAM_MAX], nx[BP_CAM_MAX], ny[BP_CAM_MAX];
            double lo = INFINITY, hi = -INFINITY, nmax = 0.0, a0, a1, a2, a3;
            int nk = 0, nn = 0;
            for (i = 0; i < n; i++) {
                double mx = X[i] - sh * sth[i], my = Y[i] + sh * cth[i];
                double lx = (mx - cx) * cpsi + (my - cy) * spsi;
                double ly = -(mx - cx) * spsi + (my - cy) * cpsi;
                if (lx >= 0.0 && lx <= p->camera_range && fabs(ly) <= m->fov_tan * lx + 2.5) {
                    kx[nk] = lx;
                    ky[nk] = ly;
                    nk++;
                    lo = lx < lo ? lx : lo;
                    hi = lx > hi ? lx : hi;
                }
                if (fabs(lx) <= 1.0) {
                    nx[nn] = lx;
                    ny[nn] = ly;
                    nn++;
                    nmax = fabs(ly) > nmax ? fabs(ly) : nmax;
                }
            }
            if (nk < MIN_FIT_POINTS || hi - lo < MIN_FIT_SPAN || nn < 3 || nmax > 10.0) {
                out[side].valid = 0;
                out[side].ey = out[side].ephi = out[side].c = out[side].dc = 0.0;
                continue;
            }
            line_fit(nx, ny, nn, &a1, &a0);
            for (i = 0; i < nk; i++) {
                ky[i] = ky[i] - a0 - a1 * kx[i];
            }
            cubic_terms(kx, ky, nk, &a2, &a3);
            out[side].valid = 1;
            out[side].ey = a0;
            out[side].ephi = a1;
            out[side].c = 2.0 * a2;
            out[side].dc = 6.0 * a3;
        }
    }
}

int bp_camera_measure(const bp_model *m, bp_state *st, const bp_truth *po,
                      bp_marker *left, bp_marker *right)
{
    const bp_params *p;
    bp_marker seen[2], got[2];
    double quality = 1.0, p_drop, gain;
    uint64_t mc;
    int i, side, cap;
    if (m == NULL || st == NULL || po == NULL || left == NULL || right == NULL) {
        return BP_EARG;
    }
    p = &m->p;
    for (i = 0; i < p->outage_n; i++) {
        if (p->outage_start[i] <= po->s && po->s <= p->outage_end[i]
            && p->outage_quality[i] < quality) {
            quality = p->outage_quality[i];
        }
    }
    p_drop = 1.0 - (1.0 - p->dropout) * quality;
    gain = quality > 0.0 ? 1.0 / quality : 0.0;
    ideal(m, po, seen);
    mc = (uint64_t)st->cam_count;
    st->cam_count += 1;
    for (side = 0; side < 2; side++) {
        double n0 = bp_normal(m->noise_key, 6u * mc + 3u * (uint64_t)side + 0u);
        double n1 = bp_normal(m->noise_key, 6u * mc + 3u * (uint64_t)side + 1u);
        double n2 = bp_normal(m->noise_key, 6u * mc + 3u * (uint64_t)side + 2u);
        int drop = bp_uniform(m->drop_key, 2u * mc + (uint64_t)side) < p_drop;
        memset(&got[side], 0, sizeof got[side]);
        if (!seen[side].valid || drop || quality <= 0.0) {
            continue;
        }
        got[side].valid = 1;
        got[side].ey = seen[side].ey + gain * p->noise_ey * n0;
        got[side].ephi = seen[side].ephi + gain * p->noise_ephi * n1;
        got[side].c = seen[side].c + gain * p->noise_c * n2;
        got[side].dc = seen[side].dc;
        got[side].quality = quality;
        got[side].range = p->camera_range;
    }
    /* deque(maxlen = latency_n + 1): append, report the oldest */
    cap = m->latency_n + 1;
    if (st->buf_len < cap) {
        int at = (st->buf_head + st->buf_len) % cap;
        st->buf[at][0] = got[0];
        st->buf[at][1] = got[1];
        st->buf_len += 1;
    } else {
        st->buf[st->buf_head][0] = got[0];
        st->buf[st->buf_head][1] = got[1];
        st->buf_head = (st->buf_head + 1) % cap;
    }
    *left = st->buf[st->buf_head][0];
    *right = st->buf[st->buf_head][1];
    return BP_OK;
}

