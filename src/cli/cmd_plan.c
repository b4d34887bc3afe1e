/* cmd_plan.c — `cncnet plan PART -o DIR`: learn the operations that carve one part (zero-shot:
 * the model is trained on this part alone, CNC-Net §4.3), keep the best plan, and write the plan,
 * the machined part, a metrics report and the training curve. The work is the plan job
 * (job.h); this file parses the options into it and prints what it reports. */
#include "cli.h"
#include "job/job.h"
#include "mesh/mesh.h"
#include "modbus/regmap.h"
#include "post/canon.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static const char *help =
    "usage: cncnet plan PART -o DIR [--time S] [--iters N] [--seed N] [--units U]\n"
    "                   [--model CKPT | --pretrained | --no-model]\n"
    "                   [--quiet] [--grid N] [--steps M,D] [--no-drill] [--no-rotation] [--gumbel]\n"
    "                   [--losses MDSC] [--w W] [--lr LR] [--res N] [--tools F] [--post NAME]\n"
    "                   [--warm-start rough|none] [--no-holes] [--no-finish] [--no-tail] [--paper]\n\n"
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
    "  NAME.nc NAME.tbl  the G-code and its tool table (cncnet post, unless --no-post)\n"
    "  NAME.png          the target and the machined part coloured by deviation (mm), 4 views\n"
    "  NAME.paths.png    the program's toolpaths, one panel per set-up and orientation\n"
    "  NAME.ops.png      one panel per operation: its path and the shape after it\n"
    "  NAME.curve.png    the training curve (loss terms, IoU)\n"
    "  NAME.report.html  one self-contained page: figures, pictures, set-up sheet, tools\n"
    "                    (the pictures unless --no-pictures; docs/render.md)\n\n"
    "options:\n"
    "  -o DIR          output directory (created if missing)\n"
    "  --time S        wall-clock budget of the whole run in seconds (default 300): the\n"
    "                  warm start, training and the final stages share it (docs/training.md)\n"
    "  --iters N       run exactly N iterations (wins over --time; with --seed it reproduces\n"
    "                  a run exactly for the same thread count); --iters 0 trains nothing\n"
    "                  and writes the warm start's roughing plan exactly, then the holes\n"
    "                  and finishing passes unless --no-holes --no-finish (with --paper, the\n"
    "                  untrained network's inference)\n"
    "  --tools FILE    tool library (the post's format): the radius decoders choose among its\n"
    "                  mills and drills (default: default.tools from the post folders, as\n"
    "                  `cncnet post`, skipping tools smaller than one training voxel; with\n"
    "                  --tools such a tool is refused)\n"
    "  --paper-tools   the paper's normalised tool sets instead (milling radii 0.025-0.1,\n"
    "                  drilling 0.01-0.04 of the bounding-box diagonal); implies --no-post\n"
    "  --post NAME     also write NAME.nc and NAME.tbl with this dialect (default linuxcnc;\n"
    "                  see cncnet post --help)\n"
    "  --no-post       do not write G-code\n"
    "  --no-check      no dry run of the G-code written (by default the simulator checks it,\n"
    "                  as `cncnet sim NAME.nc --plan NAME.plan.json` does: program_check in\n"
    "                  the report; errors make the exit status 1)\n"
    "  --no-pictures   do not draw the pictures and the HTML report\n"
    "  --stream HOST:PORT  upload NAME.nc to a Modbus controller and start it (cncnet stream;\n"
    "                  [::1]:1502 for IPv6); its exit status becomes plan's\n"
    "  --machine FILE  machine file (default: default.machine from the post folders, as\n"
    "                  `cncnet post`): its workholding and set-ups bound what the plan may cut\n"
    "  --angle-tolerance DEG  merge orientations within DEG of each other and snap those\n"
    "                  within DEG of 0/+-90/180 before the plan is written (default 0.5)\n"
    "  --ramp-angle DEG, --material NAME, --materials FILE, --engagement F  passed to the\n"
    "                  post (cncnet post --help): entry ramps (default 3 deg) and feeds and\n"
    "                  speeds from a material's cutting data (default: the tool file's)\n"
    "  --no-rest       passed to the post: milling passes from the stock top along the whole\n"
    "                  path, not from the material the operations before left\n"
    "  --no-light      passed to the post: no deeper light passes (docs/posts.md)\n"
    "  --manual-setup  passed to the post: a rotation the machine cannot index to becomes an M0\n"
    "                  set-up stop instead of an error\n"
    "  --model CKPT    fine-tune a pretrained model (cncnet train: float32, or --export-fp16's\n"
    "                  weights-only float16) instead of starting from scratch; its grid\n"
    "                  (and, with --tools, its tool set) must match; without --tools the plan\n"
    "                  uses its normalised tool set and no G-code is written\n"
    "  --pretrained    start from the shipped model, samples/pretrained.ckpt (or $CNCNET_MODEL;\n"
    "                  setting it asks for it too, 'none' for no model) when its grid and tool\n"
    "                  set fit the plan's (it was trained on --paper-tools' set, --grid 64),\n"
    "                  else say why and start from scratch (default: from scratch)\n"
    "  --no-model      from scratch, whatever $CNCNET_MODEL says\n"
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
    "  --rough-ops N   at most N roughing operations (default: the network trains on as\n"
    "                  many as the time budget affords, 30 to 108, 30 with --iters, and\n"
    "                  the warm start's other passes follow them, untrained)\n"
    "  --no-tail       without --rough-ops: machine only the passes the network trains on\n"
    "  --no-holes      do not drill or mill the part's cylindrical holes on their own axes\n"
    "                  (by default each hole found in the mesh is drilled with the library\n"
    "                  drill of its diameter, or milled; docs/drilling.md)\n"
    "  --no-finish     no wall-finishing passes after training (default: contours of the\n"
    "                  part's exact shadow at each level take the walls' sliver off with the\n"
    "                  mills, within the --time budget; docs/finishing.md)\n"
    "  --paper         the paper's configuration: --warm-start none --no-holes --no-finish\n"
    "  --lr LR         Adam learning rate (default 1e-4)\n"
    "  --gumbel        straight-through Gumbel tool choice in training (default: softmax)\n"
    "  --res N         lattice cells of the result mesh along the longest side (default 256)\n"
    "  --quiet         no progress output\n\n"
    "Progress goes to stderr: a live line on a terminal, a line every 10 s otherwise. SIGINT\n"
    "(Ctrl-C) stops training and writes the best plan so far (exit status 130).\n"
    "When no operation improves on the stock (every feature is smaller than the tools), the\n"
    "plan has no operations and no G-code is written (a line on stderr says so; exit 0).\n"
    "exit status: 0 done, 1 everything written but the G-code (the post refused the plan,\n"
    "e.g. a rotation the machine cannot reach) or a program the dry run finds errors in,\n"
    "2 bad part or option, 3 I/O failure,\n"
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

/* What the command prints of the job: its notes, the training progress, the upload's output
 * (as `cncnet stream` prints it), and SIGINT caught while training. */
typedef struct {
    prog_t pg;
    cli_stream_ctx_t sx;
    int stream_status;       /* `cncnet stream`'s exit status for the upload */
    struct sigaction old;
} plan_ui_t;

static void on_event(void *ctx, const job_event_t *e)
{
    plan_ui_t *u = ctx;
    struct sigaction sa;
    switch (e->kind) {
    case JOB_EV_NOTE:
        fprintf(stderr, "cncnet %s: %s\n", e->cmd, e->text);
        break;
    case JOB_EV_TRAIN_BEGIN: /* Ctrl-C stops training and keeps the best plan so far */
        memset(&sa, 0, sizeof sa);
        sa.sa_handler = on_sigint;
        sigaction(SIGINT, &sa, &u->old);
        break;
    case JOB_EV_TRAIN:
        progress(&u->pg, e->train);
        break;
    case JOB_EV_TRAIN_END:
        sigaction(SIGINT, &u->old, NULL);
        if (u->pg.tty && !u->pg.quiet)
            fprintf(stderr, "\n");
        break;
    case JOB_EV_STREAM_BEGIN:
        signal(SIGPIPE, SIG_IGN); /* a controller that hangs up is an error, not a death */
        cli_stream_begin(e->path, e->crc32, e->bytes);
        break;
    case JOB_EV_STREAM:
        cli_stream_progress(&u->sx, e->stream);
        break;
    case JOB_EV_STREAM_END:
        u->stream_status = e->stream_result
                               ? cli_stream_finish(e->stream_opts, &u->sx, e->rc, e->stream_result)
                               : cli_fail("stream", e->rc);
        break;
    }
}

/* Whether plan starts from the shipped model when neither --pretrained nor --no-model is given:
 * 0, because on the parts measured (docs/training.md, "Producing the pretrained model") it
 * did not plan better than a fresh network with the same iterations. */
#define PLAN_PRETRAINED_DEFAULT 0

/* The shipped model plan starts from, or NULL: $CNCNET_MODEL (a path; "none": no model) asks
 * for one as --pretrained does, whose default is samples/pretrained.ckpt of the source tree the
 * binary was built in (BIN/../samples, as the post folders are BIN/../posts). choice: the
 * command line's --pretrained (1), --no-model (0) or neither (-1). */
static const char *pretrained_path(int choice, char *buf, size_t n)
{
    const char *env = getenv("CNCNET_MODEL");
    if (choice == 0 || (env && !strcmp(env, "none")))
        return NULL;
    if (env && *env) {
        snprintf(buf, n, "%s", env);
        return buf;
    }
    char exe[2048] = "";
    ssize_t L = readlink("/proc/self/exe", exe, sizeof exe - 1);
    char *s = L > 0 ? (exe[L] = 0, strrchr(exe, '/')) : NULL;
    if (!s)
        return choice == 1 ? "samples/pretrained.ckpt" : NULL;
    *s = 0;
    snprintf(buf, n, "%s/../samples/pretrained.ckpt", exe);
    if (choice == 1) /* asked for: a missing file is said, by the job */
        return buf;
    return PLAN_PRETRAINED_DEFAULT && access(buf, R_OK) == 0 ? buf : NULL;
}

int cmd_plan(int argc, char **argv)
{
    plan_job_t job; /* the options go straight into the job, with its defaults */
    job_plan_default(&job);
    double w = -1, lr = -1;
    long seed = 1, grid = 64;
    int no_drill = 0, no_rot = 0, gumbel = 0;
    int model_choice = -1; /* --pretrained 1, --no-model 0, neither -1 */
    const char *losses = NULL, *steps = NULL;
    char stream_host[256];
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
            job.dir = v;
        } else if (!strcmp(a, "--time")) {
            VAL();
            rc = cnc_parse_double(v, "--time", &job.seconds);
            if (rc == 0 && job.seconds <= 0)
                return cli_usage("plan", "--time must be > 0");
        } else if (!strcmp(a, "--iters")) {
            VAL();
            rc = cnc_parse_int(v, "--iters", 0, 100000000, &job.iters);
            job.no_train = rc == 0 && job.iters == 0; /* the warm start's plan, untrained */
        } else if (!strcmp(a, "--seed")) {
            VAL();
            rc = cnc_parse_int(v, "--seed", 0, 2147483647, &seed);
        } else if (!strcmp(a, "--units")) {
            VAL();
            rc = mesh_units_parse(v, &job.mm_per_unit);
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
            rc = cnc_parse_double(v, "--w-start", &job.w_start);
            if (rc == 0 && job.w_start < 0)
                return cli_usage("plan", "--w-start must be >= 0");
        } else if (!strcmp(a, "--lr")) {
            VAL();
            rc = cnc_parse_double(v, "--lr", &lr);
            if (rc == 0 && lr <= 0)
                return cli_usage("plan", "--lr must be > 0");
        } else if (!strcmp(a, "--res")) {
            VAL();
            rc = cnc_parse_res(v, &job.res);
        } else if (!strcmp(a, "--tools")) {
            VAL();
            job.tools_path = v;
        } else if (!strcmp(a, "--post")) {
            VAL();
            job.post_name = v;
        } else if (!strcmp(a, "--no-post")) {
            job.no_post = 1;
        } else if (!strcmp(a, "--no-check")) {
            job.no_check = 1;
        } else if (!strcmp(a, "--no-pictures")) {
            job.no_pictures = 1;
        } else if (!strcmp(a, "--stream")) {
            VAL();
            /* parsed once, here: a bad address is a usage error before any work */
            if (modbus_parse_hostport(v, stream_host, sizeof stream_host, &job.stream_port) < 0)
                return cli_usage("plan", "--stream: %s", cnc_last_error());
            if (job.stream_port < 1) /* port 0 listens anywhere but connects nowhere */
                return cli_usage("plan", "--stream %s: the port must be 1..65535", v);
            job.stream_host = stream_host;
        } else if (!strcmp(a, "--machine")) {
            VAL();
            job.machine_path = v;
        } else if (!strcmp(a, "--angle-tolerance")) {
            VAL();
            rc = cnc_parse_double(v, "--angle-tolerance", &job.angle_tol);
            if (rc == 0 && !(job.angle_tol >= 0 && job.angle_tol <= 45))
                return cli_usage("plan", "--angle-tolerance must be in 0..45 degrees");
        } else if (!strcmp(a, "--manual-setup")) {
            job.manual_setup = 1;
        } else if (!strcmp(a, "--no-rest")) {
            job.no_rest = 1;
        } else if (!strcmp(a, "--no-light")) {
            job.no_light = 1;
        } else if (!strcmp(a, "--ramp-angle")) {
            VAL();
            rc = cnc_parse_double(v, "--ramp-angle", &job.ramp_deg);
            if (rc == 0 && !(job.ramp_deg >= 0 && job.ramp_deg <= CANON_RAMP_MAX_DEG))
                return cli_usage("plan", "--ramp-angle must be in 0..%g degrees",
                                 CANON_RAMP_MAX_DEG);
        } else if (!strcmp(a, "--material")) {
            VAL();
            job.material = v;
        } else if (!strcmp(a, "--materials")) {
            VAL();
            job.materials_path = v;
        } else if (!strcmp(a, "--engagement")) {
            VAL();
            rc = cnc_parse_double(v, "--engagement", &job.engagement);
            if (rc == 0 && !(job.engagement >= 0.05 && job.engagement <= 1))
                return cli_usage("plan", "--engagement must be a fraction of the diameter in "
                                         "0.05..1");
        } else if (!strcmp(a, "--warm-start")) {
            VAL();
            if (!strcmp(v, "rough"))
                job.warm = 1;
            else if (!strcmp(v, "none"))
                job.warm = 0;
            else
                return cli_usage("plan", "--warm-start '%s' must be rough or none", v);
        } else if (!strcmp(a, "--no-holes")) {
            job.holes = 0;
        } else if (!strcmp(a, "--paper")) {
            job.warm = 0;
            job.holes = 0;
            job.finish = 0;
        } else if (!strcmp(a, "--no-finish")) {
            job.finish = 0;
        } else if (!strcmp(a, "--no-tail")) {
            job.no_tail = 1;
        } else if (!strcmp(a, "--rough-cells")) {
            VAL();
            rc = cnc_parse_int(v, "--rough-cells", 16, 512, &job.rough_cells);
        } else if (!strcmp(a, "--rough-ops")) {
            VAL();
            rc = cnc_parse_int(v, "--rough-ops", 1, MODEL_MAX_STEPS, &job.rough_ops);
        } else if (!strcmp(a, "--paper-tools")) {
            job.paper_tools = 1;
        } else if (!strcmp(a, "--model")) {
            VAL();
            job.model_path = v;
        } else if (!strcmp(a, "--pretrained")) {
            model_choice = 1;
        } else if (!strcmp(a, "--no-model")) {
            model_choice = 0;
        } else if (!strcmp(a, "--no-drill")) {
            no_drill = 1;
        } else if (!strcmp(a, "--no-rotation")) {
            no_rot = 1;
        } else if (!strcmp(a, "--gumbel")) {
            gumbel = 1;
        } else if (!strcmp(a, "--quiet")) {
            job.quiet = 1;
        } else if (a[0] == '-' && a[1]) {
            return cli_usage("plan", "unknown option '%s'", a);
        } else if (!job.part_path) {
            job.part_path = a;
        } else {
            return cli_usage("plan", "unexpected argument '%s'", a);
        }
        if (rc < 0)
            return cli_fail("plan", rc);
#undef VAL
    }
    if (!job.part_path)
        return cli_usage("plan", "missing PART");
    if (!job.dir)
        return cli_usage("plan", "missing -o DIR");

    /* the model and training options */
    job.mc.enc.res = (int)grid;
    if (steps) {
        int nm, nd;
        char extra;
        if (sscanf(steps, "%d,%d%c", &nm, &nd, &extra) != 2 || nm < 0 || nd < 0 || nm + nd < 1 ||
            nm + nd > MODEL_MAX_STEPS)
            return cli_usage("plan", "--steps '%s' must be M,D with 1 <= M+D <= %d", steps,
                             MODEL_MAX_STEPS);
        job.mc.max_mill = nm;
        job.mc.max_drill = nd;
    }
    if (losses) {
        if (strspn(losses, "MDSC") != strlen(losses) || !*losses)
            return cli_usage("plan", "--losses '%s' must be letters of MDSC", losses);
        job.mc.loss_m = !!strchr(losses, 'M');
        job.mc.loss_d = !!strchr(losses, 'D');
        job.mc.loss_s = !!strchr(losses, 'S');
        job.mc.loss_c = !!strchr(losses, 'C');
    }
    if (w > 0)
        job.mc.w = w;
    if (lr > 0)
        job.mc.lr = lr;
    job.mc.use_drill = !no_drill;
    job.mc.use_rot = !no_rot;
    job.mc.gumbel = gumbel;

    if (job.model_path && model_choice == 0)
        return cli_usage("plan", "--model and --no-model contradict each other");
    char model_buf[4200];
    if (!job.model_path)
        job.pretrained_path = pretrained_path(model_choice, model_buf, sizeof model_buf);

    job.seed = (uint64_t)seed;
    char dirs[8192]; /* the post folders, as `cncnet post` without --post-dir */
    cli_post_dirs(dirs, sizeof dirs, NULL);
    job.post_dirs = dirs;
    job.stop = &stop_flag;
    /* plan --stream prints what `cncnet stream` prints, whatever --quiet says */
    plan_ui_t ui = {.pg = {job.quiet, isatty(2), 0}, .sx = {.tty = isatty(2), .last_state = -1}};
    job.event = on_event;
    job.ctx = &ui;

    plan_job_result_t r;
    int rc = job_plan_run(&job, &r);
    if (rc == CNC_EINTR)
        return 130;
    if (rc < 0)
        return cli_fail("plan", rc);
    if (!job.quiet)
        printf("%s: %d ops after %ld iterations (%.0f s): iou %.4f f1 %.4f cd %.4f nc %.4f -> %s\n",
               job.part_path, r.n_ops, r.iters, r.train_seconds, r.mt.iou, r.mt.f1, r.mt.cd,
               r.mt.nc, job.dir);
    /* an interrupt after the training (in the post, the check or the pictures, which run to
     * their end) is still one: exit 130 with everything written */
    if (r.interrupted || stop_flag) {
        fprintf(stderr, "cncnet plan: interrupted; the best plan so far is written\n");
        return 130;
    }
    if (r.post_failed)
        return 1; /* everything written but the G-code */
    if (r.program_errors > 0)
        return 1; /* a program the dry run finds errors in (told on stderr) */
    return r.streamed ? ui.stream_status : 0;
}
