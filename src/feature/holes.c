/* holes.c — cylindrical holes from a part's triangles (holes.h). */
#include "feature/holes.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846
#define COVER_BINS 72 /* 5 degree bins of the circle for the coverage */
#define HOLES_PER_WALL 64 /* coaxial segments of one cylinder kept as holes */

void holes_opts_default(holes_opts_t *o)
{
    o->min_coverage = 0.9;
    o->axis_tol_deg = 2;
    o->fit_tol_rel = 0.01;
    o->fit_tol_abs = 1e-3;
    o->min_diameter = 0;
    o->max_diameter = 0;
    o->snap_deg = 0.05;
}

/* ---- small vector helpers ----------------------------------------------------------------- */

static double dot(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross(const double a[3], const double b[3], double c[3])
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static double norm3(const double a[3])
{
    return sqrt(dot(a, a));
}

static const double *vtx(const mesh_t *m, int t, int k)
{
    return m->v + 3 * (size_t)m->t[3 * t + k];
}

/* Two unit vectors u, v completing the unit axis a to a right-handed basis. */
static void basis(const double a[3], double u[3], double v[3])
{
    double h[3] = {0, 0, 0};
    h[fabs(a[0]) < 0.6 ? 0 : (fabs(a[1]) < 0.6 ? 1 : 2)] = 1;
    cross(a, h, u);
    double L = norm3(u);
    for (int i = 0; i < 3; i++)
        u[i] /= L;
    cross(a, u, v);
}

/* ---- point in mesh ------------------------------------------------------------------------ */

/* Crossings of the ray p + s d (s > 0) with the triangles (Moller-Trumbore). */
static int ray_parity(const mesh_t *m, const double p[3], const double d[3])
{
    int n = 0;
    for (int t = 0; t < m->nt; t++) {
        const double *a = vtx(m, t, 0), *b = vtx(m, t, 1), *c = vtx(m, t, 2);
        double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]}, pv[3], qv[3];
        cross(d, e2, pv);
        double det = dot(e1, pv);
        if (fabs(det) < 1e-300)
            continue;
        double inv = 1 / det, tv[3] = {p[0] - a[0], p[1] - a[1], p[2] - a[2]};
        double uu = dot(tv, pv) * inv;
        if (uu < 0 || uu > 1)
            continue;
        cross(tv, e1, qv);
        double vv = dot(d, qv) * inv;
        if (vv < 0 || uu + vv > 1)
            continue;
        if (dot(e2, qv) * inv > 0)
            n++;
    }
    return n & 1;
}

int holes_point_inside(const mesh_t *m, const double p[3])
{
    /* three directions no CAD edge or face is likely to hold: a ray grazing an edge counts
     * it twice or not at all, so the majority decides */
    static const double d[3][3] = {{0.5773502691896258, 0.5773502691896258, 0.5773502691896258},
                                   {-0.3826834323650898, 0.8191520442889918, 0.4272829405},
                                   {0.7071067811865475, -0.2588190451025208, -0.6580980}};
    int in = 0;
    for (int k = 0; k < 3; k++)
        in += ray_parity(m, p, d[k]);
    return in >= 2;
}

/* ---- edges and components ----------------------------------------------------------------- */

typedef struct {
    uint64_t key; /* (lo vertex << 32) | hi vertex */
    int tri;
} hedge_t;

static int cmp_hedge(const void *a, const void *b)
{
    uint64_t x = ((const hedge_t *)a)->key, y = ((const hedge_t *)b)->key;
    return x < y ? -1 : x > y;
}

static int cmp_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return x < y ? -1 : x > y;
}

static int uf_find(int *p, int i)
{
    while (p[i] != i)
        i = p[i] = p[p[i]];
    return i;
}

static void uf_join(int *p, int a, int b)
{
    a = uf_find(p, a);
    b = uf_find(p, b);
    if (a != b)
        p[a < b ? b : a] = a < b ? a : b;
}

/* ---- fitting ------------------------------------------------------------------------------ */

/* Least-squares circle through 2-D points (Kasa's algebraic fit, then Gauss-Newton on the
 * geometric distances); points with w[i] == 0 are ignored. 0 on success. */
static int fit_circle(const double *xy, const uint8_t *w, int n, double c[2], double *r)
{
    double S[3][4] = {{0}};
    int m = 0;
    for (int i = 0; i < n; i++) {
        if (!w[i])
            continue;
        double x = xy[2 * i], y = xy[2 * i + 1], row[4] = {x, y, 1, -(x * x + y * y)};
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 4; b++)
                S[a][b] += row[a] * row[b];
        m++;
    }
    if (m < 3)
        return -1;
    /* solve S[0..2][0..2] (D, E, F) = S[..][3] by Gaussian elimination with pivoting */
    for (int k = 0; k < 3; k++) {
        int piv = k;
        for (int i = k + 1; i < 3; i++)
            if (fabs(S[i][k]) > fabs(S[piv][k]))
                piv = i;
        if (fabs(S[piv][k]) < 1e-300)
            return -1;
        for (int b = 0; b < 4; b++) {
            double t = S[k][b];
            S[k][b] = S[piv][b];
            S[piv][b] = t;
        }
        for (int i = 0; i < 3; i++) {
            if (i == k)
                continue;
            double f = S[i][k] / S[k][k];
            for (int b = k; b < 4; b++)
                S[i][b] -= f * S[k][b];
        }
    }
    double D = S[0][3] / S[0][0], E = S[1][3] / S[1][1], F = S[2][3] / S[2][2];
    c[0] = -D / 2;
    c[1] = -E / 2;
    double r2 = c[0] * c[0] + c[1] * c[1] - F;
    if (!(r2 > 0))
        return -1;
    *r = sqrt(r2);
    for (int it = 0; it < 5; it++) { /* geometric refinement: min sum (|p - c| - r)^2 */
        double J[3][4] = {{0}};
        for (int i = 0; i < n; i++) {
            if (!w[i])
                continue;
            double dx = xy[2 * i] - c[0], dy = xy[2 * i + 1] - c[1], d = sqrt(dx * dx + dy * dy);
            if (d < 1e-300)
                continue;
            double row[4] = {-dx / d, -dy / d, -1, -(d - *r)};
            for (int a = 0; a < 3; a++)
                for (int b = 0; b < 4; b++)
                    J[a][b] += row[a] * row[b];
        }
        for (int k = 0; k < 3; k++) {
            if (fabs(J[k][k]) < 1e-300)
                return 0;
            for (int i = 0; i < 3; i++) {
                if (i == k)
                    continue;
                double f = J[i][k] / J[k][k];
                for (int b = k; b < 4; b++)
                    J[i][b] -= f * J[k][b];
            }
        }
        c[0] += J[0][3] / J[0][0];
        c[1] += J[1][3] / J[1][1];
        *r += J[2][3] / J[2][2];
    }
    return *r > 0 ? 0 : -1;
}

/* ---- the finder --------------------------------------------------------------------------- */

typedef struct {
    int tri;
    double t0, t1; /* its extent along the axis */
} wall_t;

static int cmp_wall(const void *pa, const void *pb)
{
    const wall_t *a = pa, *b = pb;
    return a->t0 < b->t0 ? -1 : (a->t0 > b->t0 ? 1 : a->tri - b->tri);
}

typedef struct {
    const mesh_t *m;
    const holes_opts_t *o;
    double *tn;      /* (nt, 3) unit normals (0 for a degenerate triangle) */
    double *ta;      /* areas */
    uint8_t *claimed;/* triangles already in an accepted hole's wall */
    wall_t *wall;    /* scratch: the current wall's triangles */
    double *xy;      /* scratch: projected vertices */
    uint8_t *w;      /* scratch: vertex weights for the fit */
    int *vstamp;     /* scratch: the stamp of the last fit that took the vertex */
    int stamp;
} finder_t;

/* Air at distance s along a from c0, at radius k r about the axis (3 probes round it, the
 * majority)? */
static int probe_air(const finder_t *F, const double c0[3], const double a[3], const double u[3],
                     const double v[3], double kr, double s)
{
    int air = 0;
    for (int k = 0; k < 3; k++) {
        double phi = 0.3 + 2 * PI * k / 3, p[3];
        for (int i = 0; i < 3; i++)
            p[i] = c0[i] + s * a[i] + kr * (cos(phi) * u[i] + sin(phi) * v[i]);
        air += !holes_point_inside(F->m, p);
    }
    return air >= 2;
}

/* One wall segment (n triangles along one cylinder, axis a, basis u v, axis point c3, radius
 * r): the checks and the hole. 1 and *h filled when it is a hole, 0 when not. */
static int segment(finder_t *F, const wall_t *w, int n, const double a[3], const double u[3],
                   const double v[3], const double c3[3], double r, hole_t *h)
{
    const mesh_t *m = F->m;
    const holes_opts_t *o = F->o;
    double area_in = 0, area_all = 0, tmin = INFINITY, tmax = -INFINITY, sag = 0, ferr = 0;
    uint8_t bins[COVER_BINS] = {0};
    for (int q = 0; q < n; q++) {
        const int t = w[q].tri;
        const double *nn = F->tn + 3 * (size_t)t;
        double ang[3];
        for (int k = 0; k < 3; k++) {
            const double *p = vtx(m, t, k);
            double x = dot(p, u) - dot(c3, u), y = dot(p, v) - dot(c3, v);
            ferr = fmax(ferr, fabs(hypot(x, y) - r));
            ang[k] = atan2(y, x);
        }
        /* concave: the facet faces the axis */
        const double *p0 = vtx(m, t, 0);
        double cen[3], rad[3];
        for (int i = 0; i < 3; i++)
            cen[i] = (p0[i] + vtx(m, t, 1)[i] + vtx(m, t, 2)[i]) / 3;
        double tc = dot(cen, a);
        for (int i = 0; i < 3; i++)
            rad[i] = cen[i] - c3[i] - tc * a[i];
        area_all += F->ta[t];
        if (dot(nn, rad) < 0)
            area_in += F->ta[t];
        /* its angular span (a facet spans less than half the circle) */
        double lo = 0, hi = 0;
        for (int k = 1; k < 3; k++) {
            double d = remainder(ang[k] - ang[0], 2 * PI);
            lo = fmin(lo, d);
            hi = fmax(hi, d);
        }
        for (int b = 0; b < COVER_BINS; b++) {
            double bc = -PI + (b + 0.5) * 2 * PI / COVER_BINS;
            double d = remainder(bc - ang[0], 2 * PI);
            if (d >= lo - 1e-12 && d <= hi + 1e-12)
                bins[b] = 1;
        }
        tmin = fmin(tmin, w[q].t0);
        tmax = fmax(tmax, w[q].t1);
        /* the facet plane's distance from the axis (the plane holds a line along a) */
        double pa[3];
        for (int i = 0; i < 3; i++)
            pa[i] = p0[i] - c3[i] - dot(p0, a) * a[i];
        sag = fmax(sag, r - fabs(dot(nn, pa)));
    }
    if (n < 4 || !(area_all > 0) || area_in < 0.9 * area_all)
        return 0; /* too few facets, or a boss / shaft (facing away from the axis) */
    int nb = 0;
    for (int b = 0; b < COVER_BINS; b++)
        nb += bins[b];
    double cover = (double)nb / COVER_BINS;
    if (cover < o->min_coverage)
        return 0; /* a fillet, a rounded corner or a hole broken open to the side */
    if (!(tmax - tmin > 0))
        return 0;
    /* which ends open into air: probes past each end at 0.9 r, 0.2 r beyond it: a drill
     * point's cone (118 degrees: 0.6 r deep on the axis) is only 0.06 r deep there, so a
     * drilled blind end reads as closed */
    double dlt = fmax(0.2 * r, 2 * o->fit_tol_abs);
    int open_hi = probe_air(F, c3, a, u, v, 0.9 * r, tmax + dlt);
    int open_lo = probe_air(F, c3, a, u, v, 0.9 * r, tmin - dlt);
    if (!open_hi && !open_lo)
        return 0; /* closed at both ends: a cavity no tool enters along the axis */
    memset(h, 0, sizeof *h);
    double s = 1, te = tmax, tb = tmin;
    if (!open_hi) { /* entered from the low end: the axis points the other way */
        s = -1;
        te = tmin;
        tb = tmax;
    }
    for (int i = 0; i < 3; i++) {
        h->axis[i] = s * a[i] + 0.0; /* + 0.0: no -0 */
        h->entry[i] = c3[i] + te * a[i];
    }
    h->diameter = 2 * r;
    h->depth = tmax - tmin;
    h->through = open_hi && open_lo;
    if (!h->through) {
        /* a flat floor: material at 0.75 r just past the wall's end (a drill point's cone is
         * 0.15 r deep there; a counterbore's inner hole is usually narrower) */
        double e = fmax(0.05 * r, 2 * o->fit_tol_abs);
        h->flat_bottom = !probe_air(F, c3, a, u, v, 0.75 * r, tb - s * e);
    }
    h->sag = fmax(0, sag);
    h->fit_error = ferr;
    h->coverage = cover;
    h->n_tri = n;
    h->parent = -1;
    return 1;
}

/* From a component's generator edges (their length-weighted mean direction ax, at least 3):
 * the cylinder and its wall, split into segments along the axis; the holes among them into
 * out[0 .. max_out). Returns their count. */
static int examine(finder_t *F, const double ax_in[3], const int *core, int n_core, hole_t *out,
                   int max_out)
{
    const mesh_t *m = F->m;
    const holes_opts_t *o = F->o;
    double a[3] = {ax_in[0], ax_in[1], ax_in[2]}, u[3], v[3];
    double L = norm3(a);
    if (!(L > 0))
        return 0;
    for (int i = 0; i < 3; i++)
        a[i] /= L;
    /* two passes: the axis from the generator edges, the circle through the core's vertices,
     * the wall; then the axis refined as the direction across all the wall's normals (the
     * null vector of sum(area n n^T), exact for a cylinder whatever its edges), the circle
     * through the wall's vertices, the wall again */
    double c[2], r = 0, tol = 0, c3[3]; /* c3: the axis point at t = 0 */
    int nw = 0;
    for (int pass = 0; pass < 2; pass++) {
        if (pass) {
            if (nw < 4)
                return 0;
            double M[9] = {0};
            for (int i = 0; i < nw; i++) {
                const double *n = F->tn + 3 * (size_t)F->wall[i].tri, w = F->ta[F->wall[i].tri];
                for (int p = 0; p < 3; p++)
                    for (int q = 0; q < 3; q++)
                        M[3 * p + q] += w * n[p] * n[q];
            }
            /* rank 2: the null vector is the largest cross product of two rows */
            double best[3] = {0, 0, 0}, bl = 0;
            for (int p = 0; p < 3; p++)
                for (int q = p + 1; q < 3; q++) {
                    double x[3];
                    cross(M + 3 * p, M + 3 * q, x);
                    double l = norm3(x);
                    if (l > bl) {
                        bl = l;
                        memcpy(best, x, sizeof x);
                    }
                }
            if (!(bl > 0))
                return 0;
            double sg = dot(best, a) < 0 ? -1 : 1;
            for (int i = 0; i < 3; i++)
                a[i] = sg * best[i] / bl;
        }
        for (int k = 0; k < 3; k++) /* float noise of the file: the coordinate axis itself */
            if (fabs(a[k]) > cos(o->snap_deg * PI / 180)) {
                double s = a[k] > 0 ? 1 : -1;
                a[0] = a[1] = a[2] = 0;
                a[k] = s;
            }
        basis(a, u, v);
        /* the circle through the triangles' vertices, outliers (beyond 3 tolerances) dropped */
        F->stamp++;
        int nv = 0, nsrc = pass ? nw : n_core;
        for (int i = 0; i < nsrc; i++)
            for (int k = 0; k < 3; k++) {
                int vi = m->t[3 * (pass ? F->wall[i].tri : core[i]) + k];
                if (F->vstamp[vi] == F->stamp)
                    continue;
                F->vstamp[vi] = F->stamp;
                const double *p = m->v + 3 * (size_t)vi;
                F->xy[2 * nv] = dot(p, u);
                F->xy[2 * nv + 1] = dot(p, v);
                F->w[nv++] = 1;
            }
        if (fit_circle(F->xy, F->w, nv, c, &r) < 0)
            return 0;
        tol = fmax(o->fit_tol_rel * r, o->fit_tol_abs);
        int dropped = 0;
        for (int i = 0; i < nv; i++) {
            double d = hypot(F->xy[2 * i] - c[0], F->xy[2 * i + 1] - c[1]) - r;
            if (fabs(d) > 3 * tol) {
                F->w[i] = 0;
                dropped++;
            }
        }
        if (dropped && fit_circle(F->xy, F->w, nv, c, &r) < 0)
            return 0;
        tol = fmax(o->fit_tol_rel * r, o->fit_tol_abs);
        if ((o->min_diameter > 0 && 2 * r < o->min_diameter) ||
            (o->max_diameter > 0 && 2 * r > o->max_diameter))
            return 0;
        /* the wall: every triangle whose vertices are on the cylinder and whose normal is across
         * the axis (so a wall split by a cross bore is one wall) */
        for (int i = 0; i < 3; i++)
            c3[i] = c[0] * u[i] + c[1] * v[i];
        const double sin_tol = sin(o->axis_tol_deg * PI / 180);
        nw = 0;
        for (int t = 0; t < m->nt; t++) {
            const double *n = F->tn + 3 * (size_t)t;
            if (F->claimed[t] || F->ta[t] <= 0 || fabs(dot(n, a)) > sin_tol)
                continue;
            int ok = 1;
            double t0 = INFINITY, t1 = -INFINITY;
            for (int k = 0; k < 3 && ok; k++) {
                const double *p = vtx(m, t, k);
                ok = fabs(hypot(dot(p, u) - c[0], dot(p, v) - c[1]) - r) <= tol;
                t0 = fmin(t0, dot(p, a));
                t1 = fmax(t1, dot(p, a));
            }
            if (!ok)
                continue;
            F->wall[nw].tri = t;
            F->wall[nw].t0 = t0;
            F->wall[nw].t1 = t1;
            nw++;
        }
    }
    for (int i = 0; i < nw; i++)
        F->claimed[F->wall[i].tri] = 1;
    /* coaxial walls apart along the axis (a bore through two webs) are holes of their own */
    qsort(F->wall, (size_t)nw, sizeof *F->wall, cmp_wall);
    int found = 0;
    for (int i = 0; i < nw;) {
        int j = i + 1;
        double reach = F->wall[i].t1;
        while (j < nw && F->wall[j].t0 <= reach + tol) {
            reach = fmax(reach, F->wall[j].t1);
            j++;
        }
        if (found < max_out && segment(F, F->wall + i, j - i, a, u, v, c3, r, &out[found]))
            found++;
        i = j;
    }
    return found;
}

static int cmp_hole(const void *pa, const void *pb)
{
    const hole_t *a = pa, *b = pb;
    if (a->diameter != b->diameter)
        return a->diameter > b->diameter ? -1 : 1;
    for (int i = 0; i < 3; i++)
        if (a->entry[i] != b->entry[i])
            return a->entry[i] < b->entry[i] ? -1 : 1;
    return 0;
}

/* Counterbores: hole i starts in the floor of a coaxial, wider blind hole j. A through hole's
 * entry becomes the end in that floor. */
static void link_counterbores(hole_t *h, int n, double tol_abs)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            if (i == j || h[j].through || !(h[j].diameter > 1.05 * h[i].diameter))
                continue;
            if (fabs(dot(h[i].axis, h[j].axis)) < cos(PI / 180))
                continue;
            const double *a = h[j].axis;
            double bot[3], e2[3], tol = fmax(tol_abs, 0.01 * h[i].diameter);
            for (int k = 0; k < 3; k++) {
                bot[k] = h[j].entry[k] - h[j].depth * a[k];
                e2[k] = h[i].entry[k] - h[i].depth * h[i].axis[k]; /* i's other end */
            }
            for (int end = 0; end < 2; end++) {
                const double *p = end ? e2 : h[i].entry;
                double d[3] = {p[0] - bot[0], p[1] - bot[1], p[2] - bot[2]};
                double along = dot(d, a), off[3];
                for (int k = 0; k < 3; k++)
                    off[k] = d[k] - along * a[k];
                if (fabs(along) > tol || norm3(off) > tol)
                    continue;
                if (end && !h[i].through)
                    continue; /* a blind hole's bottom cannot open into a floor */
                if (end) { /* through: enter from the counterbore's floor */
                    memcpy(h[i].entry, e2, sizeof e2);
                }
                for (int k = 0; k < 3; k++)
                    h[i].axis[k] = a[k];
                h[i].parent = j;
                break;
            }
            if (h[i].parent >= 0)
                break;
        }
}

int holes_find(const mesh_t *m, const holes_opts_t *opts, hole_t **out, int *n_out)
{
    *out = NULL;
    *n_out = 0;
    holes_opts_t od;
    if (!opts) {
        holes_opts_default(&od);
        opts = &od;
    }
    CNC_CHECK(m && m->nt > 0 && m->nv > 0, CNC_EINVAL, "holes: empty mesh");
    CNC_CHECK(opts->min_coverage > 0 && opts->min_coverage <= 1 && opts->axis_tol_deg > 0 &&
                  opts->axis_tol_deg < 45 && opts->fit_tol_rel >= 0 && opts->fit_tol_abs >= 0 &&
                  opts->snap_deg >= 0 && opts->snap_deg < 45,
              CNC_EINVAL, "holes: bad options");
    finder_t F = {.m = m, .o = opts};
    size_t nt = (size_t)m->nt, ne = 3 * nt;
    hedge_t *he = cnc_calloc(ne, sizeof *he);
    int *par = cnc_calloc(nt, sizeof *par), *gen_cnt = cnc_calloc(nt, sizeof *gen_cnt);
    double *gdir = cnc_calloc(nt * 3, sizeof *gdir); /* per component root: summed directions */
    int *order = cnc_calloc(nt, sizeof *order), *core = cnc_calloc(nt, sizeof *core);
    uint8_t *is_core = cnc_calloc(nt, 1);
    uint64_t *keys = cnc_calloc(nt, sizeof *keys);
    F.tn = cnc_calloc(nt * 3, sizeof *F.tn);
    F.ta = cnc_calloc(nt, sizeof *F.ta);
    F.claimed = cnc_calloc(nt, 1);
    F.wall = cnc_calloc(nt, sizeof *F.wall);
    F.xy = cnc_calloc((size_t)m->nv * 2, sizeof *F.xy);
    F.w = cnc_calloc((size_t)m->nv, 1);
    F.vstamp = cnc_calloc((size_t)m->nv, sizeof *F.vstamp);
    hole_t *hs = NULL;
    int nh = 0, cap = 0, rc = 0;
    if (!he || !par || !gen_cnt || !gdir || !order || !core || !is_core || !keys || !F.tn || !F.ta ||
        !F.claimed || !F.wall || !F.xy || !F.w || !F.vstamp) {
        rc = CNC_ENOMEM;
        goto done;
    }
    for (size_t t = 0; t < nt; t++) {
        const double *a = vtx(m, (int)t, 0), *b = vtx(m, (int)t, 1), *c = vtx(m, (int)t, 2);
        double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, nn[3];
        double e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        cross(e1, e2, nn);
        double L = norm3(nn);
        F.ta[t] = 0.5 * L;
        for (int i = 0; i < 3; i++)
            F.tn[3 * t + i] = L > 0 ? nn[i] / L : 0;
        par[t] = (int)t;
        for (int k = 0; k < 3; k++) {
            uint64_t x = (uint32_t)m->t[3 * t + k], y = (uint32_t)m->t[3 * t + (k + 1) % 3];
            he[3 * t + k].key = x < y ? (x << 32) | y : (y << 32) | x;
            he[3 * t + k].tri = (int)t;
        }
    }
    qsort(he, ne, sizeof *he, cmp_hedge);
    /* join neighbours across coplanar edges (a quad's diagonal) and across generator edges:
     * normals 0.2..45 degrees apart whose shared edge runs along n1 x n2 (the axis) */
    const double cos_flat = cos(0.2 * PI / 180), cos_max = cos(45 * PI / 180);
    const double cos_gen = cos(opts->axis_tol_deg * PI / 180);
    for (size_t i = 0; i + 1 < ne;) {
        size_t j = i;
        while (j < ne && he[j].key == he[i].key)
            j++;
        if (j - i == 2) {
            int t1 = he[i].tri, t2 = he[i + 1].tri;
            const double *n1 = F.tn + 3 * (size_t)t1, *n2 = F.tn + 3 * (size_t)t2;
            double cs = dot(n1, n2);
            if (F.ta[t1] > 0 && F.ta[t2] > 0) {
                if (cs > cos_flat) {
                    uf_join(par, t1, t2);
                } else if (cs > cos_max) {
                    double ax[3], e[3];
                    cross(n1, n2, ax);
                    double La = norm3(ax);
                    int va = (int)(he[i].key >> 32), vb = (int)(he[i].key & 0xffffffffu);
                    for (int k = 0; k < 3; k++)
                        e[k] = m->v[3 * (size_t)vb + k] - m->v[3 * (size_t)va + k];
                    double Le = norm3(e);
                    if (La > 0 && Le > 0 && fabs(dot(ax, e)) / (La * Le) > cos_gen) {
                        uf_join(par, t1, t2);
                        is_core[t1] = is_core[t2] = 1;
                        /* accumulate the edge direction (signed to the component's first) at
                         * t1 for now; summed per root below */
                        double *g = gdir + 3 * (size_t)t1;
                        double sg = dot(g, e) < 0 ? -1 : 1;
                        for (int k = 0; k < 3; k++)
                            g[k] += sg * e[k];
                        gen_cnt[t1]++;
                    }
                }
            }
        }
        i = j;
    }
    /* per component root: the summed generator directions and counts */
    for (size_t t = 0; t < nt; t++) {
        int rt = uf_find(par, (int)t);
        if (rt == (int)t || !gen_cnt[t])
            continue;
        double *g = gdir + 3 * (size_t)rt, *s = gdir + 3 * t;
        double sg = dot(g, s) < 0 ? -1 : 1;
        for (int k = 0; k < 3; k++) {
            g[k] += sg * s[k];
            s[k] = 0;
        }
        gen_cnt[rt] += gen_cnt[t];
        gen_cnt[t] = 0;
    }
    /* components by root (core triangles sorted by their root), each examined once */
    size_t ncore = 0;
    for (size_t t = 0; t < nt; t++)
        if (is_core[t])
            order[ncore++] = (int)t;
    for (size_t i = 0; i < ncore; i++) /* root in the high bits, triangle in the low */
        keys[i] = ((uint64_t)(uint32_t)uf_find(par, order[i]) << 32) | (uint32_t)order[i];
    qsort(keys, ncore, sizeof *keys, cmp_u64);
    for (size_t i = 0; i < ncore && rc == 0;) {
        int rt = (int)(keys[i] >> 32), nc = 0, seen_claimed = 0;
        size_t j = i;
        while (j < ncore && (int)(keys[j] >> 32) == rt) {
            core[nc] = (int)(keys[j] & 0xffffffffu);
            seen_claimed += F.claimed[core[nc]];
            nc++;
            j++;
        }
        i = j;
        if (gen_cnt[rt] < 3 || nc < 3 || seen_claimed * 2 > nc)
            continue; /* too little of a cylinder, or a piece of a wall already found */
        if (cap - nh < HOLES_PER_WALL) {
            int nc2 = 2 * cap + HOLES_PER_WALL;
            hole_t *p = realloc(hs, (size_t)nc2 * sizeof *p);
            if (!p) {
                rc = CNC_ENOMEM;
                break;
            }
            hs = p;
            cap = nc2;
        }
        nh += examine(&F, gdir + 3 * (size_t)rt, core, nc, hs + nh, HOLES_PER_WALL);
    }
    if (rc == 0 && nh > 0) {
        qsort(hs, (size_t)nh, sizeof *hs, cmp_hole);
        link_counterbores(hs, nh, 10 * opts->fit_tol_abs);
        *out = hs;
        *n_out = nh;
        hs = NULL;
    }
done:
    free(hs);
    free(he);
    free(par);
    free(gen_cnt);
    free(gdir);
    free(order);
    free(core);
    free(is_core);
    free(keys);
    free(F.tn);
    free(F.ta);
    free(F.claimed);
    free(F.wall);
    free(F.xy);
    free(F.w);
    free(F.vstamp);
    return rc;
}
