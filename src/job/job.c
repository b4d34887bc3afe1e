/* job.c — `cncnet plan`'s learning job (job.h): learn the operations that carve one part
 * (zero-shot: the model is trained on this part alone, CNC-Net §4.3), keep the best plan, and
 * write the plan, the machined part, a metrics report and the training curve; then the G-code
 * through the post job (post_run) and, if asked, the upload to a controller (stream_program).
 * What the command line used to do itself: it now only parses options and prints the events. */
#include "job/job.h"
#include "mesh/mesh.h"
#include "mesh/mesh_decimate.h"
#include "plan/plan.h"
#include "plan/finish.h"
#include "plan/rough.h"
#include "post/post.h"
#include "render/render.h"
#include "sim/gcode.h"
#include "sim/sim.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "voxel/norm.h"
#include "workcell/workcell.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

void job_plan_default(plan_job_t *job)
{
    /* the defaults `cncnet plan --help` gives */
    *job = (plan_job_t){.mm_per_unit = 1, .seconds = 300, .seed = 1, .res = 256,
                        .post_name = "linuxcnc", .warm = 1, .holes = 1, .finish = 1, .rough_cells = 256,
                        .rough_ops = 0, .angle_tol = 0.5, .ramp_deg = CANON_RAMP_DEG,
                        .engagement = 1};
    model_config_default(&job->mc);
}

static void emit(const plan_job_t *job, const job_event_t *e)
{
    if (job->event)
        job->event(job->ctx, e);
}

/* One line for stderr, from `cmd` (the post's own messages keep saying "cncnet post:"). */
static void note(const plan_job_t *job, const char *cmd, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static void note(const plan_job_t *job, const char *cmd, const char *fmt, ...)
{
    if (!job->event)
        return; /* nobody listening: not even the formatting */
    char text[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    job_event_t e = {.kind = JOB_EV_NOTE, .cmd = cmd, .text = text};
    emit(job, &e);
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
static double tail_cpu_estimate(const plan_t *p, double area_mm2, int res, int n_ops,
                                int pictures)
{
    double hmax = fmax(p->stock_half[0], fmax(p->stock_half[1], p->stock_half[2]));
    double h = 2 * hmax / res, nodes = 1, h_mm = h / p->norm.scale;
    for (int a = 0; a < 3; a++)
        nodes *= ceil(2 * p->stock_half[a] / h) + 4;
    double tris = 8 * area_mm2 / (h_mm * h_mm);
    /* the pictures (render.h): about 1 s of drawing and PNG encoding each at 1600x1200, the
     * deviation of every result vertex (a simplified mesh: about 1/8 of the lattice's
     * triangles), and one coarse carve and surface per operation on the contact sheet */
    double pics = pictures ? 1.0 + 0.5e-6 * tris + 0.05 * n_ops : 0;
    return 0.5 + 1e-7 * nodes * (n_ops + 1) + 4.7e-6 * tris + pics;
}

/* What --time did (docs/training.md, "The time budget"): report["time"] and one line on stderr,
 * e.g. "--time 5: 6.1 s (setup 0.4, warm start 1.9, ...); warm start stopped after 3 of 7
 * levels (1 of 6 directions); training stopped after 2 iterations (...)". budget 0: --iters. */
static void time_summary(const plan_job_t *job, const stages_t *st, double budget,
                         double reserve, double total, const rough_report_t *rr,
                         const trainer_progress_t *pr, cJSON *extra)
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
    if (!job->quiet) {
        if (budget > 0)
            note(job, "plan", "--time %g: %s", budget, line);
        else
            note(job, "plan", "%s", line);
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

/* ---- the run, stage by stage ------------------------------------------------------------- */

/* Everything one run holds; run_free releases it whichever stage failed. */
typedef struct {
    const plan_job_t *job;
    model_config_t mc;
    const char *tools_path;  /* the library in use (job's, or the default one found) */
    char tools_buf[4096];
    int lenient;             /* the default library: skip tools this grid cannot use */
    int no_post;
    mesh_t part, unit, result;
    mesh_stats_t mst;
    plan_t best;
    machfile_t mach;
    slot_tools_t slot_tools;
    model_t *m;
    model_target_t *t;
    rough_fixture_t fixture;
    rough_tool_t rtools[MODEL_MAX_TOOLS];
    int have_tools;          /* the model's slots are the library's tools (reach data) */
    char stem[256], p_plan[4096], p_mesh[4096], p_rep[4096], p_curve[4096], p_nc[4096];
    char p_png[4][4096], p_html[4096]; /* NAME.png .paths.png .ops.png .curve.png, .report.html */
    cJSON *extra;            /* findings for the report (left_for_reach, ...) */
    stages_t stg;
    double t_start, deadline, reserve;
    rough_report_t rrep;
    int n_rough;
    int n_drill_prior; /* drilling warm-start steps (drill_warm_start) */
    rough_tail_t tail;       /* the warm start's passes the cap left out (appended after
                                training: rough_tail_t), unless --rough-ops or --no-tail */
    int warm_done;           /* the warm start ran (its passes are the milling steps) */
    int regating;            /* write_result again after the gate left operations out: its
                                time goes to the "check" stage */
    trainer_progress_t pr;
    int interrupted;
    metrics_t mt;
    plan_job_result_t *res;  /* the caller's, filled by the last stages */
} run_t;

static void run_free(run_t *r)
{
    cJSON_Delete(r->extra);
    model_target_free(r->t);
    model_free(r->m);
    plan_free(&r->best);
    mesh_free(&r->part);
    mesh_free(&r->unit);
    mesh_free(&r->result);
    rough_ops_free(r->tail.ops, r->tail.n);
    free(r->tail.slots);
}

/* The output directory and any missing parents (as mkdir -p): a path component that exists
 * and is not a directory, or one that cannot be made, is an error naming it. */
static int make_dirs(const char *dir)
{
    char buf[4096];
    const size_t n = strlen(dir);
    CNC_CHECK(n > 0 && n < sizeof buf, CNC_EINVAL, "output directory '%s': empty or too long",
              dir);
    memcpy(buf, dir, n + 1);
    for (size_t i = 1; i <= n; i++) {
        if (buf[i] != '/' && buf[i] != '\0')
            continue;
        const char c = buf[i];
        buf[i] = '\0';
        if (mkdir(buf, 0777) != 0) {
            const int err = errno;
            struct stat st;
            CNC_CHECK(stat(buf, &st) == 0 && S_ISDIR(st.st_mode), CNC_EIO,
                      "%s: cannot create the output directory (%s: %s)", dir, buf,
                      strerror(err == EEXIST ? ENOTDIR : err));
        }
        buf[i] = c;
    }
    return 0;
}

/* The part read and checked, the machine file, the output folder and the file names. */
static int load_part(run_t *r)
{
    const plan_job_t *job = r->job;
    const char *part_path = job->part_path;
    mesh_read_opts_t ro;
    mesh_read_opts_default(&ro);
    ro.mm_per_unit = job->mm_per_unit;
    CNC_TRY(mesh_read(part_path, &ro, &r->part, &r->mst));
    { /* a degenerate part: no grid could hold it (PLAN_MAX_SCALE, PLAN_MAX_MM) */
        double sz[3], diag = 0;
        for (int a = 0; a < 3; a++) {
            sz[a] = r->mst.bbmax[a] - r->mst.bbmin[a];
            diag += sz[a] * sz[a];
        }
        diag = sqrt(diag);
        CNC_CHECK(diag >= 1.0 / PLAN_MAX_SCALE && diag <= PLAN_MAX_MM, CNC_EINVAL,
                  "%s: degenerate part: its bounding box is %g x %g x %g mm (the diagonal must "
                  "be %g mm to %g mm)",
                  part_path, sz[0], sz[1], sz[2], 1.0 / PLAN_MAX_SCALE, PLAN_MAX_MM);
        const char *hint = mesh_units_hint(sz); /* under 2 mm or over 2 m: a unit mistake? */
        if (hint)
            note(job, "plan", "%s: %s", part_path, hint);
    }
    char mbuf[4096];
    if (job->machine_path)
        CNC_TRY(machfile_read(job->machine_path, &r->mach));
    else if (post_find_in_dirs(job->post_dirs, "default.machine", mbuf, sizeof mbuf))
        CNC_TRY(machfile_read(mbuf, &r->mach));
    else
        machfile_default(&r->mach);
    CNC_TRY(make_dirs(job->dir));
    cnc_path_stem(part_path, r->stem, sizeof r->stem);
    snprintf(r->p_plan, sizeof r->p_plan, "%s/%s.plan.json", job->dir, r->stem);
    snprintf(r->p_mesh, sizeof r->p_mesh, "%s/%s.result.stl", job->dir, r->stem);
    snprintf(r->p_rep, sizeof r->p_rep, "%s/%s.report.json", job->dir, r->stem);
    snprintf(r->p_curve, sizeof r->p_curve, "%s/%s.curve.csv", job->dir, r->stem);
    snprintf(r->p_nc, sizeof r->p_nc, "%s/%s.nc", job->dir, r->stem);
    static const char *const pic[4] = {"png", "paths.png", "ops.png", "curve.png"};
    for (int k = 0; k < 4; k++)
        snprintf(r->p_png[k], sizeof r->p_png[k], "%s/%s.%s", job->dir, r->stem, pic[k]);
    snprintf(r->p_html, sizeof r->p_html, "%s/%s.report.html", job->dir, r->stem);
    return plan_init_for_mesh(&r->best, &r->part, part_path, job->mm_per_unit, 0);
}

/* The plan's tools are the model's tool set. */
static void plan_tools_from(plan_t *p, const model_config_t *mc)
{
    p->n_mill_tools = mc->n_mill_tools;
    p->n_drill_tools = mc->n_drill_tools;
    memcpy(p->mill_radii, mc->mill_radii, sizeof p->mill_radii);
    memcpy(p->drill_radii, mc->drill_radii, sizeof p->drill_radii);
}

/* The shipped model, on the plan's own grid and tool set (unlike --model, its normalised tool
 * set is not imposed: a default plan keeps the library's tools and its G-code). 0: r->m is the
 * model; otherwise a line says why not and the caller starts from scratch. */
static int try_pretrained(run_t *r)
{
    const plan_job_t *job = r->job;
    model_t *m = NULL;
    long iters = 0;
    int rc = model_load(job->pretrained_path, &m);
    if (rc == 0) {
        iters = model_iterations(m);
        rc = model_check_compatible(m, &r->mc);
    }
    if (rc == 0)
        rc = model_set_options(m, &r->mc);
    if (rc < 0) {
        char msg[1024];
        snprintf(msg, sizeof msg, "%s", cnc_last_error());
        /* said even under --quiet: the plan is not the one asked for */
        note(job, "plan", "pretrained model %s not used: %s; starting from scratch",
             job->pretrained_path, msg);
        model_free(m);
        return rc;
    }
    if (!job->quiet)
        note(job, "plan", "starting from the pretrained model %s (%ld iterations of cncnet train; "
                          "--no-model: from scratch)", job->pretrained_path, iters);
    r->m = m;
    return 0;
}

/* The tool set, the normalised part and the model (new, or a checkpoint to fine-tune). */
static int setup_model(run_t *r)
{
    const plan_job_t *job = r->job;
    int paper_tools = job->paper_tools;
    r->tools_path = job->tools_path;
    if (job->model_path && !r->tools_path)
        paper_tools = 1; /* the checkpoint's own (normalised) tool set: see below */
    if (!r->tools_path && !paper_tools) { /* the same default library as `cncnet post` */
        if (post_find_in_dirs(job->post_dirs, "default.tools", r->tools_buf, sizeof r->tools_buf)) {
            r->tools_path = r->tools_buf;
            r->lenient = 1;
        } else {
            r->no_post = 1; /* nothing to match the paper's normalised radii against */
        }
    }
    if (paper_tools && !r->tools_path)
        r->no_post = 1;
    if (r->tools_path)
        CNC_TRY(tools_from_library(r->tools_path, &r->best, &r->mc, r->lenient, &r->slot_tools));
    plan_tools_from(&r->best, &r->mc);
    if (mesh_alloc(&r->unit, r->part.nv, r->part.nt) < 0)
        return CNC_ENOMEM;
    memcpy(r->unit.v, r->part.v, (size_t)r->part.nv * 3 * sizeof *r->unit.v);
    memcpy(r->unit.t, r->part.t, (size_t)r->part.nt * 3 * sizeof *r->unit.t);
    norm_mesh_to_unit(&r->best.norm, &r->unit);
    if (job->model_path) { /* fine-tune a pretrained model */
        CNC_TRY(model_load(job->model_path, &r->m));
        if (!r->tools_path) { /* its tool set is normalised, so no library tool matches it */
            const model_config_t *kc = model_config(r->m);
            r->mc.n_mill_tools = kc->n_mill_tools;
            r->mc.n_drill_tools = kc->n_drill_tools;
            memcpy(r->mc.mill_radii, kc->mill_radii, sizeof r->mc.mill_radii);
            memcpy(r->mc.drill_radii, kc->drill_radii, sizeof r->mc.drill_radii);
            plan_tools_from(&r->best, &r->mc);
        }
        if (model_check_compatible(r->m, &r->mc) < 0 || model_set_options(r->m, &r->mc) < 0) {
            char msg[1024];
            snprintf(msg, sizeof msg, "%s", cnc_last_error());
            return cnc_error_set(CNC_EINVAL, "%s: %s", job->model_path, msg);
        }
    } else if (job->pretrained_path && try_pretrained(r) == 0) {
        /* loaded, and it fits */
    } else if (!(r->m = model_new(&r->mc, job->seed))) {
        return CNC_ENOMEM;
    }
    if (!(r->t = model_target_new(r->m, &r->unit, r->best.stock_half)))
        return CNC_ENOMEM;
    /* an open mesh, or a sheet: nothing to carve to */
    CNC_CHECK(model_target_n_inside(r->t) > 0, CNC_EINVAL,
              "%s: the mesh is not solid: no cell of the %d^3 grid is inside it (%d boundary "
              "edges, %d non-manifold; see cncnet info)",
              job->part_path, r->mc.enc.res, r->mst.n_boundary_edges,
              r->mst.n_nonmanifold_edges);
    return 0;
}

/* What the machine can reach: the tool assemblies (with a library) and the workholding. */
static int set_limits(run_t *r)
{
    const slot_tools_t *st = &r->slot_tools;
    double scale = r->best.norm.scale;
    model_limits_t limits;
    memset(&limits, 0, sizeof limits);
    rough_fixture_from(&r->mach, r->best.stock_half, scale, &r->fixture);
    limits.floor_z[0] = r->fixture.floor_z[0];
    limits.floor_z[1] = r->fixture.floor_z[1];
    r->have_tools = r->tools_path && st->n_mill == r->mc.n_mill_tools &&
                    st->n_drill == r->mc.n_drill_tools;
    if (r->have_tools) {
        for (int i = 0; i < st->n_mill; i++) {
            rough_tool_from(&st->mill[i], &r->mach, scale, &r->rtools[i]);
            limits.mill_reach[i] = (st->mill[i].stickout - ROUGH_ASSEMBLY_CLEAR_MM) * scale;
        }
        for (int i = 0; i < st->n_drill; i++)
            limits.drill_reach[i] = (st->drill[i].stickout - ROUGH_ASSEMBLY_CLEAR_MM) * scale;
    }
    limits.use = 1;
    model_target_set_limits(r->t, &limits);
    if (!r->have_tools)
        return 0;
    /* each operation records its slot's library tool, so that the post uses that assembly (a
     * long-reach mill and a short one share a radius) */
    int mill_no[MODEL_MAX_TOOLS], drill_no[MODEL_MAX_TOOLS];
    for (int i = 0; i < st->n_mill; i++)
        mill_no[i] = st->mill[i].number;
    for (int i = 0; i < st->n_drill; i++)
        drill_no[i] = st->drill[i].number;
    return model_target_set_tool_numbers(r->t, mill_no, st->n_mill, drill_no, st->n_drill);
}

/* This run's wall/CPU ratio so far (0.5 to 4: a loaded machine gets a larger reserve). */
static double wall_per_cpu(const run_t *r)
{
    return fmin(4, fmax(0.5, (cnc_now() - r->t_start) / fmax(1e-3, cpu_now() - r->stg.c0)));
}

/* The reserve of the final stages for n_ops operations: their CPU estimate made wall seconds by
 * this run's wall/CPU ratio so far. */
static double tail_reserve(const run_t *r, int n_ops)
{
    double tail_cpu = tail_cpu_estimate(&r->best, r->mst.area, (int)r->job->res, n_ops,
                                        !r->job->no_pictures);
    return tail_cpu * wall_per_cpu(r);
}

/* The finishing stage's share of --time (docs/finishing.md): a tenth of the budget, at
 * least 2 s, at most a quarter; none with --no-finish. */
static double finish_reserve(const run_t *r)
{
    const plan_job_t *job = r->job;
    if (!job->finish || !r->mc.use_mill)
        return 0;
    return fmin(0.25 * job->seconds, fmax(2, 0.1 * job->seconds));
}

/* Material no tool assembly reaches, into the report and on stderr. */
static void report_left(run_t *r)
{
    const rough_report_t *rr = &r->rrep;
    double sc = r->best.norm.scale, lo[3], hi[3];
    cJSON *lf = cJSON_CreateObject(), *dirs = cJSON_CreateArray();
    norm_to_mm(&r->best.norm, rr->left_lo, lo);
    norm_to_mm(&r->best.norm, rr->left_hi, hi);
    cJSON_AddNumberToObject(lf, "volume_mm3", rr->left_volume / (sc * sc * sc));
    cJSON_AddItemToObject(lf, "box_min_mm", cJSON_CreateDoubleArray(lo, 3));
    cJSON_AddItemToObject(lf, "box_max_mm", cJSON_CreateDoubleArray(hi, 3));
    cJSON_AddNumberToObject(lf, "max_depth_mm", rr->left_depth / sc);
    for (int k = 0; k < 6; k++)
        if (rr->left_dirs & (1 << k))
            cJSON_AddItemToArray(dirs, cJSON_CreateString(rough_dir_name(k)));
    cJSON_AddItemToObject(lf, "directions", dirs);
    cJSON_AddItemToObject(r->extra, "left_for_reach", lf);
    note(r->job, "plan", "%s: %.4g mm^3 of stock left where no tool reaches (from %g,%g,%g to "
                         "%g,%g,%g mm; left_for_reach in the report)",
         r->job->part_path, rr->left_volume / (sc * sc * sc), lo[0], lo[1], lo[2], hi[0], hi[1],
         hi[2]);
}

/* How many roughing passes the time budget affords when --rough-ops is not given (docs/
 * training.md, "Warm start"): the number of passes follows the part (the planner keeps only
 * passes that remove material), bounded by what the final stages can carve in time. The carve
 * costs one visit of the result lattice per operation (tail_cpu_estimate), so the cap is the
 * largest n whose reserve fits a quarter of the time left now (the warm start takes up to half
 * of it, and training the rest), never below the classical 30. A fixed-iteration run (--iters,
 * no deadline) keeps 30, so that its figures stay comparable from run to run. */
#define ROUGH_OPS_CLASSIC 30
static int auto_rough_ops(const run_t *r)
{
    if (r->deadline <= 0)
        return ROUGH_OPS_CLASSIC;
    double left = r->deadline - cnc_now();
    int n = ROUGH_OPS_CLASSIC;
    while (n < MODEL_MAX_STEPS && tail_reserve(r, n + 1 + 2) <= 0.25 * left)
        n++;
    return n;
}

/* The drilling warm start (rough_drill_priors): one drilling step per hole of the part's mesh,
 * on its axis with the widest drill of the model's set that fits, which the drilling heads
 * learn corrections to; a part without holes gets no drilling step (the untrained heads' first
 * guesses were drills at compound angles where the part has no hole). --iters 0 writes none
 * (its plan is the roughing plan; the hole stage makes the holes). */
static int drill_warm_start(run_t *r)
{
    const model_config_t *kc = model_config(r->m);
    if (!kc->use_drill)
        return 0;
    machine_op_t *dops = NULL;
    int *dslots = NULL, nd = 0;
    int rc = rough_drill_priors(&r->part, &r->best.norm, kc->drill_radii, kc->n_drill_tools,
                                kc->max_drill, kc->use_rot, &r->mach, &dops, &dslots, &nd);
    if (rc == 0)
        rc = model_target_set_drill_prior(r->t, r->m, dops, dslots, nd);
    rough_ops_free(dops, nd);
    free(dslots);
    CNC_TRY(rc);
    /* as the milling heads' (warm_start): a checkpoint's drilling heads learnt absolute
     * drills, or corrections to other parts' holes; these start on this part's */
    model_zero_drill_outputs(r->m);
    r->n_drill_prior = nd;
    if (!r->job->no_train)
        cJSON_AddNumberToObject(r->extra, "drill_warm_start", nd);
    if (!r->job->quiet && !r->job->no_train)
        note(r->job, "plan", "drilling warm start: %d drilling step%s on the part's holes", nd,
             nd == 1 ? "" : "s");
    return 0;
}

/* The classical roughing plan the network learns corrections to. */
static int warm_start(run_t *r)
{
    const plan_job_t *job = r->job;
    const model_config_t *mc = &r->mc;
    if (!job->warm || !mc->use_mill)
        return 0; /* --paper, or no milling: the network alone */
    double t0 = cnc_now();
    rough_opts_t rop;
    rough_opts_default(&rop);
    rop.cells = (int)job->rough_cells;
    rop.max_ops = job->rough_ops > 0 ? (int)job->rough_ops : auto_rough_ops(r);
    if (rop.max_ops + (mc->use_drill ? mc->max_drill : 0) > MODEL_MAX_STEPS)
        rop.max_ops = MODEL_MAX_STEPS - (mc->use_drill ? mc->max_drill : 0);
    rop.rotations = mc->use_rot;
    rop.tools = r->have_tools ? r->rtools : NULL;
    rop.fixture = &r->fixture;
    rop.report = &r->rrep;
    rop.value_only = job->rough_value_only;
    /* without --rough-ops, what the cap leaves out is machined after training all the same */
    /* (the tail's passes are checked on the planner's grid in planning order; the post groups
     * by orientation and tool, so the dry run's gate is what keeps them safe: none without it) */
    if (job->rough_ops <= 0 && !job->no_tail && !job->no_check && !r->no_post)
        rop.tail = &r->tail;
    if (r->deadline > 0) {
        double left = r->deadline - r->reserve - cnc_now();
        rop.deadline = cnc_now() + fmax(0.5 * left, 0.2 * job->seconds);
        rop.tail_deadline = cnc_now() + fmax(0.75 * left, 0.3 * job->seconds);
    }
    machine_op_t *rops = NULL;
    int *slots = NULL, nr = 0;
    const model_config_t *kc = model_config(r->m);
    CNC_TRY(rough_plan(&r->unit, r->best.stock_half, kc->mill_radii, kc->n_mill_tools, &rop,
                       kc->n_path, &rops, &slots, &nr));
    int rc = model_target_set_prior(r->t, r->m, rops, slots, nr);
    /* --iters 0: the plan is the roughing plan itself, each pass with its slot's library
     * tool, so that it can be measured against the trained variants (no inference: its
     * verdict would judge the passes on the coarse training grid) */
    for (int i = 0; rc == 0 && job->no_train && i < nr; i++) {
        const machine_op_t *op = &rops[i];
        rc = plan_add_op(&r->best, op->type, op->theta[0], op->theta[1], op->radius, op->depth,
                         op->path, op->n_path);
        if (rc == 0)
            r->best.ops[r->best.n_ops - 1].tool =
                r->have_tools ? r->slot_tools.mill[slots[i]].number : op->tool;
    }
    rough_ops_free(rops, nr);
    free(slots);
    if (rc < 0)
        return rc;
    model_zero_mill_outputs(r->m);
    r->n_rough = nr;
    r->warm_done = 1;
    if (!job->quiet) {
        char why[96] = "";
        if (r->rrep.dropped_unsafe)
            snprintf(why, sizeof why, "; %d left out: their holder needs passes the cap leaves out",
                     r->rrep.dropped_unsafe);
        note(job, "plan", "warm start: %d roughing operations of at most %d (%d planned%s; %.1f s)%s",
             nr, rop.max_ops, r->rrep.candidates, why, cnc_now() - t0,
             r->rrep.timed_out ? ", stopped by the time budget" : "");
    }
    CNC_TRY(drill_warm_start(r));
    if (r->rrep.left_cells > 0)
        report_left(r);
    cJSON_AddBoolToObject(r->extra, "rough_timed_out", r->rrep.timed_out);
    cJSON_AddNumberToObject(r->extra, "rough_ops_cap", rop.max_ops);
    cJSON_AddNumberToObject(r->extra, "rough_skipped_tools", r->rrep.skipped_tools);
    cJSON_AddNumberToObject(r->extra, "rough_candidates", r->rrep.candidates);
    cJSON_AddNumberToObject(r->extra, "rough_dropped_unsafe", r->rrep.dropped_unsafe);
    stage_mark(&r->stg, "warm_start");
    return 0;
}

/* The trainer's progress, passed on as events. */
static void on_train_progress(void *ctx, const trainer_progress_t *p)
{
    const plan_job_t *job = ctx;
    job_event_t e = {.kind = JOB_EV_TRAIN, .train = p};
    emit(job, &e);
}

/* The IoU of plan p's carved part against the part on grid g (part_in: the part's cells;
 * buf: scratch of as many). */
static double grid_iou(const plan_t *p, const grid_t *g, const uint8_t *part_in, uint8_t *buf,
                       int *rc)
{
    size_t n = grid_count(g), both = 0, any = 0;
    if ((*rc = plan_occupancy(p, g, buf)) < 0)
        return 0;
    for (size_t i = 0; i < n; i++) {
        both += buf[i] && part_in[i];
        any += buf[i] || part_in[i];
    }
    return any ? (double)both / (double)any : 1;
}

/* The best trained plan is judged on the training grid (64 cells), which cannot see a pass
 * that removes a little less along every wall; before it replaces the warm start's plan it
 * must also be at least as good on a grid of --res cells along the stock's longest side, the
 * result's own (the plan carved exactly at the cell centres, against the part's cells: on a
 * generated mixed part the trained plan read +0.0001 at 128 cells and -0.0010 at 256).
 * Otherwise the warm start's plan (the first inference) is written. Into the report as
 * fine_judge. */
static int fine_judge(run_t *r, plan_t *first)
{
    const double *hf = r->best.stock_half;
    const int cells_n = (int)r->job->res;
    double hmax = fmax(hf[0], fmax(hf[1], hf[2])), h = 2 * hmax / cells_n;
    int n[3];
    double lo[3], hi[3];
    for (int a = 0; a < 3; a++) {
        n[a] = (int)ceil(2 * hf[a] / h);
        lo[a] = -0.5 * n[a] * h;
        hi[a] = 0.5 * n[a] * h;
    }
    grid_t g;
    CNC_TRY(grid_init(&g, lo, hi, n));
    size_t cells = grid_count(&g);
    double t0 = cnc_now(), iou_first = 0, iou_best = 0;
    uint8_t *part_in = cnc_calloc(cells, 1), *buf = cnc_calloc(cells, 1);
    int rc = part_in && buf ? voxel_inside(&r->unit, &g, part_in) : CNC_ENOMEM;
    if (rc == 0)
        iou_first = grid_iou(first, &g, part_in, buf, &rc);
    if (rc == 0)
        iou_best = grid_iou(&r->best, &g, part_in, buf, &rc);
    free(part_in);
    free(buf);
    CNC_TRY(rc);
    const int keep_first = iou_best < iou_first;
    cJSON *o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "cells", cells_n);
    cJSON_AddNumberToObject(o, "warm_start_iou", iou_first);
    cJSON_AddNumberToObject(o, "trained_iou", iou_best);
    cJSON_AddStringToObject(o, "written", keep_first ? "warm_start" : "trained");
    cJSON_AddNumberToObject(o, "seconds", cnc_now() - t0);
    cJSON_AddItemToObject(r->extra, "fine_judge", o);
    if (!r->job->quiet)
        note(r->job, "plan", "the trained plan at %d cells: IoU %.4f against the warm start's "
                             "%.4f: %s written",
             cells_n, iou_best, iou_first, keep_first ? "the warm start's" : "it is");
    if (keep_first) {
        plan_take_ops(&r->best, first);
        r->pr.best_iou = r->pr.first_iou; /* the report's train_iou is the plan written's */
        r->pr.best_ops = r->best.n_ops;
    }
    return 0;
}

/* Training up to the deadline less the reserve (now for the warm start's passes and a few
 * drilling steps), the curve written beside. */
static int train(run_t *r)
{
    const plan_job_t *job = r->job;
    char p_tmp[4200];
    cnc_tmp_path(p_tmp, sizeof p_tmp, r->p_curve);
    FILE *curve = fopen(p_tmp, "w");
    CNC_CHECK(curve, CNC_EIO, "%s: cannot create", r->p_curve);
    /* + the fine judge after training (fine_judge: two carves and the part's cells at --res,
     * measured 0.7-1.1 CPU s at 256), in wall seconds as the tail's */
    const double res3 = (double)job->res * (double)job->res * (double)job->res;
    const int n_fin = r->n_rough + r->tail.n + (r->n_drill_prior > 2 ? r->n_drill_prior : 2);
    r->reserve = tail_reserve(r, n_fin) + finish_reserve(r) +
                 (r->warm_done ? 1e-7 * res3 * wall_per_cpu(r) : 0);
    trainer_opts_t to = {.iters = job->iters,
                         .deadline = r->deadline > 0 ? r->deadline - r->reserve : 0,
                         .seed = job->seed, .eval_every = 1, .stop = job->stop,
                         .progress = on_train_progress, .ctx = (void *)job, .curve = curve,
                         .w_start = job->w_start};
    if (r->deadline > 0 && to.deadline <= cnc_now())
        to.deadline = cnc_now() + 1e-3; /* no time: the initial inference only */
    if (job->no_train && r->warm_done) { /* --iters 0: the roughing plan, as it is */
        trainer_curve_header(curve);
        r->pr.best_iou = -1; /* not judged on the training grid */
        r->pr.best_ops = r->best.n_ops;
        fclose(curve);
        CNC_TRY(cnc_rename_commit(p_tmp, r->p_curve));
        if (!job->quiet)
            note(job, "plan", "--iters 0: no training; the plan is the warm start's %d roughing "
                              "operations", r->best.n_ops);
        stage_mark(&r->stg, "train");
        return 0;
    }
    job_event_t e = {.kind = JOB_EV_TRAIN_BEGIN};
    emit(job, &e);
    if (!job->quiet)
        note(job, "plan", "%s, %zu parameters, grid %d^3, %s", job->part_path,
             model_num_params(r->m), r->mc.enc.res,
             job->iters || job->no_train ? "fixed iterations" : "time budget");
    plan_t first = {0}; /* the first inference's plan (trainer_opts_t.first) */
    if (r->warm_done)
        to.first = &first;
    int trc = trainer_fit(r->m, r->t, &r->best, &to, &r->pr);
    e.kind = JOB_EV_TRAIN_END;
    emit(job, &e);
    fclose(curve);
    if (trc < 0 && trc != CNC_EINTR) {
        plan_free(&first);
        remove(p_tmp);
        return trc;
    }
    /* a trained plan unlike the warm start's: weighed against it on a finer grid */
    int frc = 0;
    if (to.first && first.n_ops > 0 && r->pr.best_iou > r->pr.first_iou)
        frc = fine_judge(r, &first);
    plan_free(&first);
    if (frc < 0) {
        remove(p_tmp);
        return frc;
    }
    r->interrupted = trc == CNC_EINTR;
    CNC_TRY(cnc_rename_commit(p_tmp, r->p_curve));
    stage_mark(&r->stg, "train");
    return 0;
}

/* The warm start's passes the cap left out (rough_tail_t), appended after the trained plan as
 * they were planned, each with its slot's library tool: the network learns on the passes that
 * remove the most; the rest of the part is machined all the same. */
static int append_tail(run_t *r)
{
    const plan_job_t *job = r->job;
    int n0 = r->best.n_ops;
    for (int i = 0; i < r->tail.n; i++) {
        const machine_op_t *op = &r->tail.ops[i];
        CNC_TRY(plan_add_op(&r->best, op->type, op->theta[0], op->theta[1], op->radius,
                            op->depth, op->path, op->n_path));
        r->best.ops[r->best.n_ops - 1].tool =
            r->have_tools ? r->slot_tools.mill[r->tail.slots[i]].number : op->tool;
    }
    cJSON *o = r->tail.n || r->tail.dropped || r->tail.thin || r->tail.cut ? cJSON_CreateObject()
                                                                          : NULL;
    if (o) {
        cJSON_AddNumberToObject(o, "ops", r->best.n_ops - n0);
        cJSON_AddNumberToObject(o, "left_out_unsafe", r->tail.dropped);
        cJSON_AddNumberToObject(o, "left_out_thin", r->tail.thin);
        cJSON_AddBoolToObject(o, "cut", r->tail.cut);
        cJSON_AddItemToObject(r->extra, "rough_tail", o);
    }
    if (!job->quiet && r->tail.n)
        note(job, "plan", "the warm start's passes beyond the cap of %d: %d operations after the "
                          "trained ones%s",
             r->n_rough, r->tail.n,
             r->tail.cut ? " (the time budget stopped it: the rest left out)"
             : r->tail.dropped ? " (some left out: unsafe after the others)" : "");
    stage_mark(&r->stg, "tail");
    return 0;
}

/* Does drilling operation op make hole h (mm, part frame): its tool axis within
 * PLAN_DRILL_ON_HOLE_DEG of the hole's (either way), its axis line through the hole's circle,
 * and its full diameter's point within the hole's wall (a through hole: or up to the break
 * beyond either end), so that a hole's drill is not taken for its counterbore's, nor one
 * flange's bore for the next one's on the same axis? */
#define PLAN_DRILL_ON_HOLE_DEG 2.0
static int drill_on_hole(const plan_t *p, const machine_op_t *op, const hole_t *h)
{
    const double *R = op->R;
    const double c = R[6] * h->axis[0] + R[7] * h->axis[1] + R[8] * h->axis[2];
    if (fabs(c) < cos(PLAN_DRILL_ON_HOLE_DEG * M_PI / 180))
        return 0;
    /* a point of the drill's axis in the part frame: R^T (x, y, depth) */
    const double q[3] = {op->path[0], op->path[1], op->depth};
    double pu[3], e[3], d[3];
    for (int i = 0; i < 3; i++)
        pu[i] = R[i] * q[0] + R[3 + i] * q[1] + R[6 + i] * q[2];
    norm_to_unit(&p->norm, h->entry, e);
    for (int i = 0; i < 3; i++)
        d[i] = pu[i] - e[i];
    const double along = d[0] * h->axis[0] + d[1] * h->axis[1] + d[2] * h->axis[2];
    const double off2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2] - along * along;
    const double sc = p->norm.scale, rad = 0.5 * h->diameter * sc;
    const double into = -along, tol = 0.05 * sc, brk = h->through ? ROUGH_HOLE_BREAK_MM * sc : 0;
    return off2 <= rad * rad && into >= -brk - tol && into <= h->depth * sc + brk + tol;
}

/* Leave out of p the operations marked in bad[] (p->n_ops entries), keeping the others' order. */
static void drop_ops(plan_t *p, const uint8_t *bad)
{
    int k = 0, dropped = 0;
    for (int i = 0; i < p->n_ops; i++) {
        if (bad[i]) {
            free(p->ops[i].path);
            dropped = 1;
            continue;
        }
        /* an engagement proved on the stock the operations before it left (machine_op_t.
         * ae_max) no longer holds once one of those is gone */
        if (dropped)
            p->ops[i].ae_max = 0;
        p->ops[k++] = p->ops[i];
    }
    p->n_ops = k;
}

/* Leave out of the plan the trained drilling operations (the first n0) that lie on a hole the
 * hole stage saw: where it made or began the hole, its operations make it exactly, with the
 * drill of its diameter or a mill, and the trained step would repeat it with a tool change;
 * where it left the hole, it did so because no assembly reaches it clear of the part and the
 * vise, or no tool of its size can make it, and the trained drill (a drill narrower than the
 * hole, its assembly unchecked) would either crash or make a wrong hole (on a NIST plate at
 * 60 s: 3 such drills, 43 vise and holder errors for the dry run's gate). Returns how many
 * were left out. */
static int drop_trained_drills(plan_t *p, int n0, const rough_hole_t *hr, int nh)
{
    uint8_t *bad = cnc_calloc((size_t)(p->n_ops > 0 ? p->n_ops : 1), 1);
    if (!bad)
        return CNC_ENOMEM;
    int dropped = 0;
    for (int i = 0; i < n0; i++) {
        for (int k = 0; p->ops[i].type == MACHINE_OP_DRILL && k < nh && !bad[i]; k++)
            bad[i] = (uint8_t)drill_on_hole(p, &p->ops[i], &hr[k].hole);
        dropped += bad[i];
    }
    drop_ops(p, bad);
    free(bad);
    return dropped;
}

/* Holes as holes (rough_plan_holes): every cylindrical hole of the part drilled or milled on its
 * own axis, appended after the trained plan (the training stage never sees or drops them),
 * into the report as "holes" and one line on stderr. The trained drilling steps on the holes it
 * makes are left out (drop_trained_drills). */
static int plan_holes(run_t *r)
{
    const plan_job_t *job = r->job;
    if (!job->holes || !r->tools_path || !r->have_tools)
        return 0; /* --no-holes, or the paper's normalised tools: no library to drill with */
    tool_lib_t lib;
    CNC_TRY(tools_read(r->tools_path, &lib));
    rough_holes_opts_t ho = {.lib = &lib, .mach = &r->mach, .fixture = &r->fixture,
                             .use_drill = r->mc.use_drill, .use_mill = r->mc.use_mill,
                             .top_only = !r->mc.use_rot};
    rough_hole_t *hr = NULL;
    int nh = 0, n0 = r->best.n_ops;
    int rc = rough_plan_holes(&r->part, &ho, &r->best, &hr, &nh);
    tools_free(&lib);
    if (rc < 0)
        return rc;
    const int replaced = drop_trained_drills(&r->best, n0, hr, nh);
    if (replaced < 0) {
        free(hr);
        return replaced;
    }
    n0 -= replaced;
    int cnt[4] = {0};
    cJSON *o = cJSON_CreateObject(), *list = cJSON_CreateArray();
    for (int i = 0; i < nh; i++) {
        const rough_hole_t *h = &hr[i];
        cnt[h->action]++;
        cJSON *e = cJSON_CreateObject();
        cJSON_AddNumberToObject(e, "diameter_mm", h->hole.diameter);
        cJSON_AddNumberToObject(e, "depth_mm", h->hole.depth);
        cJSON_AddBoolToObject(e, "through", h->hole.through);
        cJSON_AddBoolToObject(e, "flat_bottom", h->hole.flat_bottom);
        cJSON_AddItemToObject(e, "entry_mm", cJSON_CreateDoubleArray(h->hole.entry, 3));
        cJSON_AddItemToObject(e, "axis", cJSON_CreateDoubleArray(h->hole.axis, 3));
        if (h->hole.parent >= 0)
            cJSON_AddNumberToObject(e, "counterbore", h->hole.parent);
        cJSON_AddStringToObject(e, "action", rough_hole_action_name(h->action));
        if (h->tool > 0) {
            cJSON_AddNumberToObject(e, "tool", h->tool);
            cJSON_AddNumberToObject(e, "tool_d_mm", h->tool_d);
            cJSON_AddNumberToObject(e, "ops", h->n_ops);
            cJSON_AddNumberToObject(e, "setup", h->setup);
        }
        if (h->why[0])
            cJSON_AddStringToObject(e, "why", h->why);
        cJSON_AddItemToArray(list, e);
    }
    cJSON_AddNumberToObject(o, "found", nh);
    cJSON_AddNumberToObject(o, "drilled", cnt[ROUGH_HOLE_DRILLED]);
    cJSON_AddNumberToObject(o, "milled", cnt[ROUGH_HOLE_MILLED]);
    cJSON_AddNumberToObject(o, "partial", cnt[ROUGH_HOLE_PARTIAL]);
    cJSON_AddNumberToObject(o, "left", cnt[ROUGH_HOLE_LEFT]);
    cJSON_AddNumberToObject(o, "ops", r->best.n_ops - n0);
    cJSON_AddNumberToObject(o, "trained_drills_replaced", replaced);
    cJSON_AddItemToObject(o, "holes", list);
    cJSON_AddItemToObject(r->extra, "holes", o);
    if (!job->quiet && nh > 0)
        note(job, "plan", "holes: %d found: %d drilled, %d milled, %d in part, %d left (%d "
                          "operations; \"holes\" in the report)",
             nh, cnt[ROUGH_HOLE_DRILLED], cnt[ROUGH_HOLE_MILLED], cnt[ROUGH_HOLE_PARTIAL],
             cnt[ROUGH_HOLE_LEFT], r->best.n_ops - n0);
    free(hr);
    stage_mark(&r->stg, "holes");
    return 0;
}

/* Wall-finishing passes after training (plan/finish.h): contours of the part's exact shadow at
 * each level take off the sliver the roughing grid leaves on the walls. */
static int finish(run_t *r)
{
    const plan_job_t *job = r->job;
    if (!job->finish || !r->mc.use_mill || r->best.n_mill_tools < 1)
        return 0;
    double t0 = cnc_now();
    /* the directions as the plan file will have them (write_result snaps again: a no-op) */
    CNC_TRY(canon_snap_plan(&r->best, job->angle_tol));
    finish_opts_t fo;
    finish_opts_default(&fo, &r->best, (int)job->rough_cells);
    int nums[PLAN_MAX_TOOLS] = {0};
    if (r->have_tools) {
        for (int i = 0; i < r->slot_tools.n_mill && i < PLAN_MAX_TOOLS; i++)
            nums[i] = r->slot_tools.mill[i].number;
        fo.tools = r->rtools;
        fo.tool_numbers = nums;
    }
    fo.fixture = &r->fixture;
    /* Its share, which training left (train), and more where the final stages' estimate says
     * there is room; never past --time. The share itself is kept even where that estimate says
     * otherwise: it is pessimistic on large results (55 s for a tail that took 9 s on an MFCAD
     * cube), and without its finishing a plan came out below its own warm start on 5 of 10
     * real parts at 60 s (docs/bench-real.md). */
    if (r->deadline > 0)
        fo.deadline = fmax(fmin(cnc_now() + finish_reserve(r), r->deadline),
                           r->deadline - tail_reserve(r, r->best.n_ops + 2));
    finish_report_t fr;
    int frc = finish_plan(&r->unit, &r->best, &fo, &fr);
    if (frc == CNC_EINVAL) { /* a part too small for the tolerance, a plan full: no finishing */
        if (!job->quiet)
            note(job, "plan", "finish: skipped: %s", cnc_last_error());
        stage_mark(&r->stg, "finish");
        return 0;
    }
    if (frc < 0)
        return frc;
    cJSON *o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "ops", fr.ops);
    cJSON_AddNumberToObject(o, "directions", fr.dirs);
    cJSON_AddNumberToObject(o, "levels", fr.levels);
    cJSON_AddNumberToObject(o, "passes", fr.passes);
    cJSON_AddNumberToObject(o, "refused", fr.refused);
    cJSON_AddNumberToObject(o, "thin", fr.thin);
    cJSON_AddNumberToObject(o, "length_mm", fr.length / r->best.norm.scale);
    cJSON_AddBoolToObject(o, "cut", fr.timed_out);
    cJSON_AddItemToObject(r->extra, "finish", o);
    if (!job->quiet)
        note(job, "plan", "finish: %d wall-finishing operations, %.0f mm of contour (%.1f s)%s",
             fr.ops, fr.length / r->best.norm.scale, cnc_now() - t0,
             fr.timed_out ? ", stopped by the time budget" : "");
    stage_mark(&r->stg, "finish");
    return 0;
}

/* The plan written, then carved and judged as the file has it. */
static int write_result(run_t *r)
{
    const plan_job_t *job = r->job;
    /* orientations within --angle-tolerance of each other merge, and near 0/±90/180 become
     * exact, before the plan is written and carved (canon.h) */
    CNC_TRY(canon_snap_plan(&r->best, job->angle_tol));
    CNC_TRY(plan_write(r->p_plan, &r->best));
    /* carve and judge the plan as the file has it: JSON keeps 15 significant digits when they
     * read back within an ulp, so `cncnet carve NAME.plan.json` then gives these figures exactly */
    plan_free(&r->best);
    CNC_TRY(plan_read(r->p_plan, &r->best));
    CNC_TRY(plan_carve_mesh(&r->best, (int)job->res, &r->result));
    { /* simplified to the default tolerance exactly as `cncnet carve NAME.plan.json` does
       * (mesh_decimate.h); the full mesh is `cncnet carve ... --tolerance 0` */
        double ssz[3];
        plan_stock_size_mm(&r->best, ssz);
        if (mesh_simplify_result(&r->result, -1,
                                 fmax(ssz[0], fmax(ssz[1], ssz[2])) / (double)job->res,
                                 NULL) != 0 && !job->quiet)
            note(job, "plan", "result mesh: %s: writing every triangle", cnc_last_error());
    }
    CNC_TRY(mesh_write(r->p_mesh, &r->result, 0));
    /* judge the mesh as written (float32 STL, welded on reading), exactly what
     * `cncnet eval PART NAME.result.stl` and `cncnet carve` + `eval` see */
    mesh_free(&r->result);
    CNC_TRY(mesh_read(r->p_mesh, NULL, &r->result, NULL));
    if (!r->regating)
        stage_mark(&r->stg, "result_mesh");
    metrics_opts_t mo;
    metrics_opts_default(&mo);
    CNC_TRY(metrics_eval(&r->part, &r->result, &mo, &r->mt));
    if (!r->regating)
        stage_mark(&r->stg, "metrics");
    cJSON_DeleteItemFromObject(r->extra, "gouges_refused");
    cJSON_AddNumberToObject(r->extra, "gouges_refused",
                            (double)model_target_gouges_refused(r->t));
    return 0;
}

/* NAME.nc and NAME.tbl removed: a program that is not (or no longer) this plan's. */
static void remove_program(const run_t *r)
{
    char p[4200];
    snprintf(p, sizeof p, "%s/%s.nc", r->job->dir, r->stem);
    remove(p);
    snprintf(p, sizeof p, "%s/%s.tbl", r->job->dir, r->stem);
    remove(p);
}

/* NAME.nc, NAME.tbl and NAME.setup.md through the post job, with the plan's options. A refusal
 * is a finding about the plan (e.g. a rotation the machine cannot index to), not a failure of
 * the run: everything else is written, and *failed says so. */
static void post(run_t *r, int *failed)
{
    const plan_job_t *job = r->job;
    if (r->no_post)
        return;
    if (r->best.n_ops == 0) { /* nothing to machine: a program would only be a header */
        note(job, "plan", "%s: no operation improves on the stock with these tools (IoU %.4f): "
                          "no G-code written", job->part_path, r->mt.iou);
        r->no_post = 1;
        remove_program(r); /* a program from an earlier run would not be this plan's */
        return;
    }
    post_job_t pj;
    post_job_default(&pj);
    pj.plan_path = r->p_plan;
    pj.post_name = job->post_name;
    pj.post_dirs = job->post_dirs;
    pj.tools_path = r->tools_path;
    pj.machine_path = job->machine_path;
    pj.program = r->p_nc;
    pj.opt.manual_setup = job->manual_setup;
    pj.opt.ramp_deg = job->ramp_deg;
    pj.opt.rest = !job->no_rest;
    pj.opt.light = !job->no_light;
    pj.material = job->material;
    pj.materials_path = job->materials_path;
    pj.engagement = job->engagement;
    post_result_t pres;
    int rc = post_run(&pj, &pres);
    post_result_free(&pres); /* the files are what the plan job keeps */
    if (rc == 0)
        return;
    /* the post's own message, as `cncnet post` prints it */
    const char *msg = cnc_last_error()[0] ? cnc_last_error() : cnc_strerror(rc);
    note(job, "post", "%s%s", msg, pres.bad_option ? " (see 'cncnet post --help')" : "");
    note(job, "plan", "%s: the plan, mesh and report are written, but not the G-code (see the "
                      "message above; --manual-setup turns unreachable rotations into set-up "
                      "stops, --no-post skips the G-code)", r->p_plan);
    *failed = 1;
}

/* The stream's progress, passed on as events. */
static void on_stream_progress(void *ctx, const stream_progress_t *p)
{
    const plan_job_t *job = ctx;
    job_event_t e = {.kind = JOB_EV_STREAM, .stream = p};
    emit(job, &e);
}

/* Upload NAME.nc to the controller and start it. Its outcome is the controller's, not the
 * run's: it goes into res and the events, never into the job's return value. */
static void stream(const run_t *r)
{
    const plan_job_t *job = r->job;
    plan_job_result_t *res = r->res;
    stream_opts_t o;
    stream_opts_default(&o);
    o.host = job->stream_host;
    o.start = 1;
    o.name = r->p_nc;
    o.progress = on_stream_progress;
    o.ctx = (void *)job;
    res->streamed = 1;
    job_event_t e = {.kind = JOB_EV_STREAM_END, .stream_opts = &o};
    char *data = NULL;
    size_t n = 0;
    long port;
    char port_s[16];
    /* the checks and messages of `cncnet stream --port` and its program file */
    snprintf(port_s, sizeof port_s, "%d", job->stream_port);
    int rc = cnc_parse_int(port_s, "--port", 1, 65535, &port);
    if (rc == 0)
        rc = cnc_file_read(r->p_nc, 0, &data, &n);
    if (rc == 0 && n == 0)
        rc = cnc_error_set(CNC_EINVAL, "%s: empty program", r->p_nc);
    if (rc < 0) {
        free(data);
        res->stream_rc = e.rc = rc;
        emit(job, &e);
        return;
    }
    o.port = (int)port;
    job_event_t b = {.kind = JOB_EV_STREAM_BEGIN, .stream_opts = &o, .path = r->p_nc,
                     .crc32 = regmap_crc32(0, (const uint8_t *)data, n), .bytes = n};
    emit(job, &b);
    res->stream_rc = e.rc = stream_program(&o, (const uint8_t *)data, n, &res->stream);
    free(data);
    e.stream_result = &res->stream;
    emit(job, &e);
}

/* The time budget, once the set-up is done: --time bounds the whole run (docs/training.md, "The
 * time budget") with one deadline from the start; the final stages get a reserve estimated from
 * --res, the warm start half of what is left (at least a fifth of --time), training the rest.
 * 8 operations: a guess until the warm start has its passes. */
static int budget(run_t *r)
{
    const plan_job_t *job = r->job;
    stage_mark(&r->stg, "setup");
    r->deadline = job->iters || job->no_train ? 0 : r->t_start + job->seconds;
    r->reserve = tail_reserve(r, 8);
    if (r->deadline > 0 && !job->quiet && cnc_now() + r->reserve > r->deadline)
        note(job, "plan", "--time %g: the result mesh and metrics at --res %ld alone need about "
                          "%.0f s here: the run will take longer (a lower --res is faster)",
             job->seconds, job->res, r->reserve);
    return 0;
}

/* The toolpaths of the program this run wrote, read by the simulator's reader in the frame the
 * post placed the stock in (the default work zero, the stock's top centre). */
static int paths_picture(run_t *r, const render_opts_t *ro)
{
    sim_opts_t so;
    sim_opts_default(&so);
    so.mach = r->mach;
    so.plan = &r->best;
    gcode_opts_t go;
    sim_gcode_opts(&so, &go);
    gc_prog_t prog;
    int rc = gcode_read(r->p_nc, &go, &prog);
    if (rc == 0) {
        double size[3], zero[3] = {0, 0, 0};
        char title[512];
        plan_stock_size_mm(&r->best, size);
        snprintf(title, sizeof title, "%s.nc: toolpaths by set-up", r->stem);
        rc = render_picture_paths(r->p_png[1], &prog, &r->mach, size, zero, title, ro);
    }
    gcode_free(&prog);
    return rc;
}

/* The pictures beside the plan (render.h): a picture that cannot be made is noted, not fatal
 * (the plan and the program are the run's product), and its file is not left behind. */
static void pictures(run_t *r)
{
    const plan_job_t *job = r->job;
    if (job->no_pictures) { /* pictures from an earlier run would not be this plan's */
        for (int k = 0; k < 4; k++)
            remove(r->p_png[k]);
        remove(r->p_html);
        return;
    }
    render_opts_t ro;
    render_opts_default(&ro);
    double lo[3], hi[3], slo[3], shi[3];
    for (int a = 0; a < 3; a++)
        slo[a] = -r->best.stock_half[a], shi[a] = r->best.stock_half[a];
    norm_to_mm(&r->best.norm, slo, lo);
    norm_to_mm(&r->best.norm, shi, hi);
    char title[512];
    for (int k = 0; k < 4; k++) {
        int rc = 0;
        if (k == 0) {
            snprintf(title, sizeof title, "%s: IoU %.4f, %d operations", r->stem, r->mt.iou,
                     r->best.n_ops);
            rc = render_picture_overview(r->p_png[0], &r->part, &r->result, lo, hi, title, &ro,
                                         NULL, NULL);
        } else if (k == 1) {
            if (r->no_post || r->res->post_failed) {
                remove(r->p_png[1]);
                continue;
            }
            rc = paths_picture(r, &ro);
        } else if (k == 2) {
            if (r->best.n_ops == 0) {
                remove(r->p_png[2]);
                continue;
            }
            snprintf(title, sizeof title, "%s: the operations", r->stem);
            rc = render_picture_ops(r->p_png[2], &r->best, title, &ro);
        } else {
            snprintf(title, sizeof title, "%s: training", r->stem);
            rc = render_picture_curve(r->p_png[3], r->p_curve, title, &ro);
        }
        if (rc < 0) {
            note(job, "plan", "%s: no picture: %s", r->p_png[k], cnc_last_error());
            remove(r->p_png[k]);
            r->res->pictures_failed = 1;
        }
    }
}

/* NAME.report.html: the report, the pictures that were made, the set-up sheet and tools. */
static void report_html(run_t *r)
{
    const plan_job_t *job = r->job;
    if (job->no_pictures)
        return;
    static const char *const caption[4] = {
        "the target part and the machined result, coloured by deviation (mm)",
        "the toolpaths of each set-up and orientation over the stock",
        "each operation: its path and the shape after it", "the training curve"};
    char setup[4200], tbl[4200], title[512];
    snprintf(setup, sizeof setup, "%s/%s.setup.md", job->dir, r->stem);
    snprintf(tbl, sizeof tbl, "%s/%s.tbl", job->dir, r->stem);
    snprintf(title, sizeof title, "%s: cncnet plan report", r->stem);
    render_report_t rep = {.title = title, .report_json = r->p_rep};
    if (!r->no_post && !r->res->post_failed)
        rep.setup_md = setup, rep.tool_table = tbl;
    struct stat st;
    for (int k = 0; k < 4; k++)
        if (stat(r->p_png[k], &st) == 0) {
            rep.png[rep.n_png] = r->p_png[k];
            rep.caption[rep.n_png++] = caption[k];
        }
    if (render_report_html(r->p_html, &rep) < 0) {
        note(job, "plan", "%s: not written: %s", r->p_html, cnc_last_error());
        r->res->pictures_failed = 1;
    }
}

/* The dry run of the program just written (docs/training.md "The program's dry run"): the
 * simulator's own checks (holder, shank, flutes, vise, limits, rapids through material) on
 * it, as `cncnet sim NAME.nc --plan NAME.plan.json` makes them. The plan's stages keep to the
 * machine by construction; this is the independent check that they did. Its figures go into
 * the report; errors are told on stderr and make `cncnet plan` exit 1. */
static void check_program(run_t *r, uint8_t *bad, int *n_bad, int *n_unplaced)
{
    const plan_job_t *job = r->job;
    plan_job_result_t *res = r->res;
    *n_bad = *n_unplaced = 0;
    res->checked = 0;
    res->program_errors = res->program_warnings = 0;
    res->program_first[0] = 0;
    cJSON_DeleteItemFromObject(r->extra, "program_check");
    cJSON *o = cJSON_CreateObject();
    if (r->no_post || res->post_failed || job->no_check) {
        if (o) {
            cJSON_AddBoolToObject(o, "run", 0);
            cJSON_AddItemToObject(r->extra, "program_check", o);
        }
        return;
    }
    /* at the plan's own --res (the result mesh's: the fidelity asked for), at least 64 */
    const int sres = job->res > 256 ? 256 : job->res < 64 ? 64 : (int)job->res;
    int rc = sim_check_program_ops(r->p_nc, &r->mach, &r->best, sres, &res->program_errors,
                                   &res->program_warnings, res->program_first,
                                   sizeof res->program_first, bad, n_bad, n_unplaced);
    if (rc < 0) {
        note(job, "plan", "%s: no dry run: %s", r->p_nc, cnc_last_error());
        res->program_errors = res->program_warnings = 0;
        *n_bad = *n_unplaced = 0;
        cJSON_Delete(o);
        return;
    }
    res->checked = 1;
    if (o) {
        cJSON_AddBoolToObject(o, "run", 1);
        cJSON_AddNumberToObject(o, "errors", res->program_errors);
        cJSON_AddNumberToObject(o, "warnings", res->program_warnings);
        if (res->program_first[0])
            cJSON_AddStringToObject(o, "first_error", res->program_first);
        cJSON_AddItemToObject(r->extra, "program_check", o);
    }
}


/* The gate (docs/training.md "The program's dry run"): the plan's stages keep to the machine
 * by construction, but a trained step, or a pass whose holder relied on one training dropped,
 * can still meet the stock. Every operation whose block of the program holds a dry-run error
 * is left out of the plan, the plan, result and metrics are written again and the program
 * posted and checked again, for up to JOB_GATE_ROUNDS rounds (leaving one out can leave
 * material a later one's holder then meets). What is left with errors is told on stderr and
 * makes `cncnet plan` exit 1. */
#define JOB_GATE_ROUNDS 4
static int gate_program(run_t *r)
{
    const plan_job_t *job = r->job;
    plan_job_result_t *res = r->res;
    int left_out = 0, rounds = 0, n_bad = 0, n_unplaced = 0, errors0 = -1;
    uint8_t *bad = NULL;
    int rc = 0;
    for (;;) {
        free(bad);
        bad = cnc_calloc((size_t)r->best.n_ops + 1, 1);
        if (!bad)
            return CNC_ENOMEM;
        check_program(r, bad, &n_bad, &n_unplaced);
        if (errors0 < 0)
            errors0 = res->checked ? res->program_errors : 0;
        if (!res->checked || res->program_errors == 0 || n_bad == 0 || rounds == JOB_GATE_ROUNDS ||
            n_bad >= r->best.n_ops) /* never the whole plan: its errors are then told */
            break;
        if (!job->quiet)
            note(job, "plan", "%s: the dry run finds %d error%s in %d operation%s: leaving them "
                              "out and posting again (first %s)",
                 r->p_nc, res->program_errors, res->program_errors == 1 ? "" : "s", n_bad,
                 n_bad == 1 ? "" : "s", res->program_first);
        drop_ops(&r->best, bad);
        left_out += n_bad;
        rounds++;
        /* the program with errors is not this plan's any more: gone before the rewrite, so
         * that a failure below leaves no program beside a plan it does not match */
        remove_program(r);
        mesh_free(&r->result);
        r->regating = 1;
        rc = write_result(r);
        r->regating = 0;
        if (rc < 0)
            break;
        post(r, &res->post_failed);
    }
    free(bad);
    cJSON *g = errors0 >= 0 && !job->no_check && !r->no_post ? cJSON_CreateObject() : NULL;
    if (g) {
        cJSON_AddNumberToObject(g, "errors_first", errors0);
        cJSON_AddNumberToObject(g, "errors_unplaced", n_unplaced);
        cJSON_AddNumberToObject(g, "rounds", rounds);
        cJSON_AddNumberToObject(g, "ops_left_out", left_out);
        cJSON_AddItemToObject(r->extra, "program_gate", g);
    }
    if (rc < 0)
        return rc;
    if (left_out && !job->quiet)
        note(job, "plan", "the dry run's gate left out %d operation%s in %d round%s (%d errors "
                          "first); the plan, result and report are of what is left",
             left_out, left_out == 1 ? "" : "s", rounds, rounds == 1 ? "" : "s", errors0);
    if (res->program_errors > 0)
        note(job, "plan", "%s: the dry run finds %d error%s, first %s: do not run this program "
                          "(cncnet sim %s --plan %s lists them)",
             r->p_nc, res->program_errors, res->program_errors == 1 ? "" : "s",
             res->program_first, r->p_nc, r->p_plan);
    return 0;
}

/* The G-code and the pictures, then the report last, so that it has the time of every stage
 * (the upload after it is not counted), and the HTML page around it. */
static int post_and_report(run_t *r)
{
    const plan_job_t *job = r->job;
    post(r, &r->res->post_failed);
    stage_mark(&r->stg, "post");
    CNC_TRY(gate_program(r));
    stage_mark(&r->stg, "check");
    pictures(r);
    if (!job->no_pictures)
        stage_mark(&r->stg, "pictures");
    time_summary(job, &r->stg, job->iters || job->no_train ? 0 : job->seconds, r->reserve,
                 cnc_now() - r->t_start, job->warm && r->mc.use_mill ? &r->rrep : NULL, &r->pr,
                 r->extra);
    CNC_TRY(write_report(r->p_rep, &r->mt, cnc_now() - r->t_start, r->best.n_ops, r->pr.iter,
                         r->pr.best_iou, job->part_path, job->seed, r->extra));
    report_html(r);
    return 0;
}

/* The upload, only of a program this run wrote. */
static int upload(run_t *r)
{
    if (r->job->stream_host && !r->no_post && !r->res->post_failed)
        stream(r);
    return 0;
}

int job_plan_run(const plan_job_t *job, plan_job_result_t *res)
{
    /* in order; the first failure ends the run (what is written stays: each file is atomic) */
    static int (*const stages[])(run_t *) = {load_part,    setup_model,     set_limits,
                                             budget,       warm_start,      train,
                                             append_tail,  plan_holes,      finish,
                                             write_result,
                                             post_and_report, upload};
    memset(res, 0, sizeof *res);
    CNC_CHECK(job && job->part_path && job->dir, CNC_EINVAL,
              "plan job: a part and an output folder are required");
    run_t *r = cnc_calloc(1, sizeof *r);
    if (!r)
        return CNC_ENOMEM;
    r->job = job;
    r->res = res;
    r->mc = job->mc;
    r->no_post = job->no_post;
    r->t_start = cnc_now();
    r->stg.t = r->t_start;
    r->stg.c = r->stg.c0 = cpu_now();
    int rc = (r->extra = cJSON_CreateObject()) ? 0 : CNC_ENOMEM;
    for (size_t i = 0; rc == 0 && i < sizeof stages / sizeof stages[0]; i++)
        rc = stages[i](r);
    if (rc == 0) {
        res->n_ops = r->best.n_ops;
        res->iters = r->pr.iter;
        res->train_seconds = r->pr.seconds;
        res->mt = r->mt;
        res->interrupted = r->interrupted;
    }
    run_free(r);
    free(r);
    return rc;
}
