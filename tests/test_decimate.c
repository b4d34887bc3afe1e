/* test_decimate.c — mesh_decimate on a carved box with a through hole (surface.h) and on the
 * demo plate's plan carved at 64 cells (plan.h): the result stays closed, keeps its volume, loses
 * most triangles and stays within the tolerance of the original surface, both ways (distances
 * measured exactly, point to triangle, on dense samples); mesh_simplify_result's default. */
#include "util/cnc_error.h"
#include "mesh/mesh.h"
#include "mesh/mesh_decimate.h"
#include "plan/plan.h"
#include "surface/surface.h"
#include "testlib.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Box |x|<=0.4, |y|<=0.3, |z|<=0.15 minus a z cylinder of radius 0.12: material where < 0. */
static float field(double x, double y, double z)
{
    double b = fmax(fmax(fabs(x) - 0.4, fabs(y) - 0.3), fabs(z) - 0.15);
    return (float)fmax(b, 0.12 - sqrt(x * x + y * y));
}

static void vsub(const double *a, const double *b, double *o)
{
    for (int i = 0; i < 3; i++)
        o[i] = a[i] - b[i];
}
static double vdot(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* Squared distance from p to triangle abc (Ericson, Real-Time Collision Detection, 5.1.5). */
static double dist2_tri(const double *p, const double *a, const double *b, const double *c)
{
    double ab[3], ac[3], ap[3], bp[3], cp[3], q[3];
    vsub(b, a, ab), vsub(c, a, ac), vsub(p, a, ap);
    double d1 = vdot(ab, ap), d2 = vdot(ac, ap);
    if (d1 <= 0 && d2 <= 0)
        return vdot(ap, ap);
    vsub(p, b, bp);
    double d3 = vdot(ab, bp), d4 = vdot(ac, bp);
    if (d3 >= 0 && d4 <= d3)
        return vdot(bp, bp);
    double vc = d1 * d4 - d3 * d2, v, w;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        v = d1 / (d1 - d3);
        for (int i = 0; i < 3; i++)
            q[i] = a[i] + v * ab[i] - p[i];
        return vdot(q, q);
    }
    vsub(p, c, cp);
    double d5 = vdot(ab, cp), d6 = vdot(ac, cp);
    if (d6 >= 0 && d5 <= d6)
        return vdot(cp, cp);
    double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        w = d2 / (d2 - d6);
        for (int i = 0; i < 3; i++)
            q[i] = a[i] + w * ac[i] - p[i];
        return vdot(q, q);
    }
    double va = d3 * d6 - d5 * d4;
    if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (int i = 0; i < 3; i++)
            q[i] = b[i] + w * (c[i] - b[i]) - p[i];
        return vdot(q, q);
    }
    double den = 1 / (va + vb + vc);
    v = vb * den, w = vc * den;
    for (int i = 0; i < 3; i++)
        q[i] = a[i] + ab[i] * v + ac[i] * w - p[i];
    return vdot(q, q);
}

/* Distance from p to the nearest triangle of m (brute force: the meshes here are small). */
static double dist_mesh(const double *p, const mesh_t *m)
{
    double best = INFINITY;
    for (int f = 0; f < m->nt; f++) {
        const int *t = m->t + 3 * f;
        double d = dist2_tri(p, m->v + 3 * t[0], m->v + 3 * t[1], m->v + 3 * t[2]);
        if (d < best)
            best = d;
    }
    return sqrt(best);
}

/* Largest distance from points of a (vertices, edge midpoints, centroids) to the surface b. */
static double max_dev(const mesh_t *a, const mesh_t *b)
{
    double worst = 0;
    for (int f = 0; f < a->nt; f++) {
        const double *p[3];
        for (int c = 0; c < 3; c++)
            p[c] = a->v + 3 * a->t[3 * f + c];
        double s[7][3];
        for (int i = 0; i < 3; i++) {
            s[0][i] = (p[0][i] + p[1][i] + p[2][i]) / 3;
            s[1][i] = (p[0][i] + p[1][i]) / 2, s[2][i] = (p[1][i] + p[2][i]) / 2;
            s[3][i] = (p[2][i] + p[0][i]) / 2;
            s[4][i] = p[0][i], s[5][i] = p[1][i], s[6][i] = p[2][i];
        }
        for (int k = 0; k < 7; k++) {
            double d = dist_mesh(s[k], b);
            if (d > worst)
                worst = d;
        }
    }
    return worst;
}

static void test_box_with_hole(void)
{
    const int n = 33; /* nodes per axis over [-0.5, 0.5]: step 1/32 */
    int nn[3] = {n, n, n};
    double origin[3] = {-0.5, -0.5, -0.5}, step[3] = {1.0 / (n - 1), 1.0 / (n - 1), 1.0 / (n - 1)};
    float *f = malloc(sizeof(float) * n * n * n);
    CHECK(f != NULL, "alloc");
    if (!f)
        return;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            for (int k = 0; k < n; k++)
                f[(i * n + j) * n + k] =
                    field(origin[0] + i * step[0], origin[1] + j * step[1], origin[2] + k * step[2]);
    mesh_t orig = {0}, dec = {0};
    int rc = surface_extract(f, nn, origin, step, 0.0f, &orig);
    free(f);
    CHECK(rc == 0, "extract: %s", cnc_last_error());
    if (rc)
        return;
    mesh_stats_t s0, s1;
    mesh_compute_stats(&orig, &s0);
    CHECK(s0.n_boundary_edges == 0 && s0.n_nonmanifold_edges == 0, "input closed");

    CHECK(mesh_alloc(&dec, orig.nv, orig.nt) == 0, "alloc copy");
    memcpy(dec.v, orig.v, sizeof(double) * 3 * orig.nv);
    memcpy(dec.t, orig.t, sizeof(int) * 3 * orig.nt);
    const double tol = 1e-3; /* 1/31 of a lattice step */
    int removed = -1;
    rc = mesh_decimate(&dec, tol, 0, &removed);
    CHECK(rc == 0, "decimate: %s", cnc_last_error());
    CHECK(removed == orig.nt - dec.nt, "n_removed %d vs %d", removed, orig.nt - dec.nt);
    mesh_compute_stats(&dec, &s1);
    printf("box with hole: %d -> %d triangles\n", orig.nt, dec.nt);
    CHECK(s1.n_boundary_edges == 0, "boundary edges %d", s1.n_boundary_edges);
    CHECK(s1.n_nonmanifold_edges == 0, "non-manifold edges %d", s1.n_nonmanifold_edges);
    CHECK(s1.n_inconsistent_edges == 0, "inconsistent edges %d", s1.n_inconsistent_edges);
    CHECK(s1.n_degenerate == 0, "degenerate triangles %d", s1.n_degenerate);
    CHECK(s1.n_components == 1, "components %d", s1.n_components);
    CHECK(fabs(s1.volume - s0.volume) < 1e-3 * s0.volume, "volume %.9g vs %.9g", s1.volume,
          s0.volume);
    CHECK(dec.nt * 5 < orig.nt, "only %d -> %d triangles", orig.nt, dec.nt);
    /* Two-sided: the new surface near the old one, and the old one near the new one. A small
     * slack (1.5x) for the plane-quadric bound being a heuristic across several collapses. */
    double d_new = max_dev(&dec, &orig), d_old = 0;
    for (int i = 0; i < orig.nv; i++) {
        double d = dist_mesh(orig.v + 3 * i, &dec);
        if (d > d_old)
            d_old = d;
    }
    printf("max deviation: decimated->original %.3g, original->decimated %.3g (tol %g)\n", d_new,
           d_old, tol);
    CHECK(d_new <= 1.5 * tol, "decimated surface %.3g from the original", d_new);
    CHECK(d_old <= 1.5 * tol, "original vertices %.3g from the decimated surface", d_old);

    /* Deterministic: a second run gives the same mesh. */
    mesh_t again = {0};
    CHECK(mesh_alloc(&again, orig.nv, orig.nt) == 0, "alloc copy");
    memcpy(again.v, orig.v, sizeof(double) * 3 * orig.nv);
    memcpy(again.t, orig.t, sizeof(int) * 3 * orig.nt);
    CHECK(mesh_decimate(&again, tol, 0, NULL) == 0, "second run");
    CHECK(again.nt == dec.nt && again.nv == dec.nv &&
              !memcmp(again.t, dec.t, sizeof(int) * 3 * dec.nt) &&
              !memcmp(again.v, dec.v, sizeof(double) * 3 * dec.nv),
          "second run differs");

    /* min_faces stops early. */
    CHECK(mesh_decimate(&again, 10, 500, NULL) == 0 && again.nt <= dec.nt && again.nt >= 500,
          "min_faces: %d", again.nt);
    /* Bad tolerance. */
    CHECK(mesh_decimate(&again, 0, 0, NULL) == CNC_EINVAL, "tolerance 0 refused");
    CHECK(mesh_decimate(&again, NAN, 0, NULL) == CNC_EINVAL, "NaN refused");
    mesh_free(&again);
    mesh_free(&dec);
    mesh_free(&orig);
}

/* A mesh already at or below min_faces (here 2 < 4) is returned untouched. */
static void test_small_untouched(void)
{
    mesh_t m = {0};
    CHECK(mesh_alloc(&m, 4, 2) == 0, "alloc");
    double v[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
    int t[6] = {0, 1, 2, 1, 3, 2};
    memcpy(m.v, v, sizeof v), memcpy(m.t, t, sizeof t);
    /* min_faces 0 -> 4 > 2 faces: nothing to do, returns 0 untouched. */
    CHECK(mesh_decimate(&m, 1, 0, NULL) == 0 && m.nt == 2, "small mesh untouched");
    mesh_free(&m);
}

/* Triangles of a mesh in a uniform grid of cubes of side cs, for distance queries. */
typedef struct {
    const mesh_t *m;
    double lo[3], cs;
    int n[3];
    int *start, *list;
} tgrid_t;

static void tgrid_build(tgrid_t *g, const mesh_t *m, double cs)
{
    double hi[3];
    mesh_bbox(m, g->lo, hi);
    g->m = m, g->cs = cs;
    for (int a = 0; a < 3; a++) {
        g->lo[a] -= cs;
        g->n[a] = (int)((hi[a] - g->lo[a]) / cs) + 2;
    }
    size_t nc = (size_t)g->n[0] * g->n[1] * g->n[2];
    g->start = calloc(nc + 1, sizeof(int));
    int *fill = calloc(nc, sizeof(int));
    for (int pass = 0; pass < 2; pass++) {
        if (pass) {
            for (size_t c = 0; c < nc; c++)
                g->start[c + 1] += g->start[c];
            g->list = malloc(sizeof(int) * (size_t)g->start[nc]);
        }
        for (int f = 0; f < m->nt; f++) {
            int i0[3], i1[3];
            for (int a = 0; a < 3; a++) {
                double l = INFINITY, h = -INFINITY;
                for (int c = 0; c < 3; c++) {
                    double x = m->v[3 * m->t[3 * f + c] + a];
                    l = fmin(l, x), h = fmax(h, x);
                }
                i0[a] = (int)((l - g->lo[a]) / cs), i1[a] = (int)((h - g->lo[a]) / cs);
            }
            for (int i = i0[0]; i <= i1[0]; i++)
                for (int j = i0[1]; j <= i1[1]; j++)
                    for (int k = i0[2]; k <= i1[2]; k++) {
                        size_t c = ((size_t)i * g->n[1] + j) * g->n[2] + k;
                        if (!pass)
                            g->start[c + 1]++;
                        else
                            g->list[g->start[c] + fill[c]++] = f;
                    }
        }
    }
    free(fill);
}

/* Distance from p to the mesh, exact when below r (else r). */
static double tgrid_dist(const tgrid_t *g, const double *p, double r)
{
    double best = r * r;
    int i0[3], i1[3];
    for (int a = 0; a < 3; a++) {
        i0[a] = (int)((p[a] - r - g->lo[a]) / g->cs), i1[a] = (int)((p[a] + r - g->lo[a]) / g->cs);
        i0[a] = i0[a] < 0 ? 0 : i0[a], i1[a] = i1[a] >= g->n[a] ? g->n[a] - 1 : i1[a];
    }
    for (int i = i0[0]; i <= i1[0]; i++)
        for (int j = i0[1]; j <= i1[1]; j++)
            for (int k = i0[2]; k <= i1[2]; k++) {
                size_t c = ((size_t)i * g->n[1] + j) * g->n[2] + k;
                for (int q = g->start[c]; q < g->start[c + 1]; q++) {
                    const int *t = g->m->t + 3 * g->list[q];
                    double d = dist2_tri(p, g->m->v + 3 * t[0], g->m->v + 3 * t[1], g->m->v + 3 * t[2]);
                    if (d < best)
                        best = d;
                }
            }
    return sqrt(best);
}

/* Largest distance from a's surface to b's: every triangle of a sampled on a barycentric lattice
 * of spacing <= step (corners, edges and inside). */
static double max_dev_grid(const mesh_t *a, const mesh_t *b, double step, double r)
{
    tgrid_t g;
    tgrid_build(&g, b, fmax(r, 0.25));
    double worst = 0;
    for (int f = 0; f < a->nt; f++) {
        const double *p0 = a->v + 3 * a->t[3 * f], *p1 = a->v + 3 * a->t[3 * f + 1],
                     *p2 = a->v + 3 * a->t[3 * f + 2];
        double e1[3], e2[3], e3[3];
        vsub(p1, p0, e1), vsub(p2, p0, e2), vsub(p2, p1, e3);
        double l = sqrt(fmax(vdot(e1, e1), fmax(vdot(e2, e2), vdot(e3, e3))));
        int n = (int)ceil(l / step);
        n = n < 1 ? 1 : n > 400 ? 400 : n;
        for (int i = 0; i <= n; i++)
            for (int j = 0; i + j <= n; j++) {
                double q[3];
                for (int c = 0; c < 3; c++)
                    q[c] = p0[c] + (e1[c] * i + e2[c] * j) / n;
                double d = tgrid_dist(&g, q, r);
                if (d > worst)
                    worst = d;
            }
    }
    free(g.start), free(g.list);
    return worst;
}

/* The demo plate's plan (four holes, a pocket) carved at 64 cells: simplified by
 * mesh_simplify_result's default (0.01 mm here), it stays closed and within the tolerance of
 * the full mesh both ways, and --tolerance 0 (tol_mm 0) leaves it whole. */
static void test_carved_plan(void)
{
    plan_t p;
    if (plan_read("samples/demo-plate.plan.json", &p) < 0) {
        CHECK(0, "read samples/demo-plate.plan.json (run from the repository root): %s",
              cnc_last_error());
        return;
    }
    const int res = 64;
    mesh_t full = {0}, dec = {0};
    CHECK(plan_carve_mesh(&p, res, &full) == 0, "carve: %s", cnc_last_error());
    double size[3];
    plan_stock_size_mm(&p, size);
    double cell = fmax(size[0], fmax(size[1], size[2])) / res; /* 1.08 mm */
    double tol = mesh_decimate_default_tol(cell);
    CHECK(tol == MESH_DECIMATE_DEFAULT_MM, "default tolerance %g for a %g mm cell", tol, cell);
    CHECK(fabs(mesh_decimate_default_tol(0.1) - 0.005) < 1e-12, "default for 0.1 mm cells: %g",
          mesh_decimate_default_tol(0.1));
    CHECK(mesh_alloc(&dec, full.nv, full.nt) == 0, "alloc copy");
    memcpy(dec.v, full.v, sizeof(double) * 3 * full.nv);
    memcpy(dec.t, full.t, sizeof(int) * 3 * full.nt);
    double used = -1;
    CHECK(mesh_simplify_result(&dec, 0, cell, &used) == 0 && dec.nt == full.nt && used == 0,
          "tolerance 0 keeps every triangle");
    CHECK(mesh_simplify_result(&dec, -1, cell, &used) == 0 && used == tol, "default: %s",
          cnc_last_error());
    mesh_stats_t s0, s1;
    mesh_compute_stats(&full, &s0);
    mesh_compute_stats(&dec, &s1);
    printf("demo plate at %d cells: %d -> %d triangles at %g mm\n", res, full.nt, dec.nt, tol);
    CHECK(s1.n_boundary_edges == 0 && s1.n_nonmanifold_edges == 0 && s1.n_inconsistent_edges == 0,
          "not closed: %d boundary, %d non-manifold, %d inconsistent edges", s1.n_boundary_edges,
          s1.n_nonmanifold_edges, s1.n_inconsistent_edges);
    CHECK(s1.n_degenerate == 0 && s1.n_components == s0.n_components, "degenerate %d, components "
          "%d vs %d", s1.n_degenerate, s1.n_components, s0.n_components);
    CHECK(dec.nt * 10 < full.nt, "only %d -> %d triangles", full.nt, dec.nt);
    CHECK(fabs(s1.volume - s0.volume) < 1e-4 * s0.volume, "volume %.9g vs %.9g", s1.volume,
          s0.volume);
    double d_new = max_dev_grid(&dec, &full, 0.2, 0.1), d_old = max_dev_grid(&full, &dec, 0.2, 0.1);
    printf("max deviation: simplified->full %.4g mm, full->simplified %.4g mm (tol %g)\n", d_new,
           d_old, tol);
    CHECK(d_new <= tol * 1.0001, "simplified surface %.4g mm from the full one", d_new);
    CHECK(d_old <= tol * 1.0001, "full surface %.4g mm from the simplified one", d_old);
    mesh_free(&dec);
    mesh_free(&full);
    plan_free(&p);
}

int main(void)
{
    test_box_with_hole();
    test_carved_plan();
    test_small_untouched();
    return test_report("test_decimate");
}
