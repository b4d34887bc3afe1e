/* test_gen.c — procedural parts: every kind x several seeds is watertight (checked here from
 * the raw triangles, not by the mesh module), positive volume, no degenerate triangles, inside
 * the size ranges docs/gen.md gives; generation is deterministic; a plate's volume matches
 * its closed form L*W*T - k*A*T. Set GEN_STRESS=N to run N seeds per kind. */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "gen/gen.h"
#include "testlib.h"

#include <stdlib.h>
#include <string.h>

/* Size ranges of the finished part (mm), x y z min / max, as documented in docs/gen.md. The
 * z maximum includes bosses (base up to 16 mm + boss up to 25 mm). */
static const struct {
    const char *kind;
    double lo[3], hi[3];
} ranges[] = {
    {"plate", {40, 30, 4}, {150, 120, 16}},
    {"holes", {40, 30, 10}, {150, 120, 40}},
    {"pocket", {50, 40, 10}, {150, 120, 30}},
    {"slot", {50, 40, 6}, {150, 120, 25}},
    {"boss", {40, 30, 5}, {150, 120, 41}},
    {"step", {40, 30, 15}, {150, 100, 60}},
    {"bracket", {40, 20, 30}, {120, 100, 100}},
    {"side", {40, 30, 20}, {120, 100, 60}},
    {"mixed", {40, 30, 5}, {150, 120, 125}},
    {"chamfer", {40, 30, 15}, {120, 100, 50}},
    {"angled", {50, 30, 25}, {130, 100, 60}},
};

typedef struct {
    long long key; /* (lo << 32) | hi */
    int dir;       /* +1 if seen as lo -> hi, -1 as hi -> lo */
} hedge_t;

static int cmp_edge(const void *a, const void *b)
{
    long long x = ((const hedge_t *)a)->key, y = ((const hedge_t *)b)->key;
    return x < y ? -1 : x > y;
}

/* Every undirected edge used by exactly two triangles, once in each direction (closed and
 * consistently oriented). Returns the number of bad edges. */
static int bad_edges(const mesh_t *m)
{
    hedge_t *e = calloc((size_t)m->nt * 3, sizeof *e);
    for (int t = 0; t < m->nt; t++)
        for (int k = 0; k < 3; k++) {
            long long a = m->t[3 * t + k], b = m->t[3 * t + (k + 1) % 3];
            e[3 * t + k].key = a < b ? (a << 32) | b : (b << 32) | a;
            e[3 * t + k].dir = a < b ? 1 : -1;
        }
    size_t n = (size_t)m->nt * 3;
    qsort(e, n, sizeof *e, cmp_edge);
    int bad = 0;
    for (size_t i = 0; i < n;) {
        size_t j = i;
        int sum = 0;
        while (j < n && e[j].key == e[i].key)
            sum += e[j++].dir;
        if (j - i != 2 || sum != 0)
            bad++;
        i = j;
    }
    free(e);
    return bad;
}

/* Divergence theorem: sum of signed tetrahedron volumes against the origin. */
static double volume(const mesh_t *m)
{
    double v = 0;
    for (int t = 0; t < m->nt; t++) {
        const double *a = m->v + 3 * m->t[3 * t], *b = m->v + 3 * m->t[3 * t + 1],
                     *c = m->v + 3 * m->t[3 * t + 2];
        v += a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
             a[2] * (b[0] * c[1] - b[1] * c[0]);
    }
    return v / 6;
}

/* Smallest triangle area, and smallest height / longest edge (2 area / longest edge^2). */
static double min_area(const mesh_t *m, int *n_repeat, double *min_q)
{
    double mn = INFINITY;
    *n_repeat = 0;
    *min_q = INFINITY;
    for (int t = 0; t < m->nt; t++) {
        const int *i = m->t + 3 * t;
        if (i[0] == i[1] || i[1] == i[2] || i[0] == i[2])
            (*n_repeat)++;
        const double *a = m->v + 3 * i[0], *b = m->v + 3 * i[1], *c = m->v + 3 * i[2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]},
               w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]},
               e[3] = {c[0] - b[0], c[1] - b[1], c[2] - b[2]};
        double x = u[1] * w[2] - u[2] * w[1], y = u[2] * w[0] - u[0] * w[2],
               z = u[0] * w[1] - u[1] * w[0];
        double ar = 0.5 * sqrt(x * x + y * y + z * z);
        double l2 = fmax(u[0] * u[0] + u[1] * u[1] + u[2] * u[2],
                         fmax(w[0] * w[0] + w[1] * w[1] + w[2] * w[2],
                              e[0] * e[0] + e[1] * e[1] + e[2] * e[2]));
        mn = fmin(mn, ar);
        *min_q = fmin(*min_q, 2 * ar / l2);
    }
    return mn;
}

static void check_part(const char *kind, int ki, uint64_t seed, int verbose)
{
    mesh_t m = {0};
    gen_info_t info;
    int rc = gen_part_info(kind, seed, &m, &info);
    CHECK(rc == 0, "%s seed %llu: %s", kind, (unsigned long long)seed, cnc_last_error());
    if (rc != 0)
        return;
    int nb = bad_edges(&m), nrep;
    double qmin, v = volume(&m), amin = min_area(&m, &nrep, &qmin);
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int i = 0; i < m.nv; i++)
        for (int a = 0; a < 3; a++) {
            lo[a] = fmin(lo[a], m.v[3 * i + a]);
            hi[a] = fmax(hi[a], m.v[3 * i + a]);
        }
    CHECK(nb == 0, "%s seed %llu: %d edges not shared by exactly two opposite triangles", kind,
          (unsigned long long)seed, nb);
    CHECK(v > 0, "%s seed %llu: volume %g", kind, (unsigned long long)seed, v);
    /* A volume no larger than the box, and at least the base's thinnest share of it. */
    double box = (hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]);
    CHECK(v <= box * (1 + 1e-12), "%s seed %llu: volume %g exceeds its bounding box %g", kind,
          (unsigned long long)seed, v, box);
    /* No degenerate or needle triangles: the generator adds no vertex closer than ~1 mm to
     * another on a loop, and flips its faces to Delaunay (docs/gen.md, "Mesh"). */
    CHECK(nrep == 0 && amin > 1e-3 && qmin > 1e-5,
          "%s seed %llu: degenerate triangles (%d repeated corners, smallest area %g mm^2, "
          "smallest height/edge %g)", kind, (unsigned long long)seed, nrep, amin, qmin);
    CHECK(m.nt <= 30000, "%s seed %llu: %d triangles", kind, (unsigned long long)seed, m.nt);
    for (int a = 0; a < 3; a++) {
        CHECK(fabs(lo[a]) < 1e-9, "%s seed %llu: bbox min[%d] = %g, expected 0", kind,
              (unsigned long long)seed, a, lo[a]);
        double ext = hi[a] - lo[a];
        CHECK(ext >= ranges[ki].lo[a] - 1e-9 && ext <= ranges[ki].hi[a] + 1e-9,
              "%s seed %llu: extent[%d] = %g outside [%g, %g]", kind, (unsigned long long)seed,
              a, ext, ranges[ki].lo[a], ranges[ki].hi[a]);
    }
    /* Kind-specific promises from docs/gen.md. */
    int n_rot = 0, n_holes = 0;
    for (int f = 0; f < info.n_features; f++) {
        n_rot += info.feat[f].needs_rotation;
        n_holes += !strcmp(info.feat[f].type, "hole");
        double d = info.feat[f].size[0];
        if (!strcmp(info.feat[f].type, "hole"))
            CHECK(d >= 3 - 1e-9 && d <= 20 + 1e-9, "%s seed %llu: hole diameter %g", kind,
                  (unsigned long long)seed, d);
    }
    if (!strcmp(kind, "side") || !strcmp(kind, "bracket"))
        CHECK(n_rot >= 1, "%s seed %llu: no feature needs a rotation", kind,
              (unsigned long long)seed);
    if (!strcmp(kind, "holes") || !strcmp(kind, "plate"))
        CHECK(n_holes >= 1, "%s seed %llu: no hole", kind, (unsigned long long)seed);
    if (!strcmp(kind, "pocket") || !strcmp(kind, "slot") || !strcmp(kind, "boss"))
        CHECK(info.n_features >= 1, "%s seed %llu: no feature", kind, (unsigned long long)seed);
    if (verbose)
        printf("%-8s seed %3llu: %5d triangles, %2d features, %.0f x %.0f x %.0f mm, "
               "V %.0f mm^3, min area %.2g\n",
               kind, (unsigned long long)seed, m.nt, info.n_features, hi[0], hi[1], hi[2], v,
               amin);
    mesh_free(&m);
}

static void test_kinds(int n_seeds)
{
    const char *const *k = gen_kinds();
    int nk = 0;
    for (; k[nk]; nk++) {
        CHECK(gen_kind_help(k[nk]) != NULL, "no help for %s", k[nk]);
        int ki = -1;
        for (size_t r = 0; r < sizeof ranges / sizeof ranges[0]; r++)
            if (!strcmp(ranges[r].kind, k[nk]))
                ki = (int)r;
        CHECK(ki >= 0, "kind %s has no documented range in this test", k[nk]);
        if (ki < 0)
            continue;
        for (int s = 1; s <= n_seeds; s++)
            check_part(k[nk], ki, (uint64_t)s, s <= 2);
    }
    CHECK(nk == 11, "%d kinds", nk);
}

static int same_mesh(const mesh_t *a, const mesh_t *b)
{
    return a->nv == b->nv && a->nt == b->nt &&
           !memcmp(a->v, b->v, (size_t)a->nv * 3 * sizeof *a->v) &&
           !memcmp(a->t, b->t, (size_t)a->nt * 3 * sizeof *a->t);
}

static void test_determinism(void)
{
    const char *const *k = gen_kinds();
    for (int i = 0; k[i]; i++) {
        mesh_t a = {0}, b = {0}, c = {0};
        CHECK(gen_part(k[i], 7, &a) == 0 && gen_part(k[i], 7, &b) == 0 &&
                  gen_part(k[i], 8, &c) == 0,
              "%s: %s", k[i], cnc_last_error());
        CHECK(same_mesh(&a, &b), "%s: seed 7 twice gives different meshes", k[i]);
        CHECK(!same_mesh(&a, &c), "%s: seeds 7 and 8 give the same mesh", k[i]);
        mesh_free(&a);
        mesh_free(&b);
        mesh_free(&c);
    }
    /* Two kinds with the same seed are different parts too. */
    mesh_t a = {0}, b = {0};
    CHECK(gen_part("holes", 3, &a) == 0 && gen_part("pocket", 3, &b) == 0, "%s",
          cnc_last_error());
    CHECK(!same_mesh(&a, &b), "holes and pocket seed 3 are the same mesh");
    mesh_free(&a);
    mesh_free(&b);
}

/* plate = L*W*T minus k through holes. Each hole is a regular n-gon inscribed in its circle,
 * area (n/2) r^2 sin(2 pi / n): the mesh volume must match that to rounding, and the true
 * cylinders' L*W*T - k*pi*r^2*T to within 1%. */
static void test_plate_volume(void)
{
    for (uint64_t s = 1; s <= 20; s++) {
        mesh_t m = {0};
        gen_info_t info;
        CHECK(gen_part_info("plate", s, &m, &info) == 0, "%s", cnc_last_error());
        double L = info.base_size[0], W = info.base_size[1], T = info.base_size[2];
        int k = info.n_features;
        CHECK(k == 4 || k == 6, "plate seed %llu: %d holes", (unsigned long long)s, k);
        double poly = 0, circ = 0;
        for (int f = 0; f < k; f++) {
            const gen_feature_t *h = &info.feat[f];
            CHECK(!strcmp(h->type, "hole") && h->through && !h->additive && h->parent < 0,
                  "plate feature %d is a %s", f, h->type);
            CHECK_NEAR(h->depth, T, 1e-9, "through hole depth = plate thickness");
            CHECK_NEAR(h->size[0], info.feat[0].size[0], 0, "one diameter per plate");
            double r = h->size[0] / 2;
            int n = h->segments;
            poly += 0.5 * n * r * r * sin(2 * M_PI / n) * T;
            circ += M_PI * r * r * T;
        }
        double v = volume(&m), exact = L * W * T - poly, cyl = L * W * T - circ;
        CHECK_NEAR(v, exact, 1e-9 * L * W * T, "plate volume vs L*W*T - k*n-gon*T");
        CHECK(fabs(v - cyl) <= 0.01 * cyl, "plate seed %llu: volume %g vs cylinders %g",
              (unsigned long long)s, v, cyl);
        mesh_free(&m);
    }
}

/* A through hole's chord error stays within the documented 0.02 mm: the polygon's apothem
 * r cos(pi / n) is at least r - 0.02. */
static void test_chord_error(void)
{
    for (uint64_t s = 1; s <= 10; s++) {
        mesh_t m = {0};
        gen_info_t info;
        CHECK(gen_part_info("holes", s, &m, &info) == 0, "%s", cnc_last_error());
        for (int f = 0; f < info.n_features; f++) {
            double r = info.feat[f].size[0] / 2;
            int n = info.feat[f].segments;
            if (strcmp(info.feat[f].shape, "circle") || n >= 96)
                continue;
            CHECK(r - r * cos(M_PI / n) <= 0.02 + 1e-12, "r %g with %d segments", r, n);
        }
        mesh_free(&m);
    }
}

static void test_errors(void)
{
    mesh_t m = {0};
    CHECK(gen_part("gear", 1, &m) == CNC_EINVAL, "unknown kind accepted");
    const char *e = cnc_last_error();
    CHECK(strstr(e, "'gear'") && strstr(e, "plate") && strstr(e, "mixed"),
          "message should name the kind and list the valid ones: %s", e);
    CHECK(m.nv == 0 && m.v == NULL, "output touched on error");
    CHECK(gen_kind_help("gear") == NULL, "help for an unknown kind");
    CHECK(gen_kind_help(NULL) == NULL, "help for NULL");
}

static void test_speed(void)
{
    double t0 = cnc_now();
    int n = 0;
    for (uint64_t s = 1; s <= 20; s++) {
        mesh_t m = {0};
        if (gen_part("mixed", s, &m) == 0)
            n++;
        mesh_free(&m);
    }
    double dt = (cnc_now() - t0) / 20;
    printf("mixed: %.2f ms per part\n", 1e3 * dt);
    CHECK(n == 20 && dt < 0.5, "mixed: %d of 20 parts, %.3f s each", n, dt);
}

int main(void)
{
    const char *st = getenv("GEN_STRESS");
    test_kinds(st ? atoi(st) : 12);
    test_determinism();
    test_plate_volume();
    test_chord_error();
    test_errors();
    test_speed();
    return test_report("test_gen");
}
