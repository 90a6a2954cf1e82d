/*
 * Roads and speed profiles of the plant core, mirroring src/lanekeep/world/road.py and
 * lanekeep.world.speed.SpeedProfile operation by operation:
 *
 *  - a road is a piecewise-linear curvature profile kappa(s) (a repeated s is a step),
 *    heading theta(s) = int_0^s kappa exact, position (X, Y)(s) = int_0^s (cos, sin) theta
 *    by scipy's cumulative Simpson rule (unequal-interval formula, Eq. 8 of its reference)
 *    on the grid linspace(0, n ds, n + 1), ds = 0.05 m, n = ceil(length / ds);
 *  - np.interp's formula (slope (y1 - y0)/(x1 - x0) times (x - x0) plus y0, the end
 *    values outside) for the grid and the speed tables;
 *  - the foot point of a global position by Newton's method (Road.project).
 *
 * Everything is in fixed-size arrays: BP_TABLE_MAX breakpoints, BP_GRID_MAX grid points
 * (a road of up to (BP_GRID_MAX - 1) * 0.05 m). No pointers inside the structs.
 */
#ifndef BP_ROAD_H
#define BP_ROAD_H

#include <stddef.h>

#define BP_TABLE_MAX 4096
#define BP_GRID_MAX 200001
#define BP_GRID_DS 0.05

/* Error codes of the core (0 = success). */
#define BP_OK 0
#define BP_EARG 1      /* a NULL pointer or a size out of range */
#define BP_ERANGE 2    /* a parameter outside its range */
#define BP_ETABLE 3    /* a table that is not valid */
#define BP_ECAP 4      /* a build-time capacity would be exceeded */

typedef struct {
    int n;                          /* breakpoints, 1 ... BP_TABLE_MAX */
    double s[BP_TABLE_MAX];         /* non-decreasing, s[0] = 0 */
    double kappa[BP_TABLE_MAX];     /* |kappa| <= 1 */
    double cum[BP_TABLE_MAX];       /* heading at each breakpoint */
    double length;                  /* tabulated length, m */
    int grid_n;                     /* grid intervals; grid_n + 1 points */
    double grid_step;               /* linspace's step (grid_n ds) / grid_n */
    double grid_end;                /* grid_n ds, the last grid point */
    double X[BP_GRID_MAX];
    double Y[BP_GRID_MAX];
} bp_road;

typedef struct {
    double vx0;
    double scale;
    int over_distance;              /* 0: table over time, 1: over distance */
    int n;                          /* 0: constant vx0 * scale */
    double x[BP_TABLE_MAX];
    double v[BP_TABLE_MAX];
} bp_speed;

/* np.interp(x, xp[0..n-1], fp[0..n-1]) for increasing xp (n >= 1). */
double bp_interp(double x, const double *xp, const double *fp, int n);

/* Build `road` from the breakpoints (Road.__post_init__'s checks, then the grid).
 * 0 or an error code with the reason in why[0..nwhy-1]. */
int bp_road_init(bp_road *road, const double *s, const double *kappa, int n, double length,
                 char *why, size_t nwhy);
/* road_type 0: straight_then_arc(s0, radius, direction, length). */
int bp_road_straight_then_arc(bp_road *road, double s0, double radius, int direction,
                              double length, char *why, size_t nwhy);
/* road_type 1: clothoid(s0, transition, radius, direction, length). */
int bp_road_clothoid(bp_road *road, double s0, double transition, double radius, int direction,
                     double length, char *why, size_t nwhy);

double bp_road_curvature(const bp_road *road, double s);
double bp_road_heading(const bp_road *road, double s);
/* Road.point: (X, Y, theta) at s in [0, grid_end]; returns BP_ERANGE outside. */
int bp_road_point(const bp_road *road, double s, double *X, double *Y, double *theta);
/* Road.points for one s: clipped to the grid. */
void bp_road_point_clipped(const bp_road *road, double s, double *X, double *Y, double *theta);
/* Road.project: foot point of (X, Y) searched from s_guess. */
void bp_road_project(const bp_road *road, double X, double Y, double s_guess, double *s,
                     double *e_y, double *theta);

/* SpeedProfile: constant, or a table over time or distance (checks of __post_init__). */
int bp_speed_init(bp_speed *sp, double vx0, double scale, int over_distance, const double *x,
                  const double *v, int n, char *why, size_t nwhy);
double bp_speed_at(const bp_speed *sp, double t, double s);

/* check_range of lanekeep.errors: 0 if low <= v <= high (open bounds when *_open), else
 * BP_ERANGE with "<name> must lie in [low, high], got <v>" in why. NaN never passes. */
int bp_check_range(const char *name, double v, double low, double high, int low_open,
                   int high_open, char *why, size_t nwhy);
/* Python's repr of a double (shortest round trip, "nan", "inf", "1.0"). */
void bp_repr(double v, char *buf, size_t n);

#endif
