/* render_job.c — what `cncnet render` and `cncnet sim --png` run (render.h, docs/render.md):
 * the input read by the module that owns its format (mesh.h, plan.h, the simulator's G-code
 * reader and job), then drawn by one of the pictures. */
#include "render/render.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>

void render_job_default(render_job_t *job)
{
    memset(job, 0, sizeof *job);
    render_opts_default(&job->ro);
    job->target_mm_per_unit = 1;
    job->mm_per_unit = 1;
    job->res = 96;
    sim_job_default(&job->sim);
}

render_input_t render_input_kind(const char *path)
{
    char ext[16];
    cnc_path_ext(path, ext, sizeof ext);
    const char *e = ext[0] == '.' ? ext + 1 : ext;
    if (!strcasecmp(e, "stl") || !strcasecmp(e, "obj") || !strcasecmp(e, "off") ||
        !strcasecmp(e, "ply"))
        return RENDER_IN_MESH;
    if (!strcasecmp(e, "json"))
        return RENDER_IN_PLAN;
    if (!strcasecmp(e, "csv"))
        return RENDER_IN_CURVE;
    return RENDER_IN_PROGRAM;
}

static int read_target(const char *path, double mm_per_unit, mesh_t *m)
{
    mesh_read_opts_t ro;
    mesh_read_opts_default(&ro);
    ro.mm_per_unit = mm_per_unit;
    return mesh_read(path, &ro, m, NULL);
}

/* The stock box of a simulation in its output frame (sim.h: part frame + out_offset). */
static void sim_stock_box(const sim_job_t *job, const sim_report_t *rep, double lo[3],
                          double hi[3])
{
    double size[3];
    if (job->plan_path)
        plan_stock_size_mm(&rep->plan, size);
    else
        memcpy(size, job->opts.stock_mm, sizeof size);
    for (int a = 0; a < 3; a++) {
        lo[a] = rep->r.out_offset[a] - 0.5 * size[a];
        hi[a] = rep->r.out_offset[a] + 0.5 * size[a];
    }
}

int render_sim_pictures(const sim_job_t *job, const sim_report_t *rep, const char *paths_png,
                        const char *part_png, const render_opts_t *o)
{
    int rc = 0;
    if (paths_png) {
        machfile_t mach = job->opts.mach;
        if (job->machine_path)
            CNC_TRY(machfile_read(job->machine_path, &mach));
        double size[3];
        if (job->plan_path)
            plan_stock_size_mm(&rep->plan, size);
        else
            memcpy(size, job->opts.stock_mm, sizeof size);
        char title[1100];
        snprintf(title, sizeof title, "%s: toolpaths", job->program);
        CNC_TRY(render_picture_paths(paths_png, &rep->prog, &mach, size, job->opts.origin, title, o));
    }
    if (part_png) {
        mesh_t machined = {0}, target = {0};
        rc = sim_mesh(&rep->r, &machined);
        if (rc == 0 && job->target_path)
            rc = read_target(job->target_path, job->target_mm_per_unit, &target);
        if (rc == 0) {
            double lo[3], hi[3];
            sim_stock_box(job, rep, lo, hi);
            char title[1100];
            snprintf(title, sizeof title, "%s: the machined part", job->program);
            rc = render_picture_overview(part_png, job->target_path ? &target : NULL, &machined,
                                         lo, hi, title, o, NULL, NULL);
        }
        mesh_free(&machined);
        mesh_free(&target);
    }
    return rc;
}

int render_job_run(const render_job_t *job)
{
    CNC_CHECK(job && job->input && job->output, CNC_EINVAL, "render: an input and -o are required");
    int rc = 0;
    switch (render_input_kind(job->input)) {
    case RENDER_IN_MESH: {
        mesh_t m = {0}, target = {0};
        rc = read_target(job->input, job->mm_per_unit, &m);
        if (rc == 0 && job->target_path)
            rc = read_target(job->target_path, job->target_mm_per_unit, &target);
        if (rc == 0 && job->target_path)
            rc = render_picture_overview(job->output, &target, &m, NULL, NULL, job->input,
                                         &job->ro, NULL, NULL);
        else if (rc == 0)
            rc = render_picture_mesh(job->output, &m, job->input, &job->ro);
        mesh_free(&m);
        mesh_free(&target);
        return rc;
    }
    case RENDER_IN_PLAN: {
        plan_t p;
        memset(&p, 0, sizeof p);
        rc = plan_read(job->input, &p);
        if (rc == 0 && job->ops)
            rc = render_picture_ops(job->output, &p, job->input, &job->ro);
        else if (rc == 0)
            rc = render_picture_plan(job->output, &p, job->res, &job->ro);
        plan_free(&p);
        return rc;
    }
    case RENDER_IN_CURVE:
        return render_picture_curve(job->output, job->input, job->input, &job->ro);
    default: break;
    }
    /* a program: read by the simulator's reader; simulated only when the machined part is
     * wanted */
    sim_job_t sj = job->sim;
    sj.program = job->input;
    sim_report_t rep;
    if (job->machined) {
        sj.target_path = job->target_path;
        sj.target_mm_per_unit = job->target_mm_per_unit;
        rc = sim_job_run(&sj, &rep);
        if (rc == 0)
            rc = render_sim_pictures(&sj, &rep, NULL, job->output, &job->ro);
        sim_report_free(&rep);
        return rc;
    }
    memset(&rep, 0, sizeof rep);
    sim_opts_t so = sj.opts;
    if (sj.machine_path)
        rc = machfile_read(sj.machine_path, &so.mach);
    if (rc == 0 && sj.fixture >= 0)
        so.mach.fix.kind = sj.fixture;
    if (rc == 0 && sj.tools_path && (rc = tools_read(sj.tools_path, &rep.lib)) == 0) {
        so.tools = rep.lib.t;
        so.n_tools = rep.lib.n;
    }
    if (rc == 0 && sj.plan_path && (rc = plan_read(sj.plan_path, &rep.plan)) == 0)
        so.plan = &rep.plan;
    if (rc == 0 && !sj.plan_path && !(so.stock_mm[0] > 0 && so.stock_mm[1] > 0 && so.stock_mm[2] > 0))
        rc = cnc_error_set(CNC_EINVAL, "render: a program needs --plan PLAN or --stock X,Y,Z");
    gcode_opts_t go;
    if (rc == 0) {
        sim_gcode_opts(&so, &go);
        go.allow = sj.allow;
        rc = gcode_read(sj.program, &go, &rep.prog);
    }
    if (rc == 0) {
        double size[3];
        if (sj.plan_path)
            plan_stock_size_mm(&rep.plan, size);
        else
            memcpy(size, so.stock_mm, sizeof size);
        char title[1100];
        snprintf(title, sizeof title, "%s: toolpaths", sj.program);
        rc = render_picture_paths(job->output, &rep.prog, &so.mach, size, so.origin, title,
                                  &job->ro);
    }
    sim_report_free(&rep);
    return rc;
}
