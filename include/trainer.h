/* trainer.h — fitting the model to one part (cncnet plan): the iteration loop with its budget,
 * the best plan seen, progress and the training curve. */
#ifndef TRAINER_H
#define TRAINER_H

#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include "model.h"
#include "plan.h"

typedef struct {
    long iter;          /* iterations done */
    double seconds;     /* elapsed */
    double eta;         /* estimated seconds left (−1 if unknown) */
    model_stats_t train;/* the last training iteration */
    double infer_iou;   /* training-grid IoU of the last inference (argmax tools, no noise) */
    double best_iou;    /* best inference IoU so far */
    int best_ops;
} trainer_progress_t;

typedef struct {
    long iters;         /* iterations to run; 0 = until the time budget (--iters wins) */
    double seconds;     /* wall-clock budget; 0 = none. No iteration starts that would end
                           past it (judged by the slowest iteration so far) */
    uint64_t seed;      /* Gumbel noise */
    int eval_every;     /* run an inference every k iterations (>= 1) */
    volatile sig_atomic_t *stop; /* set asynchronously (SIGINT) to stop after this iteration */
    void (*progress)(void *ctx, const trainer_progress_t *p);
    void *ctx;
    FILE *curve;        /* CSV of the curve, one line per iteration (may be NULL) */
    double w_start;     /* > 0: anneal σ's w geometrically from w_start to the model's w over
                           the budget (coarse-to-fine; 0 = the model's w throughout) */
} trainer_opts_t;

/* Train on the part and keep the best inferred plan: `best` must be initialised by the caller
 * (normalisation, stock, tools = the model's) with no operations; its operations are replaced
 * whenever an inference beats the best training-grid IoU. Returns CNC_EINTR if stopped by
 * *stop (best holds what was found), 0 otherwise. */
int trainer_fit(model_t *m, model_target_t *t, plan_t *best, const trainer_opts_t *o,
                trainer_progress_t *final);

#endif
