/* sim_job.c — the simulation job (sim.h, "The simulation job"): the stock, tools and target
 * loaded, the program read and simulated, the machined part written and compared with the plan's
 * own part and the target, and the report built. What `cncnet sim` used to do in the command
 * line, kept here so the command only parses options and prints. */
#include "sim/sim.h"
#include "post/canon.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void sim_job_default(sim_job_t *job)
{
    memset(job, 0, sizeof *job);
    job->fixture = -1;
    job->target_mm_per_unit = 1;
    sim_opts_default(&job->opts);
}

void sim_report_free(sim_report_t *rep)
{
    sim_free(&rep->r);
    gcode_free(&rep->prog);
    plan_free(&rep->plan);
    tools_free(&rep->lib);
}

/* The motion as rs274 prints it: the program read again in rs274's frame (the machine zero at
 * the work zero, as with an empty parameter file), so the tests can diff it with LinuxCNC's. */
static int write_motion(const char *prog_path, const char *path, const gcode_opts_t *go)
{
    gcode_opts_t g2 = *go;
    memset(g2.machine_zero, 0, sizeof g2.machine_zero);
    g2.rs274 = 1;
    gc_prog_t p2;
    int rc = gcode_read(prog_path, &g2, &p2);
    if (rc == 0) {
        cnc_afile_t af;
        if ((rc = cnc_afile_open(&af, path, "w")) == 0) {
            rc = gcode_write_motion(af.fp, &p2);
            rc = rc < 0 ? (cnc_afile_abort(&af), rc) : cnc_afile_commit(&af);
        }
    }
    gcode_free(&p2);
    return rc;
}

/* The machined part judged against the target and the plan's own carve. */
static int judge(const sim_job_t *job, sim_report_t *rep, const mesh_t *target)
{
    mesh_t machined = {0}, plan_mesh = {0};
    int rc = 0;
    if (job->output_path || job->target_path || job->plan_path)
        rc = sim_mesh(&rep->r, &machined);
    if (rc == 0 && job->output_path)
        rc = mesh_write(job->output_path, &machined, 0);
    metrics_opts_t mo;
    metrics_opts_default(&mo);
    if (rc == 0 && job->target_path) {
        if ((rc = sim_check_target(&rep->r, target, &rep->tg)) == 0 && machined.nt > 0)
            rc = metrics_eval(target, &machined, &mo, &rep->mt);
        rep->have_target = 1;
        rep->have_mt = rc == 0 && machined.nt > 0;
    }
    if (rc == 0 && job->plan_path) {
        if ((rc = sim_iou_vs_plan(&rep->r, &rep->plan, &rep->iou_grid)) == 0)
            rc = plan_carve_mesh(&rep->plan, job->opts.res, &plan_mesh);
        rep->have_grid = rc == 0;
        if (rc == 0 && plan_mesh.nt > 0 && machined.nt > 0) {
            rc = metrics_eval(&plan_mesh, &machined, &mo, &rep->mp);
            rep->have_mp = rc == 0;
        }
    }
    mesh_free(&machined);
    mesh_free(&plan_mesh);
    return rc;
}

int sim_job_run(const sim_job_t *job, sim_report_t *rep)
{
    memset(rep, 0, sizeof *rep);
    rep->iou_grid = NAN;
    CNC_CHECK(job && job->program, CNC_EINVAL, "sim job: no program given");
    sim_opts_t so = job->opts;
    if (job->machine_path)
        CNC_TRY(machfile_read(job->machine_path, &so.mach));
    if (job->fixture >= 0)
        so.mach.fix.kind = job->fixture;
    if (job->tools_path) {
        CNC_TRY(tools_read(job->tools_path, &rep->lib));
        so.tools = rep->lib.t;
        so.n_tools = rep->lib.n;
        so.tools_name = job->tools_path;
    }
    if (job->plan_path) {
        CNC_TRY(plan_read(job->plan_path, &rep->plan));
        so.plan = &rep->plan;
    }
    mesh_t target = {0};
    if (job->target_path) {
        mesh_read_opts_t mo;
        mesh_read_opts_default(&mo);
        mo.mm_per_unit = job->target_mm_per_unit;
        CNC_TRY(mesh_read(job->target_path, &mo, &target, NULL));
    }
    gcode_opts_t go;
    sim_gcode_opts(&so, &go);
    go.allow = job->allow;
    int rc = 0;
    if (job->motion_path)
        rc = write_motion(job->program, job->motion_path, &go);
    if (rc == 0)
        rc = gcode_read(job->program, &go, &rep->prog);
    if (rc == 0)
        rc = sim_run(&rep->prog, &so, &rep->r);
    if (rc == 0)
        rc = judge(job, rep, &target);
    mesh_free(&target);
    return rc;
}

static const char *level_name(gc_level_t l)
{
    return l == GC_NOTE_ERROR ? "error" : (l == GC_NOTE_WARNING ? "warning" : "info");
}

/* Positions to 0.1 µm: enough for any machine, and the JSON stays readable. */
static void add_vec(cJSON *o, const char *k, const double *v)
{
    cJSON *a = cJSON_AddArrayToObject(o, k);
    for (int i = 0; i < 3; i++)
        cJSON_AddItemToArray(a, cJSON_CreateNumber(round(v[i] * 1e4) / 1e4));
}

/* A figure that was not measured (no target, no plan, an empty mesh) is null, never 0. */
static void add_num(cJSON *o, const char *k, int have, double v)
{
    if (have && isfinite(v))
        cJSON_AddNumberToObject(o, k, v);
    else
        cJSON_AddNullToObject(o, k);
}

static void add_crc(cJSON *o, const char *k, int have, uint32_t crc)
{
    char hx[16];
    if (!have) {
        cJSON_AddNullToObject(o, k);
        return;
    }
    snprintf(hx, sizeof hx, "%08x", (unsigned)crc);
    cJSON_AddStringToObject(o, k, hx);
}

static void add_findings(cJSON *j, const sim_result_t *r)
{
    cJSON *fa = cJSON_AddArrayToObject(j, "findings");
    for (int i = 0; i < r->n_notes; i++) {
        const gc_note_t *n = &r->notes[i];
        cJSON *f = cJSON_CreateObject();
        cJSON_AddNumberToObject(f, "line", n->line);
        cJSON_AddStringToObject(f, "level", level_name(n->level));
        cJSON_AddStringToObject(f, "kind", n->kind);
        cJSON_AddStringToObject(f, "message", n->text);
        if (n->has_pos)
            add_vec(f, "at", n->pos);
        if (n->volume > 0)
            cJSON_AddNumberToObject(f, "volume_mm3", n->volume);
        if (n->depth > 0)
            cJSON_AddNumberToObject(f, "depth_mm", n->depth);
        cJSON_AddItemToArray(fa, f);
    }
}

char *sim_report_json(const sim_job_t *job, const sim_report_t *rep)
{
    const sim_result_t *r = &rep->r;
    const sim_target_t *tg = &rep->tg;
    int have_t = job->target_path != NULL;
    cJSON *j = cJSON_CreateObject();
    if (!j)
        return NULL;
    cJSON_AddStringToObject(j, "program", job->program);
    cJSON_AddNumberToObject(j, "lines", rep->prog.n_lines);
    cJSON_AddNumberToObject(j, "moves", r->n_moves);
    cJSON_AddNumberToObject(j, "res", job->opts.res);
    cJSON_AddNumberToObject(j, "cell_mm", r->h);
    add_num(j, "iou_vs_plan", rep->have_mp, rep->mp.iou);
    add_num(j, "f1_vs_plan", rep->have_mp, rep->mp.f1);
    add_num(j, "cd_vs_plan", rep->have_mp, rep->mp.cd);
    add_num(j, "nc_vs_plan", rep->have_mp, rep->mp.nc);
    add_num(j, "iou_vs_plan_grid", rep->have_grid, rep->iou_grid);
    add_crc(j, "plan_crc32", job->plan_path != NULL,
            job->plan_path ? canon_plan_crc32(&rep->plan) : 0);
    add_crc(j, "program_plan_crc32", rep->prog.plan_crc_line > 0, rep->prog.plan_crc);
    add_num(j, "iou_vs_target", rep->have_mt, rep->mt.iou);
    add_num(j, "f1_vs_target", rep->have_mt, rep->mt.f1);
    add_num(j, "cd_vs_target", rep->have_mt, rep->mt.cd);
    add_num(j, "nc_vs_target", rep->have_mt, rep->mt.nc);
    add_num(j, "max_overcut_mm", have_t, tg->max_overcut_mm);
    if (have_t)
        add_vec(j, "max_overcut_at", tg->overcut_pos);
    add_num(j, "max_material_left_mm", have_t, tg->max_left_mm);
    if (have_t)
        add_vec(j, "max_material_left_at", tg->left_pos);
    add_num(j, "gouge_mm3", have_t, tg->gouge_mm3);
    cJSON_AddNumberToObject(j, "stock_mm3", r->stock_mm3);
    cJSON_AddNumberToObject(j, "removed_mm3", r->removed_mm3);
    cJSON_AddNumberToObject(j, "machined_mm3", r->machined_mm3);
    cJSON_AddNumberToObject(j, "cycle_time_s", r->cycle_s);
    cJSON *tb = cJSON_AddObjectToObject(j, "time_s");
    cJSON_AddNumberToObject(tb, "feed", r->feed_s);
    cJSON_AddNumberToObject(tb, "rapid", r->rapid_s);
    cJSON_AddNumberToObject(tb, "tool_change", r->tool_change_s);
    cJSON_AddNumberToObject(tb, "index", r->index_s);
    cJSON_AddNumberToObject(tb, "dwell", r->dwell_s);
    cJSON_AddNumberToObject(tb, "air", r->air_s);
    cJSON_AddNumberToObject(tb, "link", r->link_s);
    cJSON_AddNumberToObject(tb, "cutting", r->feed_s - r->air_s - r->link_s);
    cJSON_AddNumberToObject(j, "feed_mm", r->feed_mm);
    cJSON_AddNumberToObject(j, "air_mm", r->air_mm);
    cJSON_AddNumberToObject(j, "link_mm", r->link_mm);
    /* the share of the feed length below the link feed that removed nothing */
    const double fed = r->feed_mm - r->link_mm;
    cJSON_AddNumberToObject(j, "air_fraction", fed > 0 ? r->air_mm / fed : 0);
    cJSON_AddNumberToObject(j, "link_cuts", r->n_link_cuts);
    cJSON_AddNumberToObject(j, "plunges", r->n_plunges);
    cJSON_AddNumberToObject(j, "overloads", r->n_overloads);
    /* the heaviest window against its tool's max_doc x D (null: no end mill with a max_doc cut) */
    add_num(j, "max_load_ratio", r->max_load > 0, r->max_load);
    add_num(j, "max_load_line", r->max_load > 0, r->max_load_line);
    cJSON_AddNumberToObject(j, "rapid_mm", r->rapid_mm);
    cJSON_AddNumberToObject(j, "tool_changes", r->n_tool_changes);
    cJSON_AddNumberToObject(j, "index_moves", r->n_index);
    cJSON_AddNumberToObject(j, "orientations", r->n_orient);
    cJSON *ta = cJSON_AddArrayToObject(j, "tools");
    for (int i = 0; i < r->n_tools; i++) {
        cJSON *t = cJSON_CreateObject();
        cJSON_AddNumberToObject(t, "tool", r->tool[i].number);
        cJSON_AddNumberToObject(t, "diameter_mm", r->tool[i].diameter);
        cJSON_AddNumberToObject(t, "cut_length_mm", r->tool[i].cut_mm);
        cJSON_AddNumberToObject(t, "feed_time_s", r->tool[i].feed_s);
        cJSON_AddNumberToObject(t, "cutting_time_s",
                                r->tool[i].feed_s - r->tool[i].air_s - r->tool[i].link_s);
        cJSON_AddNumberToObject(t, "air_time_s", r->tool[i].air_s);
        cJSON_AddNumberToObject(t, "air_length_mm", r->tool[i].air_mm);
        cJSON_AddNumberToObject(t, "link_time_s", r->tool[i].link_s);
        cJSON_AddNumberToObject(t, "link_length_mm", r->tool[i].link_mm);
        cJSON_AddNumberToObject(t, "rapid_time_s", r->tool[i].rapid_s);
        cJSON_AddNumberToObject(t, "tool_change_time_s", r->tool[i].tool_change_s);
        cJSON_AddNumberToObject(t, "plunges", r->tool[i].n_plunges);
        add_num(t, "max_doc_mm", r->tool[i].max_doc > 0, r->tool[i].max_doc);
        cJSON_AddNumberToObject(t, "overloads", r->tool[i].n_overloads);
        add_num(t, "max_load_ratio", r->tool[i].max_load > 0, r->tool[i].max_load);
        cJSON_AddItemToArray(ta, t);
    }
    cJSON_AddNumberToObject(j, "errors", r->n_errors);
    cJSON_AddNumberToObject(j, "warnings", r->n_warnings);
    cJSON_AddNumberToObject(j, "findings_not_listed", r->n_suppressed);
    add_findings(j, r);
    cJSON_AddNumberToObject(j, "sim_seconds", r->seconds);
    char *s = cJSON_Print(j);
    cJSON_Delete(j);
    return s;
}

void sim_report_print(FILE *f, const sim_job_t *job, const sim_report_t *rep)
{
    const sim_result_t *r = &rep->r;
    const sim_target_t *tg = &rep->tg;
    const char *prog_path = job->program;
    for (int i = 0; i < r->n_notes; i++) {
        const gc_note_t *n = &r->notes[i];
        if (n->line > 0)
            fprintf(f, "%s:%d: %s: %s [%s]\n", prog_path, n->line, level_name(n->level), n->text,
                    n->kind);
        else
            fprintf(f, "%s: %s: %s [%s]\n", prog_path, level_name(n->level), n->text, n->kind);
    }
    if (r->n_suppressed)
        fprintf(f, "(%d more findings not listed; --max-findings raises the limit)\n",
                r->n_suppressed);
    fprintf(f, "%s: %d lines, %d moves, %d tool changes, %d index moves, %d orientations\n",
            prog_path, rep->prog.n_lines, r->n_moves, r->n_tool_changes, r->n_index, r->n_orient);
    fprintf(f, "cycle time %.1f s (%.2f min): feed %.1f s, rapid %.1f s, tool changes %.1f s, "
               "index %.1f s, dwell %.1f s\n",
            r->cycle_s, r->cycle_s / 60, r->feed_s, r->rapid_s, r->tool_change_s, r->index_s,
            r->dwell_s);
    const double fed = r->feed_mm - r->link_mm;
    fprintf(f, "feed %.1f s = cutting %.1f s + air %.1f s + links %.1f s; links %.1f mm, %d "
               "cutting; air %.1f of %.1f mm fed below the link feed (air fraction %.1f %%); %d "
               "straight plunges of an end mill into material\n",
            r->feed_s, r->feed_s - r->air_s - r->link_s, r->air_s, r->link_s, r->link_mm,
            r->n_link_cuts, r->air_mm, fed, fed > 0 ? 100 * r->air_mm / fed : 0.0, r->n_plunges);
    if (r->max_load > 0)
        fprintf(f, "%d overloads; heaviest section %.2f x max_doc x D (line %d)\n",
                r->n_overloads, r->max_load, r->max_load_line);
    for (int i = 0; i < r->n_tools; i++)
        fprintf(f, "  T%d (D%.3f): cut length %.1f mm, %.1f s at feed (cutting %.1f s, air %.1f s, "
                   "links %.1f s), "
                   "rapids %.1f s, tool changes %.1f s, %d plunges, %d overloads\n",
                r->tool[i].number, r->tool[i].diameter, r->tool[i].cut_mm, r->tool[i].feed_s,
                r->tool[i].feed_s - r->tool[i].air_s - r->tool[i].link_s, r->tool[i].air_s,
                r->tool[i].link_s, r->tool[i].rapid_s,
                r->tool[i].tool_change_s, r->tool[i].n_plunges, r->tool[i].n_overloads);
    fprintf(f, "removed %.1f mm³ of %.1f mm³ stock (grid %d x %d x %d, cell %.4f mm)\n",
            r->removed_mm3, r->stock_mm3, r->g.n[0], r->g.n[1], r->g.n[2], r->h);
    if (rep->have_grid)
        fprintf(f, "vs the plan's part: IoU %.4f on the grid%s", rep->iou_grid,
                rep->have_mp ? "" : "\n");
    if (rep->have_mp)
        fprintf(f, ", mesh IoU %.4f F1 %.4f CD %.4f NC %.4f\n", rep->mp.iou, rep->mp.f1,
                rep->mp.cd, rep->mp.nc);
    if (job->target_path) {
        if (rep->have_mt)
            fprintf(f, "vs the target: IoU %.4f F1 %.4f CD %.4f NC %.4f\n", rep->mt.iou,
                    rep->mt.f1, rep->mt.cd, rep->mt.nc);
        fprintf(f, "gouges %.3f mm³; largest over-cut %.3f mm", tg->gouge_mm3, tg->max_overcut_mm);
        if (tg->max_overcut_mm > 0)
            fprintf(f, " at X%.3f Y%.3f Z%.3f (line %d)", tg->overcut_pos[0], tg->overcut_pos[1],
                    tg->overcut_pos[2], tg->overcut_line);
        fprintf(f, "; most material left %.3f mm at X%.3f Y%.3f Z%.3f\n", tg->max_left_mm,
                tg->left_pos[0], tg->left_pos[1], tg->left_pos[2]);
    }
    fprintf(f, "%d errors, %d warnings (simulated in %.2f s)\n", r->n_errors, r->n_warnings,
            r->seconds);
}

/* line_op[l] for l = 1..n_lines: the plan operation whose block holds program line l (the
 * post's "OP i MILL|DRILL" comment opens operation i's block), -1 before the first. */
static int program_line_ops(const char *program, int n_ops, int **out, int *n_lines)
{
    *out = NULL;
    FILE *f = fopen(program, "r");
    CNC_CHECK(f, CNC_EIO, "%s: cannot read", program);
    int cap = 1024, n = 0, cur = -1, c, at = 0;
    int *lo = cnc_calloc((size_t)cap + 1, sizeof *lo);
    char buf[64];
    if (!lo) {
        fclose(f);
        return CNC_ENOMEM;
    }
    lo[0] = -1;
    for (;;) { /* a line's first 63 characters are enough to find the comment's opening */
        c = fgetc(f);
        if (c == EOF || c == '\n') {
            buf[at] = 0;
            const char *q = strstr(buf, "OP ");
            int i;
            char kind[8];
            if (q && sscanf(q, "OP %d %7s", &i, kind) == 2 &&
                (!strcmp(kind, "MILL") || !strcmp(kind, "DRILL")) && i >= 0 && i < n_ops &&
                !strstr(buf, "SKIPPED")) /* a skipped operation emits nothing after it */
                cur = i;
            if (n + 1 >= cap) {
                int *t = cnc_realloc(lo, (size_t)2 * cap + 1, sizeof *lo);
                if (!t) {
                    free(lo);
                    fclose(f);
                    return CNC_ENOMEM;
                }
                lo = t;
                cap *= 2;
            }
            lo[++n] = cur;
            at = 0;
            if (c == EOF)
                break;
        } else if (at < (int)sizeof buf - 1) {
            buf[at++] = (char)c;
        }
    }
    fclose(f);
    *n_lines = n;
    *out = lo;
    return 0;
}

/* The errors an operation's own motion makes (crashes, gouges, limits), which leaving the
 * operation out removes; not the program's structure (no end, a tool missing, the spindle). */
static int sim_error_is_motion(const char *kind)
{
    static const char *const k[] = {"holder-collision", "shank-collision", "fixture-collision",
                                    "flute-length",     "rapid-in-material", "gouge",
                                    "below-fixture",    "limit",             "no-retract"};
    for (size_t i = 0; i < sizeof k / sizeof k[0]; i++)
        if (!strcmp(kind, k[i]))
            return 1;
    return 0;
}

int sim_check_program_ops(const char *program, const machfile_t *mach, const plan_t *plan,
                          int res, int *errors, int *warnings, char *first, size_t n,
                          uint8_t *bad, int *n_bad, int *n_unplaced)
{
    *errors = *warnings = 0;
    if (n)
        first[0] = 0;
    if (n_bad)
        *n_bad = 0;
    if (n_unplaced)
        *n_unplaced = 0;
    CNC_CHECK(program && mach && plan, CNC_EINVAL, "dry run: no program, machine or plan");
    sim_opts_t so;
    sim_opts_default(&so);
    so.mach = *mach;
    so.plan = plan;
    if (res > 0)
        so.res = res;
    if (bad)
        so.max_per_kind = 0; /* every finding listed, so that each one has its operation */
    gcode_opts_t go;
    sim_gcode_opts(&so, &go);
    gc_prog_t prog;
    sim_result_t r;
    memset(&r, 0, sizeof r);
    int rc = gcode_read(program, &go, &prog);
    if (rc == 0)
        rc = sim_run(&prog, &so, &r);
    if (rc == 0) {
        *errors = r.n_errors, *warnings = r.n_warnings;
        for (int i = 0; i < r.n_notes && n; i++)
            if (r.notes[i].level == GC_NOTE_ERROR) {
                snprintf(first, n, "line %d: %s: %s", r.notes[i].line, r.notes[i].kind,
                         r.notes[i].text);
                break;
            }
    }
    if (bad)
        memset(bad, 0, (size_t)plan->n_ops);
    if (rc == 0 && bad && r.n_errors > 0) {
        int nl = 0, *lo = NULL;
        int *last_cut = cnc_calloc((size_t)plan->n_ops + 1, sizeof *last_cut);
        if (last_cut && program_line_ops(program, plan->n_ops, &lo, &nl) == 0) {
            /* the post writes an operation's lead-in (the retract, a tool change, the index,
             * a set-up stop) before its "OP i" comment: a line after the last cutting move of
             * a block belongs to the next operation's way in */
            for (int k = 0; k < prog.n; k++) {
                const gc_move_t *m = &prog.m[k];
                if ((m->kind == GC_FEED || m->kind == GC_ARC) && m->line >= 1 && m->line <= nl &&
                    lo[m->line] >= 0)
                    last_cut[lo[m->line]] = m->line;
            }
            int next = -1;
            for (int l = nl; l >= 1; l--) {
                int op = lo[l];
                if (l > 1 && lo[l - 1] != op && op >= 0) { /* the first line of op's block */
                    lo[l] = op;
                    next = op;
                    continue;
                }
                if (op >= 0 && l > last_cut[op] && next >= 0)
                    lo[l] = next; /* the header (op < 0) stays unplaced */
            }
            for (int i = 0; i < r.n_notes; i++) {
                const gc_note_t *e = &r.notes[i];
                if (e->level != GC_NOTE_ERROR)
                    continue;
                int l = e->line, op = l >= 1 && l <= nl ? lo[l] : -1;
                if (op < 0 || !sim_error_is_motion(e->kind)) {
                    if (n_unplaced)
                        (*n_unplaced)++;
                } else if (!bad[op]) {
                    bad[op] = 1;
                    if (n_bad)
                        (*n_bad)++;
                }
            }
        } else if (n_unplaced) { /* the errors stand, unplaced: nothing is left out for them */
            *n_unplaced = r.n_errors;
        }
        free(lo);
        free(last_cut);
    }
    sim_free(&r);
    gcode_free(&prog);
    return rc;
}

int sim_check_program(const char *program, const machfile_t *mach, const plan_t *plan, int res,
                      int *errors, int *warnings, char *first, size_t n)
{
    return sim_check_program_ops(program, mach, plan, res, errors, warnings, first, n, NULL, NULL,
                                 NULL);
}
