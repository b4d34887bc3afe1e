/* test_machine.c — the machining model against closed forms:
 * box minus one drilled hole, box minus a straight slot, a slot cut after a 90° rotation,
 * the rotation convention and its round trip, the continuous sweep, and the banded fast carver
 * against the naive exact evaluator. */
#include "machine/machine.h"
#include "plan/plan.h"
#include "util/cnc_util.h"
#include "testlib.h"

#include <stdlib.h>
#include <string.h>

static const double HALF[3] = {0.3, 0.2, 0.1};

/* Material volume of the plan's stock after its ops, by counting cell centres on a fine grid. */
static double carved_volume(const plan_t *p, int n)
{
    grid_t g;
    double lo[3], hi[3];
    for (int a = 0; a < 3; a++) {
        lo[a] = -p->stock_half[a];
        hi[a] = p->stock_half[a];
    }
    int nn[3];
    for (int a = 0; a < 3; a++)
        nn[a] = (int)(n * p->stock_half[a] / HALF[0]) + 1;
    grid_init(&g, lo, hi, nn);
    size_t cnt = grid_count(&g), in = 0;
    uint8_t *occ = malloc(cnt);
    CHECK(plan_occupancy(p, &g, occ) == 0, "occupancy");
    for (size_t i = 0; i < cnt; i++)
        in += occ[i];
    free(occ);
    return (double)in * 8 * p->stock_half[0] * p->stock_half[1] * p->stock_half[2] / (double)cnt;
}

static void make_plan(plan_t *p)
{
    memset(p, 0, sizeof *p);
    p->norm.scale = 1;
    for (int a = 0; a < 3; a++) {
        p->stock_half[a] = HALF[a];
        p->norm.half[a] = HALF[a];
    }
    plan_default_tools(p);
}

static void test_rotation_convention(void)
{
    double R[9], q[3];
    /* counter-clockwise about X takes +Y to +Z */
    machine_rotation(M_PI / 2, 0, R);
    double ey[3] = {0, 1, 0}, ez[3] = {0, 0, 1};
    for (int r = 0; r < 3; r++)
        q[r] = R[3 * r] * ey[0] + R[3 * r + 1] * ey[1] + R[3 * r + 2] * ey[2];
    CHECK_NEAR(q[2], 1, 1e-12, "Rx(90) e_y . e_z");
    /* counter-clockwise about Y takes +Z to +X */
    machine_rotation(0, M_PI / 2, R);
    for (int r = 0; r < 3; r++)
        q[r] = R[3 * r] * ez[0] + R[3 * r + 1] * ez[1] + R[3 * r + 2] * ez[2];
    CHECK_NEAR(q[0], 1, 1e-12, "Ry(90) e_z . e_x");
    /* order: X first, then Y: Ry(90) Rx(90) e_y = Ry(90) e_z = e_x */
    machine_rotation(M_PI / 2, M_PI / 2, R);
    for (int r = 0; r < 3; r++)
        q[r] = R[3 * r] * ey[0] + R[3 * r + 1] * ey[1] + R[3 * r + 2] * ey[2];
    CHECK_NEAR(q[0], 1, 1e-12, "Ry(90) Rx(90) e_y . e_x");
    /* orthonormal, det +1, and the inverse (transpose) round trip for random angles */
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 7);
    for (int t = 0; t < 100; t++) {
        machine_rotation(cnc_rng_range(&rng, -M_PI, M_PI), cnc_rng_range(&rng, -M_PI, M_PI), R);
        double det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) +
                     R[2] * (R[3] * R[7] - R[4] * R[6]);
        CHECK_NEAR(det, 1, 1e-12, "det R");
        double p[3] = {cnc_rng_uniform(&rng), cnc_rng_uniform(&rng), cnc_rng_uniform(&rng)}, back[3];
        for (int r = 0; r < 3; r++)
            q[r] = R[3 * r] * p[0] + R[3 * r + 1] * p[1] + R[3 * r + 2] * p[2];
        for (int c = 0; c < 3; c++)
            back[c] = R[c] * q[0] + R[3 + c] * q[1] + R[6 + c] * q[2];
        for (int c = 0; c < 3; c++)
            CHECK_NEAR(back[c], p[c], 1e-12, "R^T R p = p");
    }
}

static void test_drilled_hole(void)
{
    plan_t p;
    make_plan(&p);
    double r = 0.04, cz = -0.02, pt[2] = {0.1, -0.05};
    plan_add_op(&p, MACHINE_OP_DRILL, 0, 0, r, cz, pt, 1);
    double v = carved_volume(&p, 400);
    double box = 8 * HALF[0] * HALF[1] * HALF[2];
    double expect = box - M_PI * r * r * (HALF[2] - cz); /* blind hole from the top to depth cz */
    CHECK_NEAR(v, expect, 0.003 * box, "box minus a blind drilled hole");
    /* the 118° point below the full-diameter depth: tip = r / tan 59° on the axis, falling
     * linearly to 0 at the radius */
    const double tip = r / tan(59 * M_PI / 180);
    const double c0[2] = {pt[0], pt[1]};
    struct { double d, z; int cut; } probe[] = {
        {0, cz - 0.5 * tip, 1},        {0, cz - 1.05 * tip, 0},
        {0.5 * r, cz - 0.45 * tip, 1}, {0.5 * r, cz - 0.55 * tip, 0},
        {0.95 * r, cz - 0.1 * tip, 0}, {0.95 * r, cz + 0.01 * tip, 1},
    };
    for (size_t k = 0; k < sizeof probe / sizeof probe[0]; k++) {
        double q[3] = {c0[0] + probe[k].d, c0[1], probe[k].z};
        const double s = machine_eval_point(p.stock_half, p.ops, 1, q);
        CHECK((s > 0) == probe[k].cut, "drill point: d %.3f r, %.2f tip below: %s (S %g)",
              probe[k].d / r, (cz - probe[k].z) / tip, probe[k].cut ? "must be cut" : "must stay",
              s);
    }
    plan_free(&p);
}

static void test_straight_slot(void)
{
    plan_t p;
    make_plan(&p);
    double r = 0.05, cz = 0.0, path[4] = {-0.15, 0.0, 0.12, 0.04};
    plan_add_op(&p, MACHINE_OP_MILL, 0, 0, r, cz, path, 2);
    double L = sqrt(0.27 * 0.27 + 0.04 * 0.04);
    double box = 8 * HALF[0] * HALF[1] * HALF[2];
    double expect = box - (2 * r * L + M_PI * r * r) * (HALF[2] - cz); /* stadium × depth */
    CHECK_NEAR(carved_volume(&p, 400), expect, 0.003 * box, "box minus a straight slot");
    plan_free(&p);
}

static void test_rotated_slot(void)
{
    /* θx = 90°: the tool comes in from the part's +Y face (tool axis Rᵀ e_z = e_y), so the cut
     * depth is measured along y and the slot lies in the machine xy plane = part (x, -z). */
    plan_t p;
    make_plan(&p);
    double r = 0.025, cz = 0.1, path[4] = {-0.2, 0.0, 0.2, 0.0};
    plan_add_op(&p, MACHINE_OP_MILL, M_PI / 2, 0, r, cz, path, 2);
    double box = 8 * HALF[0] * HALF[1] * HALF[2];
    double expect = box - (2 * r * 0.4 + M_PI * r * r) * (HALF[1] - cz);
    CHECK_NEAR(carved_volume(&p, 400), expect, 0.003 * box, "slot after a 90 degree rotation");
    /* the cut is on the +Y side: a point just inside the +Y face on the path is air, the same
     * point mirrored to −Y is material */
    double air[3] = {0, 0.19, 0}, mat[3] = {0, -0.19, 0};
    CHECK(machine_eval_point(p.stock_half, p.ops, 1, air) > 0, "+Y side cut");
    CHECK(machine_eval_point(p.stock_half, p.ops, 1, mat) < 0, "-Y side untouched");
    plan_free(&p);
}

static void test_continuous_sweep(void)
{
    /* two path points 10 r apart: the midpoint is cut by the sweep (a union of cylinders at the
     * points, as in the reference code, would leave it) */
    plan_t p;
    make_plan(&p);
    double r = 0.025, path[4] = {-0.125, 0, 0.125, 0};
    plan_add_op(&p, MACHINE_OP_MILL, 0, 0, r, 0.05, path, 2);
    double mid[3] = {0, 0.02, 0.08}, side[3] = {0, 0.03, 0.08}, below[3] = {0, 0, 0.04};
    CHECK(machine_eval_point(p.stock_half, p.ops, 1, mid) > 0, "midpoint of the segment is cut");
    CHECK(machine_eval_point(p.stock_half, p.ops, 1, side) < 0, "beyond the radius is material");
    CHECK(machine_eval_point(p.stock_half, p.ops, 1, below) < 0, "below the tool tip is material");
    machine_hit_t hit;
    double o = machine_op_eval(&p.ops[0], mid, &hit);
    CHECK_NEAR(o, fmax(0.02 * 0.02 - r * r, 0.05 - 0.08), 1e-15, "eq. 4 value");
    CHECK(hit.term == 0 && hit.seg == 0 && fabs(hit.u - 0.5) < 1e-12, "hit info %d %d %g", hit.term,
          hit.seg, hit.u);
    plan_free(&p);
}

static void test_banded_vs_naive(void)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 3);
    plan_t p;
    make_plan(&p);
    for (int o = 0; o < 6; o++) {
        double path[40];
        int n = o == 5 ? 1 : 20;
        for (int k = 0; k < 2 * n; k++)
            path[k] = cnc_rng_range(&rng, -0.3, 0.3);
        double r = o == 5 ? p.drill_radii[1] : p.mill_radii[o % 4];
        plan_add_op(&p, o == 5 ? MACHINE_OP_DRILL : MACHINE_OP_MILL, cnc_rng_range(&rng, -1, 1),
                    cnc_rng_range(&rng, -1, 1), r, cnc_rng_range(&rng, -0.1, 0.1), path, n);
    }
    grid_t g;
    double lo[3] = {-0.32, -0.22, -0.12}, hi[3] = {0.32, 0.22, 0.12};
    grid_init_cube(&g, lo, hi, 40);
    size_t cnt = grid_count(&g);
    float *exact = malloc(cnt * sizeof *exact), *band = malloc(cnt * sizeof *band);
    double tau = 0.01;
    CHECK(machine_carve_grid(p.stock_half, p.ops, p.n_ops, &g, INFINITY, exact) == 0, "exact");
    CHECK(machine_carve_grid(p.stock_half, p.ops, p.n_ops, &g, tau, band) == 0, "banded");
    int bad = 0, cut = 0;
    for (size_t i = 0; i < cnt; i++) {
        double e = exact[i], c = e < -tau ? -tau : (e > tau ? tau : e);
        if (fabs(c - band[i]) > 1e-6)
            bad++;
        cut += exact[i] > 0;
    }
    CHECK(bad == 0, "%d of %zu banded values differ from clamp(exact)", bad, cnt);
    CHECK(cut > 0, "the ops cut something");
    free(exact);
    free(band);
    plan_free(&p);
}

/* Operations along the six axis directions take the column carver (the lateral term once per
 * grid column): against the exact naive field, and against the per-cell banded carver it
 * replaces, reached by tilting the same operations by 1e-9 rad (beyond the 1e-12 a direction
 * may be off an axis to count as one). */
static void test_column_carver(void)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 5);
    plan_t p, q;
    make_plan(&p);
    make_plan(&q);
    const double th[7][2] = {{0, 0}, {M_PI, 0}, {M_PI / 2, 0}, {-M_PI / 2, 0}, {0, M_PI / 2},
                             {0, -M_PI / 2}, {0, 0}};
    for (int o = 0; o < 7; o++) {
        double path[40];
        int n = o == 6 ? 1 : 20;
        for (int k = 0; k < 2 * n; k++)
            path[k] = cnc_rng_range(&rng, -0.3, 0.3);
        double r = o == 6 ? p.drill_radii[1] : p.mill_radii[o % 4];
        double d = cnc_rng_range(&rng, -0.1, 0.1);
        int kind = o == 6 ? MACHINE_OP_DRILL : MACHINE_OP_MILL;
        plan_add_op(&p, kind, th[o][0], th[o][1], r, d, path, n);
        plan_add_op(&q, kind, th[o][0] + 1e-9, th[o][1] - 1e-9, r, d, path, n);
    }
    grid_t g;
    double lo[3] = {-0.32, -0.22, -0.12}, hi[3] = {0.32, 0.22, 0.12};
    grid_init_cube(&g, lo, hi, 48);
    size_t cnt = grid_count(&g);
    float *exact = malloc(cnt * sizeof *exact), *col = malloc(cnt * sizeof *col);
    float *cell = malloc(cnt * sizeof *cell);
    double tau = 0.01;
    CHECK(machine_carve_grid(p.stock_half, p.ops, p.n_ops, &g, INFINITY, exact) == 0, "exact");
    CHECK(machine_carve_grid(p.stock_half, p.ops, p.n_ops, &g, tau, col) == 0, "columns");
    CHECK(machine_carve_grid(q.stock_half, q.ops, q.n_ops, &g, tau, cell) == 0, "per cell");
    int bad = 0, bad2 = 0, cut = 0;
    for (size_t i = 0; i < cnt; i++) {
        double e = exact[i], c = e < -tau ? -tau : (e > tau ? tau : e);
        bad += fabs(c - col[i]) > 1e-6;
        bad2 += fabs(cell[i] - col[i]) > 1e-6; /* 1e-9 rad moves a point by < 1e-9 */
        cut += exact[i] > 0;
    }
    CHECK(bad == 0, "%d of %zu column-carved values differ from clamp(exact)", bad, cnt);
    CHECK(bad2 == 0, "%d of %zu column-carved values differ from the per-cell carver", bad2, cnt);
    CHECK(cut > (int)(cnt / 50), "the ops cut something (%d cells)", cut);
    free(exact);
    free(col);
    free(cell);
    plan_free(&p);
    plan_free(&q);
}

int main(void)
{
    test_rotation_convention();
    test_drilled_hole();
    test_straight_slot();
    test_rotated_slot();
    test_continuous_sweep();
    test_banded_vs_naive();
    test_column_carver();
    return test_report("test_machine");
}
