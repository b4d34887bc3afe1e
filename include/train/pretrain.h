/* pretrain.h — `cncnet train`: one model pretrained over a corpus of parts (CNC-Net §4.3),
 * data-parallel over the ranks of a dist_t (dist.h; one process without mpirun).
 *
 * Each step every rank takes `batch` parts of its shard (the corpus' files i with
 * i mod size == rank, in a seeded order, epoch after epoch), runs one training iteration on
 * each (model_forward_backward), and the gradients are summed over the parts and the ranks
 * (MPI_Allreduce on the gradient slab) and divided by their number: one step of a global batch
 * of size × batch parts. Every rank then applies the same Adam update to the same weights, so
 * the weights stay identical (checked at every checkpoint: the parameter slab's CRC-32 of
 * every rank must agree). Rank 0 alone writes the checkpoint and the curve.
 *
 * With a warm start (the default) each part's milling steps start on its roughing plan
 * (rough.h, computed on the part's first visit and kept), as `cncnet plan` does, so the
 * network learns corrections to passes that already cut the part. The global gradient norm
 * is clipped to `clip` (docs/training.md, "Pretraining").
 */
#ifndef PRETRAIN_H
#define PRETRAIN_H

#include <signal.h>
#include <stdio.h>
#include "dist/dist.h"
#include "train/model.h"

#define PRETRAIN_MAX_GROUPS 32

typedef struct {
    long iter;              /* the model's iterations (steps) done */
    long done;              /* steps done in this call */
    double seconds;
    model_stats_t mean;     /* the loss terms and counts averaged over the step's parts */
    double grad_norm;       /* the global gradient's L2 norm before clipping */
    int clipped;
    double lr;
    int n_groups;           /* per-block gradient norms: group names and values */
    const char *group_name[PRETRAIN_MAX_GROUPS];
    double group_norm[PRETRAIN_MAX_GROUPS];
} pretrain_progress_t;

typedef struct {
    char **files;           /* the corpus' meshes, sorted (the shards follow this order) */
    int n_files;
    double mm_per_unit;     /* the corpus' units */
    const char *out;        /* the checkpoint */
    long iters;             /* steps to run in this call */
    double seconds;         /* stop after this (0: none); rank 0's clock decides */
    long every;             /* checkpoint every N steps */
    uint64_t seed;          /* part order */
    int batch;              /* parts per rank per step (>= 1) */
    double clip;            /* clip the global gradient norm to this (0: off) */
    int warm;               /* start each part's milling on its roughing plan */
    int rough_cells, rough_ops;
    FILE *curve;            /* rank 0: CSV, one line per step (NULL: none) */
    volatile sig_atomic_t *stop;
    void (*progress)(void *ctx, const pretrain_progress_t *p); /* rank 0, every step */
    void (*note)(void *ctx, const char *line);                  /* rank 0: checkpoints */
    void *ctx;
} pretrain_opts_t;

/* Train m (new, or loaded for --resume: identical on every rank) over the corpus. Returns 0,
 * CNC_EINTR when *stop was set on any rank (the checkpoint is written first), or CNC_E*. */
int pretrain_run(model_t *m, dist_t *d, const pretrain_opts_t *o, pretrain_progress_t *last);

#endif
