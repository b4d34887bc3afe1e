/* test_voxel.c — the inside test (voxel.h) on meshes with known answers: boxes (counts in closed
 * form, with columns passing exactly through shared edges and vertices), a box with a missing
 * triangle (the vote repairs it), a UV sphere (volume), determinism, and the grid convention. */
#include "voxel/voxel.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "testlib.h"

#include <stdlib.h>
#include <string.h>

/* An axis-aligned box [lo, hi] as 12 outward triangles; `diag` flips each face's diagonal. */
static void box_mesh(mesh_t *m, const double lo[3], const double hi[3])
{
    static const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                    {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    m->nv = 8;
    m->nt = 12;
    m->v = calloc(24, sizeof *m->v);
    m->t = calloc(36, sizeof *m->t);
    for (int i = 0; i < 8; i++)
        for (int a = 0; a < 3; a++)
            m->v[3 * i + a] = (i >> (2 - a)) & 1 ? hi[a] : lo[a];
    for (int f = 0; f < 6; f++) {
        const int *q = quads[f];
        int t[6] = {q[0], q[1], q[2], q[0], q[2], q[3]};
        memcpy(m->t + 6 * f, t, sizeof t);
    }
}

static void free_mesh(mesh_t *m)
{
    free(m->v);
    free(m->t);
}

static size_t count_inside(const mesh_t *m, const grid_t *g, uint8_t **keep)
{
    size_t n = grid_count(g), c = 0;
    uint8_t *in = malloc(n);
    CHECK(voxel_inside(m, g, in) == 0, "voxel_inside");
    for (size_t i = 0; i < n; i++)
        c += in[i];
    if (keep)
        *keep = in;
    else
        free(in);
    return c;
}

static void test_grid_convention(void)
{
    grid_t g;
    double lo[3] = {-1, 0, 2}, hi[3] = {1, 4, 3};
    int n[3] = {4, 2, 5};
    CHECK(grid_init(&g, lo, hi, n) == 0, "init");
    double p[3];
    grid_point(&g, 0, 0, 0, p);
    CHECK_NEAR(p[0], -0.75, 1e-15, "first x centre is half a cell in");
    grid_point(&g, 3, 1, 4, p);
    CHECK_NEAR(p[0], 0.75, 1e-15, "last x centre is half a cell short of the max face");
    CHECK_NEAR(p[1], 3, 1e-15, "last y centre");
    CHECK_NEAR(p[2], 2.9, 1e-15, "last z centre");
    CHECK(grid_count(&g) == 40, "count");
    int bad[3] = {0, 2, 2};
    CHECK(grid_init(&g, lo, hi, bad) == CNC_EINVAL, "size 0 refused");
}

static void test_box_counts(void)
{
    /* box [-0.5, 0.5] x [-0.3, 0.7] x [-0.25, 0.25] in a 20^3 grid over [-1, 1]^3 (cell 0.1):
     * faces fall on cell boundaries, so the count is exact: 10 x 10 x 5 cells */
    mesh_t m;
    double lo[3] = {-0.5, -0.3, -0.25}, hi[3] = {0.5, 0.7, 0.25};
    box_mesh(&m, lo, hi);
    grid_t g;
    double glo[3] = {-1, -1, -1}, ghi[3] = {1, 1, 1};
    grid_init_cube(&g, glo, ghi, 20);
    CHECK(count_inside(&m, &g, NULL) == 10 * 10 * 5, "box count");
    free_mesh(&m);

    /* a box whose face diagonals and corners lie exactly on grid columns: [-0.4, 0.4]^2 x
     * [-0.45, 0.45] in a 9^3 grid over [-0.9, 0.9]^3 (centres at 0, ±0.2, ±0.4, ...): the
     * columns x = y hit the diagonal edges, x = ±0.4 hit the side faces' edges and corners.
     * Counting each shared edge once gives parity right on every column. */
    double lo2[3] = {-0.4, -0.4, -0.45}, hi2[3] = {0.4, 0.4, 0.45};
    box_mesh(&m, lo2, hi2);
    double g2lo[3] = {-0.9, -0.9, -0.9}, g2hi[3] = {0.9, 0.9, 0.9};
    grid_init_cube(&g, g2lo, g2hi, 9);
    uint8_t *z = malloc(grid_count(&g));
    voxel_inside_z(&m, &g, z);
    size_t cz = 0;
    for (int i = 0; i < 9; i++)
        for (int j = 0; j < 9; j++) {
            /* columns at |x| < 0.4 and |y| < 0.4 strictly inside: 3 x 3 columns (0, ±0.2), and
             * the columns on the box's side faces (±0.4) are on the boundary: top-left rule
             * takes them on one side only */
            int k = 4; /* z = 0, inside in z */
            size_t idx = ((size_t)i * 9 + j) * 9 + k;
            double x = -0.8 + 0.2 * i, y = -0.8 + 0.2 * j;
            if (fabs(x) < 0.39 && fabs(y) < 0.39)
                CHECK(z[idx] == 1, "interior column (%g, %g) inside", x, y);
            if (fabs(x) > 0.41 || fabs(y) > 0.41)
                CHECK(z[idx] == 0, "exterior column (%g, %g) outside", x, y);
            cz += z[idx];
        }
    CHECK(cz >= 9 && cz <= 25, "boundary columns counted consistently (%zu)", cz);
    free(z);
    free_mesh(&m);
}

static void test_open_box_vote(void)
{
    /* drop one triangle of the top face: z columns through the hole lose parity, the x and y
     * columns do not see the top face at all, so the 2-of-3 vote is still exact */
    mesh_t m;
    double lo[3] = {-0.5, -0.3, -0.25}, hi[3] = {0.5, 0.7, 0.25};
    box_mesh(&m, lo, hi);
    m.nt = 11; /* the last triangle is half of the +z face */
    grid_t g;
    double glo[3] = {-1, -1, -1}, ghi[3] = {1, 1, 1};
    grid_init_cube(&g, glo, ghi, 20);
    CHECK(count_inside(&m, &g, NULL) == 500, "vote repairs a missing triangle");
    uint8_t *z = malloc(grid_count(&g));
    voxel_inside_z(&m, &g, z);
    size_t cz = 0;
    for (size_t i = 0; i < grid_count(&g); i++)
        cz += z[i];
    CHECK(cz != 500, "single-direction parity is wrong on the open mesh (%zu)", cz);
    free(z);
    m.nt = 12;
    free_mesh(&m);
}

static void test_sphere(void)
{
    /* UV sphere of radius 0.4, 64 x 32: volume of the polyhedron vs the voxel count */
    int nu = 64, nv = 32;
    mesh_t m;
    m.nv = nu * (nv - 1) + 2;
    m.nt = 2 * nu * (nv - 1);
    m.v = calloc((size_t)m.nv * 3, sizeof *m.v);
    m.t = calloc((size_t)m.nt * 3, sizeof *m.t);
    double R = 0.4;
    m.v[2] = R;                    /* north pole: vertex 0 */
    m.v[3 * (m.nv - 1) + 2] = -R;  /* south pole */
    for (int j = 1; j < nv; j++)
        for (int i = 0; i < nu; i++) {
            double th = M_PI * j / nv, ph = 2 * M_PI * i / nu;
            double *v = m.v + 3 * (1 + (j - 1) * nu + i);
            v[0] = R * sin(th) * cos(ph);
            v[1] = R * sin(th) * sin(ph);
            v[2] = R * cos(th);
        }
    int t = 0;
#define V(j, i) (1 + ((j) - 1) * nu + ((i) % nu))
    for (int i = 0; i < nu; i++) {
        int a[3] = {0, V(1, i), V(1, i + 1)};
        memcpy(m.t + 3 * t++, a, sizeof a);
        int b[3] = {m.nv - 1, V(nv - 1, i + 1), V(nv - 1, i)};
        memcpy(m.t + 3 * t++, b, sizeof b);
    }
    for (int j = 1; j < nv - 1; j++)
        for (int i = 0; i < nu; i++) {
            int a[3] = {V(j, i), V(j + 1, i), V(j + 1, i + 1)};
            int b[3] = {V(j, i), V(j + 1, i + 1), V(j, i + 1)};
            memcpy(m.t + 3 * t++, a, sizeof a);
            memcpy(m.t + 3 * t++, b, sizeof b);
        }
#undef V
    double vol = 0; /* divergence theorem on the polyhedron */
    for (int k = 0; k < m.nt; k++) {
        const double *p = m.v + 3 * m.t[3 * k], *q = m.v + 3 * m.t[3 * k + 1], *r = m.v + 3 * m.t[3 * k + 2];
        vol += (p[0] * (q[1] * r[2] - q[2] * r[1]) - p[1] * (q[0] * r[2] - q[2] * r[0]) +
                p[2] * (q[0] * r[1] - q[1] * r[0])) / 6;
    }
    CHECK(vol > 0, "sphere outward");
    grid_t g;
    double glo[3] = {-0.5, -0.5, -0.5}, ghi[3] = {0.5, 0.5, 0.5};
    grid_init_cube(&g, glo, ghi, 128);
    uint8_t *a, *b;
    size_t c = count_inside(&m, &g, &a);
    double cell = 1.0 / (128.0 * 128 * 128);
    CHECK_NEAR(c * cell, vol, 0.005 * vol, "sphere volume by voxels");
    count_inside(&m, &g, &b);
    CHECK(memcmp(a, b, grid_count(&g)) == 0, "deterministic");
    /* on a closed mesh every direction agrees with the vote away from ties */
    uint8_t *z = malloc(grid_count(&g));
    voxel_inside_z(&m, &g, z);
    size_t diff = 0;
    for (size_t i = 0; i < grid_count(&g); i++)
        diff += z[i] != a[i];
    CHECK(diff == 0, "z parity equals the vote on a closed mesh (%zu differ)", diff);
    free(a);
    free(b);
    free(z);
    free_mesh(&m);
}

int main(void)
{
    test_grid_convention();
    test_box_counts();
    test_open_box_vote();
    test_sphere();
    return test_report("test_voxel");
}
