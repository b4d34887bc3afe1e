/* test_job.c — the jobs the command line runs, called from C as another program would: the post
 * job (post_run), the simulation job (sim_job_run and its JSON report) and the plan job
 * (job_plan_run) on a generated part, in a scratch folder. The CLI tests check the printed
 * output; these check the library contract: files written, results filled, events in order. */
#include "gen/gen.h"
#include "job/job.h"
#include "mesh/mesh.h"
#include "plan/rough.h"
#include "post/post.h"
#include "voxel/norm.h"
#include "workcell/workcell.h"
#include "sim/sim.h"
#include "testlib.h"
#include <cjson/cJSON.h>
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static char dir[256];

static int exists(const char *path)
{
    return access(path, R_OK) == 0;
}

/* The program as post_run wrote it (malloc'ed, NUL-terminated). */
static char *slurp(const char *path)
{
    char *s = NULL;
    size_t n = 0;
    return cnc_file_read(path, 0, &s, &n) == 0 ? s : NULL;
}

static void test_post_run(void)
{
    char nc[512], nc2[512];
    snprintf(nc, sizeof nc, "%s/asym.nc", dir);
    snprintf(nc2, sizeof nc2, "%s/asym2.nc", dir);
    post_job_t job;
    post_job_default(&job);
    job.plan_path = "tests/data/post/asym.json";
    job.post_dirs = "posts";
    job.program = nc;
    post_result_t r;
    int rc = post_run(&job, &r);
    CHECK(rc == 0, "post_run: %s", cnc_last_error());
    CHECK(!strcmp(r.dialect, "linuxcnc"), "dialect '%s'", r.dialect);
    CHECK(r.prog.n_ops > 0 && r.lines > 0 && r.prog.n_tools > 0 && r.prog.cycle_s > 0,
          "ops %d lines %zu tools %d cycle %g", r.prog.n_ops, r.lines, r.prog.n_tools,
          r.prog.cycle_s);
    post_result_free(&r);
    char want[600];
    snprintf(want, sizeof want, "%s/asym.tbl", dir);
    CHECK(!strcmp(r.tbl, want) && exists(r.tbl), "tool table '%s'", r.tbl);
    snprintf(want, sizeof want, "%s/asym.setup.md", dir);
    CHECK(!strcmp(r.sheet, want) && exists(r.sheet), "set-up sheet '%s'", r.sheet);

    /* the same plan from memory: the same program, byte for byte */
    plan_t plan;
    CHECK(plan_read(job.plan_path, &plan) == 0, "%s", cnc_last_error());
    job.plan = &plan;
    job.program = nc2;
    CHECK(post_run(&job, &r) == 0, "post_run (plan in memory): %s", cnc_last_error());
    post_result_free(&r);
    char *a = slurp(nc), *b = slurp(nc2);
    CHECK(a && b && !strcmp(a, b), "a plan in memory posts differently from its file");
    free(a);
    free(b);
    plan_free(&plan);

    /* an option problem is flagged as such (the CLI makes it a usage error), and writes nothing */
    char nc3[512];
    snprintf(nc3, sizeof nc3, "%s/none.nc", dir);
    job.plan = NULL;
    job.program = nc3;
    job.post_name = "posts/linuxcnc.post";
    job.post_dirs = "/nonexistent";
    rc = post_run(&job, &r);
    CHECK(rc == CNC_EINVAL && r.bad_option, "no default.tools: rc %d bad_option %d", rc,
          r.bad_option);
    CHECK(strstr(cnc_last_error(), "default.tools") != NULL, "message '%s'", cnc_last_error());
    CHECK(!exists(nc3), "a program was written after a refusal");
    post_result_free(&r);
}

static void test_sim_job(void)
{
    char nc[512];
    snprintf(nc, sizeof nc, "%s/asym.nc", dir);
    sim_job_t job;
    sim_job_default(&job);
    job.program = nc;
    job.plan_path = "tests/data/post/asym.json";
    job.opts.res = 48;
    sim_report_t rep;
    int rc = sim_job_run(&job, &rep);
    CHECK(rc == 0, "sim_job_run: %s", cnc_last_error());
    CHECK(rep.r.n_moves > 0 && rep.have_grid, "moves %d, grid IoU %d", rep.r.n_moves,
          rep.have_grid);
    CHECK(rep.iou_grid > 0.5, "IoU against the plan %g", rep.iou_grid);
    char *s = sim_report_json(&job, &rep);
    CHECK(s && strstr(s, "\"iou_vs_plan_grid\""), "JSON report: %s", s ? s : "(null)");
    /* the program names the plan it came from: both CRCs in the report, and equal */
    const char *p = s ? strstr(s, "\"plan_crc32\":") : NULL;
    const char *q = s ? strstr(s, "\"program_plan_crc32\":") : NULL;
    CHECK(p && q && !strncmp(strchr(p, ':'), strchr(q, ':'), 12), "plan CRCs differ");
    free(s);
    sim_report_free(&rep);

    sim_job_default(&job);
    job.program = "tests/data/no-such-program.nc";
    job.opts.stock_mm[0] = job.opts.stock_mm[1] = job.opts.stock_mm[2] = 10;
    CHECK(sim_job_run(&job, &rep) < 0, "a missing program was simulated");
    sim_report_free(&rep);
}

typedef struct {
    int notes, train, begin, end, order_ok;
} events_t;

static void on_event(void *ctx, const job_event_t *e)
{
    events_t *ev = ctx;
    switch (e->kind) {
    case JOB_EV_NOTE:
        ev->notes++;
        if (!e->cmd || !e->text)
            ev->order_ok = 0;
        break;
    case JOB_EV_TRAIN_BEGIN:
        ev->begin++;
        break;
    case JOB_EV_TRAIN:
        ev->train++;
        if (ev->begin != 1 || ev->end != 0)
            ev->order_ok = 0; /* progress only between begin and end */
        break;
    case JOB_EV_TRAIN_END:
        ev->end++;
        break;
    default:
        ev->order_ok = 0; /* no stream asked for */
    }
}

static void test_job_plan(void)
{
    char part[512], out[512], f[700];
    snprintf(part, sizeof part, "%s/step.stl", dir);
    snprintf(out, sizeof out, "%s/plan", dir);
    mesh_t m = {0};
    CHECK(gen_part("step", 4, &m) == 0, "%s", cnc_last_error());
    CHECK(mesh_write(part, &m, 0) == 0, "%s", cnc_last_error());
    mesh_free(&m);
    plan_job_t job;
    job_plan_default(&job);
    job.part_path = part;
    job.dir = out;
    job.iters = 1;
    job.seed = 7;
    job.res = 32;
    job.mc.enc.res = 16;
    job.post_dirs = "posts";
    job.manual_setup = 1;
    events_t ev = {.order_ok = 1};
    job.event = on_event;
    job.ctx = &ev;
    plan_job_result_t r;
    int rc = job_plan_run(&job, &r);
    CHECK(rc == 0, "job_plan_run: %s", cnc_last_error());
    CHECK(r.iters == 1 && r.n_ops > 0 && !r.interrupted && !r.streamed, "iters %ld ops %d",
          r.iters, r.n_ops);
    CHECK(r.mt.iou > 0 && r.mt.iou <= 1, "IoU %g", r.mt.iou);
    CHECK(ev.begin == 1 && ev.end == 1 && ev.train >= 1 && ev.notes > 0 && ev.order_ok,
          "events: begin %d end %d train %d notes %d order %d", ev.begin, ev.end, ev.train,
          ev.notes, ev.order_ok);
    static const char *ext[] = {"plan.json", "result.stl", "report.json", "curve.csv"};
    for (int i = 0; i < 4; i++) {
        snprintf(f, sizeof f, "%s/step.%s", out, ext[i]);
        CHECK(exists(f), "%s not written", f);
    }
    /* the G-code through post_run: the step part's plan posts (manual set-up) */
    snprintf(f, sizeof f, "%s/step.nc", out);
    CHECK(!r.post_failed && exists(f), "%s not written (post failed: %d)", f, r.post_failed);

    /* a bad part fails with a message and no result */
    job.part_path = "tests/data/no-such-part.stl";
    CHECK(job_plan_run(&job, &r) < 0 && strstr(cnc_last_error(), "no-such-part"), "missing part: %s",
          cnc_last_error());
}

/* --iters 0 writes the warm start's roughing plan exactly: the plan file holds the very passes
 * that rough_plan makes for the part on its own (same normalisation, tools, machine and
 * grid), none dropped, none changed, no drilling step added. */
static void test_job_plan_iters0(void)
{
    char part[512], out[512], f[700];
    snprintf(part, sizeof part, "%s/bracket.stl", dir);
    snprintf(out, sizeof out, "%s/plan0", dir);
    mesh_t m = {0};
    CHECK(gen_part("bracket", 5, &m) == 0, "%s", cnc_last_error());
    CHECK(mesh_write(part, &m, 0) == 0, "%s", cnc_last_error());
    mesh_free(&m);
    plan_job_t job;
    job_plan_default(&job);
    job.part_path = part;
    job.dir = out;
    job.iters = 0;
    job.no_train = 1;
    job.holes = 0;  /* the stages after training add their own operations */
    job.finish = 0;
    job.res = 32;
    job.mc.enc.res = 16;
    job.rough_cells = 64;
    job.paper_tools = 1;
    job.no_post = 1;
    job.post_dirs = "posts";
    plan_job_result_t r;
    CHECK(job_plan_run(&job, &r) == 0, "job_plan_run --iters 0: %s", cnc_last_error());
    CHECK(r.iters == 0, "--iters 0 ran %ld iterations", r.iters);
    snprintf(f, sizeof f, "%s/bracket.plan.json", out);
    plan_t got;
    CHECK(plan_read(f, &got) == 0, "%s", cnc_last_error());

    /* the warm start on its own */
    mesh_t part_mm = {0}, unit = {0};
    CHECK(mesh_read(part, NULL, &part_mm, NULL) == 0, "%s", cnc_last_error());
    plan_t ref;
    CHECK(plan_init_for_mesh(&ref, &part_mm, part, 1, 0) == 0, "%s", cnc_last_error());
    CHECK(mesh_alloc(&unit, part_mm.nv, part_mm.nt) == 0, "alloc");
    memcpy(unit.v, part_mm.v, (size_t)part_mm.nv * 3 * sizeof *unit.v);
    memcpy(unit.t, part_mm.t, (size_t)part_mm.nt * 3 * sizeof *unit.t);
    norm_mesh_to_unit(&ref.norm, &unit);
    machfile_t mach;
    CHECK(machfile_read("posts/default.machine", &mach) == 0, "%s", cnc_last_error());
    rough_fixture_t fx;
    rough_fixture_from(&mach, ref.stock_half, ref.norm.scale, &fx);
    rough_opts_t ro;
    rough_opts_default(&ro);
    ro.cells = 64;
    ro.max_ops = 30;
    ro.fixture = &fx;
    static const double radii[] = {0.025, 0.05, 0.075, 0.1}; /* the paper's milling set */
    machine_op_t *ops = NULL;
    int *slots = NULL, n = 0;
    CHECK(rough_plan(&unit, ref.stock_half, radii, 4, &ro, 100, &ops, &slots, &n) == 0, "%s",
          cnc_last_error());
    CHECK(n > 0, "the warm start made no passes");
    CHECK(got.n_ops == n, "--iters 0 wrote %d operations, the warm start has %d", got.n_ops, n);
    double worst = 0;
    for (int i = 0; i < n && i < got.n_ops; i++) {
        const machine_op_t *a = &got.ops[i], *b = &ops[i];
        CHECK(a->type == MACHINE_OP_MILL && a->n_path == b->n_path, "op %d: type %d, %d points",
              i, a->type, a->n_path);
        double d = fmax(fabs(a->theta[0] - b->theta[0]), fabs(a->theta[1] - b->theta[1]));
        d = fmax(d, fmax(fabs(a->radius - b->radius), fabs(a->depth - b->depth)));
        for (int k = 0; k < 2 * b->n_path && a->n_path == b->n_path; k++)
            d = fmax(d, fabs(a->path[k] - b->path[k]));
        worst = fmax(worst, d);
    }
    CHECK(worst < 1e-12, "--iters 0 differs from the warm start by %g", worst);
    rough_ops_free(ops, n);
    free(slots);
    plan_free(&got);
    plan_free(&ref);
    mesh_free(&part_mm);
    mesh_free(&unit);
}

/* The program's gate (job.c gate_program): with the roughing cap's sequence check turned off
 * (rough_value_only, a fault injected for this test), the mixed sample at 6 roughing passes
 * keeps deep passes whose holders need the shallower ones left out: its first program has
 * holder collisions (214 when this was written). The gate must leave those operations out
 * and end with a program the dry run, run here on its own, finds clean, and with some
 * operations still in the plan. */
static void test_job_gate(void)
{
    char out[512], f[700], nc[700];
    snprintf(out, sizeof out, "%s/gate", dir);
    plan_job_t job;
    job_plan_default(&job);
    job.part_path = "samples/mixed.stl";
    job.dir = out;
    job.iters = 0;
    job.no_train = 1;
    job.holes = 0;
    job.finish = 0;
    job.res = 64;
    job.rough_ops = 6;
    job.rough_value_only = 1;
    job.no_pictures = 1;
    job.quiet = 1;
    job.post_dirs = "posts";
    plan_job_result_t r;
    CHECK(job_plan_run(&job, &r) == 0, "job_plan_run: %s", cnc_last_error());
    CHECK(r.checked && r.program_errors == 0, "after the gate: checked %d, %d errors (%s)",
          r.checked, r.program_errors, r.program_first);
    CHECK(r.n_ops > 0 && r.n_ops < 6, "%d operations kept of 6", r.n_ops);
    snprintf(f, sizeof f, "%s/mixed.report.json", out);
    FILE *fp = fopen(f, "rb");
    CHECK(fp, "%s not written", f);
    char *txt = calloc(1, 1 << 20);
    size_t n = fp && txt ? fread(txt, 1, (1 << 20) - 1, fp) : 0;
    if (fp)
        fclose(fp);
    cJSON *rep = n ? cJSON_Parse(txt) : NULL;
    free(txt);
    const cJSON *g = cJSON_GetObjectItem(rep, "program_gate");
    const cJSON *e0 = cJSON_GetObjectItem(g, "errors_first"), *lo = cJSON_GetObjectItem(g, "ops_left_out");
    CHECK(cJSON_IsNumber(e0) && e0->valuedouble > 0, "the injected fault gave no error: the test "
          "tests nothing (program_gate %s)", g ? "present" : "missing");
    printf("gate: %g errors in the first program, %g operations left out in %g rounds, %d kept\n",
           cJSON_IsNumber(e0) ? e0->valuedouble : -1, cJSON_IsNumber(lo) ? lo->valuedouble : -1,
           cJSON_GetObjectItem(g, "rounds") ? cJSON_GetObjectItem(g, "rounds")->valuedouble : -1,
           r.n_ops);
    CHECK(cJSON_IsNumber(lo) && lo->valuedouble >= 1 && (int)lo->valuedouble + r.n_ops <= 6,
          "ops_left_out %g with %d kept", cJSON_IsNumber(lo) ? lo->valuedouble : -1, r.n_ops);
    cJSON_Delete(rep);
    /* the program and plan as written, judged by the simulator alone */
    plan_t plan;
    snprintf(f, sizeof f, "%s/mixed.plan.json", out);
    snprintf(nc, sizeof nc, "%s/mixed.nc", out);
    CHECK(plan_read(f, &plan) == 0, "%s", cnc_last_error());
    CHECK(plan.n_ops == r.n_ops, "the plan file has %d operations, the run %d", plan.n_ops, r.n_ops);
    machfile_t mach;
    CHECK(machfile_read("posts/default.machine", &mach) == 0, "%s", cnc_last_error());
    int err = -1, warn = -1;
    char first[300];
    CHECK(sim_check_program(nc, &mach, &plan, 64, &err, &warn, first, sizeof first) == 0, "%s",
          cnc_last_error());
    CHECK(err == 0, "the gated program has %d errors: %s", err, first);
    plan_free(&plan);
}

int main(void)
{
    /* a scratch folder of this run's own (removed at the end) */
    const char *tmp = getenv("TMPDIR");
    snprintf(dir, sizeof dir, "%s/cncnet-test-job.%ld", tmp && *tmp ? tmp : "/tmp", (long)getpid());
    if (mkdir(dir, 0777) != 0) {
        printf("cannot create %s\n", dir);
        return 1;
    }
    test_post_run();
    test_sim_job();
    test_job_plan();
    test_job_plan_iters0();
    test_job_gate();
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    CHECK(system(cmd) == 0, "could not remove %s", dir);
    return test_report("test_job");
}
