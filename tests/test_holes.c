/* test_holes.c — the hole finder against the generator's own features (known answers: the
 * generator's centre, face normal, diameter, depth and through flag of every round hole,
 * counterbore and round pocket), as generated and turned to an arbitrary orientation; bosses
 * and prisms are not holes; bad input. */
#include "feature/holes.h"
#include "gen/gen.h"
#include "plan/plan.h"
#include "plan/rough.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "testlib.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static void rot_apply(const double R[9], const double t[3], const double p[3], double o[3])
{
    for (int i = 0; i < 3; i++)
        o[i] = R[3 * i] * p[0] + R[3 * i + 1] * p[1] + R[3 * i + 2] * p[2] + t[i];
}

/* R = Rz(c) Ry(b) Rx(a) */
static void rot_make(double a, double b, double c, double R[9])
{
    double X[9] = {1, 0, 0, 0, cos(a), -sin(a), 0, sin(a), cos(a)};
    double Y[9] = {cos(b), 0, sin(b), 0, 1, 0, -sin(b), 0, cos(b)};
    double Z[9] = {cos(c), -sin(c), 0, sin(c), cos(c), 0, 0, 0, 1};
    double T[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            T[3 * i + j] = 0;
            for (int k = 0; k < 3; k++)
                T[3 * i + j] += Y[3 * i + k] * X[3 * k + j];
        }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            R[3 * i + j] = 0;
            for (int k = 0; k < 3; k++)
                R[3 * i + j] += Z[3 * i + k] * T[3 * k + j];
        }
}

static double dist_to_line(const double p[3], const double c[3], const double a[3])
{
    double d[3] = {p[0] - c[0], p[1] - c[1], p[2] - c[2]};
    double t = d[0] * a[0] + d[1] * a[1] + d[2] * a[2];
    double o[3] = {d[0] - t * a[0], d[1] - t * a[1], d[2] - t * a[2]};
    return sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
}

static long n_feat, n_found, worst_pos_n;
static double worst_axis, worst_pos, worst_dia, worst_depth;

/* Every round subtractive feature of (kind, seed) found once with the generator's geometry, in
 * the orientation R (+ t); no hole found that is no feature. */
static void check_part(const char *kind, unsigned long long seed, const double R[9],
                       const double tr[3])
{
    mesh_t m;
    memset(&m, 0, sizeof m);
    gen_info_t info;
    int rc = gen_part_info(kind, seed, &m, &info);
    CHECK(rc == 0, "%s %llu: %s", kind, seed, cnc_last_error());
    if (rc)
        return;
    for (int i = 0; i < m.nv; i++) {
        double p[3];
        rot_apply(R, tr, m.v + 3 * i, p);
        memcpy(m.v + 3 * i, p, sizeof p);
    }
    hole_t *h = NULL;
    int nh = 0;
    rc = holes_find(&m, NULL, &h, &nh);
    CHECK(rc == 0, "%s %llu: %s", kind, seed, cnc_last_error());
    int *used = calloc((size_t)nh + 1, sizeof *used);
    const double zero[3] = {0, 0, 0};
    for (int k = 0; k < info.n_features; k++) {
        const gen_feature_t *f = &info.feat[k];
        /* an obround as long as it is wide is a circle */
        int round = !strcmp(f->shape, "circle") ||
                    (!strcmp(f->shape, "obround") && fabs(f->size[0] - f->size[1]) < 1e-9);
        if (f->additive || !round)
            continue;
        n_feat++;
        double c[3], nrm[3];
        rot_apply(R, tr, f->center, c);
        rot_apply(R, zero, f->normal, nrm);
        int best = -1;
        double bd = INFINITY;
        for (int i = 0; i < nh; i++) {
            double cs = fabs(h[i].axis[0] * nrm[0] + h[i].axis[1] * nrm[1] + h[i].axis[2] * nrm[2]);
            double d = dist_to_line(c, h[i].entry, h[i].axis);
            if (cs > cos(M_PI / 180) && d < 0.5 && fabs(h[i].diameter - f->size[0]) < 0.1 * f->size[0] &&
                d < bd) {
                bd = d;
                best = i;
            }
        }
        CHECK(best >= 0, "%s %llu: %s %d (d %.3f at %.2f,%.2f,%.2f) not found", kind, seed,
              f->type, k, f->size[0], c[0], c[1], c[2]);
        if (best < 0)
            continue;
        n_found++;
        used[best]++;
        const hole_t *H = &h[best];
        double cs = fabs(H->axis[0] * nrm[0] + H->axis[1] * nrm[1] + H->axis[2] * nrm[2]);
        double ang = acos(fmin(1, cs)) * 180 / M_PI;
        double derr = fabs(H->diameter - f->size[0]) / f->size[0];
        /* the entry lies on the feature's face (its start) or, for a through hole, on either
         * end of its wall */
        double e2[3];
        for (int i = 0; i < 3; i++)
            e2[i] = H->entry[i] - H->depth * H->axis[i];
        double dp = fmin(hypot(hypot(H->entry[0] - c[0], H->entry[1] - c[1]), H->entry[2] - c[2]),
                         f->through ? hypot(hypot(e2[0] - c[0], e2[1] - c[1]), e2[2] - c[2])
                                    : INFINITY);
        worst_axis = fmax(worst_axis, ang);
        worst_pos = fmax(worst_pos, dp);
        worst_dia = fmax(worst_dia, derr);
        CHECK(ang < 1, "%s %llu: feature %d axis off by %.4f deg", kind, seed, k, ang);
        CHECK(dp < 0.05, "%s %llu: feature %d entry %.4f mm from the generator's centre", kind,
              seed, k, dp);
        CHECK(derr < 0.01, "%s %llu: feature %d diameter %.5f vs %.5f", kind, seed, k,
              H->diameter, f->size[0]);
        CHECK(H->through == f->through, "%s %llu: feature %d through %d vs %d", kind, seed, k,
              H->through, f->through);
        if (!f->through) {
            /* a blind feature's wall ends at its floor; outward normal = the axis' sense */
            double sd = H->axis[0] * nrm[0] + H->axis[1] * nrm[1] + H->axis[2] * nrm[2];
            CHECK(sd > 0, "%s %llu: feature %d axis points into the part", kind, seed, k);
            CHECK(H->flat_bottom, "%s %llu: feature %d: the generator's floors are flat", kind,
                  seed, k);
            worst_depth = fmax(worst_depth, fabs(H->depth - f->depth));
            CHECK_NEAR(H->depth, f->depth, 0.05, "blind depth");
        }
        if (!strcmp(f->type, "hole") && f->parent >= 0 &&
            !strcmp(info.feat[f->parent].type, "counterbore"))
            CHECK(H->parent >= 0 && fabs(h[H->parent].diameter - info.feat[f->parent].size[0]) < 0.01,
                  "%s %llu: feature %d: its counterbore not linked (parent %d)", kind, seed, k,
                  H->parent);
    }
    for (int i = 0; i < nh; i++)
        CHECK(used[i] == 1, "%s %llu: hole %d (d %.3f at %.2f,%.2f,%.2f) matches %d features",
              kind, seed, i, h[i].diameter, h[i].entry[0], h[i].entry[1], h[i].entry[2], used[i]);
    (void)worst_pos_n;
    free(used);
    free(h);
    mesh_free(&m);
}

static void test_generated(void)
{
    static const char *kinds[] = {"holes", "plate", "pocket", "boss", "bracket", "side", "mixed"};
    const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, t0[3] = {0, 0, 0}, t1[3] = {-31.7, 12.2, 5.5};
    double R[9];
    rot_make(0.61, -0.37, 1.13, R); /* no axis of the part stays on a coordinate axis */
    for (size_t k = 0; k < sizeof kinds / sizeof *kinds; k++)
        for (unsigned long long s = 1; s <= 6; s++) {
            check_part(kinds[k], s, I, t0);
            check_part(kinds[k], s, R, t1);
        }
    printf("generated: %ld of %ld round features found; worst axis %.2e deg, entry %.2e mm, "
           "diameter %.2e, blind depth %.2e mm\n",
           n_found, n_feat, worst_axis, worst_pos, worst_dia, worst_depth);
    CHECK(n_feat > 100, "only %ld round features in the corpus", n_feat);
}

/* A closed n-gon prism about z (radius r, height 0..H): a shaft, not a hole. With inward = 1
 * the same prism's triangles reversed: a cylindrical cavity, closed at both ends. */
static void prism(mesh_t *m, int n, double r, double H, int inward)
{
    mesh_alloc(m, 2 * n + 2, 4 * n);
    for (int i = 0; i < n; i++)
        for (int z = 0; z < 2; z++) {
            double *p = m->v + 3 * (2 * i + z);
            p[0] = r * cos(2 * M_PI * i / n);
            p[1] = r * sin(2 * M_PI * i / n);
            p[2] = z * H;
        }
    int cb = 2 * n, ct = 2 * n + 1, nt = 0;
    m->v[3 * cb] = m->v[3 * cb + 1] = m->v[3 * cb + 2] = 0;
    m->v[3 * ct] = m->v[3 * ct + 1] = 0;
    m->v[3 * ct + 2] = H;
    for (int i = 0; i < n; i++) {
        int j = (i + 1) % n, a = 2 * i, b = 2 * j, tri[4][3] = {{a, b, b + 1}, {a, b + 1, a + 1},
                                                                {cb, b, a}, {ct, a + 1, b + 1}};
        for (int q = 0; q < 4; q++) {
            int *t = m->t + 3 * nt++;
            t[0] = tri[q][0];
            t[1] = inward ? tri[q][2] : tri[q][1];
            t[2] = inward ? tri[q][1] : tri[q][2];
        }
    }
}

static void test_not_holes(void)
{
    mesh_t m;
    memset(&m, 0, sizeof m);
    prism(&m, 48, 5, 20, 0);
    hole_t *h = NULL;
    int nh = -1;
    CHECK(holes_find(&m, NULL, &h, &nh) == 0 && nh == 0, "a shaft gave %d holes", nh);
    free(h);
    /* the outward prism's inside test: known points */
    double in[3] = {1, 1, 10}, out[3] = {6, 0, 10}, above[3] = {0, 0, 21};
    CHECK(holes_point_inside(&m, in) && !holes_point_inside(&m, out) &&
              !holes_point_inside(&m, above), "point-in-prism answers");
    mesh_free(&m);
    /* a cylindrical cavity inside a box (the prism turned inside out): no way in along
     * its axis, not a hole */
    mesh_t box, cav;
    memset(&box, 0, sizeof box);
    memset(&cav, 0, sizeof cav);
    prism(&box, 4, 20, 40, 0); /* a square prism: no generator edges within 45 degrees */
    for (int i = 0; i < box.nv; i++)
        box.v[3 * i + 2] -= 10;
    prism(&cav, 48, 5, 20, 1);
    CHECK(mesh_append(&box, &cav) == 0, "append");
    h = NULL;
    CHECK(holes_find(&box, NULL, &h, &nh) == 0 && nh == 0, "a closed cavity gave %d holes", nh);
    free(h);
    mesh_free(&box);
    mesh_free(&cav);
    /* a slot's round ends cover half a circle each, a pocket's corners a quarter */
    static const char *kinds[] = {"slot", "pocket"};
    for (int k = 0; k < 2; k++)
        for (unsigned long long s = 1; s <= 4; s++) {
            gen_info_t info;
            CHECK(gen_part_info(kinds[k], s, &m, &info) == 0, "gen");
            int round = 0;
            for (int i = 0; i < info.n_features; i++)
                round += !info.feat[i].additive &&
                         (!strcmp(info.feat[i].shape, "circle") ||
                          (!strcmp(info.feat[i].shape, "obround") &&
                           fabs(info.feat[i].size[0] - info.feat[i].size[1]) < 1e-9));
            h = NULL;
            CHECK(holes_find(&m, NULL, &h, &nh) == 0 && nh == round,
                  "%s %llu: %d holes for %d round features", kinds[k], s, nh, round);
            free(h);
            mesh_free(&m);
        }
}

static void test_errors(void)
{
    mesh_t m;
    memset(&m, 0, sizeof m);
    hole_t *h = (hole_t *)1;
    int nh = 7;
    CHECK(holes_find(&m, NULL, &h, &nh) == CNC_EINVAL && h == NULL && nh == 0,
          "empty mesh refused");
    prism(&m, 16, 5, 20, 0);
    holes_opts_t o;
    holes_opts_default(&o);
    o.min_coverage = 0;
    CHECK(holes_find(&m, &o, &h, &nh) == CNC_EINVAL, "coverage 0 refused");
    holes_opts_default(&o);
    o.axis_tol_deg = NAN;
    CHECK(holes_find(&m, &o, &h, &nh) == CNC_EINVAL, "a NaN tolerance refused");
    mesh_free(&m);
}

/* The planner's operations for the holes of generated parts (default tools and machine): each
 * hole made all through its depth (the carved plan is air on its axis and at 0.97 r round it,
 * from the entry to the bottom), every operation on its hole's axis, no cut into the part
 * (exactly, beyond the tessellation), drills within the documented tolerance of the hole. Holes
 * in the faces the vise grips (+-Y) or below its jaws cannot all be made: most must be. */
/* A 40 x 40 x 3 mm plate with a 12-sided through hole of circumradius 5.4 mm: a coarse
 * tessellation whose flats lie 5.4 (1 - cos 15 deg) = 0.184 mm inside the fitted circle. The
 * hole must be found and made without cutting into the flats by more than
 * ROUGH_HOLE_FACET_CUT_MM (milled to its circle it cut 0.18 mm into them). */
static void polygon_hole_plate(mesh_t *m, int n, double R)
{
    const double S = 20, H = 3;
    mesh_alloc(m, 2 * (4 + n), 2 * (4 + n) + 2 * 4 + 2 * n);
    for (int z = 0; z < 2; z++) {
        for (int c = 0; c < 4; c++) {
            double *v = m->v + 3 * (z * (4 + n) + c);
            v[0] = S * (c == 0 || c == 3 ? 1 : -1);
            v[1] = S * (c < 2 ? 1 : -1);
            v[2] = z * H;
        }
        for (int i = 0; i < n; i++) {
            double *v = m->v + 3 * (z * (4 + n) + 4 + i);
            v[0] = R * cos(2 * M_PI * i / n);
            v[1] = R * sin(2 * M_PI * i / n);
            v[2] = z * H;
        }
    }
    int nt = 0;
#define TRI(a, b, c, dx, dy, dz)                                                                  \
    do {                                                                                          \
        int *t_ = m->t + 3 * nt++;                                                                \
        t_[0] = (a), t_[1] = (b), t_[2] = (c);                                                    \
        const double *A = m->v + 3 * t_[0], *B = m->v + 3 * t_[1], *C = m->v + 3 * t_[2];        \
        double e1[3] = {B[0] - A[0], B[1] - A[1], B[2] - A[2]};                                   \
        double e2[3] = {C[0] - A[0], C[1] - A[1], C[2] - A[2]};                                   \
        double nx = e1[1] * e2[2] - e1[2] * e2[1], ny = e1[2] * e2[0] - e1[0] * e2[2];           \
        double nz = e1[0] * e2[1] - e1[1] * e2[0];                                                \
        if (nx * (dx) + ny * (dy) + nz * (dz) < 0) {                                              \
            int s_ = t_[1];                                                                       \
            t_[1] = t_[2], t_[2] = s_;                                                            \
        }                                                                                         \
    } while (0)
    /* corners c at 45 + 90 c degrees (0: +x+y, 1: -x+y, 2: -x-y, 3: +x-y); hole vertex i
     * at 30 i degrees: corner c's sector (90 c .. 90 c + 90) holds vertices 3c .. 3c+3 */
    static const int cidx[4] = {0, 1, 2, 3};
    for (int z = 0; z < 2; z++) {
        const int o = z * (4 + n);
        const double dz = z ? 1 : -1;
        for (int c = 0; c < 4; c++) {
            const int c0 = o + cidx[c], c1 = o + cidx[(c + 1) % 4];
            for (int k = c * n / 4; k < (c + 1) * n / 4; k++)
                TRI(c0, o + 4 + k, o + 4 + (k + 1) % n, 0, 0, dz);
            TRI(c0, o + 4 + ((c + 1) * n / 4) % n, c1, 0, 0, dz);
        }
    }
    for (int c = 0; c < 4; c++) { /* the outer walls, facing out */
        const int a = cidx[c], b = cidx[(c + 1) % 4];
        const double *pa = m->v + 3 * a, *pb = m->v + 3 * b;
        const double ox = 0.5 * (pa[0] + pb[0]), oy = 0.5 * (pa[1] + pb[1]);
        TRI(a, b, b + 4 + n, ox, oy, 0);
        TRI(a, b + 4 + n, a + 4 + n, ox, oy, 0);
    }
    for (int i = 0; i < n; i++) { /* the hole's wall, facing the axis */
        const int a = 4 + i, b = 4 + (i + 1) % n;
        const double *pa = m->v + 3 * a, *pb = m->v + 3 * b;
        const double ix = -0.5 * (pa[0] + pb[0]), iy = -0.5 * (pa[1] + pb[1]);
        TRI(a, b, b + 4 + n, ix, iy, 0);
        TRI(a, b + 4 + n, a + 4 + n, ix, iy, 0);
    }
#undef TRI
    m->nt = nt;
}

/* polygon_hole_plate(n, R)'s holes planned with the default tools and machine (the vise). */
static void plan_plate(int n, double R, tool_lib_t *lib, mesh_t *m, plan_t *p, rough_hole_t **hr,
                       int *nh)
{
    CHECK(tools_read("posts/default.tools", lib) == 0, "default.tools: %s", cnc_last_error());
    machfile_t mach;
    machfile_default(&mach);
    memset(m, 0, sizeof *m);
    polygon_hole_plate(m, n, R);
    memset(p, 0, sizeof *p);
    CHECK(plan_init_for_mesh(p, m, "", 1, 0) == 0, "plan init: %s", cnc_last_error());
    rough_fixture_t fx;
    rough_fixture_from(&mach, p->stock_half, p->norm.scale, &fx);
    rough_holes_opts_t ho = {.lib = lib, .mach = &mach, .fixture = &fx, .use_drill = 1,
                             .use_mill = 1};
    *hr = NULL;
    *nh = 0;
    CHECK(rough_plan_holes(m, &ho, p, hr, nh) == 0, "%s", cnc_last_error());
}

static void test_coarse_hole(void)
{
    tool_lib_t lib;
    mesh_t m;
    plan_t p;
    rough_hole_t *hr;
    int nh;
    plan_plate(12, 5.4, &lib, &m, &p, &hr, &nh);
    double *tri = calloc((size_t)m.nt * 9, sizeof *tri);
    for (int t = 0; t < m.nt; t++)
        for (int k = 0; k < 3; k++)
            norm_to_unit(&p.norm, m.v + 3 * m.t[3 * t + k], tri + 9 * t + 3 * k);
    int made = 0, gouge = 0;
    for (int i = 0; i < nh; i++)
        made += hr[i].action == ROUGH_HOLE_DRILLED || hr[i].action == ROUGH_HOLE_MILLED;
    const double tol = (ROUGH_HOLE_FACET_CUT_MM + 0.003) * p.norm.scale;
    for (int k = 0; k < p.n_ops; k++)
        gouge += machine_op_gouges(&p.ops[k], tri, m.nt, tol);
    CHECK(nh == 1 && made == 1, "the 12-sided hole: %d found, %d made", nh, made);
    CHECK(nh < 1 || fabs(hr[0].hole.sag - 5.4 * (1 - cos(M_PI / 12))) < 0.01,
          "its sag %.3f mm (0.184 expected)",
          nh ? hr[0].hole.sag : -1);
    CHECK(p.n_ops > 0 && gouge == 0, "%d of %d operations cut into its flats", gouge, p.n_ops);
    free(tri);
    free(hr);
    plan_free(&p);
    mesh_free(&m);
    tools_free(&lib);
}

/* A Ø4.2 mm hole through a 3 mm plate, fine facets (48 sides; no drill of its size in the
 * library): the 4 mm mill would fit with 0.05 mm to spare, on a spiral of hundredths of a
 * millimetre (a plunge); the 3 mm one reaches as deep and orbits, so it is the one chosen. */
static void test_orbit(void)
{
    tool_lib_t lib;
    mesh_t m;
    plan_t p;
    rough_hole_t *hr;
    int nh;
    plan_plate(48, 2.1 / cos(M_PI / 48), &lib, &m, &p, &hr, &nh);
    CHECK(nh == 1, "%d holes found", nh);
    if (nh == 1) {
        printf("orbit: a %.2f mm hole %s with T%d (%.0f mm)\n", hr[0].hole.diameter,
               rough_hole_action_name(hr[0].action), hr[0].tool, hr[0].tool_d);
        CHECK(hr[0].action == ROUGH_HOLE_MILLED && hr[0].tool_d == 3,
              "the %.2f mm hole: %s with a %.1f mm tool (the 3 mm mill orbits)",
              hr[0].hole.diameter, rough_hole_action_name(hr[0].action), hr[0].tool_d);
    }
    free(hr);
    plan_free(&p);
    mesh_free(&m);
    tools_free(&lib);
}

/* A generated part's holes planned with lib on mach's vise (top_only: as cncnet plan
 * --no-rotation sets it): rough_plan_holes' result. */
static int plan_gen(const char *kind, unsigned long long seed, const tool_lib_t *lib,
                    const machfile_t *mach, int top_only, mesh_t *m, plan_t *p,
                    rough_hole_t **hr, int *nh)
{
    memset(m, 0, sizeof *m);
    memset(p, 0, sizeof *p);
    gen_info_t info;
    CHECK(gen_part_info(kind, seed, m, &info) == 0, "gen %s %llu", kind, seed);
    CHECK(plan_init_for_mesh(p, m, "", 1, 0) == 0, "plan init");
    rough_fixture_t fx;
    rough_fixture_from(mach, p->stock_half, p->norm.scale, &fx);
    rough_holes_opts_t ho = {.lib = lib, .mach = mach, .fixture = &fx, .use_drill = 1,
                             .use_mill = 1, .top_only = top_only};
    *hr = NULL;
    *nh = 0;
    return rough_plan_holes(m, &ho, p, hr, nh);
}

static void test_plan_holes(void)
{
    tool_lib_t lib;
    int rc = tools_read("posts/default.tools", &lib);
    CHECK(rc == 0, "default.tools: %s", cnc_last_error());
    if (rc)
        return;
    machfile_t mach;
    machfile_default(&mach);
    static const struct {
        const char *kind;
        unsigned long long seed;
    } parts[] = {{"holes", 3}, {"holes", 5}, {"plate", 2}, {"side", 1}, {"mixed", 4}};
    int made = 0, total = 0, drilled = 0;
    for (size_t pi = 0; pi < sizeof parts / sizeof *parts; pi++) {
        mesh_t m;
        plan_t p;
        rough_hole_t *hr;
        int nh;
        rc = plan_gen(parts[pi].kind, parts[pi].seed, &lib, &mach, 0, &m, &p, &hr, &nh);
        CHECK(rc == 0, "%s %llu: %s", parts[pi].kind, parts[pi].seed, cnc_last_error());
        CHECK(plan_validate(&p) == 0, "%s %llu: plan: %s", parts[pi].kind, parts[pi].seed,
              cnc_last_error());
        /* the part's triangles, normalised */
        double *tri = calloc((size_t)m.nt * 9, sizeof *tri);
        for (int t = 0; t < m.nt; t++)
            for (int k = 0; k < 3; k++)
                norm_to_unit(&p.norm, m.v + 3 * m.t[3 * t + k], tri + 9 * t + 3 * k);
        int op0 = 0;
        for (int i = 0; i < nh; i++) {
            const rough_hole_t *r = &hr[i];
            total++;
            /* the cut goes at most ROUGH_HOLE_FACET_CUT_MM into the mesh's wall facets */
            const double facet = r->hole.sag + r->hole.fit_error;
            double tol = (fmin(facet, ROUGH_HOLE_FACET_CUT_MM) + 0.002) * p.norm.scale;
            for (int k = op0; k < op0 + r->n_ops; k++) {
                const machine_op_t *op = &p.ops[k];
                /* on the hole's axis: the tool direction is the axis (either sense) */
                double cs = fabs(op->R[6] * r->hole.axis[0] + op->R[7] * r->hole.axis[1] +
                                 op->R[8] * r->hole.axis[2]);
                CHECK(cs > cos(1e-6), "%s: hole %d op %d off the axis (cos %.12f)",
                      parts[pi].kind, i, k, cs);
                CHECK(!machine_op_gouges(op, tri, m.nt, tol), "%s %llu: hole %d op %d gouges",
                      parts[pi].kind, parts[pi].seed, i, k);
                if (op->type == MACHINE_OP_DRILL) {
                    double d = 2 * op->radius / p.norm.scale, D = r->hole.diameter;
                    CHECK(d <= D + ROUGH_HOLE_DRILL_OVER_MM + 1e-9 &&
                              d >= D - fmax(ROUGH_HOLE_DRILL_UNDER_MM, ROUGH_HOLE_DRILL_UNDER * D) - 1e-9,
                          "a %.3f drill in a %.3f hole", d, D);
                    /* the drill's point on the axis: its path point is the axis in the machine
                     * frame */
                    double e[3], q[3];
                    norm_to_unit(&p.norm, r->hole.entry, e);
                    for (int a = 0; a < 3; a++)
                        q[a] = op->R[3 * a] * e[0] + op->R[3 * a + 1] * e[1] + op->R[3 * a + 2] * e[2];
                    CHECK(hypot(q[0] - op->path[0], q[1] - op->path[1]) / p.norm.scale < 1e-6,
                          "drill %d off the hole's centre by %g mm", k,
                          hypot(q[0] - op->path[0], q[1] - op->path[1]) / p.norm.scale);
                }
            }
            op0 += r->n_ops;
            if (r->action != ROUGH_HOLE_DRILLED && r->action != ROUGH_HOLE_MILLED) {
                printf("  %s %llu: hole %d (d %.3f depth %.3f) %s: %s\n", parts[pi].kind,
                       parts[pi].seed, i, r->hole.diameter, r->hole.depth,
                       rough_hole_action_name(r->action), r->why);
                continue;
            }
            made++;
            drilled += r->action == ROUGH_HOLE_DRILLED;
            /* carved: air along the hole, from just below the entry to just above the bottom */
            double u[3], v[3], h = 0;
            {
                const double *a = r->hole.axis;
                double t[3] = {fabs(a[0]) < 0.6, fabs(a[0]) >= 0.6, 0};
                u[0] = a[1] * t[2] - a[2] * t[1];
                u[1] = a[2] * t[0] - a[0] * t[2];
                u[2] = a[0] * t[1] - a[1] * t[0];
                double L = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
                for (int q = 0; q < 3; q++)
                    u[q] /= L;
                v[0] = a[1] * u[2] - a[2] * u[1];
                v[1] = a[2] * u[0] - a[0] * u[2];
                v[2] = a[0] * u[1] - a[1] * u[0];
            }
            int open = 0, probes = 0;
            for (int s = 1; s < 10; s++)
                for (int ring = 0; ring < 2; ring++)
                    for (int q = 0; q < 4; q++) {
                        const double over = fmax(0, facet - ROUGH_HOLE_FACET_CUT_MM);
                        double rr = ring ? 0.97 * (0.5 * r->hole.diameter - over) : 0,
                               ph = q * M_PI / 2 + 0.2;
                        double pm[3], pu[3];
                        for (int a = 0; a < 3; a++)
                            pm[a] = r->hole.entry[a] - r->hole.axis[a] * r->hole.depth * (s + 0.13) / 10.3 +
                                    rr * (cos(ph) * u[a] + sin(ph) * v[a]);
                        norm_to_unit(&p.norm, pm, pu);
                        h = machine_eval_point(p.stock_half, p.ops, p.n_ops, pu);
                        probes++;
                        open += h > 0;
                    }
            CHECK(open == probes, "%s %llu: hole %d (d %.3f, %s T%d): %d of %d points inside it "
                  "cut", parts[pi].kind, parts[pi].seed, i, r->hole.diameter,
                  rough_hole_action_name(r->action), r->tool, open, probes);
        }
        free(tri);
        free(hr);
        plan_free(&p);
        mesh_free(&m);
    }
    printf("planned: %d of %d holes made (%d drilled)\n", made, total, drilled);
    CHECK(made >= 0.7 * total && drilled > 3, "only %d of %d holes made, %d drilled", made,
          total, drilled);
    tools_free(&lib);
}

/* Rotations off (cncnet plan --no-rotation, rough_holes_opts_t.top_only): every hole
 * operation along +Z, none from below or a side (a through hole's lower end would be a second
 * set-up the plan may not have). With rotations the same parts have such operations, so the
 * check can fail. */
static void test_top_only(void)
{
    tool_lib_t lib;
    CHECK(tools_read("posts/default.tools", &lib) == 0, "default.tools: %s", cnc_last_error());
    machfile_t mach;
    machfile_default(&mach);
    static const struct {
        const char *kind;
        unsigned long long seed;
    } parts[] = {{"side", 1}, {"holes", 3}, {"mixed", 4}};
    int other_rot = 0, other_top = 0, made_top = 0, ops_top = 0;
    for (size_t pi = 0; pi < sizeof parts / sizeof *parts; pi++)
        for (int top = 0; top < 2; top++) {
            mesh_t m;
            plan_t p;
            rough_hole_t *hr;
            int nh;
            CHECK(plan_gen(parts[pi].kind, parts[pi].seed, &lib, &mach, top, &m, &p, &hr,
                           &nh) == 0,
                  "%s: %s", parts[pi].kind, cnc_last_error());
            for (int k = 0; k < p.n_ops; k++) {
                const int up = p.ops[k].R[8] > 1 - 1e-9;
                if (top)
                    other_top += !up;
                else
                    other_rot += !up;
            }
            for (int i = 0; top && i < nh; i++)
                made_top += hr[i].action == ROUGH_HOLE_DRILLED || hr[i].action == ROUGH_HOLE_MILLED;
            ops_top += top ? p.n_ops : 0;
            free(hr);
            plan_free(&p);
            mesh_free(&m);
        }
    printf("top only: %d operations off +Z with rotations, %d without; %d holes made from the "
           "top in %d operations\n", other_rot, other_top, made_top, ops_top);
    CHECK(other_rot > 0, "no operation off +Z even with rotations: the check cannot fail");
    CHECK(other_top == 0, "%d hole operations off +Z with rotations off", other_top);
    CHECK(made_top > 0 && ops_top > 0, "no hole made from the top with rotations off");
    tools_free(&lib);
}

/* The drilling warm start (rough_drill_priors) against the generator's own features: each
 * drill on a round feature's axis (within 1e-3 deg and 0.05 mm), with the widest drill that
 * fits it, at the full diameter's depth the docs give (a flat floor: the point touching it; a
 * through hole: 0.5 mm past its exit); one per round feature a drill fits, largest first up to
 * the cap; none where no drill fits. */
static void test_drill_priors(void)
{
    static const char *kinds[] = {"holes", "plate", "side", "angled", "pocket"};
    const double radii[4] = {0.01, 0.02, 0.03, 0.04}; /* the paper's drills (normalised) */
    int n_ops = 0, n_kinds_with = 0;
    double worst_ang = 0, worst_off = 0, wd = 0;
    for (size_t kk = 0; kk < sizeof kinds / sizeof *kinds; kk++)
        for (unsigned long long seed = 1; seed <= 3; seed++) {
            mesh_t m = {0};
            gen_info_t info;
            if (gen_part_info(kinds[kk], seed, &m, &info) < 0)
                continue;
            norm_t nm;
            norm_from_mesh(&m, &nm);
            machine_op_t *ops = NULL;
            int *slots = NULL, n = 0;
            int rc = rough_drill_priors(&m, &nm, radii, 4, 20, 1, NULL, &ops, &slots, &n);
            CHECK(rc == 0, "%s %llu: rough_drill_priors: %s", kinds[kk], seed, cnc_last_error());
            /* the round features a drill fits (the finder's "holes": round holes, counterbores
             * and round pockets) */
            int fits = 0;
            for (int k = 0; k < info.n_features; k++) {
                const gen_feature_t *f = &info.feat[k];
                if (!f->additive && !strcmp(f->shape, "circle") &&
                    0.5 * f->size[0] * cos(M_PI / f->segments) * nm.scale >= radii[0] - 1e-9)
                    fits++;
            }
            CHECK(n == (fits < 20 ? fits : 20), "%s %llu: %d drills for %d round features", kinds[kk],
                  seed, n, fits);
            n_kinds_with += n > 0;
            for (int i = 0; i < n; i++) {
                const machine_op_t *op = &ops[i];
                const double *R = op->R, a[3] = {R[6], R[7], R[8]};
                CHECK(op->type == MACHINE_OP_DRILL && op->n_path == 1, "a drill at one point");
                if (i > 0)
                    CHECK(op->radius <= ops[i - 1].radius + 1e-12, "largest first");
                /* the full diameter's point of the drill's axis, in mm */
                const double q[3] = {op->path[0], op->path[1], op->depth};
                double pu[3], p[3];
                for (int j = 0; j < 3; j++)
                    pu[j] = R[j] * q[0] + R[3 + j] * q[1] + R[6 + j] * q[2];
                norm_to_mm(&nm, pu, p);
                /* the coaxial round feature whose depth the drill's point matches (a hole and
                 * its counterbore share the axis) */
                int hit = -1;
                double best = INFINITY, err = INFINITY;
                for (int k = 0; k < info.n_features; k++) {
                    const gen_feature_t *f = &info.feat[k];
                    if (f->additive || strcmp(f->shape, "circle"))
                        continue;
                    const double *nr = f->normal;
                    double c = fabs(a[0] * nr[0] + a[1] * nr[1] + a[2] * nr[2]);
                    double d[3] = {p[0] - f->center[0], p[1] - f->center[1], p[2] - f->center[2]};
                    double al = d[0] * nr[0] + d[1] * nr[1] + d[2] * nr[2];
                    double off = sqrt(fmax(0, d[0] * d[0] + d[1] * d[1] + d[2] * d[2] - al * al));
                    if (acos(fmin(1, c)) * 180 / M_PI > 1e-3 || off > 0.05)
                        continue;
                    /* depth along the cut (-normal) from the feature's start */
                    double into = -al, tip = op->radius / nm.scale * MACHINE_DRILL_TIP_RATIO, e;
                    if (f->through) /* 0.5 mm past the far end, whichever end it entered */
                        e = fmin(fabs(into - (f->depth + ROUGH_HOLE_BREAK_MM)),
                                 fabs(into + ROUGH_HOLE_BREAK_MM));
                    else
                        e = fabs(into + tip - f->depth); /* the point touches the floor */
                    if (e < err) {
                        err = e;
                        best = off;
                        hit = k;
                    }
                }
                CHECK(hit >= 0, "%s %llu: drill %d off every round feature", kinds[kk], seed, i);
                if (hit < 0)
                    continue;
                const gen_feature_t *f = &info.feat[hit];
                worst_off = fmax(worst_off, best);
                worst_ang = fmax(worst_ang, acos(fmin(1, fabs(a[0] * f->normal[0] +
                                                             a[1] * f->normal[1] +
                                                             a[2] * f->normal[2]))) * 180 / M_PI);
                /* the widest of the drills that fits inside the feature's polygon (the
                 * generator's circle of `segments` vertices: its inscribed radius) */
                double want = 0;
                for (int j = 0; j < 4; j++)
                    if (radii[j] <= 0.5 * f->size[0] * cos(M_PI / f->segments) * nm.scale + 1e-9)
                        want = fmax(want, radii[j]);
                CHECK_NEAR(op->radius, want, 1e-12, "the widest drill that fits");
                wd = fmax(wd, err);
                CHECK(err < 0.05, "%s %llu: drill %d depth off by %.3f mm", kinds[kk], seed, i, err);
                n_ops++;
            }
            rough_ops_free(ops, n);
            free(slots);
            mesh_free(&m);
        }
    printf("drill priors: %d drills; worst axis %.2e deg, offset %.2e mm, depth %.2e mm\n", n_ops,
           worst_ang, worst_off, wd);
    CHECK(n_ops > 30 && n_kinds_with >= 8, "only %d drills on %d parts", n_ops, n_kinds_with);
    /* no drill fits: none; a cap of 2: the two largest */
    mesh_t m = {0};
    gen_info_t info;
    CHECK(gen_part_info("holes", 2, &m, &info) == 0, "gen");
    norm_t nm;
    norm_from_mesh(&m, &nm);
    machine_op_t *ops = NULL;
    int *slots = NULL, n = -1;
    const double huge[1] = {0.4};
    CHECK(rough_drill_priors(&m, &nm, huge, 1, 20, 1, NULL, &ops, &slots, &n) == 0 && n == 0,
          "no drill fits: %d drills", n);
    rough_ops_free(ops, n > 0 ? n : 0);
    free(slots);
    CHECK(rough_drill_priors(&m, &nm, radii, 4, 2, 1, NULL, &ops, &slots, &n) == 0 && n == 2,
          "a cap of 2: %d", n);
    rough_ops_free(ops, n);
    free(slots);
    /* without rotations only +Z: the side holes of a `side` part are left, its top ones kept */
    mesh_t sd = {0};
    gen_info_t si;
    CHECK(gen_part_info("side", 1, &sd, &si) == 0, "gen side");
    norm_t sn;
    norm_from_mesh(&sd, &sn);
    int n_all = 0, n_top = 0, top_feat = 0;
    CHECK(rough_drill_priors(&sd, &sn, radii, 4, 20, 1, NULL, &ops, &slots, &n_all) == 0, "all");
    rough_ops_free(ops, n_all);
    free(slots);
    CHECK(rough_drill_priors(&sd, &sn, radii, 4, 20, 0, NULL, &ops, &slots, &n_top) == 0, "top");
    for (int i = 0; i < n_top; i++)
        CHECK(ops[i].R[8] > 1 - 1e-9, "no rotation: drill %d axis z %.3f", i, ops[i].R[8]);
    rough_ops_free(ops, n_top);
    free(slots);
    for (int k = 0; k < si.n_features; k++) {
        const gen_feature_t *f = &si.feat[k];
        top_feat += !f->additive && !strcmp(f->shape, "circle") &&
                    (f->normal[2] > 0.5 || (f->through && f->normal[2] < -0.5)) &&
                    0.5 * f->size[0] * cos(M_PI / f->segments) * sn.scale >= radii[0] - 1e-9;
    }
    CHECK(n_top < n_all && n_top == top_feat, "no rotation: %d drills of %d (%d top features)",
          n_top, n_all, top_feat);
    mesh_free(&sd);
    mesh_free(&m);
}

int main(void)
{
    test_generated();
    test_not_holes();
    test_errors();
    test_plan_holes();
    test_coarse_hole();
    test_orbit();
    test_top_only();
    test_drill_priors();
    return test_report("test_holes");
}
