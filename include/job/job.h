/* job.h — the end-to-end jobs the command line runs, above the pipeline: `cncnet plan`'s
 * learning job (a part in; the plan, the machined part, the metrics report, the training curve,
 * the G-code through the post job and, if asked, the upload to a controller out). It depends on
 * every pipeline module (mesh, voxel, workcell, plan, train, metrics, post, modbus); nothing in
 * the pipeline depends on it. The command line parses options into a plan_job_t, prints the
 * events the job reports as it goes, and turns the result into an exit status.
 */
#ifndef JOB_H
#define JOB_H

#include <signal.h>
#include <stddef.h>
#include <stdint.h>
#include "metrics/metrics.h"
#include "modbus/stream.h"
#include "train/model.h"
#include "train/trainer.h"

typedef enum {
    JOB_EV_NOTE,         /* a line for stderr: cmd and text */
    JOB_EV_TRAIN_BEGIN,  /* training starts: the moment to catch SIGINT (plan_job_t.stop) */
    JOB_EV_TRAIN,        /* one training iteration: train */
    JOB_EV_TRAIN_END,    /* training ended (also when interrupted) */
    JOB_EV_STREAM_BEGIN, /* the program is read and its upload starts: path, crc32, bytes, opts */
    JOB_EV_STREAM,       /* upload and run progress: stream */
    JOB_EV_STREAM_END,   /* the upload ended: rc, stream_result (NULL when nothing was sent:
                          * the program could not be read, or the port is 0) */
} job_event_kind_t;

typedef struct {
    job_event_kind_t kind;
    const char *cmd;     /* JOB_EV_NOTE: the command the line comes from ("plan", "post",
                          * "stream"), as `cncnet CMD: ` would print it */
    const char *text;    /* JOB_EV_NOTE: the line, without that prefix and the newline */
    const trainer_progress_t *train;
    const stream_progress_t *stream;
    const stream_opts_t *stream_opts;     /* JOB_EV_STREAM_BEGIN, _END */
    const char *path;                     /* JOB_EV_STREAM_BEGIN: the program */
    uint32_t crc32;                       /* its CRC-32 (regmap_crc32) */
    size_t bytes;                         /* its size */
    int rc;                               /* JOB_EV_STREAM_END: stream_program's result */
    const stream_result_t *stream_result; /* JOB_EV_STREAM_END */
} job_event_t;

/* `cncnet plan` (its --help and docs/training.md say what each option does). */
typedef struct {
    const char *part_path;   /* the part mesh (required) */
    const char *dir;         /* the output folder, created if missing (required) */
    double mm_per_unit;      /* the part's units (1: mm) */
    double seconds;          /* --time: the budget of the whole run (unused with iters) */
    long iters;              /* --iters: exactly this many iterations (0: --time) */
    int no_train;            /* --iters 0: no training, no time budget: the warm start's plan
                              * exactly as the roughing planner made it (no drilling steps, no
                              * inference verdict); with --paper, the untrained network's
                              * inference */
    uint64_t seed;           /* initial weights and Gumbel noise */
    long res;                /* lattice cells of the result mesh along the longest side */
    model_config_t mc;       /* model and training options (grid, steps, losses, w, lr, ...) */
    double w_start;          /* anneal w from this (0: off) */
    const char *model_path;  /* fine-tune this checkpoint (NULL: from scratch); one that does
                              * not fit the plan's grid or tool set is an error */
    const char *pretrained_path; /* without model_path: start from this checkpoint (the shipped
                              * samples/pretrained.ckpt) if it loads and fits the plan's grid
                              * and tool set, else say why and start from scratch (NULL: none) */
    const char *tools_path;  /* tool library (NULL: default.tools from post_dirs, lenient) */
    const char *machine_path;/* machine file (NULL: default.machine from post_dirs, built-in) */
    const char *post_name;   /* the post's dialect ("linuxcnc") */
    const char *post_dirs;   /* ':'-separated folders of posts and default files */
    int paper_tools;         /* the paper's normalised tool sets (no G-code) */
    int no_post;             /* write no G-code */
    int manual_setup;        /* the post's --manual-setup */
    double ramp_deg;         /* the post's --ramp-angle (canon_opts_t.ramp_deg) */
    int no_rest;             /* the post's --no-rest (canon_opts_t.rest = 0) */
    int no_light;            /* the post's --no-light (canon_opts_t.light = 0) */
    int no_check;            /* no dry run of the program written (sim_check_program) */
    int no_tail;             /* --no-tail: the passes beyond the roughing cap are not machined */
    int rough_value_only;    /* tests only: rough_opts_t.value_only (a fault for the gate) */
    const char *material;    /* the post's --material (NULL: the tool file's feeds) */
    const char *materials_path; /* the post's --materials */
    double engagement;       /* the post's --engagement */
    int warm;                /* start from the classical roughing plan */
    int finish;              /* wall-finishing passes after training (plan/finish.h) */
    int holes;               /* drill or mill the part's cylindrical holes on their own axes
                              * (rough_plan_holes; --no-holes: 0) */
    long rough_cells, rough_ops; /* rough_ops 0: as many as the time budget affords (30 with --iters) */
    double angle_tol;        /* orientation snapping before the plan is written, degrees */
    const char *stream_host; /* upload the program to this controller (NULL: no upload) */
    int stream_port;
    int quiet;               /* no progress notes (findings and warnings are still reported) */
    int no_pictures;         /* write no NAME.png, NAME.paths.png, NAME.ops.png, NAME.curve.png,
                                NAME.report.html (render.h); stale ones are removed */
    volatile sig_atomic_t *stop; /* set to stop training (the best plan so far is kept) */
    void (*event)(void *ctx, const job_event_t *e); /* NULL: silent */
    void *ctx;
} plan_job_t;

typedef struct {
    int n_ops;               /* operations of the plan written */
    long iters;              /* training iterations run */
    double train_seconds;    /* seconds of training, as the progress lines count them */
    metrics_t mt;            /* the result mesh against the part */
    int interrupted;         /* training was stopped by plan_job_t.stop: all is written */
    int post_failed;         /* the post refused the plan: all but the G-code is written */
    int checked;             /* the program written had its dry run: */
    int program_errors;      /* the simulator's errors on it (a crash, a limit, ...): do not run */
    int program_warnings;
    char program_first[320]; /* the first error, "line N: kind: text" */
    int pictures_failed;     /* a picture could not be made (noted): the rest is written */
    int streamed;            /* an upload was tried: stream_rc, stream */
    int stream_rc;
    stream_result_t stream;
} plan_job_result_t;

/* plan_job_t with the command line's defaults (300 s, seed 1, --res 256, linuxcnc, warm start,
 * 256 roughing cells and 30 operations, holes on, 0.5 deg, model_config_default). */
void job_plan_default(plan_job_t *job);

/* Run the job: every file in job->dir as `cncnet plan` writes it. 0 when the plan, mesh, report
 * and curve are written (a refused post, an interruption and the upload's outcome are in res);
 * CNC_E* with the stored message otherwise (CNC_EINTR: interrupted before anything was written). */
int job_plan_run(const plan_job_t *job, plan_job_result_t *res);

#endif
