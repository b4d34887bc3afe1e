/* test_rough.c — the roughing plan that warm-starts training (rough.h): it never cuts a part
 * voxel of its own grid, it removes most of what can be removed on generated parts, its
 * operations are well formed, and a warm-started model's first inference is that plan. */
#include "gen/gen.h"
#include "mesh/mesh.h"
#include "machine/machine.h"
#include "train/model.h"
#include "voxel/norm.h"
#include "plan/rough.h"
#include "voxel/voxel.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "testlib.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* The planner's grid (rough.h): `cells` along the longest side, near-cubic cells. */
static void rough_grid(const double half[3], int cells, grid_t *g)
{
    double side = 2 * fmax(half[0], fmax(half[1], half[2])), h = side / cells;
    int n[3];
    double lo[3], hi[3];
    for (int a = 0; a < 3; a++) {
        n[a] = (int)lround(2 * half[a] / h);
        n[a] = n[a] < 1 ? 1 : n[a];
        lo[a] = -half[a];
        hi[a] = half[a];
    }
    grid_init(g, lo, hi, n);
}

/* Only the field's sign matters here (material where < 0): the clamped, banded carving has the
 * exact field's sign (machine.h; test_machine compares the two) and touches only the points
 * within reach of each path, where the exact one evaluates every operation everywhere. */
#define SIGN_TAU 1e-3

static void norm_part(const char *kind, uint64_t seed, mesh_t *part, norm_t *nm)
{
    gen_part(kind, seed, part);
    norm_from_mesh(part, nm);
    norm_mesh_to_unit(nm, part);
}

/* A verdict that drops every step, checking what the model tells it: the IoU of the steps
 * kept (none) never changes, and the warm-start flag marks exactly the first n_warm steps. */
typedef struct {
    int calls, n_warm, same_ref, warm_ok;
    double ref;
} drop_all_t;

static int drop_all(void *ctx, const model_step_t *s)
{
    drop_all_t *d = ctx;
    if (d->calls++ == 0)
        d->ref = s->iou_kept;
    d->same_ref &= s->iou_kept == d->ref;
    d->warm_ok &= s->warm == (s->step < d->n_warm);
    return 0;
}

int main(void)
{
    /* mills of 1.5 .. 10 mm radius, as a library would give them */
    static const double mm[] = {10, 6, 4, 2.5, 1.5};
    const struct {
        const char *kind;
        uint64_t seed;
        double min_iou;
    } cases[] = {{"pocket", 3, 0.95}, {"boss", 4, 0.92}, {"step", 5, 0.95}, {"side", 6, 0.90},
                 {"slot", 7, 0.93},   {"bracket", 8, 0.9}, {"mixed", 9, 0.90}};
    double edge_len[2] = {0, 0}; /* top-side paths without and with the edge lanes left out */
    for (size_t ci = 0; ci < sizeof cases / sizeof cases[0]; ci++) {
        mesh_t part = {0};
        norm_t nm;
        norm_part(cases[ci].kind, cases[ci].seed, &part, &nm);
        double radii[5];
        for (int i = 0; i < 5; i++)
            radii[i] = mm[i] * nm.scale;
        rough_opts_t o;
        rough_opts_default(&o);
        o.cells = 96;
        o.max_ops = 40;
        machine_op_t *ops = NULL;
        int *slots = NULL, n = 0;
        double t0 = cnc_now();
        int rc = rough_plan(&part, nm.half, radii, 5, &o, 50, &ops, &slots, &n);
        double secs = cnc_now() - t0;
        CHECK(rc == 0, "%s: %s", cases[ci].kind, cnc_last_error());
        CHECK(n >= 1 && n <= o.max_ops, "%s: %d operations", cases[ci].kind, n);
        /* well formed: axis-aligned rotations, a library tool, n_path points, depth in range */
        double top = fmax(nm.half[0], fmax(nm.half[1], nm.half[2]));
        for (int i = 0; i < n; i++) {
            const machine_op_t *op = &ops[i];
            CHECK(op->type == MACHINE_OP_MILL && op->n_path == 50, "op %d form", i);
            CHECK(slots[i] >= 0 && slots[i] < 5 && op->radius == radii[slots[i]], "op %d tool", i);
            for (int k = 0; k < 9; k++)
                CHECK(fabs(op->R[k]) < 1e-9 || fabs(fabs(op->R[k]) - 1) < 1e-9,
                      "op %d: rotation is an axis permutation", i);
            CHECK(op->depth > -top - 0.1 && op->depth < top, "op %d depth %g", i, op->depth);
            /* a path of some length: an end mill cannot ramp into a single point */
            double span = 0;
            for (int k = 1; k < op->n_path; k++)
                span = fmax(span, hypot(op->path[2 * k] - op->path[0],
                                        op->path[2 * k + 1] - op->path[1]));
            CHECK(span > 0, "%s: op %d is a path of no length (a straight plunge)",
                  cases[ci].kind, i);
        }
        /* never into the part at the planner's grid; IoU of what is left */
        grid_t g;
        rough_grid(nm.half, o.cells, &g);
        size_t nv = grid_count(&g);
        uint8_t *in = calloc(nv, 1);
        float *field = calloc(nv, sizeof *field);
        voxel_inside(&part, &g, in);
        machine_carve_grid(nm.half, ops, n, &g, SIGN_TAU, field);
        long gouge = 0, inter = 0, uni = 0, n_in = 0;
        for (size_t i = 0; i < nv; i++) {
            int mat = field[i] < 0;
            gouge += in[i] && !mat;
            inter += in[i] && mat;
            uni += in[i] || mat;
            n_in += in[i];
        }
        double iou = (double)inter / (double)uni;
        printf("%-8s %2d ops  %.2f s  IoU %.4f at %d^3-ish, %ld part cells cut of %ld\n",
               cases[ci].kind, n, secs, iou, o.cells, gouge, n_in);
        CHECK(gouge == 0, "%s: the plan cuts %ld part cells", cases[ci].kind, gouge);
        CHECK(iou >= cases[ci].min_iou, "%s: IoU %.4f below %.2f", cases[ci].kind, iou,
              cases[ci].min_iou);
        free(in);
        free(field);
        /* nor into the part's true surface between the cell centres: a finer grid, offset */
        {
            grid_t gf;
            int nf[3];
            double lo[3], hi[3];
            for (int a = 0; a < 3; a++) {
                nf[a] = (int)(g.n[a] * 2.3) + 1;
                lo[a] = -nm.half[a];
                hi[a] = nm.half[a];
            }
            grid_init(&gf, lo, hi, nf);
            size_t nff = grid_count(&gf);
            uint8_t *fin = calloc(nff, 1);
            float *ff = calloc(nff, sizeof *ff);
            voxel_inside(&part, &gf, fin);
            machine_carve_grid(nm.half, ops, n, &gf, SIGN_TAU, ff);
            long fg = 0, fn = 0;
            for (size_t i = 0; i < nff; i++) {
                fg += fin[i] && ff[i] >= 0;
                fn += fin[i];
            }
            printf("         %ld of %ld part points of a 2.3x finer grid cut\n", fg, fn);
            CHECK(fg == 0, "%s: the plan cuts %ld points inside the part", cases[ci].kind, fg);
            free(fin);
            free(ff);
        }
        /* no rotations: the top direction only */
        o.rotations = 0;
        rough_ops_free(ops, n);
        free(slots);
        {
            /* the lanes on a pass's first and last rows that cut nothing the others do not are
             * left out (edge_lanes): top side, no cap; the cells the plan with them removes
             * that the plan without them leaves, and both plans' path lengths */
            double len[2] = {0, 0};
            long cut[2] = {0, 0}, lost = 0;
            grid_t g2;
            rough_grid(nm.half, o.cells, &g2);
            const size_t n2 = grid_count(&g2);
            float *f2[2] = {calloc(n2, sizeof(float)), calloc(n2, sizeof(float))};
            for (int e = 0; e < 2; e++) {
                rough_opts_t oe = o;
                oe.max_ops = 400;
                oe.edge_lanes = e;
                machine_op_t *eo = NULL;
                int *es = NULL, en = 0;
                CHECK(rough_plan(&part, nm.half, radii, 5, &oe, 50, &eo, &es, &en) == 0, "%s",
                      cnc_last_error());
                CHECK(en < oe.max_ops, "%s: %d operations: the cap binds", cases[ci].kind, en);
                for (int i = 0; i < en; i++)
                    for (int k = 1; k < eo[i].n_path; k++)
                        len[e] += hypot(eo[i].path[2 * k] - eo[i].path[2 * k - 2],
                                        eo[i].path[2 * k + 1] - eo[i].path[2 * k - 1]);
                machine_carve_grid(nm.half, eo, en, &g2, SIGN_TAU, f2[e]);
                rough_ops_free(eo, en);
                free(es);
            }
            for (size_t i = 0; i < n2; i++) {
                cut[0] += f2[0][i] >= 0, cut[1] += f2[1][i] >= 0;
                lost += f2[0][i] >= 0 && f2[1][i] < 0; /* cut without, left with */
            }
            printf("         edge lanes left out: path %.3f -> %.3f, cells cut %ld -> %ld, %ld "
                   "of those left\n",
                   len[0], len[1], cut[0], cut[1], lost);
            CHECK(lost == 0, "%s: leaving out the edge lanes leaves %ld cells the plan cut",
                  cases[ci].kind, lost);
            CHECK(len[1] <= len[0] * 1.01, "%s: the path grows %.3f -> %.3f", cases[ci].kind,
                  len[0], len[1]);
            edge_len[0] += len[0], edge_len[1] += len[1];
            free(f2[0]);
            free(f2[1]);
        }
        CHECK(rough_plan(&part, nm.half, radii, 5, &o, 50, &ops, &slots, &n) == 0, "no rotation");
        for (int i = 0; i < n; i++)
            CHECK(ops[i].theta[0] == 0 && ops[i].theta[1] == 0, "op %d rotates", i);
        rough_ops_free(ops, n);
        free(slots);
        mesh_free(&part);
    }

    /* step, bracket and mixed: 25-34 % shorter; pocket, side and slot about the same */
    CHECK(edge_len[1] < 0.85 * edge_len[0], "edge lanes: the top-side paths %.3f -> %.3f",
          edge_len[0], edge_len[1]);

    /* The walks along the lanes' ends (docs/training.md "Warm start"): one 25 mm mill on the
     * bracket sample (a wall standing on a base); with and without them it cuts nothing of the
     * part, and the material it leaves more than two cells off the part is bounded. */
    {
        mesh_t part = {0};
        norm_t nm;
        CHECK(mesh_read("samples/bracket.stl", NULL, &part, NULL) == 0, "%s", cnc_last_error());
        norm_from_mesh(&part, &nm);
        norm_mesh_to_unit(&nm, &part);
        double r = 12.5 * nm.scale;
        long left[2] = {0, 0}, cut[2] = {0, 0};
        int nops[2] = {0, 0};
        for (int w = 0; w < 2; w++) {
            rough_opts_t o;
            rough_opts_default(&o);
            o.cells = 96;
            o.max_ops = 40;
            o.walks = w;
            machine_op_t *ops = NULL;
            int *slots = NULL, n = 0;
            CHECK(rough_plan(&part, nm.half, &r, 1, &o, 50, &ops, &slots, &n) == 0, "%s",
                  cnc_last_error());
            grid_t g;
            rough_grid(nm.half, o.cells, &g);
            const size_t nv = grid_count(&g);
            uint8_t *in = calloc(nv, 1);
            float *field = calloc(nv, sizeof *field);
            voxel_inside(&part, &g, in);
            machine_carve_grid(nm.half, ops, n, &g, SIGN_TAU, field);
            /* material left more than 2 cells from the part: what a cusp leaves, not the
             * skin of a wall */
            const int nx = g.n[0], ny = g.n[1], nz = g.n[2];
            for (int i = 0; i < nx; i++)
                for (int j = 0; j < ny; j++)
                    for (int k = 0; k < nz; k++) {
                        const size_t c = ((size_t)i * ny + j) * nz + k;
                        cut[w] += in[c] && !(field[c] < 0);
                        if (in[c] || !(field[c] < 0))
                            continue;
                        int near = 0;
                        for (int a = i - 2; a <= i + 2 && !near; a++)
                            for (int b = j - 2; b <= j + 2 && !near; b++)
                                for (int e = k - 2; e <= k + 2 && !near; e++)
                                    near = a >= 0 && b >= 0 && e >= 0 && a < nx && b < ny &&
                                           e < nz && in[((size_t)a * ny + b) * nz + e];
                        left[w] += !near;
                    }
            nops[w] = n;
            free(in);
            free(field);
            rough_ops_free(ops, n);
            free(slots);
        }
        printf("walks: one 25 mm mill on samples/bracket.stl leaves %ld cells (2 cells off the part) without walks, %ld with "
               "(%d -> %d operations)\n", left[0], left[1], nops[0], nops[1]);
        CHECK(cut[0] == 0 && cut[1] == 0, "part cells cut: %ld / %ld", cut[0], cut[1]);
        /* The lanes now reach all the material within r of their safe centres (rough.c
         * lanes_reach), which takes the lane ends' cusps the walks were written for: before it,
         * the lanes alone left 1060 cells here (cusps against the wall) and the walks 968. The
         * walks must never leave more, and the lanes alone must leave fewer than the cusps did
         * (a regression of lanes_reach brings them back). */
        CHECK(left[1] <= left[0], "walks leave %ld cells, %ld without", left[1], left[0]);
        CHECK(left[0] < 1060, "the lanes alone leave %ld cells (1060: the cusps)", left[0]);
        mesh_free(&part);
    }

    /* bad options are refused with a message */
    {
        mesh_t part = {0};
        norm_t nm;
        norm_part("plate", 1, &part, &nm);
        double r = 0.05;
        rough_opts_t o;
        rough_opts_default(&o);
        o.cells = 4;
        machine_op_t *ops;
        int *slots, n;
        CHECK(rough_plan(&part, nm.half, &r, 1, &o, 50, &ops, &slots, &n) == CNC_EINVAL,
              "cells 4 refused");
        CHECK(strstr(cnc_last_error(), "cells") != NULL, "message: %s", cnc_last_error());
        mesh_free(&part);
    }

    /* the deadline (docs/training.md, "The time budget"): without one every direction and level
     * is finished and the report counts them; one already past stops the planner before its
     * first pass, and one a little ahead stops it within a mill's work of it */
    {
        mesh_t part = {0};
        norm_t nm;
        norm_part("pocket", 3, &part, &nm);
        double radii[3] = {6 * nm.scale, 4 * nm.scale, 2.5 * nm.scale};
        rough_opts_t o;
        rough_opts_default(&o);
        o.cells = 96;
        rough_report_t rep;
        o.report = &rep;
        machine_op_t *ops;
        int *slots, n;
        CHECK(rough_plan(&part, nm.half, radii, 3, &o, 50, &ops, &slots, &n) == 0, "no deadline");
        CHECK(!rep.timed_out && rep.dirs_done == 6 && rep.dirs_total == 6, "%d of %d directions",
              rep.dirs_done, rep.dirs_total);
        CHECK(rep.levels_total > 0 && rep.levels_done == rep.levels_total, "%d of %d levels",
              rep.levels_done, rep.levels_total);
        CHECK(n > 0, "no deadline: %d passes", n);
        int n_full = n;
        rough_ops_free(ops, n);
        free(slots);
        o.deadline = cnc_now() - 1;
        CHECK(rough_plan(&part, nm.half, radii, 3, &o, 50, &ops, &slots, &n) == 0, "past deadline");
        CHECK(rep.timed_out && n == 0 && rep.dirs_done == 0 && rep.levels_done == 0,
              "a past deadline: timed_out %d, %d passes, %d directions, %d levels", rep.timed_out,
              n, rep.dirs_done, rep.levels_done);
        rough_ops_free(ops, n);
        free(slots);
        double t0 = cnc_now();
        o.deadline = t0 + 0.05;
        CHECK(rough_plan(&part, nm.half, radii, 3, &o, 50, &ops, &slots, &n) == 0, "deadline");
        double took = cnc_now() - t0;
        printf("         deadline 0.05 s: %.2f s, %d of %d passes, %d of %d levels, timed out %d\n",
               took, n, n_full, rep.levels_done, rep.levels_total, rep.timed_out);
        CHECK(n <= n_full && rep.levels_done <= rep.levels_total, "a deadline adds no pass");
        CHECK(!rep.timed_out || rep.levels_done < rep.levels_total || rep.dirs_done < 6,
              "timed out with everything done");
        rough_ops_free(ops, n);
        free(slots);
        mesh_free(&part);
    }

    /* a warm-started model (zeroed milling outputs) infers exactly the rough plan's passes,
     * less any that would lower the training-grid IoU, in order */
    {
        model_config_t c;
        test_small_model_config(&c, 20);
        c.max_drill = 2;
        model_t *m = model_new(&c, 3);
        mesh_t part = {0};
        norm_t nm;
        norm_part("pocket", 3, &part, &nm);
        model_target_t *t = model_target_new(m, &part, nm.half);
        rough_opts_t o;
        rough_opts_default(&o);
        o.cells = 64;
        machine_op_t *ops;
        int *slots, n;
        CHECK(rough_plan(&part, nm.half, c.mill_radii, c.n_mill_tools, &o, c.n_path, &ops, &slots,
                         &n) == 0,
              "rough: %s", cnc_last_error());
        CHECK(model_target_set_prior(t, m, ops, slots, n) == 0, "prior: %s", cnc_last_error());
        model_zero_mill_outputs(m);
        plan_t pl;
        memset(&pl, 0, sizeof pl);
        memcpy(pl.stock_half, nm.half, sizeof pl.stock_half);
        model_stats_t st;
        /* each slot's library tool number reaches the plan (machine_op_t.tool) */
        int mill_no[MODEL_MAX_TOOLS], drill_no[MODEL_MAX_TOOLS];
        for (int i = 0; i < MODEL_MAX_TOOLS; i++)
            mill_no[i] = 101 + i, drill_no[i] = 201 + i;
        CHECK(model_target_set_tool_numbers(t, mill_no, c.n_mill_tools, drill_no,
                                            c.n_drill_tools) == 0,
              "tool numbers: %s", cnc_last_error());
        CHECK(model_infer(m, t, &pl, &st) == 0, "infer: %s", cnc_last_error());
        int k = 0, same = 1, mills = 0, numbered = 1;
        for (int i = 0; i < pl.n_ops; i++)
            if (pl.ops[i].type == MACHINE_OP_DRILL)
                numbered &= pl.ops[i].tool >= 201 && pl.ops[i].tool < 201 + c.n_drill_tools &&
                            pl.ops[i].radius == c.drill_radii[pl.ops[i].tool - 201];
        for (int i = 0; i < pl.n_ops; i++) {
            const machine_op_t *a = &pl.ops[i];
            if (a->type != MACHINE_OP_MILL)
                continue;
            mills++;
            while (k < n && fabs(ops[k].depth - a->depth) > 1e-6)
                k++; /* a pass the inference dropped */
            if (k == n) {
                same = 0;
                break;
            }
            same &= a->theta[0] == ops[k].theta[0] && a->theta[1] == ops[k].theta[1] &&
                    a->radius == ops[k].radius && a->n_path == ops[k].n_path;
            numbered &= a->tool == 101 + slots[k]; /* the rough pass's slot */
            for (int j = 0; j < 2 * a->n_path; j++)
                same &= fabs(a->path[j] - ops[k].path[j]) < 1e-6;
            k++;
        }
        printf("warm start: %d rough passes, %d in the first inference, training-grid IoU %.4f\n", n,
               mills, st.iou);
        CHECK(same && mills >= 1, "the first inference is the rough plan");
        CHECK(numbered, "every inferred operation records its slot's tool number");
        CHECK(st.iou > 0.9, "warm-start IoU %.4f", st.iou);
        /* the model asks the verdict of every step (model_infer_judged): with every step
         * dropped the stock's IoU stays the reference throughout and is the result; the first
         * n steps are the warm-start passes */
        {
            drop_all_t d = {0, n, 1, 1, 0};
            model_stats_t sd;
            CHECK(model_infer_judged(m, t, drop_all, &d, &sd) == 0, "judged: %s", cnc_last_error());
            CHECK(d.calls >= n && d.same_ref && d.warm_ok, "%d verdicts asked (%d passes): "
                  "reference kept %d, warm flags %d", d.calls, n, d.same_ref, d.warm_ok);
            CHECK(sd.iou == d.ref, "nothing kept: IoU %.6f, the stock's %.6f", sd.iou, d.ref);
            CHECK(model_infer_judged(m, t, NULL, NULL, &sd) == 0 && sd.n_mill == n,
                  "no judge keeps every step: %d milling steps for %d passes", sd.n_mill, n);
        }
        /* the warm-start steps are the milling phase, whatever max_mill says */
        CHECK(model_forward_backward(m, t, NULL, 0, &st) == 0, "train: %s", cnc_last_error());
        CHECK(st.n_mill == n, "%d milling steps for %d passes", st.n_mill, n);
        /* too many passes for the step budget are refused */
        machine_op_t many[MODEL_MAX_STEPS];
        int ms[MODEL_MAX_STEPS];
        for (int i = 0; i < MODEL_MAX_STEPS; i++) {
            many[i] = ops[0];
            ms[i] = slots[0];
        }
        CHECK(model_target_set_prior(t, m, many, ms, MODEL_MAX_STEPS) == CNC_EINVAL,
              "too many warm-start passes refused");
        plan_free(&pl);
        rough_ops_free(ops, n);
        free(slots);
        model_target_free(t);
        model_free(m);
        mesh_free(&part);
    }
    return test_report("test_rough");
}
