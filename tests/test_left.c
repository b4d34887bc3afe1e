/* test_left.c — where the material is left (metrics_left, docs/metrics.md "Material left"):
 * known answers on parts built from 1 mm cubes, so every volume, bound and thickness is known
 * exactly from the construction, not from the code under test. */
#include "testlib.h"
#include "metrics/metrics.h"
#include "util/cnc_error.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define NX 10
#define NY 10
#define NZ 10

/* A closed mesh of the union of unit cubes occ[i][j][k] (mm): one outward quad per face between
 * a filled and an empty cell. The shapes below never touch along an edge only, so it is a
 * manifold solid. */
static mesh_t cubes(const unsigned char occ[NX][NY][NZ])
{
    mesh_t m = {0};
    int cap = 6 * NX * NY * NZ;
    m.v = malloc(sizeof *m.v * 3 * 4 * (size_t)cap);
    m.t = malloc(sizeof *m.t * 3 * 2 * (size_t)cap);
    for (int i = 0; i < NX; i++)
        for (int j = 0; j < NY; j++)
            for (int k = 0; k < NZ; k++) {
                if (!occ[i][j][k])
                    continue;
                for (int a = 0; a < 3; a++)
                    for (int s = 0; s < 2; s++) {
                        int c[3] = {i, j, k};
                        c[a] += s ? 1 : -1;
                        const int inside = c[0] >= 0 && c[1] >= 0 && c[2] >= 0 && c[0] < NX &&
                                           c[1] < NY && c[2] < NZ && occ[c[0]][c[1]][c[2]];
                        if (inside)
                            continue;
                        /* the face at coordinate a = (idx + s), its corners in the plane of
                         * the other two axes, wound counter-clockwise seen from outside */
                        const int b = (a + 1) % 3, d = (a + 2) % 3;
                        const int uv[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
                        const int base = m.nv;
                        for (int q = 0; q < 4; q++) {
                            double p[3] = {i, j, k};
                            p[a] += s;
                            p[b] += uv[q][s ? 0 : 1];
                            p[d] += uv[q][s ? 1 : 0];
                            memcpy(m.v + 3 * (size_t)m.nv++, p, sizeof p);
                        }
                        const int tri[6] = {0, 1, 2, 0, 2, 3};
                        for (int q = 0; q < 6; q++)
                            m.t[3 * (size_t)(m.nt + q / 3) + q % 3] = base + tri[q];
                        m.nt += 2;
                    }
            }
    return m;
}

static unsigned char occ[NX][NY][NZ], occ2[NX][NY][NZ];

static void fill(unsigned char o[NX][NY][NZ], int v)
{
    memset(o, v, sizeof occ);
}

static void box(unsigned char o[NX][NY][NZ], int x0, int x1, int y0, int y1, int z0, int z1, int v)
{
    for (int i = x0; i < x1; i++)
        for (int j = y0; j < y1; j++)
            for (int k = z0; k < z1; k++)
                o[i][j][k] = (unsigned char)v;
}

static metrics_left_opts_t opts(void)
{
    metrics_left_opts_t o;
    metrics_left_opts_default(&o);
    o.res = 100; /* 0.1 mm cells: the unit cubes fall on cell boundaries */
    o.n_points = 20000;
    o.n_surface = 200000;
    return o;
}

int main(void)
{
    metrics_left_opts_t o = opts();
    metrics_left_t L;
    const double cell = 1e-3; /* mm³ per 0.1 mm cell */

    /* 1. A cube and itself: nothing to remove, nothing left, every bound 1. */
    fill(occ, 1);
    mesh_t full = cubes(occ);
    CHECK(metrics_left(&full, &full, &o, &L) == 0, "%s", cnc_last_error());
    CHECK_NEAR(L.stock_iou, 1, 1e-12, "cube: stock IoU");
    CHECK_NEAR(L.bound_iou, 1, 1e-12, "cube: bound");
    CHECK_NEAR(L.left_mm3, 0, 1e-12, "cube: nothing left");
    CHECK_NEAR(L.left_max_mm, 0, 1e-9, "cube: thickness");

    /* 2. A 6×6×3 pocket in the top, 2 mm walls; the result leaves its floor 1 mm high. Left:
     * 36 mm³, 1 mm thick; the four vertical inside corners within 1.5 mm of both walls
     * (1.5×1.5×1 each, 9 mm³) are corners. Of the rest, what lies nearer a wall than the floor
     * (x − 2 < z − 7 along each wall's 3 mm between the corners: ½ mm² × 3 mm × 4 = 6 mm³) is
     * wall, and 21 mm³ floor. The part fills (1000 − 108)/1000 of its stock. */
    fill(occ, 1);
    box(occ, 2, 8, 2, 8, 7, 10, 0);
    fill(occ2, 1);
    box(occ2, 2, 8, 2, 8, 8, 10, 0);
    mesh_t pocket = cubes(occ), shallow = cubes(occ2);
    CHECK(metrics_left(&pocket, &shallow, &o, &L) == 0, "%s", cnc_last_error());
    CHECK_NEAR(L.stock_iou, 0.892, 1e-9, "pocket: stock IoU");
    CHECK_NEAR(L.bound_iou, 1, 1e-12, "pocket: reachable from the top");
    CHECK_NEAR(L.left_mm3, 36, 40 * cell, "pocket: left volume");
    CHECK_NEAR(L.over_mm3, 0, 1e-12, "pocket: no over-cut");
    CHECK_NEAR(L.class_mm3[METRICS_LEFT_CORNER], 9, 0.2, "pocket: corners");
    CHECK_NEAR(L.class_mm3[METRICS_LEFT_FLOOR], 21, 1.0, "pocket: floor");
    CHECK_NEAR(L.class_mm3[METRICS_LEFT_WALL], 6, 1.0, "pocket: wall");
    CHECK_NEAR(L.class_mm3[METRICS_LEFT_UNDERCUT] + L.class_mm3[METRICS_LEFT_NARROW], 0, 1e-12,
               "pocket: no undercut, nothing narrow");
    CHECK_NEAR(L.left_max_mm, 1, 1e-6, "pocket: 1 mm left on the floor");
    CHECK(L.over_max_mm < 1e-6, "pocket: deepest over-cut %g", L.over_max_mm);

    /* 2b. More left cells than are classified (108,000 > 50,000): the uncut pocket. The classes
     * are shares of the whole left volume and still sum to it; the four corners' columns
     * (1.5 × 1.5 × 3 mm each, 27 mm³) within the sampling error of a third of the cells. */
    CHECK(metrics_left(&pocket, &full, &o, &L) == 0, "%s", cnc_last_error());
    CHECK_NEAR(L.left_mm3, 108, 1e-9, "uncut pocket: left");
    {
        double sum = 0;
        for (int q = 0; q < METRICS_LEFT_N; q++)
            sum += L.class_mm3[q];
        CHECK_NEAR(sum, L.left_mm3, 1e-9, "sampled classes sum to the volume left");
    }
    CHECK_NEAR(L.class_mm3[METRICS_LEFT_CORNER], 27, 1.5, "uncut pocket: corners");

    /* 3. A closed 2×2×2 cavity: no cutter along an axis reaches it. Bound 992/1000; the uncut
     * stock leaves exactly the cavity, all of it an undercut. */
    fill(occ, 1);
    box(occ, 4, 6, 4, 6, 4, 6, 0);
    mesh_t cavity = cubes(occ);
    CHECK(metrics_left(&cavity, &full, &o, &L) == 0, "%s", cnc_last_error());
    CHECK_NEAR(L.bound_iou, 0.992, 1e-12, "cavity: the bound keeps the cavity");
    CHECK_NEAR(L.left_mm3, 8, 1e-9, "cavity: left");
    CHECK_NEAR(L.class_mm3[METRICS_LEFT_UNDERCUT], 8, 1e-9, "cavity: undercut");
    /* The same cavity opened by a 2×2 channel from the side under a 2 mm roof: reachable along
     * X only; an L-shaped duct (down from the top, then sideways) leaves its horizontal leg
     * out of reach of all six directions. */
    fill(occ, 1);
    box(occ, 4, 6, 4, 6, 4, 10, 0); /* shaft down from the top */
    box(occ, 4, 10, 4, 6, 4, 6, 0); /* then along +X to the side: reachable along X */
    box(occ, 1, 4, 4, 6, 4, 6, 0);  /* and along −X, closed at x = 1: a blind leg */
    mesh_t duct = cubes(occ);
    CHECK(metrics_left(&duct, &full, &o, &L) == 0, "%s", cnc_last_error());
    /* the blind leg x 1..4 is under the roof (z 6..10) and walled at x 0..1: its cells see the
     * part along ±Y, ±Z and −X, and along +X they look down the duct toward the open side at
     * x = 10: reachable. Nothing is an undercut; the bound is 1. */
    CHECK_NEAR(L.bound_iou, 1, 1e-12, "duct: every cell reachable along some axis");
    CHECK_NEAR(L.class_mm3[METRICS_LEFT_UNDERCUT], 0, 1e-12, "duct: no undercut");
    /* A true undercut: a T-slot cross bar under a 2 mm roof, reachable only by a cutter that
     * turns: the bar's ends beyond the stem, closed on both sides along X. */
    fill(occ, 1);
    box(occ, 4, 6, 4, 6, 6, 10, 0); /* stem from the top */
    box(occ, 2, 8, 4, 6, 4, 6, 0);  /* cross bar, closed at x = 2 and x = 8, y 4..6 */
    mesh_t tslot = cubes(occ);
    CHECK(metrics_left(&tslot, &full, &o, &L) == 0, "%s", cnc_last_error());
    /* the bar's two wings (x 2..4 and 6..8, 2×2×2 each, 16 mm³) meet the part in all six
     * directions: the roof, the floor, the walls in Y, the wing's closed end along X one way
     * and, the other way, past the stem's foot, the other wing's closed end. The part is
     * 1000 − 16 (stem) − 24 (bar) = 960 mm³; the bound adds the wings: 960/976. */
    CHECK_NEAR(L.class_mm3[METRICS_LEFT_UNDERCUT], 16, 1e-9, "T-slot: wings undercut");
    CHECK_NEAR(L.bound_iou, 960.0 / 976, 1e-9, "T-slot: bound");

    /* 4. A 1×1 square through hole along Z, the tool 3 mm: left in it is narrow. */
    fill(occ, 1);
    box(occ, 4, 5, 4, 5, 0, 10, 0);
    mesh_t hole = cubes(occ);
    CHECK(metrics_left(&hole, &full, &o, &L) == 0, "%s", cnc_last_error());
    CHECK_NEAR(L.left_mm3, 10, 1e-9, "hole: left");
    CHECK_NEAR(L.class_mm3[METRICS_LEFT_NARROW], 10, 1e-9, "hole: narrow");
    /* on the plug's end faces the thickness rises to 0.5 mm at the centre, which ~66 samples
     * of its 2 mm² approach but need not hit */
    CHECK(L.left_max_mm <= 0.5 + 1e-9 && L.left_max_mm > 0.4, "hole: thickness %g, not in (0.4, 0.5]",
          L.left_max_mm);
    o.tool_d_mm = 0.5; /* a tool that fits: the plug is no longer narrow */
    CHECK(metrics_left(&hole, &full, &o, &L) == 0, "%s", cnc_last_error());
    CHECK_NEAR(L.class_mm3[METRICS_LEFT_NARROW], 0, 1e-9, "hole, 0.5 mm tool: not narrow");
    o = opts();

    /* 5. An over-cut: the result's pocket 1 mm deeper than the part's. 36 mm³ over, 1 mm deep,
     * nothing left. */
    CHECK(metrics_left(&shallow, &pocket, &o, &L) == 0, "%s", cnc_last_error());
    CHECK_NEAR(L.over_mm3, 36, 40 * cell, "over-cut: volume");
    CHECK_NEAR(L.left_mm3, 0, 1e-12, "over-cut: nothing left");
    CHECK_NEAR(L.over_max_mm, 1, 1e-6, "over-cut: 1 mm deep");

    /* 6. The exact distance against its naive twin: random points in and around the pocket
     * part, every one equal to the last bit, sign included. */
    {
        cnc_rng_t rng;
        cnc_rng_seed(&rng, 9);
        enum { NQ = 3000 };
        static double q[3 * NQ], fast[NQ], slow[NQ];
        for (int i = 0; i < 3 * NQ; i++)
            q[i] = cnc_rng_range(&rng, -3, 13);
        CHECK(metrics_mesh_distance(&pocket, q, NQ, 0, fast) == 0, "%s", cnc_last_error());
        CHECK(metrics_mesh_distance(&pocket, q, NQ, 1, slow) == 0, "%s", cnc_last_error());
        int diff = 0, in = 0;
        for (int i = 0; i < NQ; i++) {
            diff += fast[i] != slow[i];
            in += slow[i] < 0;
        }
        CHECK(diff == 0, "%d of %d distances differ from the brute-force search", diff, NQ);
        CHECK(in > NQ / 10 && in < NQ / 2, "inside points %d of %d (a sign test that can fail)",
              in, NQ);
        const double c[3] = {5, 5, 5}, top[3] = {5, 5, 12};
        double dc, dt;
        metrics_mesh_distance(&pocket, c, 1, 0, &dc);
        metrics_mesh_distance(&pocket, top, 1, 0, &dt);
        CHECK_NEAR(dc, -2, 1e-12, "the pocket part's centre: 2 mm under the pocket's floor");
        /* 2 mm above the top over the pocket's centre: the rim (3 mm aside, 2 mm down) is nearer
         * than the floor 5 mm below */
        CHECK_NEAR(dt, sqrt(13), 1e-12, "above the pocket: the distance to its rim");
    }

    /* 7. Bad input: an empty mesh, a bad option. */
    mesh_t empty = {0};
    CHECK(metrics_left(&empty, NULL, &o, &L) == CNC_EINVAL, "empty target accepted");
    o.tool_d_mm = -1;
    CHECK(metrics_left(&full, NULL, &o, &L) == CNC_EINVAL, "negative tool accepted");
    o = opts();
    o.res = 3;
    CHECK(metrics_left(&full, NULL, &o, &L) == CNC_EINVAL, "res 3 accepted");

    mesh_free(&full), mesh_free(&pocket), mesh_free(&shallow), mesh_free(&cavity);
    mesh_free(&duct), mesh_free(&tslot), mesh_free(&hole);
    return test_report("test_left");
}
