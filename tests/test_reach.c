/* test_reach.c — planning respects the machine: on a deep narrow pocket
 * (narrower than any holder, deeper than the short tools' stick-out) the warm start never puts
 * a short tool's holder below the stock top inside it, uses a long-reach tool there or leaves
 * the material and reports it, and never goes below the vise's floor; a pocket deeper than
 * every tool's reach is cut as deep as the tools reach (reach levels); the inference's exact
 * gouge check refuses a cut into a wall that the training grid cannot see; the planner's cost
 * does not grow with the tool radius in cells. */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "workcell/workcell.h"
#include "mesh/mesh.h"
#include "train/model.h"
#include "voxel/norm.h"
#include "plan/rough.h"
#include "testlib.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Append quad a b c d (planar, any order around it) facing n. */
static void quad(mesh_t *m, const double q[4][3], const double n[3])
{
    int b = m->nv;
    m->v = realloc(m->v, (size_t)(m->nv + 4) * 3 * sizeof *m->v);
    m->t = realloc(m->t, (size_t)(m->nt + 2) * 3 * sizeof *m->t);
    for (int i = 0; i < 4; i++)
        memcpy(m->v + 3 * (size_t)(b + i), q[i], 3 * sizeof(double));
    m->nv += 4;
    double e1[3], e2[3], c[3];
    for (int a = 0; a < 3; a++) {
        e1[a] = q[1][a] - q[0][a];
        e2[a] = q[2][a] - q[0][a];
    }
    c[0] = e1[1] * e2[2] - e1[2] * e2[1];
    c[1] = e1[2] * e2[0] - e1[0] * e2[2];
    c[2] = e1[0] * e2[1] - e1[1] * e2[0];
    int flip = c[0] * n[0] + c[1] * n[1] + c[2] * n[2] < 0;
    int t[6] = {0, 1, 2, 0, 2, 3};
    for (int k = 0; k < 6; k++)
        m->t[3 * (size_t)m->nt + k] = b + t[flip ? (k % 3 == 1 ? k + 1 : k % 3 == 2 ? k - 1 : k) : k];
    m->nt += 2;
}

/* An axis box face: axis a at value v, spanning [lo, hi] on the other two, facing s·e_a. */
static void face(mesh_t *m, int a, double v, const double lo[2], const double hi[2], int s)
{
    int u = (a + 1) % 3, w = (a + 2) % 3;
    double q[4][3], n[3] = {0, 0, 0};
    double uu[4] = {lo[0], hi[0], hi[0], lo[0]}, ww[4] = {lo[1], lo[1], hi[1], hi[1]};
    for (int i = 0; i < 4; i++) {
        q[i][a] = v;
        q[i][u] = uu[i];
        q[i][w] = ww[i];
    }
    n[a] = s;
    quad(m, q, n);
}

/* A W x W x H mm block with a square pocket [p0, p1]^2 in its top, its floor at z = fl (mm). */
static void pocket_block(mesh_t *m, double W, double H, double p0, double p1, double fl)
{
    memset(m, 0, sizeof *m);
    /* faces (a, value, u-range, w-range, sign); u = a+1, w = a+2 (mod 3) */
    double full[2][2] = {{0, 0}, {W, H}};
    face(m, 0, 0, (double[]){0, 0}, (double[]){W, H}, -1); /* x = 0: u = y, w = z */
    face(m, 0, W, (double[]){0, 0}, (double[]){W, H}, 1);
    face(m, 1, 0, (double[]){0, 0}, (double[]){H, W}, -1); /* y: u = z, w = x */
    face(m, 1, W, (double[]){0, 0}, (double[]){H, W}, 1);
    face(m, 2, 0, (double[]){0, 0}, (double[]){W, W}, -1); /* z: u = x, w = y */
    (void)full;
    /* the top ring */
    face(m, 2, H, (double[]){0, 0}, (double[]){W, p0}, 1);
    face(m, 2, H, (double[]){0, p1}, (double[]){W, W}, 1);
    face(m, 2, H, (double[]){0, p0}, (double[]){p0, p1}, 1);
    face(m, 2, H, (double[]){p1, p0}, (double[]){W, p1}, 1);
    /* the pocket: walls facing in, the floor up */
    face(m, 0, p0, (double[]){p0, fl}, (double[]){p1, H}, 1);
    face(m, 0, p1, (double[]){p0, fl}, (double[]){p1, H}, -1);
    face(m, 1, p0, (double[]){fl, p0}, (double[]){H, p1}, 1);
    face(m, 1, p1, (double[]){fl, p0}, (double[]){H, p1}, -1);
    face(m, 2, fl, (double[]){p0, p0}, (double[]){p1, p1}, 1);
}

/* A 40 x 40 x 60 mm block with an 8 x 8 mm pocket 50 mm deep in its top (mm). */
static void pocket_part(mesh_t *m)
{
    pocket_block(m, 40, 60, 16, 24, 10);
}

/* The planner's assembly ends with the machine's spindle nose above the gauge line, as the
 * simulator models it: a short tool in a deep pocket is refused by the planner, not crashed. */
static void check_spindle_nose(const tool_lib_t *lib, const machfile_t *mach, double sc)
{
    const tool_t *t = &lib->t[0];
    rough_tool_t bare, full;
    rough_tool_from(t, NULL, sc, &bare);
    rough_tool_from(t, mach, sc, &full);
    CHECK(full.n_seg == bare.n_seg + 1, "the nose adds one segment (%d -> %d)", bare.n_seg,
          full.n_seg);
    const int k = full.n_seg - 1;
    CHECK_NEAR(full.seg_z0[k], (t->length - ROUGH_ASSEMBLY_CLEAR_MM) * sc, 1e-12, "nose bottom");
    CHECK_NEAR(full.seg_z1[k], (t->length + mach->spindle_nose_len) * sc, 1e-12, "nose top");
    CHECK_NEAR(full.seg_r[k], (0.5 * mach->spindle_nose_d + ROUGH_ASSEMBLY_CLEAR_MM) * sc, 1e-12,
               "nose radius");
}

/* Reach levels: a 16 x 16 mm pocket 110 mm deep in a 40 x 40 x 120 mm block, deeper than every
 * mill's stick-out and narrower than every holder. Its floor is the top direction's only level
 * below the top, and no assembly reaches it: before the reach levels the planner cut nothing in
 * the pocket from the top. Now the mills that fit cut it down to the longest stick-out among
 * them (less the assembly's clearance and 4 cells), and never put a holder below the stock's
 * top. */
static void check_reach_levels(const tool_lib_t *lib, const machfile_t *mach)
{
    mesh_t part, unit = {0};
    pocket_block(&part, 40, 120, 12, 28, 10);
    mesh_weld(&part, 1e-9);
    norm_t nm;
    CHECK(norm_from_mesh(&part, &nm) == 0, "norm");
    mesh_alloc(&unit, part.nv, part.nt);
    memcpy(unit.v, part.v, (size_t)part.nv * 3 * sizeof *unit.v);
    memcpy(unit.t, part.t, (size_t)part.nt * 3 * sizeof *unit.t);
    norm_mesh_to_unit(&nm, &unit);
    double sc = nm.scale, radii[64], fit = 0;
    rough_tool_t rt[64];
    const tool_t *tl[64];
    int n_m = 0;
    for (int i = 0; i < lib->n && n_m < 64; i++)
        if (lib->t[i].type == TOOL_MILL) {
            tl[n_m] = &lib->t[i];
            rough_tool_from(&lib->t[i], mach, sc, &rt[n_m]);
            radii[n_m] = rt[n_m].radius;
            /* the deepest a mill narrower than the pocket (with the planner's margins) and
             * fast enough for a reach level could go: its stick-out, from the tool file */
            if (lib->t[i].diameter <= 12 &&
                lib->t[i].diameter * lib->t[i].max_doc * lib->t[i].feed >= ROUGH_REACH_MIN_MRR)
                fit = fmax(fit, lib->t[i].stickout);
            n_m++;
        }
    CHECK(fit > 0 && fit < 110, "the pocket (110 mm) is deeper than every stick-out (%g)", fit);
    rough_fixture_t fx;
    rough_fixture_from(mach, nm.half, sc, &fx);
    rough_opts_t o;
    rough_opts_default(&o);
    o.cells = 128;
    o.max_ops = 60;
    o.tools = rt;
    o.fixture = &fx;
    machine_op_t *ops = NULL;
    int *slots = NULL, n = 0;
    CHECK(rough_plan(&unit, nm.half, radii, n_m, &o, 50, &ops, &slots, &n) == 0, "rough: %s",
          cnc_last_error());
    double p0[2] = {(12 - nm.center[0]) * sc, (12 - nm.center[1]) * sc};
    double p1[2] = {(28 - nm.center[0]) * sc, (28 - nm.center[1]) * sc};
    int in_pocket = 0, holder_in = 0;
    double deepest = INFINITY;
    for (int i = 0; i < n; i++) {
        const machine_op_t *op = &ops[i];
        if (op->theta[0] != 0 || op->theta[1] != 0)
            continue;
        const tool_t *t = tl[slots[i]];
        for (int k = 0; k < op->n_path; k++) {
            double x = op->path[2 * k], y = op->path[2 * k + 1];
            if (x < p0[0] || x > p1[0] || y < p0[1] || y > p1[1] || op->depth > nm.half[2] - 1e-9)
                continue;
            in_pocket++;
            deepest = fmin(deepest, op->depth);
            if (op->depth + t->stickout * sc < nm.half[2] - 1e-9)
                holder_in++;
        }
    }
    double below = in_pocket ? (nm.half[2] - deepest) / sc : 0;
    printf("reach levels: %d ops, %d path points in the 110 mm pocket, deepest %.1f mm below the "
           "top (longest fitting stick-out %.0f mm), %d with the holder inside\n",
           n, in_pocket, below, fit, holder_in);
    CHECK(in_pocket > 0, "nothing cut in the pocket from the top");
    /* less the assembly's clearance and 4 cells of the planner's grid (its longest side) */
    double cell_mm = 2 * fmax(nm.half[0], fmax(nm.half[1], nm.half[2])) / o.cells / sc;
    CHECK(below > fit - ROUGH_ASSEMBLY_CLEAR_MM - 4 * cell_mm,
          "cut %.1f mm deep, the longest fitting tool reaches %.0f", below, fit);
    CHECK(holder_in == 0, "%d path points put the holder below the stock top", holder_in);
    rough_ops_free(ops, n);
    free(slots);
    mesh_free(&unit);
    mesh_free(&part);
}

int main(void)
{
    mesh_t part;
    pocket_part(&part);
    mesh_weld(&part, 1e-9);
    norm_t nm;
    CHECK(norm_from_mesh(&part, &nm) == 0, "norm");
    mesh_t unit = {0};
    mesh_alloc(&unit, part.nv, part.nt);
    memcpy(unit.v, part.v, (size_t)part.nv * 3 * sizeof *unit.v);
    memcpy(unit.t, part.t, (size_t)part.nt * 3 * sizeof *unit.t);
    norm_mesh_to_unit(&nm, &unit);
    double sc = nm.scale;

    tool_lib_t lib;
    CHECK(tools_read("posts/default.tools", &lib) == 0, "tools: %s", cnc_last_error());
    machfile_t mach;
    machfile_default(&mach);
    CHECK(mach.spindle_nose_d > 0 && mach.spindle_nose_len > 0, "the default machine has a nose");
    check_spindle_nose(&lib, &mach, sc);
    check_reach_levels(&lib, &mach);
    double radii[64];
    rough_tool_t rt[64];
    const tool_t *tl[64];
    int nm_ = 0;
    for (int i = 0; i < lib.n && nm_ < 64; i++)
        if (lib.t[i].type == TOOL_MILL) {
            tl[nm_] = &lib.t[i];
            rough_tool_from(&lib.t[i], &mach, sc, &rt[nm_]);
            radii[nm_] = rt[nm_].radius;
            nm_++;
        }
    rough_fixture_t fx;
    rough_fixture_from(&mach, nm.half, sc, &fx);
    double floor1 = fx.floor_z[0], floor2 = fx.floor_z[1];
    CHECK(fabs(floor1 - (-nm.half[2] + mach.fix.grip_depth * sc)) < 1e-12, "floor %g", floor1);

    /* the pocket in the normalised part frame */
    double px0 = (16 - nm.center[0]) * sc, px1 = (24 - nm.center[0]) * sc;
    double py0 = (16 - nm.center[1]) * sc, py1 = (24 - nm.center[1]) * sc;

    for (int pass = 0; pass < 2; pass++) { /* 0: the bare model (before), 1: the machine */
        rough_opts_t o;
        rough_opts_default(&o);
        o.cells = 96;
        o.max_ops = 60;
        rough_report_t rep;
        o.report = &rep;
        if (pass) {
            o.tools = rt;
            o.fixture = &fx;
        }
        machine_op_t *ops = NULL;
        int *slots = NULL, n = 0;
        double t0 = cnc_now();
        CHECK(rough_plan(&unit, nm.half, radii, nm_, &o, 50, &ops, &slots, &n) == 0, "rough: %s",
              cnc_last_error());
        double secs = cnc_now() - t0;
        int holder_in = 0, below_floor = 0, long_in = 0, in_pocket = 0;
        double deepest = INFINITY;
        for (int i = 0; i < n; i++) {
            const machine_op_t *op = &ops[i];
            const tool_t *t = tl[slots[i]];
            int top = op->theta[0] == 0 && op->theta[1] == 0;
            int bottom = fabs(op->theta[0] - M_PI) < 1e-9 && op->theta[1] == 0;
            if (top && op->depth < floor1 - 1e-9)
                below_floor++;
            if (bottom && op->depth < floor2 - 1e-9)
                below_floor++;
            if (!top)
                continue;
            for (int k = 0; k < op->n_path; k++) {
                double x = op->path[2 * k], y = op->path[2 * k + 1];
                if (x < px0 || x > px1 || y < py0 || y > py1 || op->depth > nm.half[2] - 1e-9)
                    continue;
                in_pocket++;
                deepest = fmin(deepest, op->depth);
                /* the holder's nose is stick-out above the tip: above the stock top */
                if (op->depth + t->stickout * sc < nm.half[2] - 1e-9)
                    holder_in++;
                if (t->reach >= 30)
                    long_in++;
            }
        }
        printf("%s: %d ops in %.2f s; %d path points in the pocket (deepest %.1f mm below the "
               "top), %d with the holder inside, %d by a long-reach tool, %d below the floor; "
               "left for reach %.1f mm^3\n",
               pass ? "machine" : "bare   ", n, secs, in_pocket,
               in_pocket ? (nm.half[2] - deepest) / sc : 0.0, holder_in, long_in, below_floor,
               rep.left_volume / (sc * sc * sc));
        if (pass) {
            CHECK(holder_in == 0, "%d pocket path points put the holder below the stock top",
                  holder_in);
            CHECK(below_floor == 0, "%d passes below the vise's floor", below_floor);
            CHECK(long_in > 0 || rep.left_cells > 0,
                  "the pocket is neither cut by a long-reach tool nor reported");
            CHECK(rep.left_cells == 0 || (rep.left_dirs & 1), "left material names the top");
        } else {
            CHECK(holder_in > 0, "the bare model did put a holder inside (the case is real)");
        }
        rough_ops_free(ops, n);
        free(slots);
    }

    /* the exact gouge check: a drill in the pocket's centre, narrower and wider than it */
    {
        model_config_t c;
        test_small_model_config(&c, 4);
        model_t *m = model_new(&c, 1);
        model_target_t *t = model_target_new(m, &unit, nm.half);
        CHECK(t && model_target_n_inside(t) > 0, "target");
        double cxy[2] = {(20 - nm.center[0]) * sc, (20 - nm.center[1]) * sc};
        machine_op_t op;
        memset(&op, 0, sizeof op);
        op.type = MACHINE_OP_DRILL;
        op.n_path = 1;
        op.path = cxy;
        /* the full diameter 3 mm above the pocket's floor: the 118° point reaches
         * 3.9 / tan 59° = 2.34 mm lower, still above it */
        op.depth = (13 - nm.center[2]) * sc;
        machine_op_update_rotation(&op);
        op.radius = 3.9 * sc;
        CHECK(!model_target_op_gouges(t, &op), "a 7.8 mm drill in the 8 mm pocket is no gouge");
        op.depth = (12 - nm.center[2]) * sc; /* 2 mm above: the point is 0.34 mm into the floor */
        CHECK(model_target_op_gouges(t, &op), "a drill whose point reaches the floor gouges");
        op.depth = (13 - nm.center[2]) * sc;
        op.radius = 4.1 * sc;
        CHECK(model_target_op_gouges(t, &op), "an 8.2 mm drill in the 8 mm pocket gouges");
        op.radius = 3.9 * sc; /* 0.2 mm off the centre of the pocket: into a wall by 0.1 mm */
        cxy[0] += 0.2 * sc;
        CHECK(model_target_op_gouges(t, &op), "a drill 0.2 mm off centre gouges");
        op.depth = (8 - nm.center[2]) * sc; /* below the pocket's floor */
        cxy[0] -= 0.2 * sc;
        CHECK(model_target_op_gouges(t, &op), "a drill through the floor gouges");
        /* the machining model's check itself: no triangles, nothing to gouge */
        CHECK(!machine_op_gouges(&op, NULL, 0, MODEL_GOUGE_TOL), "no triangles: no gouge");
        /* the path's box grown by a margin (the columns a tool of that radius can reach) */
        double seg[4] = {0.1, -0.2, -0.3, 0.4}, lo[2], hi[2];
        machine_op_t sop = op;
        sop.type = MACHINE_OP_MILL;
        sop.n_path = 2;
        sop.path = seg;
        machine_op_path_box(&sop, 0.05, lo, hi);
        CHECK(lo[0] == -0.3 - 0.05 && hi[0] == 0.1 + 0.05 && lo[1] == -0.2 - 0.05 &&
                  hi[1] == 0.4 + 0.05,
              "path box [%g, %g] x [%g, %g]", lo[0], hi[0], lo[1], hi[1]);
        model_target_free(t);
        model_free(m);
    }

    /* a huge tool on a small part: skipped, and the planner's time and memory stay bounded */
    {
        double big[2] = {50.0, 0.02};
        rough_opts_t o;
        rough_opts_default(&o);
        o.cells = 128;
        rough_report_t rep;
        o.report = &rep;
        machine_op_t *ops = NULL;
        int *slots = NULL, n = 0;
        double t0 = cnc_now();
        CHECK(rough_plan(&unit, nm.half, big, 2, &o, 20, &ops, &slots, &n) == 0, "huge tool: %s",
              cnc_last_error());
        double secs = cnc_now() - t0;
        printf("huge tool: %d ops, %d tools skipped, %.2f s\n", n, rep.skipped_tools, secs);
        CHECK(rep.skipped_tools == 1, "the tool 50 x the part is skipped");
        CHECK(secs < 20, "%.1f s", secs);
        for (int i = 0; i < n; i++)
            CHECK(slots[i] == 1, "op %d uses the skipped tool", i);
        rough_ops_free(ops, n);
        free(slots);
        /* a deadline already past: no pass, no error */
        o.deadline = cnc_now() - 1;
        double small[1] = {0.02};
        CHECK(rough_plan(&unit, nm.half, small, 1, &o, 20, &ops, &slots, &n) == 0, "deadline");
        CHECK(n == 0 && rep.timed_out, "a past deadline adds no pass (%d)", n);
        rough_ops_free(ops, n);
        free(slots);
    }
    tools_free(&lib);
    mesh_free(&unit);
    mesh_free(&part);
    return test_report("test_reach");
}
