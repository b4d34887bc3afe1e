/* trainer.h — fitting the model to one part (cncnet plan): the iteration loop with its budget,
 * the best plan seen, progress and the training curve. */
#ifndef TRAINER_H
#define TRAINER_H

#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include "train/model.h"
#include "plan/plan.h"

typedef struct {
    long iter;          /* iterations done */
    double seconds;     /* elapsed */
    double eta;         /* estimated seconds left (−1 if unknown) */
    model_stats_t train;/* the last training iteration */
    double infer_iou;   /* training-grid IoU of the last inference (argmax tools, no noise) */
    double best_iou;    /* best inference IoU so far */
    double first_iou;   /* the first inference's (the warm start's plan, as judged) */
    int best_ops;
    /* the time budget (docs/training.md, "The time budget") */
    int cut;            /* 1: training stopped because the next iteration would end past the
                           deadline (by its estimate); 0: --iters, SIGINT or no budget */
    double next_estimate; /* when cut: the estimated seconds of the iteration not started */
    double infer_seconds; /* the slowest inference (the initial one included) */
    double step_seconds;  /* the slowest training step (forward, backward, update); 0: none */
} trainer_progress_t;

/* Without a measured training step, its first estimate is this many times the initial
 * inference (measured: a forward and backward costs 2-3 inferences; a high guess only makes
 * the budget stop the first iteration earlier). */
#define TRAINER_STEP_PER_INFER 3.0

typedef struct {
    long iters;         /* iterations to run; 0 = until the time budget (--iters wins) */
    double seconds;     /* wall-clock budget from the call; 0 = none */
    double deadline;    /* cnc_now() time by which training must end, its last inference
                           included; 0 = none (with seconds too, the earlier wins). No training
                           step starts that would end past it with the inference after it, by
                           the slowest step so far, or before the first one step_estimate, or
                           TRAINER_STEP_PER_INFER times the initial inference. The initial
                           inference (the warm start's plan) always runs. Ignored with iters. */
    double step_estimate; /* seconds of a training step before one is measured (0: unknown) */
    uint64_t seed;      /* Gumbel noise */
    int eval_every;     /* run an inference every k iterations (>= 1) */
    volatile sig_atomic_t *stop; /* set asynchronously (SIGINT) to stop after this iteration */
    void (*progress)(void *ctx, const trainer_progress_t *p);
    void *ctx;
    FILE *curve;        /* CSV of the curve, one line per iteration (may be NULL) */
    double w_start;     /* > 0: anneal σ's w geometrically from w_start to the model's w over
                           the budget (coarse-to-fine; 0 = the model's w throughout) */
    plan_t *first;      /* non-NULL: receives a deep copy (plan_copy; plan_free it) of the
                           first inference's plan (the warm start's, as judged), so that the
                           caller can weigh the best one against it on a finer grid */
} trainer_opts_t;

/* The curve file's header line (the columns trainer_fit writes, one line per iteration). */
void trainer_curve_header(FILE *curve);

/* Train on the part and keep the best inferred plan: `best` must be initialised by the caller
 * (normalisation, stock, tools = the model's) with no operations; its operations are replaced
 * whenever an inference beats the best training-grid IoU. Returns CNC_EINTR if stopped by
 * *stop (best holds what was found), 0 otherwise. */
int trainer_fit(model_t *m, model_target_t *t, plan_t *best, const trainer_opts_t *o,
                trainer_progress_t *final);

#endif
