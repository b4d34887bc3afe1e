/* post_job.c — the post job (post.h, "The post job"): the plan, dialect, machine file and tool
 * library found and read, the canonical stream built and emitted, and the program, tool table,
 * set-up sheet and motion written. What `cncnet post` used to do in the command line, so that
 * `cncnet plan` runs the same job without building a command line for it. */
#include "post/post.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <stdio.h>
#include <string.h>
#include <unistd.h>

void post_job_default(post_job_t *job)
{
    memset(job, 0, sizeof *job);
    job->post_name = "linuxcnc";
    job->tbl_inch = -1;
    job->engagement = 1;
    canon_opts_default(&job->opt);
}

int post_find_in_dirs(const char *dirs, const char *name, char *out, size_t n)
{
    const char *s = dirs ? dirs : "";
    while (*s) {
        const char *e = strchr(s, ':');
        size_t k = e ? (size_t)(e - s) : strlen(s);
        if (k > 0) {
            snprintf(out, n, "%.*s/%s", (int)k, s, name);
            if (access(out, R_OK) == 0)
                return 1;
        }
        s += k;
        if (*s == ':')
            s++;
    }
    return 0;
}

/* An option problem (not a file's): the command line reports it as a usage error (exit 2 and a
 * pointer to --help), as it did when it checked these itself. */
static int bad_option(post_result_t *out, const char *msg)
{
    out->bad_option = 1;
    return cnc_error_set(CNC_EINVAL, "%s", msg);
}

/* The program from the memory buffer, atomically (a reader never sees half a program). */
static int write_program(const char *path, const post_buf_t *buf)
{
    cnc_afile_t af;
    CNC_TRY(cnc_afile_open(&af, path, "w"));
    if (fwrite(buf->data, 1, buf->n, af.fp) != buf->n) {
        cnc_afile_abort(&af);
        return cnc_error_set(CNC_EIO, "%s: write failed", path);
    }
    return cnc_afile_commit(&af);
}

static int write_motion(const char *path, const canon_prog_t *prog, const post_dialect_t *d,
                        int inch)
{
    cnc_afile_t af;
    CNC_TRY(cnc_afile_open(&af, path, "w"));
    int rc = canon_write_motion(af.fp, prog, inch, inch ? d->dec_in : d->dec_mm);
    if (rc < 0) {
        cnc_afile_abort(&af);
        return rc;
    }
    return cnc_afile_commit(&af);
}

/* The files in order, the dialect and the plan already read. */
static int emit(const post_job_t *job, const post_dialect_t *d, const machfile_t *mach,
                const tool_lib_t *lib, const char *tools_path, const plan_t *plan,
                post_result_t *out)
{
    canon_opts_t opt = job->opt;
    opt.rotary = d->rotary;
    canon_prog_t prog;
    post_buf_t buf = {0};
    int rc = canon_build(plan, lib, mach, &opt, &prog);
    if (rc < 0)
        return rc;
    post_info_t info = {job->plan_path, mach->name, tools_path, job->inch};
    post_writer_t w = {post_buf_write, &buf};
    rc = post_emit(d, &prog, plan, &info, &w);
    /* The tool table and the set-up sheet first, the program last: a failure part-way never
     * leaves a new program beside an old table or sheet (each file is itself atomic). */
    if (rc == 0)
        rc = tools_save_tbl(out->tbl, prog.tools, prog.n_tools,
                            job->tbl_inch < 0 ? job->inch : job->tbl_inch);
    if (rc == 0)
        rc = post_write_setup_sheet(&prog, plan, mach, d, out->sheet);
    if (rc == 0)
        rc = write_program(out->program, &buf);
    if (rc == 0 && job->motion)
        rc = write_motion(job->motion, &prog, d, job->inch);
    if (rc == 0) {
        for (size_t i = 0; i < buf.n; i++)
            out->lines += buf.data[i] == '\n';
        out->prog = prog; /* the caller's now */
    } else {
        canon_free(&prog);
    }
    post_buf_free(&buf);
    return rc;
}

void post_result_free(post_result_t *out)
{
    canon_free(&out->prog);
}

int post_run(const post_job_t *job, post_result_t *out)
{
    memset(out, 0, sizeof *out);
    CNC_CHECK(job && job->program && (job->plan || job->plan_path), CNC_EINVAL,
              "post job: a plan and a program path are required");
    /* every output path as given or refused: a path cut to fit a buffer would name another file */
    if (strlen(job->program) >= sizeof out->program ||
        (job->tbl && strlen(job->tbl) >= sizeof out->tbl) ||
        (job->sheet && strlen(job->sheet) >= sizeof out->sheet))
        return bad_option(out, "output path too long");
    snprintf(out->program, sizeof out->program, "%s", job->program);
    /* PROGRAM with its extension replaced by .tbl / .setup.md */
    char stem[4096];
    snprintf(stem, sizeof stem, "%s", job->program);
    char *slash = strrchr(stem, '/'), *dot = strrchr(stem, '.');
    if (dot && (!slash || dot > slash))
        *dot = 0;
    if ((!job->tbl || !job->sheet) && strlen(stem) + 10 > sizeof stem)
        return bad_option(out, "output path too long");
    if (job->tbl)
        snprintf(out->tbl, sizeof out->tbl, "%s", job->tbl);
    else
        snprintf(out->tbl, sizeof out->tbl, "%s.tbl", stem);
    if (job->sheet)
        snprintf(out->sheet, sizeof out->sheet, "%s", job->sheet);
    else
        snprintf(out->sheet, sizeof out->sheet, "%s.setup.md", stem);

    const char *dirs = job->post_dirs ? job->post_dirs : "";
    post_dialect_t d;
    CNC_TRY(post_dialect_find(job->post_name ? job->post_name : "linuxcnc", dirs, &d));
    snprintf(out->dialect, sizeof out->dialect, "%s", d.name);
    if (job->rotation)
        CNC_TRY(post_dialect_set_rotation(&d, job->rotation)); /* CNC_EINVAL: bad input */
    if (job->opt.arc_tol_mm > 0 && !d.arcs) {
        char msg[1200];
        snprintf(msg, sizeof msg, "--arc-tolerance: post %s takes no arcs (arcs 0 in %s)", d.name,
                 d.path);
        return bad_option(out, msg);
    }
    machfile_t mach;
    char path_buf[4096], tools_buf[4096];
    if (job->machine_path)
        CNC_TRY(machfile_read(job->machine_path, &mach));
    else if (post_find_in_dirs(dirs, "default.machine", path_buf, sizeof path_buf))
        CNC_TRY(machfile_read(path_buf, &mach));
    else
        machfile_default(&mach);
    const char *tools_path = job->tools_path;
    if (!tools_path) {
        if (!post_find_in_dirs(dirs, "default.tools", tools_buf, sizeof tools_buf)) {
            char msg[8400];
            snprintf(msg, sizeof msg, "no default.tools in %s: give --tools FILE", dirs);
            return bad_option(out, msg);
        }
        tools_path = tools_buf;
    }
    tool_lib_t lib;
    CNC_TRY(tools_read(tools_path, &lib));
    if (job->material) {
        /* the material's cutting data replace the file's feeds (but for feeds=fixed tools) */
        char mat_buf[4096];
        const char *mat_path = job->materials_path;
        if (!mat_path) {
            if (!post_find_in_dirs(dirs, "materials.tbl", mat_buf, sizeof mat_buf)) {
                tools_free(&lib);
                char msg[8400];
                snprintf(msg, sizeof msg, "no materials.tbl in %s: give --materials FILE", dirs);
                return bad_option(out, msg);
            }
            mat_path = mat_buf;
        }
        mat_table_t mt;
        int rc_m = materials_read(mat_path, &mt);
        if (rc_m == 0)
            rc_m = materials_apply(&mt, job->material, &mach, job->engagement, &lib);
        materials_free(&mt);
        if (rc_m < 0) {
            tools_free(&lib);
            out->bad_option = rc_m == CNC_EINVAL;
            return rc_m;
        }
    }
    plan_t own;
    const plan_t *plan = job->plan;
    int rc = 0;
    if (!plan) {
        if ((rc = plan_read(job->plan_path, &own)) < 0) {
            tools_free(&lib);
            return rc;
        }
        plan = &own;
    }
    rc = emit(job, &d, &mach, &lib, tools_path, plan, out);
    if (plan == &own)
        plan_free(&own);
    tools_free(&lib);
    return rc;
}
