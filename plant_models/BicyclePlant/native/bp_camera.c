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

/* Camera._ideal without a global pose: Eq. (2) fitted to the road ahead, the
 * least-squares line (dc, c) through kappa at s + d_s + xs, xs = arange(0, range, 0.5);
 * the offsets -e_y - d_s e_phi +- half the lane width. */
static void ideal_from_curvature(const bp_model *m, const bp_truth *po, bp_marker out[2])
{
    const bp_params *p = &m->p;
    double half = 0.5 * p->lane_width;
    double xs[BP_CAM_MAX], kap[BP_CAM_MAX], c, dc, base, s0 = po->s + p->d_s;
    int n = (int)ceil((p->camera_range + 1e-9 - 0.0) / 0.5), i, side;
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
}

/* The road's centre line at ss = s + arange(-2, range + 5, 0.5) (Road.points) and the
 * camera's pose: the lens at (X, Y) + d_s (cos psi, sin psi). */
typedef struct {
    double X[BP_CAM_MAX], Y[BP_CAM_MAX], sth[BP_CAM_MAX], cth[BP_CAM_MAX];
    int n;
    double cx, cy, cpsi, spsi;
} road_view;

static void sample_road(const bp_model *m, const bp_truth *po, road_view *v)
{
    const bp_params *p = &m->p;
    int i;
    v->cpsi = cos(po->psi);
    v->spsi = sin(po->psi);
    v->cx = po->X + p->d_s * v->cpsi;
    v->cy = po->Y + p->d_s * v->spsi;
    v->n = (int)ceil(((p->camera_range + 5.0) - (-2.0)) / 0.5);
    if (v->n > BP_CAM_MAX) {
        v->n = BP_CAM_MAX;      /* not reached: camera_range <= 200 m gives 414 */
    }
    for (i = 0; i < v->n; i++) {
        double th;
        bp_road_point_clipped(&m->road, po->s + (-2.0 + (double)i * 0.5), &v->X[i], &v->Y[i],
                              &th);
        v->sth[i] = sin(th);
        v->cth[i] = cos(th);
    }
}

/* One marker's points in the camera frame: (mx, my) = (X, Y) + sh (-sin th, cos th),
 * (lx, ly) its rotation by -psi about the lens; kept (k) those in view (0 <= lx <= range,
 * |ly| <= fov_tan lx + 2.5, with their lx span lo .. hi) and near (n) those with
 * |lx| <= 1 (with the largest |ly|, nmax). */
typedef struct {
    double kx[BP_CAM_MAX], ky[BP_CAM_MAX], nx[BP_CAM_MAX], ny[BP_CAM_MAX];
    int nk, nn;
    double lo, hi, nmax;
} marker_points;

static void select_points(const bp_model *m, const road_view *v, double sh, marker_points *q)
{
    int i;
    q->lo = INFINITY;
    q->hi = -INFINITY;
    q->nmax = 0.0;
    q->nk = 0;
    q->nn = 0;
    for (i = 0; i < v->n; i++) {
        double mx = v->X[i] - sh * v->sth[i], my = v->Y[i] + sh * v->cth[i];
        double lx = (mx - v->cx) * v->cpsi + (my - v->cy) * v->spsi;
        double ly = -(mx - v->cx) * v->spsi + (my - v->cy) * v->cpsi;
        if (lx >= 0.0 && lx <= m->p.camera_range && fabs(ly) <= m->fov_tan * lx + 2.5) {
            q->kx[q->nk] = lx;
            q->ky[q->nk] = ly;
            q->nk++;
            q->lo = lx < q->lo ? lx : q->lo;
            q->hi = lx > q->hi ? lx : q->hi;
        }
        if (fabs(lx) <= 1.0) {
            q->nx[q->nn] = lx;
            q->ny[q->nn] = ly;
            q->nn++;
            q->nmax = fabs(ly) > q->nmax ? fabs(ly) : q->nmax;
        }
    }
}

/* One marker's polynomial, or valid 0 when not in view (e.g. the car left the road): the
 * offset and heading (a0, a1) where the camera measures best, at the lens (x = 0), by the
 * line through the near points; the curvature terms of Eq. (1), c = 2 a2, dc = 6 a3, by
 * least squares of the rest ly - a0 - a1 lx over what is in view. */
static void fit_marker(marker_points *q, bp_marker *out)
{
    double a0, a1, a2, a3;
    int i;
    if (q->nk < MIN_FIT_POINTS || q->hi - q->lo < MIN_FIT_SPAN || q->nn < 3
        || q->nmax > 10.0) {
        out->valid = 0;
        out->ey = out->ephi = out->c = out->dc = 0.0;
        return;
    }
    line_fit(q->nx, q->ny, q->nn, &a1, &a0);
    for (i = 0; i < q->nk; i++) {
        q->ky[i] = q->ky[i] - a0 - a1 * q->kx[i];
    }
    cubic_terms(q->kx, q->ky, q->nk, &a2, &a3);
    out->valid = 1;
    out->ey = a0;
    out->ephi = a1;
    out->c = 2.0 * a2;
    out->dc = 6.0 * a3;
}

/* Camera._ideal: the marker polynomials before noise (valid 0: not in view). */
static void ideal(const bp_model *m, const bp_truth *po, bp_marker out[2])
{
    double half = 0.5 * m->p.lane_width;
    road_view v;
    marker_points q;
    int side;
    if (m->p.model == 0) {
        ideal_from_curvature(m, po, out);
        return;
    }
    sample_road(m, po, &v);
    for (side = 0; side < 2; side++) {
        select_points(m, &v, side == 0 ? half : -half, &q);
        fit_marker(&q, &out[side]);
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

