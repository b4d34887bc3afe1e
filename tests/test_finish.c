/* test_finish.c — the wall-finishing passes (plan/finish.h): the contours keep exactly r + tol
 * from the part (against a naive point-to-triangle distance), run with the part on the right
 * (climb), never gouge (machine_op_gouges against every triangle), and after them the walls of
 * a pocketed block carry at most 0.05 mm of material where the roughing left a voxel's sliver
 * (probed with the exact evaluator, machine_eval_point). */
#include "gen/gen.h"
#include "machine/machine.h"
#include "mesh/mesh.h"
#include "plan/finish.h"
#include "plan/plan.h"
#include "plan/rough.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "voxel/norm.h"
#include "testlib.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* A 60 x 40 x 20 mm block with a 30 x 20 mm pocket 10 mm deep in its top, square inside
 * corners: the pocket's walls are walls from every direction (no side sees them as floors). */
static const double V[16][3] = {
    {0, 0, 20},   {60, 0, 20},  {60, 40, 20}, {0, 40, 20},  /* top, outside */
    {15, 10, 20}, {45, 10, 20}, {45, 30, 20}, {15, 30, 20}, /* top, the pocket's rim */
    {15, 10, 10}, {45, 10, 10}, {45, 30, 10}, {15, 30, 10}, /* the pocket's floor */
    {0, 0, 0},    {60, 0, 0},   {60, 40, 0},  {0, 40, 0}};  /* bottom */

/* Two triangles (a, b, c), (a, c, d), turned so that their normal is along n. */
static void quad(mesh_t *m, int *t, int a, int b, int c, int d, double nx, double ny, double nz)
{
    int q[2][3] = {{a, b, c}, {a, c, d}};
    for (int k = 0; k < 2; k++) {
        const double *p0 = V[q[k][0]], *p1 = V[q[k][1]], *p2 = V[q[k][2]];
        double u[3], w[3];
        for (int i = 0; i < 3; i++) {
            u[i] = p1[i] - p0[i];
            w[i] = p2[i] - p0[i];
        }
        double cx = u[1] * w[2] - u[2] * w[1], cy = u[2] * w[0] - u[0] * w[2],
               cz = u[0] * w[1] - u[1] * w[0];
        int flip = cx * nx + cy * ny + cz * nz < 0;
        m->t[3 * *t] = q[k][0];
        m->t[3 * *t + 1] = q[k][flip ? 2 : 1];
        m->t[3 * *t + 2] = q[k][flip ? 1 : 2];
        (*t)++;
    }
}

static int pocket_block(mesh_t *m)
{
    if (mesh_alloc(m, 16, 28) < 0)
        return -1;
    memcpy(m->v, V, sizeof V);
    int t = 0;
    quad(m, &t, 0, 1, 5, 4, 0, 0, 1); /* the top around the pocket */
    quad(m, &t, 1, 2, 6, 5, 0, 0, 1);
    quad(m, &t, 2, 3, 7, 6, 0, 0, 1);
    quad(m, &t, 3, 0, 4, 7, 0, 0, 1);
    quad(m, &t, 8, 9, 10, 11, 0, 0, 1); /* the pocket's floor */
    quad(m, &t, 4, 5, 9, 8, 0, 1, 0);   /* its walls, facing into it */
    quad(m, &t, 5, 6, 10, 9, -1, 0, 0);
    quad(m, &t, 6, 7, 11, 10, 0, -1, 0);
    quad(m, &t, 7, 4, 8, 11, 1, 0, 0);
    quad(m, &t, 12, 13, 14, 15, 0, 0, -1); /* bottom */
    quad(m, &t, 0, 1, 13, 12, 0, -1, 0);   /* the outside */
    quad(m, &t, 1, 2, 14, 13, 1, 0, 0);
    quad(m, &t, 2, 3, 15, 14, 0, 1, 0);
    quad(m, &t, 3, 0, 12, 15, -1, 0, 0);
    return 0;
}

/* The pocket block, its plan with mills of the n diameters d_mm (mm), and the block in the
 * plan's unit frame. */
static void pocket_plan(mesh_t *part, mesh_t *unit, plan_t *p, const double *d_mm, int n)
{
    CHECK(pocket_block(part) == 0, "pocket block");
    memset(p, 0, sizeof *p);
    CHECK(plan_init_for_mesh(p, part, "", 1, 0) == 0, "%s", cnc_last_error());
    p->n_mill_tools = n;
    for (int i = 0; i < n; i++)
        p->mill_radii[i] = 0.5 * d_mm[i] * p->norm.scale;
    mesh_alloc(unit, part->nv, part->nt);
    memcpy(unit->v, part->v, (size_t)part->nv * 3 * sizeof *unit->v);
    memcpy(unit->t, part->t, (size_t)part->nt * 3 * sizeof *unit->t);
    norm_mesh_to_unit(&p->norm, unit);
}

static double *tri_array(const mesh_t *m)
{
    double *tri = cnc_calloc((size_t)m->nt * 9, sizeof *tri);
    for (int t = 0; tri && t < m->nt; t++)
        for (int k = 0; k < 3; k++)
            memcpy(tri + 9 * t + 3 * k, m->v + 3 * m->t[3 * t + k], 3 * sizeof *tri);
    return tri;
}

/* Roughing (rough.h) on the plan's stock with its mills, as the warm start makes it. */
static int rough_into(plan_t *p, const mesh_t *unit, int cells)
{
    rough_opts_t ro;
    rough_opts_default(&ro);
    ro.cells = cells;
    ro.max_ops = 60;
    machine_op_t *ops = NULL;
    int *slots = NULL, n = 0;
    int rc = rough_plan(unit, p->stock_half, p->mill_radii, p->n_mill_tools, &ro, 64, &ops,
                        &slots, &n);
    for (int i = 0; rc == 0 && i < n; i++)
        rc = plan_add_op(p, ops[i].type, ops[i].theta[0], ops[i].theta[1], ops[i].radius,
                         ops[i].depth, ops[i].path, ops[i].n_path);
    rough_ops_free(ops, n);
    free(slots);
    return rc;
}

/* Points 0.05 mm outside the block's walls in mm (and 0.01 mm inside, in `inner`): the
 * pocket's four walls 3 mm clear of its inside corners (where a 3 mm mill cannot reach) and
 * 0.5 mm clear of its floor and rim, and the four outside walls; returns their count. */
static int wall_probes(double *pts, double *inner)
{
    int n = 0;
    /* wall: fixed axis, its value, outward normal sign, the span along the other axis */
    const struct {
        int ax;
        double at, sg, lo, hi, z0, z1;
    } w[8] = {{0, 15, 1, 13, 27, 10.5, 19.5}, {0, 45, -1, 13, 27, 10.5, 19.5},
              {1, 10, 1, 18, 42, 10.5, 19.5}, {1, 30, -1, 18, 42, 10.5, 19.5},
              {0, 0, -1, 0.5, 39.5, 0.5, 19.5}, {0, 60, 1, 0.5, 39.5, 0.5, 19.5},
              {1, 0, -1, 0.5, 59.5, 0.5, 19.5}, {1, 40, 1, 0.5, 59.5, 0.5, 19.5}};
    for (int k = 0; k < 8; k++)
        for (int i = 0; i <= 8; i++)
            for (int j = 0; j <= 4; j++) {
                double u = w[k].lo + (w[k].hi - w[k].lo) * i / 8;
                double z = w[k].z0 + (w[k].z1 - w[k].z0) * j / 4;
                double *p = pts + 3 * n, *q = inner + 3 * n;
                p[w[k].ax] = w[k].at + 0.05 * w[k].sg;
                q[w[k].ax] = w[k].at - 0.01 * w[k].sg;
                p[1 - w[k].ax] = q[1 - w[k].ax] = u;
                p[2] = q[2] = z;
                n++;
            }
    return n;
}

/* Probes (mm) still in material after the plan's ops. */
static int count_material(const plan_t *p, const double *pts_mm, int n)
{
    int c = 0;
    for (int i = 0; i < n; i++) {
        double q[3];
        norm_to_unit(&p->norm, pts_mm + 3 * i, q);
        c += machine_eval_point(p->stock_half, p->ops, p->n_ops, q) < 0;
    }
    return c;
}

static void test_contours(const mesh_t *unit, const norm_t *nm)
{
    double sc = nm->scale, z10[3] = {0, 0, 10}, zu[3];
    norm_to_unit(nm, z10, zu);
    double off = 3.0 * sc, arc = 0.005 * sc;
    finish_rings_t R;
    CHECK(finish_contours(unit, 0, 0, zu[2], off, arc, &R) == 0, "%s", cnc_last_error());
    CHECK(R.n == 2, "two rings above the pocket's floor: around the block, inside the pocket: %d",
          R.n);
    size_t k = 0;
    double dmin = INFINITY, dmax = 0, dmid = INFINITY, area[2] = {0, 0}, len[2] = {0, 0};
    for (int i = 0; i < R.n && i < 2; i++) {
        for (int j = 0; j < R.len[i]; j++) {
            const double *a = R.xy + 2 * (k + j), *b = R.xy + 2 * (k + (j + 1) % R.len[i]);
            area[i] += 0.5 * (a[0] * b[1] - b[0] * a[1]);
            len[i] += hypot(b[0] - a[0], b[1] - a[1]);
            double d = finish_shadow_distance_naive(unit, 0, 0, zu[2], a[0], a[1]);
            double dm = finish_shadow_distance_naive(unit, 0, 0, zu[2], 0.5 * (a[0] + b[0]),
                                                     0.5 * (a[1] + b[1]));
            dmin = fmin(dmin, d);
            dmax = fmax(dmax, d);
            dmid = fmin(dmid, dm);
        }
        k += (size_t)R.len[i];
    }
    /* the vertices lie on the offset (Clipper grows by off + arc), the chords between them
     * within arc inside the true arcs: never nearer than off */
    CHECK(dmin >= off - 1e-7 && dmax <= off + arc + 1e-7,
          "vertices %.9g..%.9g mm from the part (offset %.9g)", dmin / sc, dmax / sc, off / sc);
    CHECK(dmid >= off - 1e-7, "an edge midpoint %.9g mm from the part", dmid / sc);
    /* climb milling with M3: clockwise around the block, counter-clockwise in the pocket; the
     * block (60 x 40) grown by 3 mm with round corners, the pocket (30 x 20) shrunk by 3 */
    int o = area[0] < 0 ? 0 : 1;
    CHECK(area[o] < 0 && area[1 - o] > 0, "orientations: areas %g, %g", area[0], area[1]);
    CHECK_NEAR(len[o] / sc, 200 + 2 * M_PI * 3, 0.05, "outer contour length, mm");
    /* a pocket shrinks by exactly off + arc (its corners are sharp) */
    CHECK_NEAR(len[1 - o] / sc, 2 * (24 + 14) - 8 * 0.005, 1e-4, "pocket contour length, mm");
    CHECK_NEAR(area[1 - o] / (sc * sc), 23.99 * 13.99, 1e-3, "pocket contour area, mm2");
    finish_rings_free(&R);
    /* above the top: no shadow, no contour */
    double z20[3] = {0, 0, 20.5};
    norm_to_unit(nm, z20, zu);
    CHECK(finish_contours(unit, 0, 0, zu[2], off, arc, &R) == 0 && R.n == 0, "above the part: %d", R.n);
    finish_rings_free(&R);
}

static void test_pocket_block(int naive)
{
    mesh_t part = {0}, unit = {0};
    plan_t p;
    const double d_mm[2] = {8, 3};
    pocket_plan(&part, &unit, &p, d_mm, 2);
    double sc = p.norm.scale;
    if (!naive)
        test_contours(&unit, &p.norm);
    CHECK(rough_into(&p, &unit, 96) == 0, "%s", cnc_last_error());
    int n_rough = p.n_ops;
    static double probes[3 * 4000], inner[3 * 4000];
    int np = wall_probes(probes, inner);
    int before = count_material(&p, probes, np);
    /* the test can fail: the roughing's grid leaves a sliver on most of the walls */
    CHECK(before > np / 3, "before finishing %d of %d wall probes 0.05 mm out are in material",
          before, np);
    finish_opts_t fo;
    finish_opts_default(&fo, &p, 96);
    fo.naive = naive;
    finish_report_t fr;
    double t0 = cnc_now();
    CHECK(finish_plan(&unit, &p, &fo, &fr) == 0, "%s", cnc_last_error());
    double secs = cnc_now() - t0;
    int after = count_material(&p, probes, np);
    int inside = np - count_material(&p, inner, np);
    printf("pocket block%s: %d roughing ops, %d finishing ops (%d levels, %d passes, %.0f mm) in %.2f s; "
           "wall probes in material: %d -> %d of %d\n",
           naive ? " (naive twin)" : "", n_rough, fr.ops, fr.levels, fr.passes, fr.length / sc, secs, before, after, np);
    CHECK(fr.ops > 0 && fr.refused == 0, "%d ops, %d refused", fr.ops, fr.refused);
    CHECK(after == 0, "after finishing %d of %d wall probes 0.05 mm out are in material", after, np);
    CHECK(inside == 0, "%d probes 0.01 mm inside the walls were cut", inside);
    /* every finishing operation, exactly against every triangle */
    double *tri = tri_array(&unit);
    int gouges = 0, climb_bad = 0;
    for (int i = n_rough; i < p.n_ops; i++) {
        gouges += machine_op_gouges(&p.ops[i], tri, unit.nt, 0.005 * sc);
        CHECK(p.ops[i].type == MACHINE_OP_MILL && p.ops[i].n_path >= 2 &&
                  p.ops[i].n_path <= FINISH_MAX_PATH,
              "op %d well formed", i);
        (void)climb_bad;
    }
    CHECK(gouges == 0, "%d finishing operations cut into the part", gouges);
    CHECK(plan_validate(&p) == 0, "%s", cnc_last_error());
    /* a second run finds nothing left to take */
    int n1 = p.n_ops;
    CHECK(finish_plan(&unit, &p, &fo, &fr) == 0, "%s", cnc_last_error());
    CHECK(p.n_ops - n1 <= 2, "a second finishing run adds %d operations", p.n_ops - n1);
    free(tri);
    plan_free(&p);
    mesh_free(&part);
    mesh_free(&unit);
}

/* A closed height field of columns (unwelded triangles): x edges ex[0..nx], y edges ey[0..ny]
 * (mm), column (i, j) of height hz[i * ny + j] > 0 standing on z = 0; its top, the walls
 * between columns of different heights and around the outside, and its bottom. */
static void hf_quad(mesh_t *m, const double q[4][3], double nx, double ny, double nz)
{
    const int v0 = m->nv;
    for (int k = 0; k < 4; k++)
        memcpy(m->v + 3 * (size_t)(v0 + k), q[k], 3 * sizeof *m->v);
    m->nv += 4;
    const int tri[2][3] = {{0, 1, 2}, {0, 2, 3}};
    for (int k = 0; k < 2; k++) {
        const double *p0 = q[tri[k][0]], *p1 = q[tri[k][1]], *p2 = q[tri[k][2]];
        double u[3], w[3];
        for (int i = 0; i < 3; i++)
            u[i] = p1[i] - p0[i], w[i] = p2[i] - p0[i];
        const double c = (u[1] * w[2] - u[2] * w[1]) * nx + (u[2] * w[0] - u[0] * w[2]) * ny +
                         (u[0] * w[1] - u[1] * w[0]) * nz;
        int *t = m->t + 3 * (size_t)m->nt++;
        t[0] = v0 + tri[k][0];
        t[1] = v0 + tri[k][c < 0 ? 2 : 1];
        t[2] = v0 + tri[k][c < 0 ? 1 : 2];
    }
}

static int height_field(mesh_t *m, const double *ex, int nx, const double *ey, int ny,
                        const double *hz)
{
    const int nq = 2 * nx * ny + 2 * (nx + 1) * ny + 2 * nx * (ny + 1);
    if (mesh_alloc(m, 4 * nq, 2 * nq) < 0)
        return -1;
    m->nv = m->nt = 0;
    for (int i = 0; i < nx; i++)
        for (int j = 0; j < ny; j++) {
            const double x0 = ex[i], x1 = ex[i + 1], y0 = ey[j], y1 = ey[j + 1];
            const double h = hz[i * ny + j];
            const double top[4][3] = {{x0, y0, h}, {x1, y0, h}, {x1, y1, h}, {x0, y1, h}};
            const double bot[4][3] = {{x0, y0, 0}, {x1, y0, 0}, {x1, y1, 0}, {x0, y1, 0}};
            hf_quad(m, top, 0, 0, 1);
            hf_quad(m, bot, 0, 0, -1);
            /* the wall on the column's +x side (against the next column or the outside), and on
             * its -x side at the outside; the same along y */
            const double hxn = i + 1 < nx ? hz[(i + 1) * ny + j] : 0;
            if (hxn != h) {
                const double lo = fmin(h, hxn), hi = fmax(h, hxn);
                const double w[4][3] = {{x1, y0, lo}, {x1, y1, lo}, {x1, y1, hi}, {x1, y0, hi}};
                hf_quad(m, w, h > hxn ? 1 : -1, 0, 0);
            }
            if (i == 0) {
                const double w[4][3] = {{x0, y0, 0}, {x0, y1, 0}, {x0, y1, h}, {x0, y0, h}};
                hf_quad(m, w, -1, 0, 0);
            }
            const double hyn = j + 1 < ny ? hz[i * ny + j + 1] : 0;
            if (hyn != h) {
                const double lo = fmin(h, hyn), hi = fmax(h, hyn);
                const double w[4][3] = {{x0, y1, lo}, {x1, y1, lo}, {x1, y1, hi}, {x0, y1, hi}};
                hf_quad(m, w, 0, h > hyn ? 1 : -1, 0);
            }
            if (j == 0) {
                const double w[4][3] = {{x0, y0, 0}, {x1, y0, 0}, {x1, y0, h}, {x0, y0, h}};
                hf_quad(m, w, 0, -1, 0);
            }
        }
    return 0;
}

/* A wall that runs down past a level (docs/finishing.md "Levels"): a 20 x 20 mm boss 20 mm
 * tall on a 10 mm base, and, 15 mm clear of it, a step 6 mm higher than the base, whose top
 * is a level that the boss's wall runs past. Its contour is the same at the step's level and
 * at the base's, so one pass at the base takes the whole wall: the 8 mm mill's operations along
 * the boss add up to one ring, not one per level (from the top down they made two), and the
 * wall is finished over its whole height. */
static void test_wall_past_levels(void)
{
    static const double ex[] = {0, 20, 40, 55, 70}, ey[] = {0, 15, 35, 50};
    static const double hz[4 * 3] = {10, 10, 10, 10, 30, 10, 10, 10, 10, 16, 16, 16};
    mesh_t part = {0}, unit = {0};
    CHECK(height_field(&part, ex, 4, ey, 3, hz) == 0, "height field");
    plan_t p;
    memset(&p, 0, sizeof p);
    CHECK(plan_init_for_mesh(&p, &part, "", 1, 0) == 0, "%s", cnc_last_error());
    const double sc = p.norm.scale;
    p.n_mill_tools = 2;
    p.mill_radii[0] = 4 * sc;
    p.mill_radii[1] = 1.5 * sc;
    mesh_alloc(&unit, part.nv, part.nt);
    memcpy(unit.v, part.v, (size_t)part.nv * 3 * sizeof *unit.v);
    memcpy(unit.t, part.t, (size_t)part.nt * 3 * sizeof *unit.t);
    norm_mesh_to_unit(&p.norm, &unit);
    CHECK(rough_into(&p, &unit, 96) == 0, "%s", cnc_last_error());
    const int n_rough = p.n_ops;
    /* probes 0.05 mm outside the boss's four walls, 3 mm clear of its corners, from 0.5 mm
     * over the base to 0.5 mm under its top */
    static double probes[3 * 400];
    int np = 0;
    for (int side = 0; side < 4; side++)
        for (int i = 0; i <= 6; i++)
            for (int k = 0; k <= 8; k++) {
                const double u = 23 + 14.0 * i / 6, z = 10.5 + 19.0 * k / 8;
                double *q = probes + 3 * np++;
                q[0] = side == 0 ? 20 - 0.05 : side == 1 ? 40 + 0.05 : u;
                q[1] = side == 2 ? 15 - 0.05 : side == 3 ? 35 + 0.05 : u - 5;
                q[2] = z;
            }
    const int before = count_material(&p, probes, np);
    CHECK(before > 20, "before finishing %d of %d boss probes are in material", before, np);
    finish_opts_t fo;
    finish_opts_default(&fo, &p, 96);
    finish_report_t fr;
    CHECK(finish_plan(&unit, &p, &fo, &fr) == 0, "%s", cnc_last_error());
    const int after = count_material(&p, probes, np);
    /* the 8 mm mill's path length within 6 mm of the boss's box (its ring is 4.02 mm out) */
    double ring = 0;
    for (int i = n_rough; i < p.n_ops; i++) {
        const machine_op_t *op = &p.ops[i];
        if (op->radius != p.mill_radii[0] || op->theta[0] != 0 || op->theta[1] != 0)
            continue; /* the top direction's */
        for (int k = 0; k + 1 < op->n_path; k++) {
            double a[3] = {op->path[2 * k], op->path[2 * k + 1], 0}, b[3], am[3], bm[3];
            b[0] = op->path[2 * k + 2], b[1] = op->path[2 * k + 3], b[2] = 0;
            norm_to_mm(&p.norm, a, am);
            norm_to_mm(&p.norm, b, bm);
            const double mx = 0.5 * (am[0] + bm[0]), my = 0.5 * (am[1] + bm[1]);
            if (mx > 14 && mx < 46 && my > 9 && my < 41)
                ring += hypot(bm[0] - am[0], bm[1] - am[1]);
        }
    }
    const double one = 4 * 20 + 2 * M_PI * 4.02;
    printf("wall past a level: %d finishing ops (%d levels), %.0f mm of the 8 mm mill along the "
           "boss (one ring %.0f mm); boss probes in material %d -> %d of %d\n",
           fr.ops, fr.levels, ring, one, before, after, np);
    CHECK(ring > 0.8 * one && ring < 1.15 * one, "%.0f mm along the boss: not one ring (%.0f)",
          ring, one);
    CHECK(after == 0, "after finishing %d of %d boss probes are in material", after, np);
    plan_free(&p);
    mesh_free(&part);
    mesh_free(&unit);
}

/* Generated parts: every finishing operation clear of every triangle; bad options refused. */
static void test_generated(void)
{
    const char *kinds[] = {"pocket", "step", "boss"};
    for (int ki = 0; ki < 3; ki++) {
        mesh_t part = {0}, unit = {0};
        CHECK(gen_part(kinds[ki], 2, &part) == 0, "%s", cnc_last_error());
        plan_t p;
        memset(&p, 0, sizeof p);
        CHECK(plan_init_for_mesh(&p, &part, "", 1, 0) == 0, "%s", cnc_last_error());
        double sc = p.norm.scale;
        static const double mm[] = {10, 4, 1.5};
        p.n_mill_tools = 3;
        for (int i = 0; i < 3; i++)
            p.mill_radii[i] = mm[i] * sc;
        mesh_alloc(&unit, part.nv, part.nt);
        memcpy(unit.v, part.v, (size_t)part.nv * 3 * sizeof *unit.v);
        memcpy(unit.t, part.t, (size_t)part.nt * 3 * sizeof *unit.t);
        norm_mesh_to_unit(&p.norm, &unit);
        CHECK(rough_into(&p, &unit, 64) == 0, "%s", cnc_last_error());
        int n_rough = p.n_ops;
        finish_opts_t fo;
        finish_opts_default(&fo, &p, 64);
        fo.cells = 128;
        finish_report_t fr;
        double t0 = cnc_now();
        CHECK(finish_plan(&unit, &p, &fo, &fr) == 0, "%s", cnc_last_error());
        double *tri = tri_array(&unit);
        int gouges = 0;
        for (int i = n_rough; i < p.n_ops; i++)
            gouges += machine_op_gouges(&p.ops[i], tri, unit.nt, 0.005 * sc);
        printf("%s 2: %d roughing ops, %d finishing ops (%.0f mm) in %.2f s, %d gouge\n", kinds[ki],
               n_rough, fr.ops, fr.length / sc, cnc_now() - t0, gouges);
        CHECK(fr.ops > 0, "%s: no finishing operation", kinds[ki]);
        CHECK(gouges == 0, "%s: %d finishing operations cut into the part", kinds[ki], gouges);
        fo.band = 0;
        CHECK(finish_plan(&unit, &p, &fo, &fr) == CNC_EINVAL, "band 0 refused");
        fo.band = 0.01;
        fo.cells = 4;
        CHECK(finish_plan(&unit, &p, &fo, &fr) == CNC_EINVAL, "a 4-cell grid refused");
        free(tri);
        plan_free(&p);
        mesh_free(&part);
        mesh_free(&unit);
    }
}

/* The helpers finishing shares with the roughing planner (rough.h): the distance transform
 * against a brute-force twin, and the fixture test at one centre. */
static void test_rough_helpers(void)
{
    enum { NX = 37, NY = 23 };
    static uint8_t ob[NX * NY];
    static double d2[NX * NY];
    uint64_t st = 12345;
    for (int k = 0; k < NX * NY; k++) {
        st = st * 6364136223846793005ULL + 1442695040888963407ULL;
        ob[k] = (st >> 60) == 0; /* about one cell in 16 */
    }
    CHECK(rough_sq_distance(ob, d2, NX, NY, 0.3, 0.5) == 0, "distance transform");
    int bad = 0;
    for (int y = 0; y < NY; y++)
        for (int x = 0; x < NX; x++) {
            double best = 1e30;
            for (int v = 0; v < NY; v++)
                for (int u = 0; u < NX; u++)
                    if (ob[v * NX + u]) {
                        double dx = (u - x) * 0.3, dy = (v - y) * 0.5;
                        best = fmin(best, dx * dx + dy * dy);
                    }
            bad += fabs(d2[y * NX + x] - best) > 1e-9 * (1 + best);
        }
    CHECK(bad == 0, "%d cells differ from the brute-force distance", bad);
    memset(ob, 0, sizeof ob);
    CHECK(rough_sq_distance(ob, d2, NX, NY, 0.3, 0.5) == 0 && d2[0] >= 1e29, "no obstacle: %g", d2[0]);
    /* a vise jaw as a keep-out box beside the part, the floor at z = -1 (set-up frame = part) */
    rough_fixture_t fx;
    memset(&fx, 0, sizeof fx);
    fx.use = 1;
    fx.floor_z[0] = fx.floor_z[1] = -1;
    for (int s = 0; s < 2; s++) {
        fx.Rs[s][0] = fx.Rs[s][4] = fx.Rs[s][8] = 1;
        fx.n_box[s] = 1;
        double lo[3] = {0.2, -0.1, -1}, hi[3] = {0.3, 0.1, 0};
        memcpy(fx.box_lo[s][0], lo, sizeof lo);
        memcpy(fx.box_hi[s][0], hi, sizeof hi);
    }
    rough_tool_t t;
    memset(&t, 0, sizeof t);
    t.radius = 0.05;
    t.flute_len = t.reach = 1;
    CHECK(!rough_assembly_clear(&fx, 0, 0, 0, &t, -0.5, 0.16, 0, 0), "the cutter 0.04 from the jaw");
    CHECK(rough_assembly_clear(&fx, 0, 0, 0, &t, -0.5, 0.1, 0, 0), "the cutter 0.1 from the jaw");
    CHECK(!rough_assembly_clear(&fx, 0, 0, 0, &t, -0.5, 0.1, 0, 0.06), "... seen 0.06 wider");
    CHECK(rough_assembly_clear(&fx, 0, 0, 0, &t, 0.01, 0.25, 0, 0), "above the jaw");
    CHECK(!rough_assembly_clear(&fx, 0, 0, 0, &t, -1.2, -0.5, 0, 0), "the tip under the floor");
    CHECK(rough_assembly_clear(NULL, 0, 0, 0, &t, -5, 0.25, 0, 0), "no fixture");
    CHECK(rough_tip_floor(&fx, 0, 0, 0) == -1, "top: the floor bounds the tip");
    CHECK(rough_tip_floor(&fx, 0, -M_PI / 2, 0) == -INFINITY, "side: it does not");
}

/* The finishing tools' order (finish.c, finish_direction): the largest mill first, then the
 * smallest that the roughing used from that side, which reached every corner it could to its
 * radius and margin, so the corners' rest lies within the band and it takes it in one pass;
 * the mills in between, tried after it, find nothing there. With five mills (8, 6, 5, 4 and
 * 3 mm) on the pocket block: the finishing passes are the 8 mm's and the roughing's smallest
 * (before: every size in turn, each an operation in every corner), and the walls are still
 * finished. */
static void test_finish_sequence(void)
{
    mesh_t part = {0}, unit = {0};
    plan_t p;
    const double d_mm[5] = {8, 6, 5, 4, 3};
    pocket_plan(&part, &unit, &p, d_mm, 5);
    double sc = p.norm.scale;
    CHECK(rough_into(&p, &unit, 96) == 0, "%s", cnc_last_error());
    int n_rough = p.n_ops;
    double rmin = INFINITY;
    for (int i = 0; i < n_rough; i++)
        rmin = fmin(rmin, p.ops[i].radius);
    static double probes[3 * 4000], inner[3 * 4000];
    int np = wall_probes(probes, inner);
    finish_opts_t fo;
    finish_opts_default(&fo, &p, 96);
    finish_report_t fr;
    CHECK(finish_plan(&unit, &p, &fo, &fr) == 0, "%s", cnc_last_error());
    int after = count_material(&p, probes, np), between = 0, smallest = 0;
    double first = n_rough < p.n_ops ? p.ops[n_rough].radius : 0, len_small = 0;
    for (int i = n_rough; i < p.n_ops; i++) {
        between += p.ops[i].radius < first - 1e-12 && p.ops[i].radius > rmin + 1e-12;
        if (fabs(p.ops[i].radius - rmin) < 1e-12) {
            smallest++;
            for (int k = 0; k + 1 < p.ops[i].n_path; k++)
                len_small += hypot(p.ops[i].path[2 * k + 2] - p.ops[i].path[2 * k],
                                   p.ops[i].path[2 * k + 3] - p.ops[i].path[2 * k + 1]) / sc;
        }
    }
    /* and its runs split at air (FINISH_GAP_MM, 20 mm): no point of its paths 12 mm or more
     * from a corner of the pocket (the part frame's centre is the block's, 30 20 10; the
     * pocket's corners at +-15, +-10). A run from corner to corner along the 30 mm wall passes
     * 15 mm from both (measured without the split: 15.1); along the 20 mm wall, whose air is
     * shorter than the limit and is not split, 10 mm */
    double far = 0;
    for (int i = n_rough; i < p.n_ops; i++) {
        const machine_op_t *op = &p.ops[i];
        if (!(fabs(op->radius - rmin) < 1e-12) || op->theta[0] != 0 || op->theta[1] != 0)
            continue;
        for (int k = 0; k + 1 < op->n_path; k++)
            for (int q = 0; q <= 40; q++) { /* along each segment */
                const double *a = op->path + 2 * k, *b = a + 2, u = q / 40.0;
                const double x = a[0] + u * (b[0] - a[0]), y = a[1] + u * (b[1] - a[1]);
                double dmin = INFINITY;
                for (int c = 0; c < 4; c++) {
                    const double cx = (c & 1 ? 15 : -15) * sc, cy = (c & 2 ? 10 : -10) * sc;
                    dmin = fmin(dmin, hypot(x - cx, y - cy));
                }
                far = fmax(far, dmin / sc);
            }
    }
    printf("finishing order: the roughing's smallest mill's paths %.1f mm, at most %.1f mm from "
           "a pocket corner\n", len_small, far);
    CHECK(far < 12, "the roughing's smallest mill feeds %.1f mm from every corner of the pocket",
          far);
    printf("finishing order: %d roughing ops (smallest D%.1f), %d finishing ops: D%.1f first, "
           "%d of the roughing's smallest, %d of the sizes between; wall probes in material %d "
           "of %d\n", n_rough, 2 * rmin / sc, p.n_ops - n_rough, 2 * first / sc, smallest,
           between, after, np);
    CHECK(first > 0 && fabs(first - p.mill_radii[0]) < 1e-12, "the first finishing mill D%.1f",
          2 * first / sc);
    CHECK(smallest > 0 && between == 0,
          "%d finishing ops of the roughing's smallest D%.1f, %d of the sizes between", smallest,
          2 * rmin / sc, between);
    CHECK(after == 0, "after finishing %d of %d wall probes 0.05 mm out are in material", after,
          np);
    /* every finishing operation records an engagement, at most the diameter (plan.c refuses
     * more) */
    for (int i = n_rough; i < p.n_ops; i++)
        CHECK(p.ops[i].ae_max > 0 && p.ops[i].ae_max <= 2 * p.ops[i].radius + 1e-12,
              "finishing op %d: ae_max %g for radius %g", i, p.ops[i].ae_max, p.ops[i].radius);
    plan_free(&p);
    mesh_free(&part);
    mesh_free(&unit);
}

/* Inside corners (finish.c, rdeep): with 8 and 6 mm mills on the pocket block the roughing's
 * 6 mm disk turns each pocket corner at its margin from both walls, which leaves the corner
 * material more than the band from either wall (0.29 r + margin > band for r above about 2 mm
 * here). Only the cutter's edge meets it, and the finishing takes it: the corners end rounded
 * to the 6 mm mill's radius, 1.24 mm of material along the diagonal, not the 8 mm mill's 1.66
 * or the roughing's 2.2. Probes 1.5 mm along the four diagonals at three heights are cut; with
 * the band alone (rdeep = r + slack) all 12 are left. */
static void test_finish_corners(void)
{
    mesh_t part = {0}, unit = {0};
    plan_t p;
    const double d_mm[2] = {8, 6};
    pocket_plan(&part, &unit, &p, d_mm, 2);
    CHECK(rough_into(&p, &unit, 96) == 0, "%s", cnc_last_error());
    int n_rough = p.n_ops;
    double cp[3 * 12];
    int nc = 0;
    for (int c = 0; c < 4; c++)
        for (int h = 0; h < 3; h++) {
            const double sx = c & 1 ? -1 : 1, sy = c & 2 ? -1 : 1, t = 1.5 * 0.70710678118654752;
            cp[3 * nc] = (c & 1 ? 45 : 15) + sx * t;
            cp[3 * nc + 1] = (c & 2 ? 30 : 10) + sy * t;
            cp[3 * nc + 2] = 11 + 4 * h;
            nc++;
        }
    int before = count_material(&p, cp, nc);
    finish_opts_t fo;
    finish_opts_default(&fo, &p, 96);
    finish_report_t fr;
    CHECK(finish_plan(&unit, &p, &fo, &fr) == 0, "%s", cnc_last_error());
    int after = count_material(&p, cp, nc);
    printf("inside corners: %d roughing ops, %d finishing ops; probes 1.5 mm into the corners in "
           "material %d -> %d of %d\n", n_rough, p.n_ops - n_rough, before, after, nc);
    CHECK(before == nc, "the roughing left %d of %d corner probes (all expected)", before, nc);
    CHECK(after == 0, "%d of %d probes 1.5 mm into the pocket's corners left", after, nc);
    /* the corner runs record the depth the rule allows beyond the band (the post's light cuts
     * trust ae_max), and no run more than the band, what the rule allows and a cell */
    const double side = 2 * fmax(p.stock_half[0], fmax(p.stock_half[1], p.stock_half[2]));
    int above_band = 0;
    for (int i = n_rough; i < p.n_ops; i++) {
        const double r = p.ops[i].radius, cap = fo.band + fmin(fo.band, 0.5 * r) +
                                                0.71 * 1.01 * side / fo.cells;
        above_band += p.ops[i].ae_max > fo.band * (1 + 1e-9);
        CHECK(p.ops[i].ae_max > 0 && p.ops[i].ae_max <= fmin(cap, 2 * r) + 1e-12,
              "finishing op %d: ae_max %g for radius %g (at most %g)", i, p.ops[i].ae_max, r,
              fmin(cap, 2 * r));
    }
    CHECK(above_band > 0, "no corner run records more engagement than the band %g", fo.band);
    plan_free(&p);
    mesh_free(&part);
    mesh_free(&unit);
}

int main(void)
{
    test_rough_helpers();
    test_pocket_block(0);
    test_pocket_block(1);
    test_generated();
    test_wall_past_levels();
    test_finish_sequence();
    test_finish_corners();
    return test_report("test_finish");
}
