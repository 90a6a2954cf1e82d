/* Roads and speed profiles (see bp_road.h; the library: src/lanekeep/world/road.py). */
#include "bp_road.h"
#include "lk_repr.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void say(char *why, size_t n, const char *msg)
{
    if (why != NULL && n > 0) {
        snprintf(why, n, "%s", msg);
    }
}

void bp_repr(double v, char *buf, size_t n)
{
    if (buf != NULL && n > 0) {
        lk_shortest_repr(buf, n, v);
    }
}

int bp_check_range(const char *name, double v, double low, double high, int low_open,
                   int high_open, char *why, size_t nwhy)
{
    int lo_ok = isinf(low) && low < 0 ? 1 : (low_open ? v > low : v >= low);
    int hi_ok = isinf(high) && high > 0 ? 1 : (high_open ? v < high : v <= high);
    if (isfinite(v) && lo_ok && hi_ok) {
        return BP_OK;
    }
    if (why != NULL && nwhy > 0) {                /* lk_repr.h: the controller's message too */
        int lo_unb = isinf(low) && low < 0, hi_unb = isinf(high) && high > 0;
        lk_range_message(why, nwhy, name == NULL ? "value" : name, v, !lo_unb, low, !hi_unb,
                         high, low_open, high_open);
    }
    return BP_ERANGE;
}

/* The j with xp[j] <= x < xp[j + 1] (numpy's binary_search_with_guess), for
 * xp[0] <= x < xp[n - 1]. */
static int bracket(double x, const double *xp, int n)
{
    int lo = 0, hi = n - 1;
    while (hi - lo > 1) {
        int mid = lo + (hi - lo) / 2;
        if (xp[mid] <= x) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

double bp_interp(double x, const double *xp, const double *fp, int n)
{
    int j;
    double slope, r;
    if (xp == NULL || fp == NULL || n < 1) {
        return NAN;
    }
    if (n == 1) {
        return fp[0];           /* numpy: left, right and the value are all fp[0] */
    }
    if (isnan(x)) {
        return x;
    }
    if (x > xp[n - 1]) {
        return fp[n - 1];
    }
    if (x < xp[0]) {
        return fp[0];
    }
    if (x == xp[n - 1]) {
        return fp[n - 1];
    }
    j = bracket(x, xp, n);
    if (x == xp[j]) {
        return fp[j];
    }
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    r = slope * (x - xp[j]) + fp[j];
    if (isnan(r)) {
        r = slope * (x - xp[j + 1]) + fp[j + 1];
        if (isnan(r) && fp[j] == fp[j + 1]) {
            r = fp[j];
        }
    }
    return r;
}

/* The grid's s_i of np.linspace(0, grid_end, grid_n + 1). */
static double grid_s(const bp_road *road, int i)
{
    return i == road->grid_n ? road->grid_end : (double)i * road->grid_step + 0.0;
}

/* np.interp on the grid (x within [0, grid_end]): the grid is uniform, so the bracket
 * comes from x / step, corrected to numpy's. */
static double grid_interp(const bp_road *road, double x, const double *fp)
{
    int n = road->grid_n, j;
    double slope, r, xj, xj1;
    if (isnan(x)) {
        return x;
    }
    if (x >= road->grid_end) {
        return fp[n];           /* x > end: right value; x == end: fp[n] */
    }
    if (x < 0.0) {
        return fp[0];
    }
    j = (int)(x / road->grid_step);
    if (j > n - 1) {
        j = n - 1;
    }
    while (j > 0 && grid_s(road, j) > x) {
        j--;
    }
    while (j < n - 1 && grid_s(road, j + 1) <= x) {
        j++;
    }
    xj = grid_s(road, j);
    xj1 = grid_s(road, j + 1);
    if (x == xj) {
        return fp[j];
    }
    slope = (fp[j + 1] - fp[j]) / (xj1 - xj);
    r = slope * (x - xj) + fp[j];
    if (isnan(r)) {
        r = slope * (x - xj1) + fp[j + 1];
        if (isnan(r) && fp[j] == fp[j + 1]) {
            r = fp[j];
        }
    }
    return r;
}

/* i = clip(searchsorted(sp, s, side="right") - 1, 0, n - 1). */
static int segment(const bp_road *road, double s)
{
    int lo = 0, hi = road->n;       /* count of sp <= s, by bisection */
    while (lo < hi) {
        int mid = lo + (hi - lo) / 2;
        if (road->s[mid] <= s) {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    lo -= 1;
    if (lo < 0) {
        lo = 0;
    }
    if (lo > road->n - 1) {
        lo = road->n - 1;
    }
    return lo;
}

double bp_road_curvature(const bp_road *road, double s)
{
    int i, j;
    double span, w;
    if (road == NULL || road->n < 1) {
        return NAN;
    }
    i = segment(road, s);
    j = i + 1 < road->n - 1 ? i + 1 : road->n - 1;
    span = road->s[j] - road->s[i];
    w = span > 0 ? (s - road->s[i]) / span : 0.0;
    if (w < 0.0) {
        w = 0.0;
    }
    if (w > 1.0) {
        w = 1.0;
    }
    if (s < 0) {
        return road->kappa[0];
    }
    return road->kappa[i] + w * (road->kappa[j] - road->kappa[i]);
}

double bp_road_heading(const bp_road *road, double s)
{
    int i, j;
    double ds, k0, span, slope;
    if (road == NULL || road->n < 1) {
        return NAN;
    }
    i = segment(road, s);
    ds = s - road->s[i];
    k0 = road->kappa[i];
    j = i + 1 < road->n - 1 ? i + 1 : road->n - 1;
    span = road->s[j] - road->s[i];
    slope = (span > 0 && j > i) ? (road->kappa[j] - road->kappa[i]) / span : 0.0;
    if (j > i ? ds <= span : 1) {
        return road->cum[i] + k0 * ds + 0.5 * slope * (ds * ds);
    }
    return road->cum[j] + road->kappa[j] * (ds - span);
}

/* Road.__post_init__'s breakpoint checks: s starts at 0 and does not decrease, kappa is
 * finite with |kappa| <= 1 1/m, breakpoint by breakpoint (s[i] before kappa[i]). */
static int check_breakpoints(const double *s, const double *kappa, int n, char *why,
                             size_t nwhy)
{
    int i;
    for (i = 0; i < n; i++) {
        if (!isfinite(s[i]) || (i == 0 && s[0] != 0.0) || (i > 0 && s[i] < s[i - 1])) {
            if (why != NULL && nwhy > 0) {
                char v[40];
                bp_repr(s[i], v, sizeof v);
                snprintf(why, nwhy, "s_points must start at 0 and not decrease, got s[%d] = %s",
                         i, v);
            }
            return BP_ETABLE;
        }
        if (!isfinite(kappa[i]) || fabs(kappa[i]) > 1.0) {
            if (why != NULL && nwhy > 0) {
                char v[40];
                bp_repr(kappa[i], v, sizeof v);
                snprintf(why, nwhy, "kappa_points must be finite with |kappa| <= 1 1/m, got "
                         "kappa[%d] = %s", i, v);
            }
            return BP_ETABLE;
        }
    }
    return BP_OK;
}

/* The grid's interval count n = ceil(length / ds) for a length in [1, 1e6] m, or BP_ECAP
 * when its n + 1 points do not fit this build. */
static int grid_size(double length, int *gn, char *why, size_t nwhy)
{
    int rc = bp_check_range("length", length, 1.0, 1e6, 0, 0, why, nwhy);
    if (rc) {
        return rc;
    }
    *gn = (int)ceil(length / BP_GRID_DS);
    if (*gn + 1 > BP_GRID_MAX) {
        if (why != NULL && nwhy > 0) {
            snprintf(why, nwhy, "road_length %g m needs %d grid points, more than the %d of "
                     "this build (roads up to %g m)", length, *gn + 1, BP_GRID_MAX,
                     (BP_GRID_MAX - 1) * BP_GRID_DS);
        }
        return BP_ECAP;
    }
    return BP_OK;
}

/* The breakpoints and the exact heading at each (Road.heading's cum, the running sum of
 * seg = 0.5 (kappa[i] + kappa[i-1]) (s[i] - s[i-1]), cum[0] = 0). */
static void store_breakpoints(bp_road *road, const double *s, const double *kappa, int n)
{
    int i;
    road->n = n;
    road->cum[0] = 0.0;
    for (i = 0; i < n; i++) {
        road->s[i] = s[i];
        road->kappa[i] = kappa[i];
        if (i > 0) {
            road->cum[i] = road->cum[i - 1]
                + 0.5 * (kappa[i] + kappa[i - 1]) * (s[i] - s[i - 1]);
        }
    }
}

/* np.linspace(0, gn ds, gn + 1): step = (gn ds) / gn, the last point exactly gn ds. */
static void set_grid(bp_road *road, double length, int gn)
{
    double stop = (double)gn * BP_GRID_DS;
    double step = stop / (double)gn;
    road->length = length;
    road->grid_n = gn;
    road->grid_step = step;
    road->grid_end = stop;
}

/* cumulative_simpson(f, x=s, initial=0) in place on `out` (which first holds f on the
 * grid): interval i from the points i, i+1, i+2 (scipy's h1 formula) when i is even and
 * not the last, else from i+1, i, i-1 (h2, the reversed grid); `out` then holds the
 * running sums. out[i + 1] overwrites f[i + 1] only after the last use but two, which are
 * kept in f_im1, f_i. dx[k] = s[k+1] - s[k] as np.diff takes it. */
static void cumulative_simpson(const bp_road *road, double *out)
{
    int i, gn = road->grid_n;
    double acc = 0.0, f_im1 = 0.0, f_i = out[0];
    out[0] = 0.0;
    for (i = 0; i < gn; i++) {
        double x21, x32, x31, r31, r32, rr, f1, f2, f3, sub;
        double f_ip1 = out[i + 1];
        if (i % 2 == 0 && i < gn - 1) {
            x21 = grid_s(road, i + 1) - grid_s(road, i);
            x32 = grid_s(road, i + 2) - grid_s(road, i + 1);
            f1 = f_i;
            f2 = f_ip1;
            f3 = out[i + 2];
        } else {
            x21 = grid_s(road, i + 1) - grid_s(road, i);
            x32 = grid_s(road, i) - grid_s(road, i - 1);
            f1 = f_ip1;
            f2 = f_i;
            f3 = f_im1;
        }
        x31 = x21 + x32;
        r31 = x21 / x31;
        r32 = x21 / x32;
        rr = r31 * r32;
        sub = x21 / 6 * ((3 - r31) * f1 + (3 + rr + r31) * f2 + (-rr) * f3);
        acc = acc + sub;
        f_im1 = f_i;
        f_i = f_ip1;
        out[i + 1] = acc;
    }
}

/* The centre line X(s), Y(s) on the grid: the integrals of f = cos theta (X) and
 * sin theta (Y), theta = bp_road_heading, by cumulative_simpson. */
static void integrate_centre_line(bp_road *road)
{
    int i;
    for (i = 0; i <= road->grid_n; i++) {
        double th = bp_road_heading(road, grid_s(road, i));
        road->X[i] = cos(th);
        road->Y[i] = sin(th);
    }
    cumulative_simpson(road, road->X);
    cumulative_simpson(road, road->Y);
}

int bp_road_init(bp_road *road, const double *s, const double *kappa, int n, double length,
                 char *why, size_t nwhy)
{
    int rc, gn = 0;
    if (road == NULL || s == NULL || kappa == NULL) {
        say(why, nwhy, "bp_road_init: NULL argument");
        return BP_EARG;
    }
    if (n < 1 || n > BP_TABLE_MAX) {
        if (why != NULL && nwhy > 0) {
            snprintf(why, nwhy, "a road needs 1 to %d breakpoints, got %d", BP_TABLE_MAX, n);
        }
        return n < 1 ? BP_ETABLE : BP_ECAP;
    }
    rc = check_breakpoints(s, kappa, n, why, nwhy);
    if (rc == BP_OK) {
        rc = grid_size(length, &gn, why, nwhy);
    }
    if (rc) {
        return rc;
    }
    store_breakpoints(road, s, kappa, n);
    set_grid(road, length, gn);
    integrate_centre_line(road);
    return BP_OK;
}

/* The arc's signed curvature direction / radius, or BP_ERANGE when direction is not +-1. */
static int arc_curvature(int direction, double radius, double *kap, char *why, size_t nwhy)
{
    if (direction != 1 && direction != -1) {
        if (why != NULL && nwhy > 0) {
            snprintf(why, nwhy, "direction must be +1 (left) or -1 (right), got %d", direction);
        }
        return BP_ERANGE;
    }
    *kap = (double)direction / radius;
    return BP_OK;
}

/* The checks of an arc of radius `radius` turning `direction` that starts at s0 (a clothoid:
 * after a transition of *transition m, when not NULL) on a road `length` m long, in this
 * order; BP_OK and its curvature in *kap, else the first failure (the reason in why). */
static int arc_start(double s0, const double *transition, double radius, int direction,
                     double length, double *kap, char *why, size_t nwhy)
{
    int rc = bp_check_range("road_s0", s0, 0.0, length, 0, 0, why, nwhy);
    if (rc == BP_OK && transition != NULL) {
        rc = bp_check_range("transition", *transition, 0.0, length, 1, 0, why, nwhy);
    }
    if (rc == BP_OK) {
        rc = bp_check_range("road_radius", radius, 1.0, INFINITY, 0, 0, why, nwhy);
    }
    if (rc) {
        return rc;
    }
    return arc_curvature(direction, radius, kap, why, nwhy);
}

int bp_road_straight_then_arc(bp_road *road, double s0, double radius, int direction,
                              double length, char *why, size_t nwhy)
{
    double s[3], k[3], kap;
    int rc = arc_start(s0, NULL, radius, direction, length, &kap, why, nwhy);
    if (rc) {
        return rc;
    }
    if (s0 == 0.0) {
        return bp_road_init(road, &s0, &kap, 1, length, why, nwhy);
    }
    s[0] = 0.0; s[1] = s0; s[2] = s0;
    k[0] = 0.0; k[1] = 0.0; k[2] = kap;
    return bp_road_init(road, s, k, 3, length, why, nwhy);
}

int bp_road_clothoid(bp_road *road, double s0, double transition, double radius, int direction,
                     double length, char *why, size_t nwhy)
{
    double s[3], k[3], kap;
    int rc = arc_start(s0, &transition, radius, direction, length, &kap, why, nwhy);
    if (rc) {
        return rc;
    }
    if (s0 == 0.0) {
        s[0] = 0.0; s[1] = transition;
        k[0] = 0.0; k[1] = kap;
        return bp_road_init(road, s, k, 2, length, why, nwhy);
    }
    s[0] = 0.0; s[1] = s0; s[2] = s0 + transition;
    k[0] = 0.0; k[1] = 0.0; k[2] = kap;
    return bp_road_init(road, s, k, 3, length, why, nwhy);
}

int bp_road_point(const bp_road *road, double s, double *X, double *Y, double *theta)
{
    if (road == NULL || X == NULL || Y == NULL || theta == NULL) {
        return BP_EARG;
    }
    if (!(0.0 <= s && s <= road->grid_end)) {
        return BP_ERANGE;
    }
    *X = grid_interp(road, s, road->X);
    *Y = grid_interp(road, s, road->Y);
    *theta = bp_road_heading(road, s);
    return BP_OK;
}

void bp_road_point_clipped(const bp_road *road, double s, double *X, double *Y, double *theta)
{
    if (road == NULL || X == NULL || Y == NULL || theta == NULL) {
        return;
    }
    if (s < 0.0) {              /* np.clip */
        s = 0.0;
    }
    if (s > road->grid_end) {
        s = road->grid_end;
    }
    *X = grid_interp(road, s, road->X);
    *Y = grid_interp(road, s, road->Y);
    *theta = bp_road_heading(road, s);
}

void bp_road_project(const bp_road *road, double X, double Y, double s_guess, double *s_out,
                     double *e_y_out, double *theta_out)
{
    double s = s_guess, cx = NAN, cy = NAN, th = NAN, e_y;
    int it;
    if (road == NULL || s_out == NULL || e_y_out == NULL || theta_out == NULL) {
        return;
    }
    for (it = 0; it < 20; it++) {
        double dx, dy, along, k, den, ds;
        double sc = s > 0.0 ? s : 0.0;
        sc = sc < road->grid_end ? sc : road->grid_end;
        bp_road_point(road, sc, &cx, &cy, &th);
        dx = X - cx;
        dy = Y - cy;
        along = dx * cos(th) + dy * sin(th);
        e_y = -dx * sin(th) + dy * cos(th);
        k = bp_road_curvature(road, s);
        den = 1.0 - k * e_y;
        ds = along / (den > 0.1 ? den : 0.1);
        s += ds;
        if (fabs(ds) < 1e-10) {
            break;
        }
    }
    {
        double sc = s > 0.0 ? s : 0.0;
        sc = sc < road->grid_end ? sc : road->grid_end;
        bp_road_point(road, sc, &cx, &cy, &th);
    }
    *s_out = s;
    *e_y_out = -(X - cx) * sin(th) + (Y - cy) * cos(th);
    *theta_out = th;
}

int bp_speed_init(bp_speed *sp, double vx0, double scale, int over_distance, const double *x,
                  const double *v, int n, char *why, size_t nwhy)
{
    int i, rc;
    if (sp == NULL || (n > 0 && (x == NULL || v == NULL))) {
        say(why, nwhy, "bp_speed_init: NULL argument");
        return BP_EARG;
    }
    rc = bp_check_range("vx0", vx0, 0.0, 100.0, 0, 0, why, nwhy);
    if (rc == BP_OK) {
        rc = bp_check_range("speed_scale", scale, 0.0, 10.0, 1, 0, why, nwhy);
    }
    if (rc) {
        return rc;
    }
    if (n < 0 || n > BP_TABLE_MAX) {
        if (why != NULL && nwhy > 0) {
            snprintf(why, nwhy, "a speed table holds at most %d rows, got %d", BP_TABLE_MAX, n);
        }
        return BP_ECAP;
    }
    for (i = 0; i < n; i++) {
        if (!isfinite(x[i]) || !isfinite(v[i]) || (i > 0 && !(x[i] > x[i - 1]))
            || v[i] < 0 || v[i] > 100) {
            say(why, nwhy, "speed table must have increasing abscissae and speeds in "
                "[0, 100] m/s");
            return BP_ETABLE;
        }
    }
    sp->vx0 = vx0;
    sp->scale = scale;
    sp->over_distance = over_distance ? 1 : 0;
    sp->n = n;
    for (i = 0; i < n; i++) {
        sp->x[i] = x[i];
        sp->v[i] = v[i];
    }
    return BP_OK;
}

double bp_speed_at(const bp_speed *sp, double t, double s)
{
    if (sp == NULL) {
        return NAN;
    }
    if (sp->n == 0) {
        return sp->vx0 * sp->scale;
    }
    return bp_interp(sp->over_distance ? s : t, sp->x, sp->v, sp->n) * sp->scale;
}
