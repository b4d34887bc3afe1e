/* test_surface.c — marching tetrahedra against closed forms: a sphere (volume, area, closed,
 * outward), a box with faces between lattice nodes (flat faces come out flat), material reaching
 * the lattice border (still closed: the cap sits half a step inside), and nodes exactly on the
 * iso value (no zero-area triangles). Closedness is checked here independently of mesh.c. */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "surface/surface.h"
#include "testlib.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef double (*field_fn)(const double p[3], const void *ctx);

/* Sample fn on an n³ lattice starting at o with step h. */
static float *sample(field_fn fn, const void *ctx, const int n[3], const double o[3], double h)
{
    float *f = malloc((size_t)n[0] * n[1] * n[2] * sizeof *f);
    for (int i = 0; i < n[0]; i++)
        for (int j = 0; j < n[1]; j++)
            for (int k = 0; k < n[2]; k++) {
                double p[3] = {o[0] + i * h, o[1] + j * h, o[2] + k * h};
                f[((size_t)i * n[1] + j) * n[2] + k] = (float)fn(p, ctx);
            }
    return f;
}

static void free_mesh(mesh_t *m)
{
    free(m->v);
    free(m->t);
    memset(m, 0, sizeof *m);
}

/* Half-edge (a -> b) keyed by its undirected edge. */
typedef struct {
    int lo, hi, fwd;
} hedge_t;

static int hedge_cmp(const void *x, const void *y)
{
    const hedge_t *a = x, *b = y;
    if (a->lo != b->lo)
        return a->lo < b->lo ? -1 : 1;
    if (a->hi != b->hi)
        return a->hi < b->hi ? -1 : 1;
    return a->fwd - b->fwd;
}

/* Number of undirected edges NOT used exactly twice with opposite directions (0 = closed and
 * consistently oriented). Degenerate triangles (repeated index) count as bad too. */
static int bad_edges(const mesh_t *m)
{
    size_t ne = (size_t)m->nt * 3;
    hedge_t *h = malloc((ne ? ne : 1) * sizeof *h);
    int bad = 0;
    for (int t = 0; t < m->nt; t++)
        for (int e = 0; e < 3; e++) {
            int a = m->t[3 * t + e], b = m->t[3 * t + (e + 1) % 3];
            if (a == b)
                bad++;
            hedge_t *x = &h[3 * (size_t)t + e];
            x->lo = a < b ? a : b;
            x->hi = a < b ? b : a;
            x->fwd = a < b;
        }
    qsort(h, ne, sizeof *h, hedge_cmp);
    for (size_t i = 0; i < ne;) {
        size_t j = i;
        while (j < ne && h[j].lo == h[i].lo && h[j].hi == h[i].hi)
            j++;
        if (j - i != 2 || h[i].fwd == h[i + 1].fwd)
            bad++;
        i = j;
    }
    free(h);
    return bad;
}

static void tri_geom(const mesh_t *m, int t, double cr[3], double cen[3])
{
    const double *a = m->v + 3 * m->t[3 * t], *b = m->v + 3 * m->t[3 * t + 1],
                 *c = m->v + 3 * m->t[3 * t + 2];
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    cr[0] = u[1] * w[2] - u[2] * w[1];
    cr[1] = u[2] * w[0] - u[0] * w[2];
    cr[2] = u[0] * w[1] - u[1] * w[0];
    for (int x = 0; x < 3; x++)
        cen[x] = (a[x] + b[x] + c[x]) / 3;
}

/* Signed volume by the divergence theorem, area, and the smallest triangle area. */
static void vol_area(const mesh_t *m, double *vol, double *area, double *min_area)
{
    double v = 0, s = 0, mn = INFINITY;
    for (int t = 0; t < m->nt; t++) {
        const double *a = m->v + 3 * m->t[3 * t], *b = m->v + 3 * m->t[3 * t + 1],
                     *c = m->v + 3 * m->t[3 * t + 2];
        v += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
              a[2] * (b[0] * c[1] - b[1] * c[0])) / 6.0;
        double cr[3], cen[3];
        tri_geom(m, t, cr, cen);
        double at = 0.5 * sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
        s += at;
        if (at < mn)
            mn = at;
    }
    *vol = v;
    *area = s;
    *min_area = mn;
}

static double sphere_fn(const double p[3], const void *ctx)
{
    const double *c = ctx; /* centre x, y, z, radius */
    double dx = p[0] - c[0], dy = p[1] - c[1], dz = p[2] - c[2];
    return sqrt(dx * dx + dy * dy + dz * dz) - c[3];
}

static double box_fn(const double p[3], const void *ctx)
{
    const double *e = ctx; /* half-extents a, b, c */
    return fmax(fabs(p[0]) - e[0], fmax(fabs(p[1]) - e[1], fabs(p[2]) - e[2]));
}

static double const_fn(const double p[3], const void *ctx)
{
    (void)p;
    return *(const double *)ctx;
}

static double plane_fn(const double p[3], const void *ctx)
{
    (void)ctx;
    return p[0]; /* material where x < 0 */
}

static void test_sphere(void)
{
    const double R = 0.7, h = 2.0 / 64;
    const double ctx[4] = {0.013, -0.021, 0.007, R}; /* off-centre: no symmetry luck */
    int n[3] = {65, 65, 65};
    double o[3] = {-1, -1, -1}, st[3] = {h, h, h};
    float *f = sample(sphere_fn, ctx, n, o, h);
    mesh_t m;
    CHECK(surface_extract(f, n, o, st, 0.0f, &m) == 0, "%s", cnc_last_error());
    CHECK(m.nt > 1000, "sphere: %d triangles", m.nt);
    CHECK(bad_edges(&m) == 0, "sphere: %d edges not shared by exactly two opposite half-edges",
          bad_edges(&m));
    double vol, area, mn;
    vol_area(&m, &vol, &area, &mn);
    double v0 = 4.0 / 3.0 * M_PI * R * R * R, a0 = 4 * M_PI * R * R;
    CHECK(vol > 0, "sphere volume %g must be positive (outward orientation)", vol);
    CHECK_NEAR(vol / v0, 1.0, 0.01, "sphere volume / (4/3 pi R^3)");
    CHECK_NEAR(area / a0, 1.0, 0.02, "sphere area / (4 pi R^2)");
    CHECK(mn > 0, "sphere: a zero-area triangle (min area %g)", mn);
    /* Every triangle faces away from the centre, and every vertex lies on the sphere to within
     * the chord error of linear interpolation over one diagonal (h * sqrt(3))^2 / (8 R). */
    int inward = 0;
    for (int t = 0; t < m.nt; t++) {
        double cr[3], cen[3];
        tri_geom(&m, t, cr, cen);
        if (cr[0] * (cen[0] - ctx[0]) + cr[1] * (cen[1] - ctx[1]) + cr[2] * (cen[2] - ctx[2]) <= 0)
            inward++;
    }
    CHECK(inward == 0, "sphere: %d triangles face inward", inward);
    double chord = 3 * h * h / (8 * R), worst = 0;
    for (int v = 0; v < m.nv; v++)
        worst = fmax(worst, fabs(sphere_fn(m.v + 3 * v, ctx)));
    CHECK(worst <= chord, "sphere: a vertex %g off the sphere (chord bound %g)", worst, chord);
    free_mesh(&m);
    free(f);
}

static void test_box(void)
{
    /* Faces at ±a, ±b, ±c fall between lattice nodes (-0.5 + k/64): 0.31*64 = 19.84 etc. */
    const double e[3] = {0.31, 0.23, 0.17}, h = 1.0 / 64;
    int n[3] = {65, 65, 65};
    double o[3] = {-0.5, -0.5, -0.5}, st[3] = {h, h, h};
    float *f = sample(box_fn, e, n, o, h);
    mesh_t m;
    CHECK(surface_extract(f, n, o, st, 0.0f, &m) == 0, "%s", cnc_last_error());
    CHECK(bad_edges(&m) == 0, "box: %d bad edges", bad_edges(&m));
    double vol, area, mn;
    vol_area(&m, &vol, &area, &mn);
    double v0 = 8 * e[0] * e[1] * e[2];
    /* Away from the box's edges the field is |x| - a at both ends of every cut lattice edge
     * (a vertex more than 2h from the other two faces has both endpoints within sqrt(3)h, where
     * the other terms stay below -h while this one is above -h), so the linear interpolation is
     * exact and the vertex lies ON the face. Near an edge, max() switches terms inside a cell
     * and the cut is a chamfer; the field is convex, so the piecewise-linear interpolant is >=
     * the field and every vertex lies inside or on the box. */
    double flat_worst = 0, out_worst = 0;
    int n_flat = 0;
    for (int v = 0; v < m.nv; v++) {
        const double *p = m.v + 3 * v;
        int near = 0;
        for (int x = 0; x < 3; x++)
            near += fabs(fabs(p[x]) - e[x]) < 2 * h;
        double fv = box_fn(p, e);
        out_worst = fmax(out_worst, fv);
        if (near == 1) {
            flat_worst = fmax(flat_worst, fabs(fv));
            n_flat++;
        }
    }
    CHECK(n_flat > m.nv / 2, "box: only %d of %d vertices on flat parts", n_flat, m.nv);
    CHECK(flat_worst < 1e-6 * h, "box: a face vertex %g off its face", flat_worst);
    CHECK(out_worst < 1e-6 * h, "box: a vertex %g outside the box", out_worst);
    /* So the volume can only fall short, by the chamfers along the 12 edges (total length
     * 8(a+b+c)); each chamfer lies in the box part of the cells the edge's bisector planes
     * cross near the edge, well under h^2 of cross-section. */
    double ltot = 8 * (e[0] + e[1] + e[2]);
    CHECK(vol <= v0 * (1 + 1e-9), "box volume %.9g exceeds 8abc = %.9g", vol, v0);
    CHECK(vol >= v0 - h * h * ltot, "box volume %.9g below 8abc - h^2 L = %.9g", vol,
          v0 - h * h * ltot);
    printf("box: volume %.9g, 8abc = %.9g, chamfer loss per unit edge %.4f h^2\n", vol, v0,
           (v0 - vol) / ltot / (h * h));
    CHECK(mn > 0, "box: a zero-area triangle");
    free_mesh(&m);
    free(f);
}

static void test_border(void)
{
    /* Everything is material: the border nodes are treated as outside and the field is
     * reflected there (|-1| = +1), so every cut edge runs from a border node to an interior one
     * and is cut at its midpoint: every vertex lies on the box B half a step inside the border,
     * and the enclosed region (pieces of tetrahedra around interior nodes, inside the convex B)
     * is within B. Along B's 12 edges the Kuhn diagonal of a cell can cross the corner of B, so
     * the cut there is a small chamfer rather than the right angle: the volume falls short of
     * ((n-2)h)^3 by at most a sliver of each cell column along B's edges (bound h^2/4 each). */
    const double minus1 = -1, h = 0.1;
    int n[3] = {9, 7, 6};
    double o[3] = {1, 2, 3}, st[3] = {h, h, h};
    float *f = sample(const_fn, &minus1, n, o, h);
    mesh_t m;
    CHECK(surface_extract(f, n, o, st, 0.0f, &m) == 0, "%s", cnc_last_error());
    CHECK(bad_edges(&m) == 0, "full lattice: %d bad edges", bad_edges(&m));
    double vol, area, mn;
    vol_area(&m, &vol, &area, &mn);
    double v0 = (n[0] - 2) * h * (n[1] - 2) * h * (n[2] - 2) * h;
    double ledge = 4 * h * ((n[0] - 2) + (n[1] - 2) + (n[2] - 2));
    CHECK(vol <= v0 + 1e-12, "full lattice volume %.9g exceeds ((n-2)h)^3 = %.9g", vol, v0);
    CHECK(vol >= v0 - 0.25 * h * h * ledge, "full lattice volume %.9g too small (bound %.9g)", vol,
          v0 - 0.25 * h * h * ledge);
    printf("full lattice: volume %.9g, ((n-2)h)^3 = %.9g, chamfer loss per unit edge %.4f h^2\n",
           vol, v0, (v0 - vol) / ledge / (h * h));
    int off = 0;
    for (int v = 0; v < m.nv; v++) {
        int on = 0;
        for (int x = 0; x < 3; x++) {
            double lo = o[x] + 0.5 * h, hi = o[x] + (n[x] - 1.5) * h, c = m.v[3 * v + x];
            CHECK(c >= lo - 1e-12 && c <= hi + 1e-12, "vertex outside the half-step box");
            on |= fabs(c - lo) < 1e-12 || fabs(c - hi) < 1e-12;
        }
        off += !on;
    }
    CHECK(off == 0, "full lattice: %d vertices not on the half-step box", off);
    free_mesh(&m);
    free(f);

    /* A sphere cut by the lattice border on several sides: still closed and outward. */
    const double ctx[4] = {0.3, 0.1, 0.0, 0.9};
    int n2[3] = {41, 41, 41};
    double o2[3] = {-1, -1, -1}, st2[3] = {0.05, 0.05, 0.05};
    float *f2 = sample(sphere_fn, ctx, n2, o2, 0.05);
    CHECK(surface_extract(f2, n2, o2, st2, 0.0f, &m) == 0, "%s", cnc_last_error());
    CHECK(bad_edges(&m) == 0, "clipped sphere: %d bad edges", bad_edges(&m));
    vol_area(&m, &vol, &area, &mn);
    CHECK(vol > 0, "clipped sphere volume %g must be positive", vol);
    CHECK(vol < 4.0 / 3.0 * M_PI * 0.9 * 0.9 * 0.9, "clipped sphere volume %g too large", vol);
    free_mesh(&m);
    free(f2);
}

static void test_on_iso(void)
{
    /* field = x with nodes exactly at x = 0 (o = -1, h = 0.125): those nodes are nudged to the
     * outside, so the cut sits a hair inside x = 0 and no triangle collapses onto a node. */
    int n[3] = {17, 9, 9};
    double o[3] = {-1, -0.5, -0.5}, st[3] = {0.125, 0.125, 0.125};
    float *f = sample(plane_fn, NULL, n, o, 0.125);
    mesh_t m;
    CHECK(surface_extract(f, n, o, st, 0.0f, &m) == 0, "%s", cnc_last_error());
    CHECK(bad_edges(&m) == 0, "plane on nodes: %d bad edges", bad_edges(&m));
    double vol, area, mn;
    vol_area(&m, &vol, &area, &mn);
    CHECK(mn > 1e-20, "plane on nodes: min triangle area %g", mn);
    /* The material lies in x < 0 with the y, z caps half a step inside the border (the field
     * does not vary in y, z, so reflected border values cut those edges at their midpoints). */
    CHECK(vol > 0 && vol < 1.0 * (7 * 0.125) * (7 * 0.125), "plane on nodes: volume %g", vol);
    double worst = 0;
    for (int v = 0; v < m.nv; v++)
        if (m.v[3 * v] > -0.5 && fabs(m.v[3 * v + 1]) < 0.4 && fabs(m.v[3 * v + 2]) < 0.4)
            worst = fmax(worst, fabs(m.v[3 * v]));
    /* surface.c keeps vertices 1e-3 of an edge away from the nodes (so welding cannot merge
     * them): a plane through the nodes comes out at most 1e-3 step off, and no more */
    CHECK(worst <= 1.0001e-3 * 0.125, "plane on nodes: a vertex %g off x = 0", worst);
    free_mesh(&m);
    free(f);
}

static void test_errors(void)
{
    float f[8] = {-1, 1, 1, 1, 1, 1, 1, NAN};
    int n[3] = {2, 2, 2};
    double o[3] = {0, 0, 0}, st[3] = {1, 1, 1}, bad[3] = {1, 0, 1};
    mesh_t m;
    CHECK(surface_extract(f, n, o, st, 0.0f, &m) == CNC_EINVAL, "NaN field accepted");
    CHECK(strstr(cnc_last_error(), "NaN") != NULL, "message: %s", cnc_last_error());
    f[7] = 1;
    CHECK(surface_extract(f, n, o, bad, 0.0f, &m) == CNC_EINVAL, "zero step accepted");
    int n1[3] = {1, 2, 2};
    CHECK(surface_extract(f, n1, o, st, 0.0f, &m) == CNC_EINVAL, "n = 1 accepted");
    /* No sign change at all (the only inside node is on the border, so it is outside). */
    CHECK(surface_extract(f, n, o, st, 0.0f, &m) == 0, "%s", cnc_last_error());
    CHECK(m.nt == 0 && m.nv == 0, "2x2x2 lattice: all nodes are border nodes, got %d tris", m.nt);
    free_mesh(&m);
}

static void test_speed(void)
{
    /* 257³, the evaluation lattice; timed, not asserted (the figure goes in the report). */
    const double ctx[4] = {0.0, 0.0, 0.0, 0.4};
    int n[3] = {257, 257, 257};
    double h = 1.0 / 256, o[3] = {-0.5, -0.5, -0.5}, st[3] = {h, h, h};
    float *f = sample(sphere_fn, ctx, n, o, h);
    double t0 = cnc_now();
    mesh_t m;
    CHECK(surface_extract(f, n, o, st, 0.0f, &m) == 0, "%s", cnc_last_error());
    double dt = cnc_now() - t0;
    printf("surface_extract 257^3 sphere: %d vertices, %d triangles, %.3f s\n", m.nv, m.nt, dt);
    CHECK(bad_edges(&m) == 0, "257^3 sphere not closed");
    free_mesh(&m);
    free(f);
}

int main(void)
{
    test_sphere();
    test_box();
    test_border();
    test_on_iso();
    test_errors();
    test_speed();
    return test_report("test_surface");
}
