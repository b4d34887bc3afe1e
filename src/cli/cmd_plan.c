/* cmd_plan.c — `cncnet plan PART -o DIR`: learn the operations that carve one part (zero-shot:
 * the model is trained on this part alone, CNC-Net §4.3), keep the best plan, and write the plan,
 * the machined part, a metrics report and the training curve. */
#include "post/post.h"
#include "cli.h"
#include "workcell/workcell.h"
#include "modbus/regmap.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "mesh/mesh.h"
#include "mesh/mesh_decimate.h"
#include "metrics/metrics.h"
#include "train/model.h"
#include "voxel/norm.h"
#include "plan/plan.h"
#include "plan/rough.h"
#include "train/trainer.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

static const char *help =
    "usage: cncnet plan PART -o DIR [--time S] [--iters N] [--model CKPT] [--seed N] [--units U]\n"
    "                   [--quiet] [--grid N] [--steps M,D] [--no-drill] [--no-rotation] [--gumbel]\n"
    "                   [--losses MDSC] [--w W] [--lr LR] [--res N] [--tools F] [--post NAME]\n"
    "                   [--warm-start rough|none] [--paper]\n\n"
    "Learns, for this one part, the sequence of operations (workpiece rotations, tool radii,\n"
    "milling paths and depths, drill points) that carves it out of its bounding-box stock\n"
    "(CNC-Net, self-supervised). By default the milling steps start from a classical roughing\n"
    "plan (axis directions, floor levels, zig-zag passes) and the network learns corrections\n"
    "to it; --paper trains the network alone, as the paper. Writes into DIR, with NAME the\n"
    "part's file name:\n"
    "  NAME.plan.json    the best plan seen (judged on the training grid, argmax tools)\n"
    "  NAME.result.stl   the machined part (carved from the plan at --res cells), in mm,\n"
    "                    simplified to within 0.01 mm (or 1/20 of a cell if less) as\n"
    "                    cncnet carve does; every triangle: carve NAME.plan.json --tolerance 0\n"
    "  NAME.report.json  iou f1 cd nc (256^3 / 8192 points against the part), seconds, ops, iters\n"
    "  NAME.curve.csv    the training curve, one line per iteration\n"
    "  NAME.nc NAME.tbl  the G-code and its tool table (cncnet post, unless --no-post)\n\n"
    "options:\n"
    "  -o DIR          output directory (created if missing)\n"
    "  --time S        wall-clock budget of the whole run in seconds (default 300): the\n"
    "                  warm start, training and the final stages share it (docs/training.md)\n"
    "  --iters N       run exactly N iterations (wins over --time; with --seed it reproduces\n"
    "                  a run exactly for the same thread count)\n"
    "  --tools FILE    tool library (the post's format): the radius decoders choose among its\n"
    "                  mills and drills (default: default.tools from the post folders, as\n"
    "                  `cncnet post`, skipping tools smaller than one training voxel; with\n"
    "                  --tools such a tool is refused)\n"
    "  --paper-tools   the paper's normalised tool sets instead (milling radii 0.025-0.1,\n"
    "                  drilling 0.01-0.04 of the bounding-box diagonal); implies --no-post\n"
    "  --post NAME     also write NAME.nc and NAME.tbl with this dialect (default linuxcnc;\n"
    "                  see cncnet post --help)\n"
    "  --no-post       do not write G-code\n"
    "  --stream HOST:PORT  upload NAME.nc to a Modbus controller and start it (cncnet stream;\n"
    "                  [::1]:1502 for IPv6); its exit status becomes plan's\n"
    "  --machine FILE  machine file (default: default.machine from the post folders, as\n"
    "                  `cncnet post`): its workholding and set-ups bound what the plan may cut\n"
    "  --angle-tolerance DEG  merge orientations within DEG of each other and snap those\n"
    "                  within DEG of 0/+-90/180 before the plan is written (default 0.5)\n"
    "  --manual-setup  passed to the post: a rotation the machine cannot index to becomes an M0\n"
    "                  set-up stop instead of an error\n"
    "  --model CKPT    fine-tune a pretrained model (cncnet train) instead of starting from\n"
    "                  scratch; its grid (and, with --tools, its tool set) must match; without\n"
    "                  --tools the plan uses its normalised tool set and no G-code is written\n"
    "  --seed N        seed of the initial weights and of Gumbel noise (default 1)\n"
    "  --units U       the part's units: mm (default), cm, m, in\n"
    "  --grid N        training grid and encoder input N^3, a multiple of 16 (default 64)\n"
    "  --steps M,D     caps on milling and drilling steps (default 20,20)\n"
    "  --no-drill, --no-rotation   switch operations off (the paper's ablations)\n"
    "  --losses SET    loss terms to use, letters of MDSC (default MDSC: milling, drilling,\n"
    "                  shape, centre; eqs. 10-13)\n"
    "  --w W           sigma(x) = tanh(W x) (default 1000)\n"
    "  --w-start W0    anneal w geometrically from W0 to --w over the budget (0: off)\n"
    "  --warm-start M  rough (default): start the milling steps on a classical roughing plan\n"
    "                  (six axis directions, floor levels, zig-zag passes; docs/training.md)\n"
    "                  and learn corrections to it; none: from the network alone (the paper)\n"
    "  --rough-cells N grid of the roughing plan along the longest side (default 256)\n"
    "  --rough-ops N   at most N roughing operations (default 30)\n"
    "  --paper         the paper's configuration: --warm-start none\n"
    "  --lr LR         Adam learning rate (default 1e-4)\n"
    "  --gumbel        straight-through Gumbel tool choice in training (default: softmax)\n"
    "  --res N         lattice cells of the result mesh along the longest side (default 256)\n"
    "  --quiet         no progress output\n\n"
    "Progress goes to stderr: a live line on a terminal, a line every 10 s otherwise. SIGINT\n"
    "(Ctrl-C) stops training and writes the best plan so far (exit status 130).\n"
    "When no operation improves on the stock (every feature is smaller than the tools), the\n"
    "plan has no operations and no G-code is written (a line on stderr says so; exit 0).\n"
    "exit status: 0 done, 1 everything written but the G-code (the post refused the plan,\n"
    "e.g. a rotation the machine cannot reach), 2 bad part or option, 3 I/O failure,\n"
    "130 interrupted.\n"
    "The plan respects the machine (docs/training.md): the roughing warm start uses only depths\n"
    "and tools the tool assembly (flutes, neck, shank, holder) can reach without meeting the\n"
    "part, the stock, the vise or the table, the tip never goes below the vise jaws' top, and\n"
    "inference keeps no step that cuts into the part (checked exactly against its triangles).\n"
    "Material no tool can reach is left and reported (left_for_reach in NAME.report.json).\n"
    "A part whose bounding-box diagonal is under 0.001 mm (or over 1 km) is refused, as is a\n"
    "mesh that encloses no cell of the training grid (not solid); --time bounds the whole run.\n";

static volatile sig_atomic_t stop_flag;

static void on_sigint(int sig)
{
    (void)sig;
    stop_flag = 1;
}

typedef struct {
    int quiet, tty;
    double last;
} prog_t;

static void progress(void *ctx, const trainer_progress_t *p)
{
    prog_t *g = ctx;
    if (g->quiet)
        return;
    if (!g->tty && p->iter > 1 && p->seconds - g->last < 10)
        return;
    g->last = p->seconds;
    const model_stats_t *s = &p->train;
    char eta[32] = "";
    if (p->eta >= 0)
        snprintf(eta, sizeof eta, "  eta %.0fs", p->eta);
    /* one line: rewritten in place on a terminal (padded to erase a longer previous line) */
    fprintf(stderr,
            "%siter %ld  loss %.4f (M %.4f D %.4f S %.4f C %.4f)  ops %d+%d  iou %.3f best %.3f  "
            "%.0fs%s%s",
            g->tty ? "\r" : "", p->iter, s->loss, s->lm, s->ld, s->ls, s->lc, s->n_mill, s->n_drill,
            p->infer_iou, p->best_iou, p->seconds, eta, g->tty ? "   " : "\n");
    if (g->tty)
        fflush(stderr);
}

/* --time bounds the whole run (docs/training.md, "The time budget"): the wall and CPU
 * seconds of each stage, for the report and stderr. */
typedef struct {
    const char *name[16];
    double wall[16], cpu[16];
    int n;
    double t, c; /* when the current stage began */
    double c0;   /* CPU time at the start of the run */
} stages_t;

static double cpu_now(void)
{
    struct timespec ts;
    if (clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts) != 0)
        return 0;
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* End the current stage as `name` (its time: since the previous mark) and start the next. */
static void stage_mark(stages_t *st, const char *name)
{
    double t = cnc_now(), c = cpu_now();
    if (st->n < 16) {
        st->name[st->n] = name;
        st->wall[st->n] = t - st->t;
        st->cpu[st->n] = c - st->c;
        st->n++;
    }
    st->t = t;
    st->c = c;
}

/* The CPU seconds of the final stages (carve, result mesh written and read back, metrics, post)
 * at --res `res` (docs/training.md, "The time budget"): the carve visits the lattice's nodes once
 * per operation, and the mesh has about 8 triangles per cell of the part's surface. Constants
 * measured on the bundled samples and a 1 mm cube (2 AVX-512 cores); they overestimate a part
 * whose machined surface is smaller than its own. */
static double tail_cpu_estimate(const plan_t *p, double area_mm2, int res, int n_ops)
{
    double hmax = fmax(p->stock_half[0], fmax(p->stock_half[1], p->stock_half[2]));
    double h = 2 * hmax / res, nodes = 1, h_mm = h / p->norm.scale;
    for (int a = 0; a < 3; a++)
        nodes *= ceil(2 * p->stock_half[a] / h) + 4;
    double tris = 8 * area_mm2 / (h_mm * h_mm);
    return 0.5 + 1e-7 * nodes * (n_ops + 1) + 4.7e-6 * tris;
}

/* What --time did (docs/training.md, "The time budget"): report["time"] and one line on stderr,
 * e.g. "--time 5: 6.1 s (setup 0.4, warm start 1.9, ...); warm start stopped after 3 of 7
 * levels (1 of 6 directions); training stopped after 2 iterations (...)". budget 0: --iters. */
static void time_summary(const stages_t *st, double budget, double reserve, double total,
                         const rough_report_t *rr, const trainer_progress_t *pr, int quiet,
                         cJSON *extra)
{
    cJSON *o = cJSON_CreateObject(), *sa = cJSON_CreateArray(), *cut = cJSON_CreateArray();
    char line[2048], msg[512];
    int n = 0;
    double cpu = 0;
    n += snprintf(line + n, sizeof line - (size_t)n, "%.1f s (", total);
    for (int i = 0; i < st->n; i++) {
        cJSON *e = cJSON_CreateObject();
        cJSON_AddStringToObject(e, "stage", st->name[i]);
        cJSON_AddNumberToObject(e, "wall_s", st->wall[i]);
        cJSON_AddNumberToObject(e, "cpu_s", st->cpu[i]);
        cJSON_AddItemToArray(sa, e);
        cpu += st->cpu[i];
        if (n < (int)sizeof line - 64)
            n += snprintf(line + n, sizeof line - (size_t)n, "%s%s %.1f", i ? ", " : "",
                          st->name[i], st->wall[i]);
    }
    n += snprintf(line + n, sizeof line - (size_t)n, "; %.1f s CPU)", cpu);
    if (budget > 0) {
        cJSON_AddNumberToObject(o, "budget_s", budget);
        cJSON_AddNumberToObject(o, "reserve_s", reserve);
    } else {
        cJSON_AddNullToObject(o, "budget_s");
    }
    cJSON_AddNumberToObject(o, "wall_s", total);
    cJSON_AddNumberToObject(o, "cpu_s", cpu);
    cJSON_AddItemToObject(o, "stages", sa);
    if (rr && rr->timed_out) {
        snprintf(msg, sizeof msg, "warm start stopped after %d of %d levels (%d of %d directions)",
                 rr->levels_done, rr->levels_total, rr->dirs_done, rr->dirs_total);
        cJSON_AddItemToArray(cut, cJSON_CreateString(msg));
    }
    if (rr) {
        cJSON *w = cJSON_CreateObject();
        cJSON_AddNumberToObject(w, "levels_done", rr->levels_done);
        cJSON_AddNumberToObject(w, "levels_total", rr->levels_total);
        cJSON_AddNumberToObject(w, "directions_done", rr->dirs_done);
        cJSON_AddNumberToObject(w, "directions_total", rr->dirs_total);
        cJSON_AddBoolToObject(w, "cut", rr->timed_out);
        cJSON_AddItemToObject(o, "warm_start", w);
    }
    if (pr->cut) {
        char after[64] = "before its first iteration";
        if (pr->iter > 0)
            snprintf(after, sizeof after, "after %ld iteration%s", pr->iter, pr->iter == 1 ? "" : "s");
        snprintf(msg, sizeof msg, "training stopped %s (the next, about %.1f s, would have ended "
                 "past the deadline)", after, pr->next_estimate);
        cJSON_AddItemToArray(cut, cJSON_CreateString(msg));
    }
    cJSON *tr = cJSON_CreateObject();
    cJSON_AddNumberToObject(tr, "iters", (double)pr->iter);
    cJSON_AddBoolToObject(tr, "cut", pr->cut);
    cJSON_AddNumberToObject(tr, "step_s", pr->step_seconds);
    cJSON_AddNumberToObject(tr, "infer_s", pr->infer_seconds);
    if (pr->cut)
        cJSON_AddNumberToObject(tr, "next_estimate_s", pr->next_estimate);
    cJSON_AddItemToObject(o, "train", tr);
    cJSON_AddBoolToObject(o, "deadline_cut", cJSON_GetArraySize(cut) > 0);
    for (cJSON *c = cut->child; c && n < (int)sizeof line - 8; c = c->next)
        n += snprintf(line + n, sizeof line - (size_t)n, "; %s", c->valuestring);
    if (budget > 0) {
        cJSON_AddNumberToObject(o, "over_s", fmax(0, total - budget));
        if (total > budget && n < (int)sizeof line - 64)
            n += snprintf(line + n, sizeof line - (size_t)n, "; %.1f s over the budget",
                          total - budget);
    }
    cJSON_AddItemToObject(o, "cut", cut);
    cJSON_AddItemToObject(extra, "time", o);
    if (!quiet) {
        if (budget > 0)
            fprintf(stderr, "cncnet plan: --time %g: %s\n", budget, line);
        else
            fprintf(stderr, "cncnet plan: %s\n", line);
    }
}

static int write_report(const char *path, const metrics_t *mt, double secs, int ops, long iters,
                        double train_iou, const char *part, uint64_t seed, cJSON *extra)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "part", part);
    cJSON_AddNumberToObject(o, "iou", mt->iou);
    cJSON_AddNumberToObject(o, "f1", mt->f1);
    cJSON_AddNumberToObject(o, "cd", mt->cd);
    cJSON_AddNumberToObject(o, "nc", mt->nc);
    cJSON_AddNumberToObject(o, "train_iou", train_iou);
    cJSON_AddNumberToObject(o, "seconds", secs);
    cJSON_AddNumberToObject(o, "ops", ops);
    cJSON_AddNumberToObject(o, "iters", (double)iters);
    cJSON_AddNumberToObject(o, "seed", (double)seed);
    if (extra) /* the machine's findings (left_for_reach, ...), moved into the report */
        for (cJSON *it = extra->child; it;) {
            cJSON *next = it->next;
            cJSON_AddItemToObject(o, it->string, cJSON_DetachItemViaPointer(extra, it));
            it = next;
        }
    char *s = cJSON_Print(o);
    cJSON_Delete(o);
    cnc_afile_t f;
    int rc = cnc_afile_open(&f, path, "w");
    if (rc == 0) {
        fprintf(f.fp, "%s\n", s);
        rc = cnc_afile_commit(&f);
    }
    free(s);
    return rc;
}

/* The model's tool sets from a tool library: every mill and drill of the library
 * becomes one slot of the R^M / R^D softmax, in the library's order, its radius normalised by the
 * part's scale. A tool smaller than one training-grid voxel cannot cut anything the grid sees,
 * so it is refused with the reason (or, for the default library, skipped). */
/* The library tool behind each model slot (the reach data), filled by tools_from_library. */
typedef struct {
    int n_mill, n_drill;
    tool_t mill[MODEL_MAX_TOOLS], drill[MODEL_MAX_TOOLS];
} slot_tools_t;

static int tools_from_library(const char *path, const plan_t *plan, model_config_t *mc, int lenient,
                              slot_tools_t *st)
{
    tool_lib_t lib;
    CNC_TRY(tools_read(path, &lib));
    int nm = 0, nd = 0, rc = 0;
    double voxel = 2 * fmax(plan->stock_half[0], fmax(plan->stock_half[1], plan->stock_half[2])) /
                   mc->enc.res;
    for (int i = 0; i < lib.n && rc == 0; i++) {
        const tool_t *t = &lib.t[i];
        double r = 0.5 * t->diameter * plan->norm.scale;
        if (r > plan_reach(plan)) {
            continue; /* far larger than the part (a plan refuses it): it could cut nothing */
        } else if (r < voxel && lenient) {
            continue; /* the default library: skip what this grid cannot use */
        } else if (r < voxel) {
            rc = cnc_error_set(CNC_EINVAL,
                               "%s:%d: tool T%d (%g mm) is smaller than one voxel of the %d^3 "
                               "training grid (%.3g mm): the network could not see what it cuts",
                               path, t->line, t->number, t->diameter, mc->enc.res,
                               voxel / plan->norm.scale);
        } else if (t->type == TOOL_MILL && nm < MODEL_MAX_TOOLS) {
            st->mill[nm] = *t;
            mc->mill_radii[nm++] = r;
        } else if (t->type == TOOL_DRILL && nd < MODEL_MAX_TOOLS) {
            st->drill[nd] = *t;
            mc->drill_radii[nd++] = r;
        } else {
            rc = cnc_error_set(CNC_EINVAL, "%s: more than %d %s tools", path, MODEL_MAX_TOOLS,
                               tools_type_name(t->type));
        }
    }
    /* the default library on a coarse grid: keep at least the largest tool of each type */
    for (int ty = 0; ty < 2 && rc == 0 && lenient; ty++) {
        int *cnt = ty ? &nd : &nm;
        double *dst = ty ? mc->drill_radii : mc->mill_radii, best = 0;
        int bi = -1;
        for (int i = 0; i < lib.n && *cnt == 0; i++)
            if ((int)lib.t[i].type == ty && 0.5 * lib.t[i].diameter * plan->norm.scale > best &&
                0.5 * lib.t[i].diameter * plan->norm.scale <= plan_reach(plan)) {
                best = 0.5 * lib.t[i].diameter * plan->norm.scale;
                bi = i;
            }
        if (*cnt == 0 && best > 0) {
            (ty ? st->drill : st->mill)[*cnt] = lib.t[bi];
            dst[(*cnt)++] = best;
        }
    }
    if (rc == 0 && (nm == 0 || nd == 0))
        rc = cnc_error_set(CNC_EINVAL, "%s: the library needs at least one mill and one drill", path);
    if (rc == 0) {
        mc->n_mill_tools = nm;
        mc->n_drill_tools = nd;
        st->n_mill = nm;
        st->n_drill = nd;
    }
    tools_free(&lib);
    return rc;
}

int cmd_plan(int argc, char **argv)
{
    const char *part_path = NULL, *dir = NULL;
    double seconds = 300, w = -1, lr = -1, w_start = 0;
    long iters = 0, seed = 1, grid = 64, res = 256;
    int quiet = 0, no_drill = 0, no_rot = 0, gumbel = 0;
    const char *losses = NULL, *steps = NULL, *model_path = NULL, *tools_path = NULL;
    const char *post_name = "linuxcnc";
    int no_post = 0, paper_tools = 0, manual_setup = 0, warm = 1;
    long rough_cells = 256, rough_ops = 30;
    const char *stream_to = NULL, *mach_path = NULL;
    double angle_tol = 0.5;
    double t_start = cnc_now();
    stages_t stg = {.t = t_start, .c = cpu_now()};
    stg.c0 = stg.c;
    mesh_read_opts_t ro;
    mesh_read_opts_default(&ro);
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = NULL;
        int rc = 0;
#define VAL()                                                                                      \
    do {                                                                                           \
        if (!(v = cli_value("plan", argc, argv, &i)))                                              \
            return 2;                                                                              \
    } while (0)
        if (cli_is_help(a)) {
            fputs(help, stdout);
            return 0;
        } else if (!strcmp(a, "-o") || !strcmp(a, "--output")) {
            VAL();
            dir = v;
        } else if (!strcmp(a, "--time")) {
            VAL();
            rc = cnc_parse_double(v, "--time", &seconds);
            if (rc == 0 && seconds <= 0)
                return cli_usage("plan", "--time must be > 0");
        } else if (!strcmp(a, "--iters")) {
            VAL();
            rc = cnc_parse_int(v, "--iters", 1, 100000000, &iters);
        } else if (!strcmp(a, "--seed")) {
            VAL();
            rc = cnc_parse_int(v, "--seed", 0, 2147483647, &seed);
        } else if (!strcmp(a, "--units")) {
            VAL();
            rc = mesh_units_parse(v, &ro.mm_per_unit);
        } else if (!strcmp(a, "--grid")) {
            VAL();
            rc = cnc_parse_int(v, "--grid", 16, 128, &grid);
            if (rc == 0 && grid % 16)
                return cli_usage("plan", "--grid %ld is not a multiple of 16", grid);
        } else if (!strcmp(a, "--steps")) {
            VAL();
            steps = v;
        } else if (!strcmp(a, "--losses")) {
            VAL();
            losses = v;
        } else if (!strcmp(a, "--w")) {
            VAL();
            rc = cnc_parse_double(v, "--w", &w);
            if (rc == 0 && w <= 0)
                return cli_usage("plan", "--w must be > 0");
        } else if (!strcmp(a, "--w-start")) {
            VAL();
            rc = cnc_parse_double(v, "--w-start", &w_start);
            if (rc == 0 && w_start < 0)
                return cli_usage("plan", "--w-start must be >= 0");
        } else if (!strcmp(a, "--lr")) {
            VAL();
            rc = cnc_parse_double(v, "--lr", &lr);
            if (rc == 0 && lr <= 0)
                return cli_usage("plan", "--lr must be > 0");
        } else if (!strcmp(a, "--res")) {
            VAL();
            rc = cnc_parse_res(v, &res);
        } else if (!strcmp(a, "--tools")) {
            VAL();
            tools_path = v;
        } else if (!strcmp(a, "--post")) {
            VAL();
            post_name = v;
        } else if (!strcmp(a, "--no-post")) {
            no_post = 1;
        } else if (!strcmp(a, "--stream")) {
            VAL();
            stream_to = v;
            char hb[256];
            int pt;
            if (modbus_parse_hostport(v, hb, sizeof hb, &pt) < 0)
                return cli_usage("plan", "--stream: %s", cnc_last_error());
        } else if (!strcmp(a, "--machine")) {
            VAL();
            mach_path = v;
        } else if (!strcmp(a, "--angle-tolerance")) {
            VAL();
            rc = cnc_parse_double(v, "--angle-tolerance", &angle_tol);
            if (rc == 0 && !(angle_tol >= 0 && angle_tol <= 45))
                return cli_usage("plan", "--angle-tolerance must be in 0..45 degrees");
        } else if (!strcmp(a, "--manual-setup")) {
            manual_setup = 1;
        } else if (!strcmp(a, "--warm-start")) {
            VAL();
            if (!strcmp(v, "rough"))
                warm = 1;
            else if (!strcmp(v, "none"))
                warm = 0;
            else
                return cli_usage("plan", "--warm-start '%s' must be rough or none", v);
        } else if (!strcmp(a, "--paper")) {
            warm = 0;
        } else if (!strcmp(a, "--rough-cells")) {
            VAL();
            rc = cnc_parse_int(v, "--rough-cells", 16, 512, &rough_cells);
        } else if (!strcmp(a, "--rough-ops")) {
            VAL();
            rc = cnc_parse_int(v, "--rough-ops", 1, MODEL_MAX_STEPS, &rough_ops);
        } else if (!strcmp(a, "--paper-tools")) {
            paper_tools = 1;
        } else if (!strcmp(a, "--model")) {
            VAL();
            model_path = v;
        } else if (!strcmp(a, "--no-drill")) {
            no_drill = 1;
        } else if (!strcmp(a, "--no-rotation")) {
            no_rot = 1;
        } else if (!strcmp(a, "--gumbel")) {
            gumbel = 1;
        } else if (!strcmp(a, "--quiet")) {
            quiet = 1;
        } else if (a[0] == '-' && a[1]) {
            return cli_usage("plan", "unknown option '%s'", a);
        } else if (!part_path) {
            part_path = a;
        } else {
            return cli_usage("plan", "unexpected argument '%s'", a);
        }
        if (rc < 0)
            return cli_fail("plan", rc);
#undef VAL
    }
    if (!part_path)
        return cli_usage("plan", "missing PART");
    if (!dir)
        return cli_usage("plan", "missing -o DIR");

    model_config_t mc;
    model_config_default(&mc);
    mc.enc.res = (int)grid;
    if (steps) {
        int nm, nd;
        char extra;
        if (sscanf(steps, "%d,%d%c", &nm, &nd, &extra) != 2 || nm < 0 || nd < 0 || nm + nd < 1 ||
            nm + nd > MODEL_MAX_STEPS)
            return cli_usage("plan", "--steps '%s' must be M,D with 1 <= M+D <= %d", steps,
                             MODEL_MAX_STEPS);
        mc.max_mill = nm;
        mc.max_drill = nd;
    }
    if (losses) {
        if (strspn(losses, "MDSC") != strlen(losses) || !*losses)
            return cli_usage("plan", "--losses '%s' must be letters of MDSC", losses);
        mc.loss_m = !!strchr(losses, 'M');
        mc.loss_d = !!strchr(losses, 'D');
        mc.loss_s = !!strchr(losses, 'S');
        mc.loss_c = !!strchr(losses, 'C');
    }
    if (w > 0)
        mc.w = w;
    if (lr > 0)
        mc.lr = lr;
    mc.use_drill = !no_drill;
    mc.use_rot = !no_rot;
    mc.gumbel = gumbel;

    mesh_t part = {0}, unit = {0}, result = {0};
    plan_t best = {0};
    int post_failed = 0, exit_status = 0;
    model_t *m = NULL;
    model_target_t *t = NULL;
    FILE *curve = NULL;
    char stem[256], p_plan[4096], p_mesh[4096], p_rep[4096], p_curve[4096], p_tmp[4200];
    mesh_stats_t mst;
    slot_tools_t slot_tools;
    memset(&slot_tools, 0, sizeof slot_tools);
    machfile_t mach;
    cJSON *extra = cJSON_CreateObject();
    int rc = mesh_read(part_path, &ro, &part, &mst);
    if (rc < 0)
        goto done;
    { /* a degenerate part: no grid could hold it (PLAN_MAX_SCALE, PLAN_MAX_MM) */
        double sz[3], diag = 0;
        for (int a = 0; a < 3; a++) {
            sz[a] = mst.bbmax[a] - mst.bbmin[a];
            diag += sz[a] * sz[a];
        }
        diag = sqrt(diag);
        if (!(diag >= 1.0 / PLAN_MAX_SCALE) || !(diag <= PLAN_MAX_MM)) {
            rc = cnc_error_set(CNC_EINVAL,
                               "%s: degenerate part: its bounding box is %g x %g x %g mm (the "
                               "diagonal must be %g mm to %g mm)",
                               part_path, sz[0], sz[1], sz[2], 1.0 / PLAN_MAX_SCALE, PLAN_MAX_MM);
            goto done;
        }
        const char *hint = mesh_units_hint(sz); /* under 2 mm or over 2 m: a unit mistake? */
        if (hint)
            fprintf(stderr, "cncnet plan: %s: %s\n", part_path, hint);
    }
    if (mach_path)
        rc = machfile_read(mach_path, &mach);
    else {
        char dirs[8192], mbuf[4096];
        cli_post_dirs(dirs, sizeof dirs, NULL);
        if (post_find_in_dirs(dirs, "default.machine", mbuf, sizeof mbuf))
            rc = machfile_read(mbuf, &mach);
        else
            machfile_default(&mach);
    }
    if (rc < 0)
        goto done;
    if (mkdir(dir, 0777) != 0) {
        struct stat st;
        if (stat(dir, &st) != 0 || !S_ISDIR(st.st_mode)) {
            rc = cnc_error_set(CNC_EIO, "%s: cannot create the output directory", dir);
            goto done;
        }
    }
    cnc_path_stem(part_path, stem, sizeof stem);
    snprintf(p_plan, sizeof p_plan, "%s/%s.plan.json", dir, stem);
    snprintf(p_mesh, sizeof p_mesh, "%s/%s.result.stl", dir, stem);
    snprintf(p_rep, sizeof p_rep, "%s/%s.report.json", dir, stem);
    snprintf(p_curve, sizeof p_curve, "%s/%s.curve.csv", dir, stem);
    if ((rc = plan_init_for_mesh(&best, &part, part_path, ro.mm_per_unit, 0)) < 0)
        goto done;
    char tools_buf[4096];
    int lenient = 0;
    if (model_path && !tools_path)
        paper_tools = 1; /* the checkpoint's own (normalised) tool set: see below */
    if (!tools_path && !paper_tools) { /* the same default library as `cncnet post` */
        char dirs[8192];
        cli_post_dirs(dirs, sizeof dirs, NULL);
        if (post_find_in_dirs(dirs, "default.tools", tools_buf, sizeof tools_buf)) {
            tools_path = tools_buf;
            lenient = 1;
        } else {
            no_post = 1; /* nothing to match the paper's normalised radii against */
        }
    }
    if (paper_tools && !tools_path)
        no_post = 1;
    if (tools_path && (rc = tools_from_library(tools_path, &best, &mc, lenient, &slot_tools)) < 0)
        goto done;
    /* the plan's tools are the model's tool set */
    best.n_mill_tools = mc.n_mill_tools;
    best.n_drill_tools = mc.n_drill_tools;
    memcpy(best.mill_radii, mc.mill_radii, sizeof best.mill_radii);
    memcpy(best.drill_radii, mc.drill_radii, sizeof best.drill_radii);
    if (mesh_alloc(&unit, part.nv, part.nt) < 0) {
        rc = CNC_ENOMEM;
        goto done;
    }
    memcpy(unit.v, part.v, (size_t)part.nv * 3 * sizeof *unit.v);
    memcpy(unit.t, part.t, (size_t)part.nt * 3 * sizeof *unit.t);
    norm_mesh_to_unit(&best.norm, &unit);
    if (model_path) { /* fine-tune a pretrained model */
        if ((rc = model_load(model_path, &m)) < 0)
            goto done;
        if (!tools_path) { /* its tool set is normalised, so no library tool matches it */
            const model_config_t *kc = model_config(m);
            mc.n_mill_tools = kc->n_mill_tools;
            mc.n_drill_tools = kc->n_drill_tools;
            memcpy(mc.mill_radii, kc->mill_radii, sizeof mc.mill_radii);
            memcpy(mc.drill_radii, kc->drill_radii, sizeof mc.drill_radii);
            best.n_mill_tools = mc.n_mill_tools;
            best.n_drill_tools = mc.n_drill_tools;
            memcpy(best.mill_radii, mc.mill_radii, sizeof best.mill_radii);
            memcpy(best.drill_radii, mc.drill_radii, sizeof best.drill_radii);
        }
        if ((rc = model_check_compatible(m, &mc)) < 0 || (rc = model_set_options(m, &mc)) < 0) {
            char msg[1024];
            snprintf(msg, sizeof msg, "%s", cnc_last_error());
            rc = cnc_error_set(CNC_EINVAL, "%s: %s", model_path, msg);
            goto done;
        }
    } else if (!(m = model_new(&mc, (uint64_t)seed))) {
        rc = CNC_ENOMEM;
        goto done;
    }
    if (!(t = model_target_new(m, &unit, best.stock_half))) {
        rc = CNC_ENOMEM;
        goto done;
    }
    if (model_target_n_inside(t) == 0) { /* an open mesh, or a sheet: nothing to carve to */
        rc = cnc_error_set(CNC_EINVAL,
                           "%s: the mesh is not solid: no cell of the %ld^3 grid is inside it "
                           "(%d boundary edges, %d non-manifold; see cncnet info)",
                           part_path, grid, mst.n_boundary_edges, mst.n_nonmanifold_edges);
        goto done;
    }
    /* what the machine can reach: the tool assemblies (with a library) and the workholding */
    rough_fixture_t fixture;
    model_limits_t limits;
    memset(&limits, 0, sizeof limits);
    rough_fixture_from(&mach, best.stock_half, best.norm.scale, &fixture);
    limits.floor_z[0] = fixture.floor_z[0];
    limits.floor_z[1] = fixture.floor_z[1];
    rough_tool_t rtools[MODEL_MAX_TOOLS];
    int have_tools = tools_path && slot_tools.n_mill == mc.n_mill_tools &&
                     slot_tools.n_drill == mc.n_drill_tools;
    if (have_tools) {
        for (int i = 0; i < slot_tools.n_mill; i++) {
            rough_tool_from(&slot_tools.mill[i], best.norm.scale, &rtools[i]);
            limits.mill_reach[i] =
                (slot_tools.mill[i].stickout - ROUGH_ASSEMBLY_CLEAR_MM) * best.norm.scale;
        }
        for (int i = 0; i < slot_tools.n_drill; i++)
            limits.drill_reach[i] =
                (slot_tools.drill[i].stickout - ROUGH_ASSEMBLY_CLEAR_MM) * best.norm.scale;
    }
    limits.use = 1;
    model_target_set_limits(t, &limits);
    if (have_tools) { /* each operation records its slot's library tool, so that the post uses
                       * that assembly (a long-reach mill and a short one share a radius) */
        int mill_no[MODEL_MAX_TOOLS], drill_no[MODEL_MAX_TOOLS];
        for (int i = 0; i < slot_tools.n_mill; i++)
            mill_no[i] = slot_tools.mill[i].number;
        for (int i = 0; i < slot_tools.n_drill; i++)
            drill_no[i] = slot_tools.drill[i].number;
        if ((rc = model_target_set_tool_numbers(t, mill_no, slot_tools.n_mill, drill_no,
                                                slot_tools.n_drill)) < 0)
            goto done;
    }
    stage_mark(&stg, "setup");
    /* --time bounds the whole run (docs/training.md, "The time budget"): one deadline from the
     * start; the final stages get a reserve estimated from --res (CPU seconds, made wall seconds
     * by this run's wall/CPU ratio so far), the warm start half of what is left (at least a
     * fifth of --time), training the rest */
    double deadline = iters ? 0 : t_start + seconds;
    int n_ops_est = 8; /* the plan's operations: a guess until the warm start has its passes */
    double tail_cpu = tail_cpu_estimate(&best, mst.area, (int)res, n_ops_est);
    double wall_per_cpu = fmin(4, fmax(0.5, (cnc_now() - t_start) / fmax(1e-3, cpu_now() - stg.c0)));
    double reserve = tail_cpu * wall_per_cpu;
    if (deadline > 0 && !quiet && cnc_now() + reserve > deadline)
        fprintf(stderr, "cncnet plan: --time %g: the result mesh and metrics at --res %ld alone "
                        "need about %.0f s here: the run will take longer (a lower --res is "
                        "faster)\n", seconds, res, reserve);
    rough_report_t rrep;
    memset(&rrep, 0, sizeof rrep);
    double t_rough = 0;
    int n_rough = 0;
    if (warm && mc.use_mill) { /* the classical roughing plan the network learns corrections to */
        double t0 = cnc_now();
        rough_opts_t rop;
        rough_opts_default(&rop);
        rop.cells = (int)rough_cells;
        rop.max_ops = (int)rough_ops;
        if (rop.max_ops + (mc.use_drill ? mc.max_drill : 0) > MODEL_MAX_STEPS)
            rop.max_ops = MODEL_MAX_STEPS - (mc.use_drill ? mc.max_drill : 0);
        rop.rotations = mc.use_rot;
        rop.tools = have_tools ? rtools : NULL;
        rop.fixture = &fixture;
        rop.report = &rrep;
        if (deadline > 0) {
            double left = deadline - reserve - cnc_now();
            rop.deadline = cnc_now() + fmax(0.5 * left, 0.2 * seconds);
        }
        machine_op_t *rops = NULL;
        int *slots = NULL, nr = 0;
        const model_config_t *kc = model_config(m);
        if ((rc = rough_plan(&unit, best.stock_half, kc->mill_radii, kc->n_mill_tools, &rop,
                             kc->n_path, &rops, &slots, &nr)) < 0)
            goto done;
        rc = model_target_set_prior(t, m, rops, slots, nr);
        rough_ops_free(rops, nr);
        free(slots);
        if (rc < 0)
            goto done;
        model_zero_mill_outputs(m);
        n_rough = nr;
        t_rough = cnc_now() - t0;
        if (!quiet)
            fprintf(stderr, "cncnet plan: warm start: %d roughing operations (%.1f s)%s\n", nr,
                    t_rough, rrep.timed_out ? ", stopped by the time budget" : "");
        if (rrep.left_cells > 0) { /* material no tool assembly reaches */
            double sc = best.norm.scale, lo[3], hi[3];
            cJSON *lf = cJSON_CreateObject(), *dirs = cJSON_CreateArray();
            norm_to_mm(&best.norm, rrep.left_lo, lo);
            norm_to_mm(&best.norm, rrep.left_hi, hi);
            cJSON_AddNumberToObject(lf, "volume_mm3", rrep.left_volume / (sc * sc * sc));
            cJSON_AddItemToObject(lf, "box_min_mm", cJSON_CreateDoubleArray(lo, 3));
            cJSON_AddItemToObject(lf, "box_max_mm", cJSON_CreateDoubleArray(hi, 3));
            cJSON_AddNumberToObject(lf, "max_depth_mm", rrep.left_depth / sc);
            for (int k = 0; k < 6; k++)
                if (rrep.left_dirs & (1 << k))
                    cJSON_AddItemToArray(dirs, cJSON_CreateString(rough_dir_name(k)));
            cJSON_AddItemToObject(lf, "directions", dirs);
            cJSON_AddItemToObject(extra, "left_for_reach", lf);
            fprintf(stderr, "cncnet plan: %s: %.4g mm^3 of stock left where no tool reaches "
                            "(from %g,%g,%g to %g,%g,%g mm; left_for_reach in the report)\n",
                    part_path, rrep.left_volume / (sc * sc * sc), lo[0], lo[1], lo[2], hi[0],
                    hi[1], hi[2]);
        }
        cJSON_AddBoolToObject(extra, "rough_timed_out", rrep.timed_out);
        cJSON_AddNumberToObject(extra, "rough_skipped_tools", rrep.skipped_tools);
        stage_mark(&stg, "warm_start");
    }
    cnc_tmp_path(p_tmp, sizeof p_tmp, p_curve);
    curve = fopen(p_tmp, "w");
    if (!curve) {
        rc = cnc_error_set(CNC_EIO, "%s: cannot create", p_curve);
        goto done;
    }
    prog_t pg = {quiet, isatty(2), 0};
    /* training: up to the deadline less the reserve, now for the warm start's passes and a few
     * drilling steps */
    n_ops_est = n_rough + 2;
    tail_cpu = tail_cpu_estimate(&best, mst.area, (int)res, n_ops_est);
    wall_per_cpu = fmin(4, fmax(0.5, (cnc_now() - t_start) / fmax(1e-3, cpu_now() - stg.c0)));
    reserve = tail_cpu * wall_per_cpu;
    trainer_opts_t to = {.iters = iters, .deadline = deadline > 0 ? deadline - reserve : 0,
                         .seed = (uint64_t)seed, .eval_every = 1, .stop = &stop_flag,
                         .progress = progress, .ctx = &pg, .curve = curve, .w_start = w_start};
    if (deadline > 0 && to.deadline <= cnc_now())
        to.deadline = cnc_now() + 1e-3; /* no time: the initial inference only */
    struct sigaction sa, old;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_sigint;
    sigaction(SIGINT, &sa, &old);
    trainer_progress_t pr;
    if (!quiet)
        fprintf(stderr, "cncnet plan: %s, %zu parameters, grid %ld^3, %s\n", part_path,
                model_num_params(m), grid, iters ? "fixed iterations" : "time budget");
    int trc = trainer_fit(m, t, &best, &to, &pr);
    sigaction(SIGINT, &old, NULL);
    if (pg.tty && !quiet)
        fprintf(stderr, "\n");
    fclose(curve);
    curve = NULL;
    if (trc < 0 && trc != CNC_EINTR) {
        rc = trc;
        remove(p_tmp);
        goto done;
    }
    if ((rc = cnc_rename_commit(p_tmp, p_curve)) < 0)
        goto done;
    stage_mark(&stg, "train");
    /* orientations within --angle-tolerance of each other merge, and near 0/±90/180 become
     * exact, before the plan is written and carved (canon.h) */
    if ((rc = canon_snap_plan(&best, angle_tol)) < 0)
        goto done;
    if ((rc = plan_write(p_plan, &best)) < 0)
        goto done;
    /* carve and judge the plan as the file has it: JSON keeps 15 significant digits when they
     * read back within an ulp, so `cncnet carve NAME.plan.json` then gives these figures exactly */
    plan_free(&best);
    if ((rc = plan_read(p_plan, &best)) < 0)
        goto done;
    if ((rc = plan_carve_mesh(&best, (int)res, &result)) < 0)
        goto done;
    { /* simplified to the default tolerance exactly as `cncnet carve NAME.plan.json` does
       * (mesh_decimate.h); the full mesh is `cncnet carve ... --tolerance 0` */
        double ssz[3];
        plan_stock_size_mm(&best, ssz);
        if (mesh_simplify_result(&result, -1, fmax(ssz[0], fmax(ssz[1], ssz[2])) / (double)res,
                                 NULL) != 0 && !quiet)
            fprintf(stderr, "cncnet plan: result mesh: %s: writing every triangle\n",
                    cnc_last_error());
    }
    if ((rc = mesh_write(p_mesh, &result, 0)) < 0)
        goto done;
    /* judge the mesh as written (float32 STL, welded on reading), exactly what
     * `cncnet eval PART NAME.result.stl` and `cncnet carve` + `eval` see */
    mesh_free(&result);
    if ((rc = mesh_read(p_mesh, NULL, &result, NULL)) < 0)
        goto done;
    stage_mark(&stg, "result_mesh");
    metrics_opts_t mo;
    metrics_opts_default(&mo);
    metrics_t mt;
    if ((rc = metrics_eval(&part, &result, &mo, &mt)) < 0)
        goto done;
    stage_mark(&stg, "metrics");
    cJSON_AddNumberToObject(extra, "gouges_refused", (double)model_target_gouges_refused(t));
    if (!no_post && best.n_ops == 0) { /* nothing to machine: a program would only be a header */
        fprintf(stderr, "cncnet plan: %s: no operation improves on the stock with these tools "
                        "(IoU %.4f): no G-code written\n", part_path, mt.iou);
        no_post = 1;
        char stale[4200]; /* a program from an earlier run would not be this plan's */
        snprintf(stale, sizeof stale, "%s/%s.nc", dir, stem);
        remove(stale);
        snprintf(stale, sizeof stale, "%s/%s.tbl", dir, stem);
        remove(stale);
    }
    if (!no_post) { /* NAME.nc and NAME.tbl through the post-processor, same options */
        char p_nc[4096];
        snprintf(p_nc, sizeof p_nc, "%s/%s.nc", dir, stem);
        char *pargv[14];
        int pc = 0;
        pargv[pc++] = "post";
        pargv[pc++] = p_plan;
        pargv[pc++] = "--post";
        pargv[pc++] = (char *)post_name;
        if (tools_path) {
            pargv[pc++] = "--tools";
            pargv[pc++] = (char *)tools_path;
        }
        if (manual_setup)
            pargv[pc++] = "--manual-setup";
        if (mach_path) {
            pargv[pc++] = "--machine";
            pargv[pc++] = (char *)mach_path;
        }
        pargv[pc++] = "-o";
        pargv[pc++] = p_nc;
        pargv[pc++] = "--quiet";
        pargv[pc] = NULL;
        int prc = cmd_post(pc, pargv);
        if (prc != 0) { /* a finding about the plan (e.g. a rotation the machine cannot
                         * index to), not a failure of the run: everything else is written */
            fprintf(stderr, "cncnet plan: %s: the plan, mesh and report are written, but not the "
                            "G-code (see the message above; --manual-setup turns unreachable "
                            "rotations into set-up stops, --no-post skips the G-code)\n", p_plan);
            post_failed = 1;
        }
    }
    stage_mark(&stg, "post");
    /* the report last, so that it has the time of every stage (the stream is not counted) */
    time_summary(&stg, iters ? 0 : seconds, reserve, cnc_now() - t_start,
                 warm && mc.use_mill ? &rrep : NULL, &pr, quiet, extra);
    if ((rc = write_report(p_rep, &mt, cnc_now() - t_start, best.n_ops, pr.iter, pr.best_iou,
                           part_path, (uint64_t)seed, extra)) < 0)
        goto done;
    if (stream_to && !no_post && !post_failed) { /* send the program to a controller */
        char p_nc[4096], host[256], port[16];
        int pnum = 0;
        snprintf(p_nc, sizeof p_nc, "%s/%s.nc", dir, stem);
        if ((rc = modbus_parse_hostport(stream_to, host, sizeof host, &pnum)) < 0)
            goto done;
        snprintf(port, sizeof port, "%d", pnum);
        char *sargv[] = {"stream", p_nc, "--host", host, "--port", port, "--start", NULL};
        int src = cmd_stream(7, sargv);
        if (src != 0 && exit_status == 0)
            exit_status = src;
    }
    if (!quiet)
        printf("%s: %d ops after %ld iterations (%.0f s): iou %.4f f1 %.4f cd %.4f nc %.4f -> %s\n",
               part_path, best.n_ops, pr.iter, pr.seconds, mt.iou, mt.f1, mt.cd, mt.nc, dir);
    if (trc == CNC_EINTR) {
        fprintf(stderr, "cncnet plan: interrupted; the best plan so far is written\n");
        rc = CNC_EINTR;
    }
    if (post_failed && rc == 0)
        exit_status = 1;
done:
    cJSON_Delete(extra);
    if (curve)
        fclose(curve);
    model_target_free(t);
    model_free(m);
    plan_free(&best);
    mesh_free(&part);
    mesh_free(&unit);
    mesh_free(&result);
    if (rc == CNC_EINTR)
        return 130;
    return rc < 0 ? cli_fail("plan", rc) : exit_status;
}
