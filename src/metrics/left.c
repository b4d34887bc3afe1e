/* left.c — where the material is left (metrics.h, docs/metrics.md "Material left"): the
 * stock-alone and six-direction reachability bounds of a part, and for a machined result, how
 * much material it leaves, how thick, and on which kind of surface.
 *
 * Everything is measured in the part's own units (mm) on a grid over the part's bounding box,
 * which is the stock (plan-format.md: the stock is the part's bounding box). */
#include "metrics/metrics.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "voxel/voxel.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Reach flags: bit 2a+s is set when a cutter of vanishing radius coming from the side s (0: −,
 * 1: +) along axis a meets no part cell before the cell, i.e. the cell's column toward that side
 * is free of the part. */
#define REACH_ALL 0x3f
/* Left cells classified at most (the rest by the same shares): each needs a nearest-sample
 * query and six bounded axis walks. */
#define LEFT_MAX_CLASSIFIED 50000

static const char *class_name[METRICS_LEFT_N] = {"floors", "walls", "angled", "narrow",
                                                 "corners", "undercuts"};

const char *metrics_left_class_name(int k)
{
    return k >= 0 && k < METRICS_LEFT_N ? class_name[k] : "?";
}

void metrics_left_opts_default(metrics_left_opts_t *o)
{
    memset(o, 0, sizeof *o);
    o->res = 256;
    o->n_points = 100000;
    o->n_surface = 400000;
    o->tool_d_mm = 3;
    o->corner_r_mm = -1;
    o->angled_deg = 10;
    o->seed = 1;
}

typedef struct {
    grid_t g;
    int n[3];
    size_t st[3]; /* flat-index strides */
    double h[3];
} lgrid_t;

static size_t at(const lgrid_t *L, const int c[3])
{
    return c[0] * L->st[0] + c[1] * L->st[1] + c[2] * L->st[2];
}

/* The six column scans: reach[idx] gets bit 2a+s when the column from the cell toward side s of
 * axis a holds no part cell (the cell itself excluded). */
static void reach_scan(const lgrid_t *L, const uint8_t *part, uint8_t *reach)
{
    for (int a = 0; a < 3; a++) {
        const int b = (a + 1) % 3, d = (a + 2) % 3;
        for (int s = 0; s < 2; s++) {
            const uint8_t bit = (uint8_t)(1u << (2 * a + s));
#pragma omp parallel for schedule(static)
            for (int u = 0; u < L->n[b]; u++)
                for (int v = 0; v < L->n[d]; v++) {
                    int c[3];
                    c[b] = u, c[d] = v;
                    int blocked = 0;
                    for (int t = 0; t < L->n[a]; t++) {
                        c[a] = s ? L->n[a] - 1 - t : t;
                        const size_t i = at(L, c);
                        if (!blocked)
                            reach[i] |= bit;
                        if (part[i])
                            blocked = 1;
                    }
                }
        }
    }
}

/* Along axis a through cell c: the distance (mm) to the nearest part cell on either side and
 * the width of the air gap that holds c (the sum of both sides). Only distances up to `far` mm
 * matter to the classes (a corner's radius, a narrow gap's width), so each side is walked at
 * most that far and reads INFINITY beyond it (as it does when the column leaves the stock):
 * the cost per left cell is bounded by far / h, whatever the resolution. */
static void axis_runs(const lgrid_t *L, const uint8_t *part, const int c[3], int a, double far,
                      double *dist, double *gap)
{
    double side[2];
    const int kmax = (int)ceil(far / L->h[a]) + 1;
    for (int s = 0; s < 2; s++) {
        int q[3] = {c[0], c[1], c[2]};
        side[s] = INFINITY;
        for (int k = 1; k <= kmax; k++) {
            q[a] += s ? 1 : -1;
            if (q[a] < 0 || q[a] >= L->n[a])
                break;
            if (part[at(L, q)]) {
                side[s] = (k - 0.5) * L->h[a];
                break;
            }
        }
    }
    *dist = fmin(side[0], side[1]);
    *gap = side[0] + side[1];
}

/* The closest point of triangle abc to p (Ericson, "Real-Time Collision Detection" §5.1.5:
 * the Voronoi regions of the vertices, then the edges, then the face). */
static void closest_on_tri(const double p[3], const double a[3], const double b[3],
                           const double c[3], double q[3])
{
    double ab[3], ac[3], ap[3], bp[3], cp[3];
    for (int i = 0; i < 3; i++)
        ab[i] = b[i] - a[i], ac[i] = c[i] - a[i], ap[i] = p[i] - a[i], bp[i] = p[i] - b[i],
        cp[i] = p[i] - c[i];
#define DOT(u, v) ((u)[0] * (v)[0] + (u)[1] * (v)[1] + (u)[2] * (v)[2])
    const double d1 = DOT(ab, ap), d2 = DOT(ac, ap), d3 = DOT(ab, bp), d4 = DOT(ac, bp);
    const double d5 = DOT(ab, cp), d6 = DOT(ac, cp);
#undef DOT
    double v, w;
    if (d1 <= 0 && d2 <= 0) {
        memcpy(q, a, 3 * sizeof *q);
        return;
    }
    if (d3 >= 0 && d4 <= d3) {
        memcpy(q, b, 3 * sizeof *q);
        return;
    }
    if (d6 >= 0 && d5 <= d6) {
        memcpy(q, c, 3 * sizeof *q);
        return;
    }
    const double vc = d1 * d4 - d3 * d2, vb = d5 * d2 - d1 * d6, va = d3 * d6 - d5 * d4;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        v = d1 / (d1 - d3);
        for (int i = 0; i < 3; i++)
            q[i] = a[i] + v * ab[i];
        return;
    }
    if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        w = d2 / (d2 - d6);
        for (int i = 0; i < 3; i++)
            q[i] = a[i] + w * ac[i];
        return;
    }
    if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (int i = 0; i < 3; i++)
            q[i] = b[i] + w * (c[i] - b[i]);
        return;
    }
    const double den = 1 / (va + vb + vc);
    v = vb * den, w = vc * den;
    for (int i = 0; i < 3; i++)
        q[i] = a[i] + ab[i] * v + ac[i] * w;
}

/* Exact distance to the target's surface: its triangles bucketed on a coarse uniform grid (each
 * in every cell its bounding box overlaps), searched in growing shells of cells around the
 * query until no unvisited triangle can be nearer than the best found. */
typedef struct {
    const mesh_t *m;
    int n[3];
    double lo[3], h, size; /* size: the mesh's longest side (the ties' scale) */
    int *start, *list; /* CSR: cell c's triangles are list[start[c] .. start[c+1]) */
} tgrid_t;

static void tri_box(const mesh_t *m, int f, double lo[3], double hi[3])
{
    for (int a = 0; a < 3; a++)
        lo[a] = INFINITY, hi[a] = -INFINITY;
    for (int k = 0; k < 3; k++) {
        const double *v = m->v + 3 * (size_t)m->t[3 * (size_t)f + k];
        for (int a = 0; a < 3; a++)
            lo[a] = fmin(lo[a], v[a]), hi[a] = fmax(hi[a], v[a]);
    }
}

static void tgrid_range(const tgrid_t *g, const double lo[3], const double hi[3], int c0[3],
                        int c1[3])
{
    for (int a = 0; a < 3; a++) {
        c0[a] = (int)floor((lo[a] - g->lo[a]) / g->h);
        c1[a] = (int)floor((hi[a] - g->lo[a]) / g->h);
        c0[a] = c0[a] < 0 ? 0 : c0[a] >= g->n[a] ? g->n[a] - 1 : c0[a];
        c1[a] = c1[a] < 0 ? 0 : c1[a] >= g->n[a] ? g->n[a] - 1 : c1[a];
    }
}

/* Entries (triangle, cell) at most: a coarser grid is tried when a mesh of long slivers would
 * need more. */
#define TGRID_MAX_ENTRIES (64L * 1024 * 1024)

static int tgrid_build(tgrid_t *g, const mesh_t *m)
{
    memset(g, 0, sizeof *g);
    g->m = m;
    double lo[3], hi[3], longest = 0;
    mesh_bbox(m, lo, hi);
    for (int a = 0; a < 3; a++)
        longest = fmax(longest, hi[a] - lo[a]);
    CNC_CHECK(longest > 0 && isfinite(longest), CNC_EINVAL, "the mesh has an empty bounding box");
    g->size = longest;
    for (int cells = 48;; cells /= 2) {
        g->h = longest / cells;
        for (int a = 0; a < 3; a++) {
            g->lo[a] = lo[a];
            g->n[a] = (int)ceil((hi[a] - lo[a]) / g->h) + 1;
        }
        size_t total = 0; /* counted in size_t: no int can overflow before the limit says so */
        for (int f = 0; f < m->nt; f++) {
            double bl[3], bh[3];
            int c0[3], c1[3];
            tri_box(m, f, bl, bh);
            tgrid_range(g, bl, bh, c0, c1);
            total += (size_t)(c1[0] - c0[0] + 1) * (c1[1] - c0[1] + 1) * (c1[2] - c0[2] + 1);
        }
        if (total <= (size_t)TGRID_MAX_ENTRIES)
            break;
        if (cells <= 1)
            return cnc_error_set(CNC_ENOMEM, "%d triangles need %zu bucket entries (at most %ld)",
                                 m->nt, total, TGRID_MAX_ENTRIES);
    }
    const size_t nc = (size_t)g->n[0] * g->n[1] * g->n[2];
    g->start = cnc_calloc(nc + 1, sizeof *g->start);
    if (!g->start)
        return CNC_ENOMEM;
    for (int pass = 0; pass < 2; pass++) {
        for (int f = 0; f < m->nt; f++) {
            double bl[3], bh[3];
            int c0[3], c1[3];
            tri_box(m, f, bl, bh);
            tgrid_range(g, bl, bh, c0, c1);
            for (int i = c0[0]; i <= c1[0]; i++)
                for (int j = c0[1]; j <= c1[1]; j++)
                    for (int k = c0[2]; k <= c1[2]; k++) {
                        const size_t c = ((size_t)i * g->n[1] + j) * g->n[2] + k;
                        if (pass == 0)
                            g->start[c + 1]++;
                        else
                            g->list[g->start[c]++] = f;
                    }
        }
        if (pass == 0) {
            for (size_t c = 0; c < nc; c++)
                g->start[c + 1] += g->start[c];
            g->list = malloc(sizeof *g->list * (size_t)(g->start[nc] ? g->start[nc] : 1));
            if (!g->list)
                return CNC_ENOMEM;
        } else { /* the fill advanced each start to the next cell's: shift back */
            for (size_t c = nc; c > 0; c--)
                g->start[c] = g->start[c - 1];
            g->start[0] = 0;
        }
    }
    return 0;
}

static void tgrid_free(tgrid_t *g)
{
    free(g->start);
    free(g->list);
}

/* The signed distance from x to the surface, + outside along the nearest triangle's outward
 * normal. At an edge or a vertex several faces are equally near; the one whose normal x − q
 * follows most closely decides (outside a convex edge x − q lies between both normals, inside
 * a concave one between both inward ones; a face x − q only grazes says nothing). */
/* Offer triangle f as the nearest to x: keep it if nearer than the best, or as near (within tie)
 * and the offset x − q more nearly along its normal (the side it decides is then reliable). */
static void offer_tri(const mesh_t *m, int f, const double x[3], double tie, double *best,
                      double *best_cos, double *sd)
{
    const double *a = m->v + 3 * (size_t)m->t[3 * (size_t)f];
    const double *b = m->v + 3 * (size_t)m->t[3 * (size_t)f + 1];
    const double *cc = m->v + 3 * (size_t)m->t[3 * (size_t)f + 2];
    double q[3];
    closest_on_tri(x, a, b, cc, q);
    const double d[3] = {x[0] - q[0], x[1] - q[1], x[2] - q[2]};
    const double len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    if (len > *best + tie)
        return;
    const double n[3] = {(b[1] - a[1]) * (cc[2] - a[2]) - (b[2] - a[2]) * (cc[1] - a[1]),
                         (b[2] - a[2]) * (cc[0] - a[0]) - (b[0] - a[0]) * (cc[2] - a[2]),
                         (b[0] - a[0]) * (cc[1] - a[1]) - (b[1] - a[1]) * (cc[0] - a[0])};
    const double nn = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    const double dn = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
    const double cs = len > 0 && nn > 0 ? fabs(dn) / (len * nn) : 1;
    if (len < *best - tie || cs > *best_cos) {
        *best = fmin(*best, len), *best_cos = cs;
        *sd = dn >= 0 ? len : -len;
    }
}

static double tgrid_distance(const tgrid_t *g, const double x[3])
{
    const mesh_t *m = g->m;
    int c[3];
    double out2 = 0; /* squared distance from x to the grid's box */
    for (int a = 0; a < 3; a++) {
        const double u = (x[a] - g->lo[a]) / g->h;
        c[a] = (int)floor(u);
        const double e = c[a] < 0 ? -u * g->h : c[a] >= g->n[a] ? (u - g->n[a]) * g->h : 0;
        out2 += e * e;
        c[a] = c[a] < 0 ? 0 : c[a] >= g->n[a] ? g->n[a] - 1 : c[a];
    }
    const double out = sqrt(out2);
    double best = INFINITY, best_cos = -1, sd = 0;
    const double tie = 1e-9 * g->size;
    const int rmax = g->n[0] + g->n[1] + g->n[2];
    for (int r = 0; r <= rmax; r++) {
        /* every unvisited cell is at least r − 1 cells away inside the box, and the way into
         * the box across it */
        if (r > 0 && best <= hypot((r - 1) * g->h, out))
            break;
        for (int i = c[0] - r; i <= c[0] + r; i++)
            for (int j = c[1] - r; j <= c[1] + r; j++)
                for (int k = c[2] - r; k <= c[2] + r; k++) {
                    if (abs(i - c[0]) != r && abs(j - c[1]) != r && abs(k - c[2]) != r)
                        continue; /* inside: an earlier shell */
                    if (i < 0 || j < 0 || k < 0 || i >= g->n[0] || j >= g->n[1] || k >= g->n[2])
                        continue;
                    const size_t cell = ((size_t)i * g->n[1] + j) * g->n[2] + k;
                    for (int e = g->start[cell]; e < g->start[cell + 1]; e++)
                        offer_tri(m, g->list[e], x, tie, &best, &best_cos, &sd);
                }
    }
    return sd;
}

int metrics_mesh_distance(const mesh_t *m, const double *pts, int n, int naive, double *sd)
{
    CNC_CHECK(m && m->nt > 0 && pts && sd && n >= 0, CNC_EINVAL,
              "distance: no mesh, points or output");
    tgrid_t g;
    CNC_TRY(tgrid_build(&g, m));
    if (naive) { /* the twin: every triangle for every point, the same choice among ties */
        for (int i = 0; i < n; i++) {
            double best = INFINITY, best_cos = -1;
            sd[i] = 0;
            for (int f = 0; f < m->nt; f++)
                offer_tri(m, f, pts + 3 * (size_t)i, 1e-9 * g.size, &best, &best_cos, &sd[i]);
        }
    } else {
#pragma omp parallel for schedule(dynamic, 64)
        for (int i = 0; i < n; i++)
            sd[i] = tgrid_distance(&g, pts + 3 * (size_t)i);
    }
    tgrid_free(&g);
    return 0;
}

static int cmp_double(const void *x, const void *y)
{
    const double a = *(const double *)x, b = *(const double *)y;
    return (a > b) - (a < b);
}

/* The q-quantile (0..1) of v[0..n), sorted in place; 0 for n == 0. */
static double quantile(double *v, size_t n, double q)
{
    if (!n)
        return 0;
    qsort(v, n, sizeof *v, cmp_double);
    size_t k = (size_t)ceil(q * (double)n);
    return v[k ? k - 1 : 0];
}

int metrics_left(const mesh_t *target, const mesh_t *result, const metrics_left_opts_t *o,
                 metrics_left_t *out)
{
    memset(out, 0, sizeof *out);
    CNC_CHECK(o->res >= CNC_RES_MIN && o->res <= CNC_RES_MAX, CNC_EINVAL,
              "resolution %d is out of range [%d, %d]", o->res, CNC_RES_MIN, CNC_RES_MAX);
    CNC_CHECK(o->n_points >= 1 && o->n_surface >= 1, CNC_EINVAL,
              "sample counts must be positive");
    CNC_CHECK(isfinite(o->tool_d_mm) && o->tool_d_mm > 0 && isfinite(o->angled_deg) &&
                  o->angled_deg > 0 && o->angled_deg < 45,
              CNC_EINVAL, "tool diameter %g mm must be > 0 and the angled tolerance %g° in (0, 45)",
              o->tool_d_mm, o->angled_deg);
    CNC_CHECK(target->nt > 0, CNC_EINVAL, "the target mesh has no triangles");
    const double corner_r = o->corner_r_mm > 0 ? o->corner_r_mm : 0.5 * o->tool_d_mm;
    double lo[3], hi[3], size[3], longest = 0;
    mesh_bbox(target, lo, hi);
    for (int a = 0; a < 3; a++) {
        size[a] = hi[a] - lo[a];
        CNC_CHECK(isfinite(size[a]), CNC_EINVAL, "the target's bounding box is not finite");
        longest = fmax(longest, size[a]);
    }
    CNC_CHECK(longest > 0, CNC_EINVAL, "the target has an empty bounding box");
    /* Cells about res along the longest side, at least 8 along the others (a thin plate still
     * has an inside), on exactly the stock's box. */
    lgrid_t L;
    int n[3];
    for (int a = 0; a < 3; a++) {
        n[a] = (int)lround(size[a] / longest * o->res);
        n[a] = n[a] < 8 ? 8 : n[a] > VOXEL_MAX_N ? VOXEL_MAX_N : n[a];
        if (size[a] <= 0) { /* a flat part: give the box a cell's thickness */
            lo[a] -= 0.5 * longest / o->res, hi[a] += 0.5 * longest / o->res;
            size[a] = hi[a] - lo[a];
        }
    }
    CNC_TRY(grid_init(&L.g, lo, hi, n));
    for (int a = 0; a < 3; a++)
        L.n[a] = n[a], L.h[a] = size[a] / n[a];
    L.st[2] = 1, L.st[1] = (size_t)n[2], L.st[0] = (size_t)n[1] * n[2];
    const size_t N = grid_count(&L.g);
    const double cell_mm3 = L.h[0] * L.h[1] * L.h[2];

    int rc = 0;
    uint8_t *part = cnc_calloc(N, 1), *reach = cnc_calloc(N, 1), *res = NULL;
    double *tpts = NULL, *tnrm = NULL, *rpts = NULL, *rnrm = NULL, *thick = NULL;
    tgrid_t tg = {0};
    metrics_kdtree_t *kd = NULL;
    if (!part || !reach) {
        rc = cnc_error_set(CNC_ENOMEM, "out of memory for a %zu-cell grid", N);
        goto done;
    }
    if ((rc = voxel_inside(target, &L.g, part)) < 0)
        goto done;
    reach_scan(&L, part, reach);
    size_t n_part = 0, n_bound = 0;
    for (size_t i = 0; i < N; i++) {
        n_part += part[i];
        n_bound += part[i] || !reach[i];
    }
    out->cell_mm[0] = L.h[0], out->cell_mm[1] = L.h[1], out->cell_mm[2] = L.h[2];
    out->part_mm3 = n_part * cell_mm3;
    out->stock_mm3 = N * cell_mm3;
    out->bound_mm3 = n_bound * cell_mm3;
    out->stock_iou = (double)n_part / (double)N;
    out->bound_iou = n_bound ? (double)n_part / (double)n_bound : 0;
    if (!result)
        goto done;

    /* The result on the same grid: material left (result, not part) and over-cut (part, not
     * result), in cells. */
    if (result->nt <= 0) {
        rc = cnc_error_set(CNC_EINVAL, "the result mesh has no triangles");
        goto done;
    }
    if (!(res = cnc_calloc(N, 1))) {
        rc = cnc_error_set(CNC_ENOMEM, "out of memory for a %zu-cell grid", N);
        goto done;
    }
    if ((rc = voxel_inside(result, &L.g, res)) < 0)
        goto done;
    /* The part's surface, densely sampled with its normals: the nearest sample gives each left
     * cell's nearest face and its outward normal (the face the material is left on). */
    cnc_rng_t rng;
    cnc_rng_seed(&rng, o->seed);
    tpts = malloc(sizeof *tpts * 3 * (size_t)o->n_surface);
    tnrm = malloc(sizeof *tnrm * 3 * (size_t)o->n_surface);
    rpts = malloc(sizeof *rpts * 3 * (size_t)o->n_points);
    rnrm = malloc(sizeof *rnrm * 3 * (size_t)o->n_points);
    thick = malloc(sizeof *thick * 2 * (size_t)o->n_points);
    if (!tpts || !tnrm || !rpts || !rnrm || !thick) {
        rc = cnc_error_set(CNC_ENOMEM, "out of memory for the surface samples");
        goto done;
    }
    if ((rc = metrics_sample_surface(target, o->n_surface, &rng, tpts, tnrm)) < 0 ||
        (rc = metrics_sample_surface(result, o->n_points, &rng, rpts, rnrm)) < 0 ||
        (rc = metrics_kdtree_build(tpts, o->n_surface, &kd)) < 0 ||
        (rc = tgrid_build(&tg, target)) < 0)
        goto done;
    const double cos_ang = cos(o->angled_deg * M_PI / 180), sin_ang = sin(o->angled_deg * M_PI / 180);
    const double far = fmax(o->tool_d_mm, corner_r);
    /* the left cells, counted first: at most LEFT_MAX_CLASSIFIED of them are classified */
    size_t n_left = 0;
    for (size_t i = 0; i < N; i++)
        n_left += res[i] && !part[i];
    const size_t stride = n_left > LEFT_MAX_CLASSIFIED ? (n_left + LEFT_MAX_CLASSIFIED - 1) / LEFT_MAX_CLASSIFIED : 1;
    double cls[METRICS_LEFT_N] = {0}, left = 0, over = 0;
#pragma omp parallel for schedule(dynamic, 1) reduction(+ : left, over)
    for (int i = 0; i < L.n[0]; i++) {
        double cl[METRICS_LEFT_N] = {0};
        for (int j = 0; j < L.n[1]; j++)
            for (int k = 0; k < L.n[2]; k++) {
                const int c[3] = {i, j, k};
                const size_t idx = at(&L, c);
                if (part[idx] && !res[idx])
                    over += 1;
                if (!res[idx] || part[idx])
                    continue;
                left += 1;
                /* classify a fixed share of the left cells when there are many (a hash of the
                 * cell, so the same cells for a seed and thread count): bounded time */
                if (stride > 1 && (uint32_t)(idx * 2654435761u) % (uint32_t)stride)
                    continue;
                double p[3], d2;
                grid_point(&L.g, i, j, k, p);
                const int s = metrics_kdtree_nearest(kd, p, &d2);
                int kind;
                double dist[3], gap[3];
                for (int a = 0; a < 3; a++)
                    axis_runs(&L, part, c, a, far, &dist[a], &gap[a]);
                const double *nv = tnrm + 3 * (size_t)s;
                int ax = 0;
                for (int a = 1; a < 3; a++)
                    if (fabs(nv[a]) > fabs(nv[ax]))
                        ax = a;
                if (!reach[idx]) {
                    kind = METRICS_LEFT_UNDERCUT;
                } else if (fmin(gap[0], fmin(gap[1], gap[2])) < o->tool_d_mm) {
                    kind = METRICS_LEFT_NARROW;
                } else {
                    /* an inside corner as seen from an approach it is reachable from: the
                     * part within corner_r along both axes across that approach */
                    int corner = 0;
                    for (int a = 0; a < 3 && !corner; a++)
                        if (reach[idx] & (3u << (2 * a)))
                            corner = dist[(a + 1) % 3] <= corner_r && dist[(a + 2) % 3] <= corner_r;
                    /* a face seen end-on from its own side is a floor; one parallel to an axis
                     * the cell is reached along (a vertical wall of any azimuth, a bore) is
                     * a wall, cut by the side of a cutter on that axis; the rest is angled */
                    int wall = 0;
                    for (int a = 0; a < 3 && !wall; a++)
                        wall = fabs(nv[a]) <= sin_ang && (reach[idx] & (3u << (2 * a)));
                    if (corner)
                        kind = METRICS_LEFT_CORNER;
                    else if (fabs(nv[ax]) >= cos_ang &&
                             (reach[idx] & (1u << (2 * ax + (nv[ax] > 0)))))
                        kind = METRICS_LEFT_FLOOR;
                    else if (wall || fabs(nv[ax]) >= cos_ang)
                        kind = METRICS_LEFT_WALL;
                    else
                        kind = METRICS_LEFT_ANGLED;
                }
                cl[kind] += 1;
            }
#pragma omp critical
        for (int q = 0; q < METRICS_LEFT_N; q++)
            cls[q] += cl[q];
    }
    out->left_mm3 = left * cell_mm3;
    out->over_mm3 = over * cell_mm3;
    double ncls = 0;
    for (int q = 0; q < METRICS_LEFT_N; q++)
        ncls += cls[q];
    for (int q = 0; q < METRICS_LEFT_N; q++) /* the sampled shares of the whole left volume */
        out->class_mm3[q] = ncls > 0 ? cls[q] / ncls * out->left_mm3 : 0;
    /* Thickness on the result's surface: each sample's exact signed distance to the part's
     * surface (tgrid_distance; +: material left, −: over-cut). All samples count toward the
     * percentiles (a sample on the part's surface leaves 0); "reachable" keeps those whose cell
     * some axis approach reaches (the others marked NaN, then dropped). */
    size_t n_all = (size_t)o->n_points, n_reach = 0;
    double *th_all = thick, *th_reach = thick + n_all, over_max = 0, lmax = 0;
#pragma omp parallel for schedule(dynamic, 256) reduction(max : over_max, lmax)
    for (size_t q = 0; q < n_all; q++) {
        const double *x = rpts + 3 * q;
        const double sd = tgrid_distance(&tg, x), th = sd > 0 ? sd : 0;
        if (sd < 0)
            over_max = fmax(over_max, -sd);
        lmax = fmax(lmax, th);
        th_all[q] = th;
        int c[3];
        for (int a = 0; a < 3; a++) {
            c[a] = (int)floor((x[a] - lo[a]) / L.h[a]);
            c[a] = c[a] < 0 ? 0 : c[a] >= L.n[a] ? L.n[a] - 1 : c[a];
        }
        th_reach[q] = reach[at(&L, c)] ? th : NAN;
    }
    for (size_t q = 0; q < n_all; q++)
        if (!isnan(th_reach[q]))
            th_reach[n_reach++] = th_reach[q];
    out->left_max_mm = lmax;
    out->over_max_mm = over_max;
    out->left_p95_mm = quantile(th_all, n_all, 0.95);
    out->left_p95_reach_mm = quantile(th_reach, n_reach, 0.95);
done:
    metrics_kdtree_free(kd);
    free(part);
    free(reach);
    free(res);
    free(tpts);
    free(tnrm);
    free(rpts);
    free(rnrm);
    free(thick);
    tgrid_free(&tg);
    return rc;
}
