/* test_plan.c — plan files and the whole ground-floor chain:
 *  - write → read round trip keeps every value; a plan given in mm reads as its normalised twin;
 *  - the optional per-operation library tool number: round trip, absent in old plans, bad values;
 *  - the carved surface (plan_carve_mesh) is closed and its volume matches the exact occupancy;
 *  - `eval`'s IoU between two carved meshes agrees with an independent occupancy computation
 *    straight from the machining model at the same 256³ cell centres. */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "metrics/metrics.h"
#include "plan/plan.h"
#include "testlib.h"

#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static void make_plan(plan_t *p)
{
    memset(p, 0, sizeof *p);
    p->norm.center[0] = 10;
    p->norm.center[1] = -5;
    p->norm.center[2] = 20;
    p->norm.scale = 0.01;
    double size[3] = {60, 40, 20};
    for (int a = 0; a < 3; a++)
        p->stock_half[a] = p->norm.half[a] = 0.5 * size[a] * p->norm.scale;
    p->mm_per_unit = 1;
    plan_default_tools(p);
    double path[6] = {-0.2, 0, 0.0, 0.08, 0.2, 0.05}, pt[2] = {0.1, -0.02};
    plan_add_op(p, MACHINE_OP_MILL, 0, 0, 0.05, 0.05, path, 3);
    plan_add_op(p, MACHINE_OP_DRILL, M_PI / 2, 0, 0.02, 0.1, pt, 1);
    plan_add_op(p, MACHINE_OP_MILL, 0.3, -0.4, 0.025, 0.08, path, 2);
}

static void test_round_trip(void)
{
    plan_t a, b;
    make_plan(&a);
    char path[] = "/tmp/cncnet-test-plan-XXXXXX";
    int fd = mkstemp(path);
    close(fd);
    CHECK(plan_write(path, &a) == 0, "write: %s", cnc_last_error());
    CHECK(plan_read(path, &b) == 0, "read: %s", cnc_last_error());
    CHECK(b.n_ops == a.n_ops, "op count");
    for (int a3 = 0; a3 < 3; a3++) {
        CHECK_NEAR(b.norm.center[a3], a.norm.center[a3], 1e-12, "center");
        CHECK_NEAR(b.stock_half[a3], a.stock_half[a3], 1e-12, "stock");
    }
    for (int i = 0; i < a.n_ops && i < b.n_ops; i++) {
        CHECK(a.ops[i].type == b.ops[i].type && a.ops[i].n_path == b.ops[i].n_path, "op %d shape", i);
        CHECK_NEAR(b.ops[i].radius, a.ops[i].radius, 1e-15, "radius");
        CHECK_NEAR(b.ops[i].depth, a.ops[i].depth, 1e-15, "depth");
        for (int k = 0; k < 9; k++)
            CHECK_NEAR(b.ops[i].R[k], a.ops[i].R[k], 1e-15, "matrix");
        for (int k = 0; k < 2 * a.ops[i].n_path; k++)
            CHECK_NEAR(b.ops[i].path[k], a.ops[i].path[k], 1e-15, "path");
    }
    plan_free(&b);
    /* the hand-written fixture gives its drill in mm: it must equal the normalised values */
    CHECK(plan_read("tests/data/plans/good.json", &b) == 0, "good.json: %s", cnc_last_error());
    CHECK(b.n_ops == 2, "good.json ops");
    if (b.n_ops == 2) {
        CHECK_NEAR(b.ops[1].radius, 0.02, 1e-12, "radius_mm 2 at 0.01/mm");
        CHECK_NEAR(b.ops[1].depth, 0.1, 1e-12, "depth_mm 10");
    }
    plan_free(&b);
    unlink(path);
    plan_free(&a);
}

/* operations[i].tool: the library tool number the planner chose, optional. */
static void test_tool_field(void)
{
    plan_t a, b;
    make_plan(&a);
    a.ops[0].tool = 12;
    a.ops[1].tool = 99999;
    char path[] = "/tmp/cncnet-test-plan-XXXXXX";
    int fd = mkstemp(path);
    close(fd);
    CHECK(plan_write(path, &a) == 0, "write: %s", cnc_last_error());
    CHECK(plan_read(path, &b) == 0, "read: %s", cnc_last_error());
    CHECK(b.n_ops == 3 && b.ops[0].tool == 12 && b.ops[1].tool == 99999 && b.ops[2].tool == 0,
          "tool numbers round trip: %d %d %d", b.n_ops > 0 ? b.ops[0].tool : -1,
          b.n_ops > 1 ? b.ops[1].tool : -1, b.n_ops > 2 ? b.ops[2].tool : -1);
    plan_free(&b);
    /* an operation without a number writes no "tool" field (old readers, old goldens) */
    char *text = NULL;
    size_t len = 0;
    CHECK(cnc_file_read(path, 1 << 24, &text, &len) == 0, "read text");
    int n_fields = 0;
    for (const char *c = text; c && (c = strstr(c, "\"tool\"")); c++)
        n_fields++;
    CHECK(n_fields == 2, "%d \"tool\" fields for 2 numbered operations", n_fields);
    /* an old plan without the field loads unchanged, every tool 0 */
    CHECK(plan_read("tests/data/plans/good.json", &b) == 0, "good.json: %s", cnc_last_error());
    for (int i = 0; i < b.n_ops; i++)
        CHECK(b.ops[i].tool == 0, "good.json op %d tool %d", i, b.ops[i].tool);
    plan_free(&b);
    /* bad values: one line naming operations[0].tool */
    static const struct {
        const char *val, *expect;
    } bad[] = {
        {"0", "operations[0].tool: 0 is not a tool number"},
        {"-3", "operations[0].tool: -3 is not a tool number"},
        {"2.5", "operations[0].tool: 2.5 is not a tool number"},
        {"100000", "operations[0].tool: 100000 is not a tool number"},
        {"1e999", "operations[0].tool: is not a finite number"},
        {"\"T12\"", "operations[0].tool: must be a number"},
        {"null", "operations[0].tool: must be a number"},
    };
    const char *key = "\"tool\":\t12";
    char *at = text ? strstr(text, key) : NULL;
    CHECK(at != NULL, "the written plan has %s", key);
    for (size_t k = 0; at && k < sizeof bad / sizeof bad[0]; k++) {
        char *mod = malloc(len + 64);
        size_t pre = (size_t)(at - text);
        memcpy(mod, text, pre);
        int w = sprintf(mod + pre, "\"tool\": %s", bad[k].val);
        strcpy(mod + pre + w, at + strlen(key));
        FILE *f = fopen(path, "w");
        fputs(mod, f);
        fclose(f);
        free(mod);
        int rc = plan_read(path, &b);
        CHECK(rc == CNC_EFORMAT && strstr(cnc_last_error(), bad[k].expect) &&
                  strstr(cnc_last_error(), path) && !strchr(cnc_last_error(), '\n'),
              "tool %s: rc %d, '%s'", bad[k].val, rc, cnc_last_error());
    }
    free(text);
    /* in memory: plan_write refuses what plan_read would */
    a.ops[2].tool = -1;
    CHECK(plan_write(path, &a) == CNC_EFORMAT && strstr(cnc_last_error(), "operations[2].tool"),
          "write tool -1: %s", cnc_last_error());
    a.ops[2].tool = 100000;
    CHECK(plan_validate(&a) == CNC_EFORMAT && strstr(cnc_last_error(), "operations[2].tool"),
          "validate tool 100000: %s", cnc_last_error());
    unlink(path);
    plan_free(&a);
}

/* Volume of a closed mesh by the divergence theorem. */
static double mesh_volume(const mesh_t *m)
{
    double v = 0;
    for (int k = 0; k < m->nt; k++) {
        const double *p = m->v + 3 * m->t[3 * k], *q = m->v + 3 * m->t[3 * k + 1],
                     *r = m->v + 3 * m->t[3 * k + 2];
        v += (p[0] * (q[1] * r[2] - q[2] * r[1]) - p[1] * (q[0] * r[2] - q[2] * r[0]) +
              p[2] * (q[0] * r[1] - q[1] * r[0])) / 6;
    }
    return v;
}

static void test_carve_and_eval(void)
{
    plan_t a, b;
    make_plan(&a);
    make_plan(&b);
    double pocket[4] = {-0.15, -0.1, 0.15, -0.1};
    plan_add_op(&b, MACHINE_OP_MILL, 0, 0, 0.075, 0.02, pocket, 2);
    mesh_t ma = {0}, mb = {0};
    CHECK(plan_carve_mesh(&a, 128, &ma) == 0, "carve a");
    CHECK(plan_carve_mesh(&b, 128, &mb) == 0, "carve b");
    mesh_stats_t st;
    mesh_compute_stats(&mb, &st);
    CHECK(st.n_boundary_edges == 0 && st.n_nonmanifold_edges == 0, "carved mesh is closed");
    /* the exact occupancy on a fine grid gives the volume of the machined part (mm³) */
    grid_t g;
    double lo[3], hi[3];
    for (int i = 0; i < 3; i++) {
        lo[i] = -b.stock_half[i];
        hi[i] = b.stock_half[i];
    }
    int n[3] = {300, 200, 100};
    grid_init(&g, lo, hi, n);
    size_t cnt = grid_count(&g), in = 0;
    uint8_t *occ = malloc(cnt);
    plan_occupancy(&b, &g, occ);
    for (size_t i = 0; i < cnt; i++)
        in += occ[i];
    double vol_exact = (double)in / (double)cnt * 60 * 40 * 20;
    CHECK_NEAR(mesh_volume(&mb), vol_exact, 0.003 * 48000, "surface volume vs exact occupancy");
    free(occ);

    /* IoU through eval (voxelised meshes) vs IoU straight from the model at the same cells:
     * eval normalises by the target's (a's carved mesh's) bounding box */
    metrics_opts_t mo;
    metrics_opts_default(&mo);
    metrics_t m;
    CHECK(metrics_eval(&ma, &mb, &mo, &m) == 0, "eval: %s", cnc_last_error());
    double tlo[3], thi[3];
    mesh_bbox(&ma, tlo, thi);
    double diag = sqrt((thi[0] - tlo[0]) * (thi[0] - tlo[0]) + (thi[1] - tlo[1]) * (thi[1] - tlo[1]) +
                       (thi[2] - tlo[2]) * (thi[2] - tlo[2]));
    for (int i = 0; i < 3; i++) { /* eval cell box [-0.5, 0.5]³ mapped into the plan frame */
        double c = 0.5 * (tlo[i] + thi[i]);
        lo[i] = ((-0.5 * diag + c) - a.norm.center[i]) * a.norm.scale;
        hi[i] = ((0.5 * diag + c) - a.norm.center[i]) * a.norm.scale;
    }
    grid_init_cube(&g, lo, hi, 256);
    cnt = grid_count(&g);
    uint8_t *oa = malloc(cnt), *ob = malloc(cnt);
    plan_occupancy(&a, &g, oa);
    plan_occupancy(&b, &g, ob);
    double iou, f1;
    metrics_iou_f1(oa, ob, cnt, &iou, &f1);
    CHECK(iou < 0.99 && iou > 0.5, "the pocket changes the part (iou %g)", iou);
    CHECK_NEAR(m.iou, iou, 0.003, "eval IoU vs model occupancy IoU");
    CHECK_NEAR(m.f1, f1, 0.002, "eval F1 vs model occupancy F1");
    free(oa);
    free(ob);
    /* a carved part against itself */
    CHECK(metrics_eval(&mb, &mb, &mo, &m) == 0, "self eval");
    CHECK(m.iou == 1 && m.cd == 0, "self: iou %g cd %g", m.iou, m.cd);
    mesh_free(&ma);
    mesh_free(&mb);
    plan_free(&a);
    plan_free(&b);
}

int main(void)
{
    test_round_trip();
    test_tool_field();
    test_carve_and_eval();
    return test_report("test_plan");
}
