/* surface.c — iso-surface extraction by marching tetrahedra (surface.h).
 *
 * Why tetrahedra and not the marching-cubes table: every cube is split into the six Kuhn
 * (Freudenthal) tetrahedra around its main diagonal (0,0,0)-(1,1,1). Each tetrahedron is the
 * chain 0 < e_a < e_a+e_b < (1,1,1) for a permutation (a,b,c) of the axes, so every lattice
 * edge it uses joins a node p to p+d with d in {0,1}^3 \ {0}, and each cube face is split along
 * the diagonal from its min to its max corner — the same split the neighbouring cube makes.
 * Hence the triangulation of the lattice is conforming, the surface inside each tetrahedron is
 * one triangle or one quad whose edges lie on tetrahedron faces, and the whole surface is
 * watertight with no ambiguous cases to resolve.
 *
 * Memory: the lattice is swept slab by slab in x; only the vertex indices of the edges of two
 * node planes and of the edges between them are kept (10 ints per (j,k) node), so a 257³
 * lattice needs a few MB beyond the field and the output mesh. The sweep is serial, which keeps
 * the vertex and triangle order (and so the output file) deterministic; it is fast because a
 * cube whose eight corners lie on one side is rejected after eight comparisons.
 */
#include "surface/surface.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Growable output arrays. */
typedef struct {
    double *v;
    int *t;
    size_t nv, nt, cap_v, cap_t;
} out_t;

/* Extraction state for one call. */
typedef struct {
    const float *field;
    int n[3];
    double origin[3], step[3];
    double iso;   /* iso value as double */
    double nudge; /* |value| below this becomes +nudge (outside): see node_value */
    /* Edge → vertex index tables, -1 = not yet created. Edge type d = dx | dy<<1 | dz<<2.
     * plane[0] holds the in-plane edges (d = 2, 4, 6) of node plane i, plane[1] those of plane
     * i+1, cross the edges d = 1, 3, 5, 7 from plane i to plane i+1. */
    int *plane[2]; /* 3 * n1 * n2 each */
    int *cross;    /* 4 * n1 * n2 */
    out_t out;
    int err;
} ext_t;

/* The value at node (i,j,k) relative to iso, as the extraction sees it.
 *  - Border nodes are outside (surface.h): a negative (material) value there is reflected to
 *    its absolute value, so the closing cap passes between the border layer and the first
 *    interior layer, at a position that varies smoothly with the field instead of collapsing
 *    onto the border nodes (which would give slivers).
 *  - A value within `nudge` of iso is moved to +nudge: a node exactly on the iso value would
 *    put the vertices of all its edges on the node itself and give zero-area triangles; moving
 *    it consistently to the outside (every tetrahedron sees the same value) keeps the mesh
 *    closed and the triangles non-degenerate. */
static inline double node_value(const ext_t *e, int i, int j, int k)
{
    double v = (double)e->field[((size_t)i * (size_t)e->n[1] + (size_t)j) * (size_t)e->n[2] + (size_t)k] - e->iso;
    if (i == 0 || j == 0 || k == 0 || i == e->n[0] - 1 || j == e->n[1] - 1 || k == e->n[2] - 1)
        v = fabs(v);
    if (fabs(v) < e->nudge)
        v = e->nudge;
    return v;
}

static int out_vertex(ext_t *e, const double p[3])
{
    out_t *o = &e->out;
    if (o->nv >= (size_t)INT_MAX) {
        e->err = cnc_error_set(CNC_ENOMEM, "surface: more than %d vertices", INT_MAX);
        return -1;
    }
    if (o->nv == o->cap_v) {
        size_t cap = o->cap_v ? o->cap_v * 2 : 4096;
        double *v = cnc_realloc(o->v, cap, 3 * sizeof *v);
        if (!v) {
            e->err = CNC_ENOMEM;
            return -1;
        }
        o->v = v;
        o->cap_v = cap;
    }
    memcpy(o->v + 3 * o->nv, p, 3 * sizeof *p);
    return (int)o->nv++;
}

static void out_tri(ext_t *e, int a, int b, int c)
{
    out_t *o = &e->out;
    if (e->err)
        return;
    if (o->nt >= (size_t)INT_MAX) {
        e->err = cnc_error_set(CNC_ENOMEM, "surface: more than %d triangles", INT_MAX);
        return;
    }
    if (o->nt == o->cap_t) {
        size_t cap = o->cap_t ? o->cap_t * 2 : 8192;
        int *t = cnc_realloc(o->t, cap, 3 * sizeof *t);
        if (!t) {
            e->err = CNC_ENOMEM;
            return;
        }
        o->t = t;
        o->cap_t = cap;
    }
    o->t[3 * o->nt] = a;
    o->t[3 * o->nt + 1] = b;
    o->t[3 * o->nt + 2] = c;
    o->nt++;
}

/* A tetrahedron corner: lattice node and its value. `c` is the corner offset within the cube
 * (bit 0 = +x, bit 1 = +y, bit 2 = +z). */
typedef struct {
    int i, j, k, c;
    double v;
} corner_t;

/* The vertex on the lattice edge between corners a and b (one inside, one outside), created
 * on first use. Along the edge the field is taken linear, so the vertex sits where the linear
 * interpolant crosses iso — on the continuous field, not on the occupancy. */
static int edge_vertex(ext_t *e, const corner_t *a, const corner_t *b, int i0)
{
    /* Orient the edge from its lower to its higher node: d = b - a in {0,1}^3. */
    if (a->c > b->c) {
        const corner_t *s = a;
        a = b;
        b = s;
    }
    int d = b->c ^ a->c; /* the chain property makes b->c a superset of a->c's bits */
    size_t jk = (size_t)a->j * (size_t)e->n[2] + (size_t)a->k;
    size_t n12 = (size_t)e->n[1] * (size_t)e->n[2];
    int *slot;
    if (d & 1) { /* crosses from plane i0 to i0+1: d = 1, 3, 5, 7 → 0..3 */
        slot = &e->cross[(size_t)(d >> 1) * n12 + jk];
    } else { /* in the plane of a: d = 2, 4, 6 → 0..2 */
        slot = &e->plane[a->i - i0][(size_t)((d >> 1) - 1) * n12 + jk];
    }
    if (*slot >= 0)
        return *slot;
    double t = a->v / (a->v - b->v); /* in (0, 1): the values have opposite signs */
    /* Keep every vertex at least 1e-3 of an edge from the lattice nodes: when a node value is
     * almost iso, the vertices on its edges would otherwise crowd within float noise of each
     * other and a reader's vertex welding (mesh_read, 1e-6 of the diagonal) would merge them into
     * degenerate, non-manifold triangles. The shift is at most 1e-3 of a lattice step. */
    t = t < 1e-3 ? 1e-3 : (t > 1 - 1e-3 ? 1 - 1e-3 : t);
    double p[3];
    int ia[3] = {a->i, a->j, a->k}, ib[3] = {b->i, b->j, b->k};
    for (int ax = 0; ax < 3; ax++) {
        double pa = e->origin[ax] + ia[ax] * e->step[ax];
        double pb = e->origin[ax] + ib[ax] * e->step[ax];
        p[ax] = pa + t * (pb - pa);
    }
    *slot = out_vertex(e, p);
    return *slot;
}

/* Even permutations of (0,1,2,3) that bring a given corner (or pair) to the front, so the
 * reordered tetrahedron keeps its positive orientation. */
static const int lone_perm[4][4] = {{0, 1, 2, 3}, {1, 0, 3, 2}, {2, 0, 1, 3}, {3, 0, 2, 1}};

/* The surface inside one positively oriented tetrahedron q[0..3] (det[q1-q0, q2-q0, q3-q0] > 0).
 * For such a tetrahedron the face (q1,q2,q3) has its normal pointing away from q0, and so does
 * the triangle cut on the edges q0q1, q0q2, q0q3; a quad with q0,q1 inside and q2,q3 outside,
 * taken as (q0q2, q0q3, q1q3, q1q2), has its normal towards q2,q3. These give the outward
 * orientation without any geometric test. */
static void tet_polygonise(ext_t *e, const corner_t *q, int i0)
{
    int mask = 0, nin = 0;
    for (int a = 0; a < 4; a++)
        if (q[a].v < 0) {
            mask |= 1 << a;
            nin++;
        }
    if (nin == 0 || nin == 4)
        return;
    if (nin == 1 || nin == 3) {
        int lone = 0;
        int want = nin == 1 ? 1 : 0; /* the corner alone on its side */
        for (int a = 0; a < 4; a++)
            if (((mask >> a) & 1) == want)
                lone = a;
        const int *p = lone_perm[lone];
        int v1 = edge_vertex(e, &q[p[0]], &q[p[1]], i0);
        int v2 = edge_vertex(e, &q[p[0]], &q[p[2]], i0);
        int v3 = edge_vertex(e, &q[p[0]], &q[p[3]], i0);
        if (e->err)
            return;
        if (nin == 1)
            out_tri(e, v1, v2, v3); /* faces away from the lone inside corner */
        else
            out_tri(e, v1, v3, v2); /* lone outside corner: faces towards it */
        return;
    }
    /* Two inside, two outside: an even permutation (a, b, c, d) with a, b inside. */
    static const int pair_perm[16][4] = {
        [0x3] = {0, 1, 2, 3}, [0x5] = {0, 2, 3, 1}, [0x9] = {0, 3, 1, 2},
        [0x6] = {1, 2, 0, 3}, [0xA] = {1, 3, 2, 0}, [0xC] = {2, 3, 0, 1},
    };
    const int *p = pair_perm[mask];
    int ac = edge_vertex(e, &q[p[0]], &q[p[2]], i0);
    int ad = edge_vertex(e, &q[p[0]], &q[p[3]], i0);
    int bd = edge_vertex(e, &q[p[1]], &q[p[3]], i0);
    int bc = edge_vertex(e, &q[p[1]], &q[p[2]], i0);
    if (e->err)
        return;
    /* Split the quad along its shorter diagonal (better-shaped triangles); the diagonal lies
     * inside the tetrahedron, so the choice does not affect the neighbours. */
    const double *P = e->out.v;
    double d1 = 0, d2 = 0;
    for (int ax = 0; ax < 3; ax++) {
        double u = P[3 * ac + ax] - P[3 * bd + ax], w = P[3 * ad + ax] - P[3 * bc + ax];
        d1 += u * u;
        d2 += w * w;
    }
    if (d1 <= d2) {
        out_tri(e, ac, ad, bd);
        out_tri(e, ac, bd, bc);
    } else {
        out_tri(e, ac, ad, bc);
        out_tri(e, ad, bd, bc);
    }
}

/* The six Kuhn tetrahedra of a cube as corner offsets; the odd permutations of the axes have
 * their last two corners swapped so that all six are positively oriented (for positive steps). */
static const int kuhn[6][4] = {
    {0, 1, 3, 7}, /* x, y, z (even) */
    {0, 2, 6, 7}, /* y, z, x (even) */
    {0, 4, 5, 7}, /* z, x, y (even) */
    {0, 1, 7, 5}, /* x, z, y (odd: swapped) */
    {0, 2, 7, 3}, /* y, x, z (odd: swapped) */
    {0, 4, 7, 6}, /* z, y, x (odd: swapped) */
};

static void cube_polygonise(ext_t *e, int i, int j, int k, const double val[8])
{
    corner_t c[8];
    for (int a = 0; a < 8; a++) {
        c[a].i = i + (a & 1);
        c[a].j = j + ((a >> 1) & 1);
        c[a].k = k + ((a >> 2) & 1);
        c[a].c = a;
        c[a].v = val[a];
    }
    for (int t = 0; t < 6 && !e->err; t++) {
        corner_t q[4] = {c[kuhn[t][0]], c[kuhn[t][1]], c[kuhn[t][2]], c[kuhn[t][3]]};
        tet_polygonise(e, q, i);
    }
}

int surface_extract(const float *field, const int n[3], const double origin[3],
                    const double step[3], float iso, mesh_t *out)
{
    memset(out, 0, sizeof *out);
    CNC_CHECK(field && n && origin && step, CNC_EINVAL, "surface: NULL argument");
    for (int a = 0; a < 3; a++) {
        CNC_CHECK(n[a] >= 2 && n[a] <= 65536, CNC_EINVAL,
                  "surface: lattice size n[%d] = %d must be in 2..65536", a, n[a]);
        CNC_CHECK(isfinite(step[a]) && step[a] > 0, CNC_EINVAL,
                  "surface: step[%d] = %g must be positive and finite", a, step[a]);
        CNC_CHECK(isfinite(origin[a]), CNC_EINVAL, "surface: origin[%d] is not finite", a);
    }
    CNC_CHECK(isfinite(iso), CNC_EINVAL, "surface: iso value %g is not finite", (double)iso);
    size_t count = (size_t)n[0] * (size_t)n[1] * (size_t)n[2];

    /* Scale of the field for the nudge; NaN is refused (no side can be chosen for it). */
    double vmax = 0;
    for (size_t idx = 0; idx < count; idx++) {
        double v = (double)field[idx];
        if (isnan(v)) {
            size_t jk = idx % ((size_t)n[1] * (size_t)n[2]);
            return cnc_error_set(CNC_EINVAL, "surface: field is NaN at node (%zu, %zu, %zu)",
                                 idx / ((size_t)n[1] * (size_t)n[2]), jk / (size_t)n[2],
                                 jk % (size_t)n[2]);
        }
        if (isinf(v))
            return cnc_error_set(CNC_EINVAL, "surface: field is infinite at flat index %zu", idx);
        double a = fabs(v - iso);
        if (a > vmax)
            vmax = a;
    }

    ext_t e;
    memset(&e, 0, sizeof e);
    e.field = field;
    memcpy(e.n, n, sizeof e.n);
    memcpy(e.origin, origin, sizeof e.origin);
    memcpy(e.step, step, sizeof e.step);
    e.iso = (double)iso;
    /* 1e-7 of the field's range: far below float resolution of any value that matters, far
     * above double rounding, so nudged vertices are distinct points. */
    e.nudge = vmax > 0 ? 1e-7 * vmax : DBL_MIN;

    size_t n12 = (size_t)n[1] * (size_t)n[2];
    e.plane[0] = cnc_calloc(3 * n12, sizeof(int));
    e.plane[1] = cnc_calloc(3 * n12, sizeof(int));
    e.cross = cnc_calloc(4 * n12, sizeof(int));
    double *vals[2] = {cnc_calloc(n12, sizeof(double)), cnc_calloc(n12, sizeof(double))};
    int rc = 0;
    if (!e.plane[0] || !e.plane[1] || !e.cross || !vals[0] || !vals[1]) {
        rc = CNC_ENOMEM;
        goto done;
    }
    memset(e.plane[0], 0xff, 3 * n12 * sizeof(int)); /* all -1 */
    for (int j = 0; j < n[1]; j++)
        for (int k = 0; k < n[2]; k++)
            vals[0][(size_t)j * n[2] + k] = node_value(&e, 0, j, k);

    for (int i = 0; i + 1 < n[0] && !e.err; i++) {
        memset(e.plane[1], 0xff, 3 * n12 * sizeof(int));
        memset(e.cross, 0xff, 4 * n12 * sizeof(int));
        double *v0 = vals[0], *v1 = vals[1];
        for (int j = 0; j < n[1]; j++)
            for (int k = 0; k < n[2]; k++)
                v1[(size_t)j * n[2] + k] = node_value(&e, i + 1, j, k);
        for (int j = 0; j + 1 < n[1] && !e.err; j++) {
            for (int k = 0; k + 1 < n[2] && !e.err; k++) {
                size_t b = (size_t)j * n[2] + k;
                double val[8] = {v0[b],         v1[b],         v0[b + n[2]],     v1[b + n[2]],
                                 v0[b + 1],     v1[b + 1],     v0[b + n[2] + 1], v1[b + n[2] + 1]};
                int nneg = 0;
                for (int a = 0; a < 8; a++)
                    nneg += val[a] < 0;
                if (nneg == 0 || nneg == 8)
                    continue;
                cube_polygonise(&e, i, j, k, val);
            }
        }
        /* Slide the window: plane i+1 becomes plane i. */
        int *tp = e.plane[0];
        e.plane[0] = e.plane[1];
        e.plane[1] = tp;
        vals[0] = v1;
        vals[1] = v0;
    }
    rc = e.err;

done:
    free(e.plane[0]);
    free(e.plane[1]);
    free(e.cross);
    free(vals[0]);
    free(vals[1]);
    if (rc < 0) {
        free(e.out.v);
        free(e.out.t);
        return rc;
    }
    /* Shrink to fit and hand over. */
    out->nv = (int)e.out.nv;
    out->nt = (int)e.out.nt;
    out->v = e.out.v;
    out->t = e.out.t;
    if (out->nv > 0) {
        double *v = realloc(out->v, (size_t)out->nv * 3 * sizeof *v);
        if (v)
            out->v = v;
    }
    if (out->nt > 0) {
        int *t = realloc(out->t, (size_t)out->nt * 3 * sizeof *t);
        if (t)
            out->t = t;
    }
    return 0;
}
