/* metrics.h — the paper's evaluation metrics (CNC-Net §4.2), documented in docs/metrics.md.
 *
 * Both shapes are normalised by the TARGET's transform (norm.h). Then:
 *  - IoU and F1 (volumetric Dice, 2|A∩B|/(|A|+|B|)) on the 256³ cell centres of [-0.5, 0.5]³;
 *  - symmetric Chamfer distance × 1000: mean squared nearest-neighbour distance from the
 *    result's samples to the target's plus the other way, on 8,192 points per surface sampled
 *    uniformly by area;
 *  - normal consistency: mean |cos| between each sample's normal and its nearest neighbour's
 *    normal, averaged over both directions.
 * Sampling is seeded, so the figures are reproducible.
 */
#ifndef METRICS_H
#define METRICS_H

#include <stdint.h>
#include "mesh/mesh.h"
#include "util/cnc_util.h"

typedef struct {
    int res;        /* voxel resolution for IoU/F1 (default 256) */
    int n_points;   /* surface samples per shape (default 8192) */
    uint64_t seed;  /* sampling seed (default 1) */
} metrics_opts_t;

typedef struct {
    double iou, f1, cd, nc;
} metrics_t;

void metrics_opts_default(metrics_opts_t *o);

/* Evaluate `result` against `target` (both in the same units, e.g. mm). */
int metrics_eval(const mesh_t *target, const mesh_t *result, const metrics_opts_t *o,
                 metrics_t *out);

/* Volumetric IoU and F1 of two occupancy arrays of n cells. */
void metrics_iou_f1(const uint8_t *a, const uint8_t *b, size_t n, double *iou, double *f1);

/* Sample n points uniformly by area, with their face normals (pts, nrm are (n, 3)). */
int metrics_sample_surface(const mesh_t *m, int n, cnc_rng_t *rng, double *pts, double *nrm);

/* Symmetric Chamfer distance (already multiplied by 1000) and normal consistency of
 * two sampled point sets, with a spatial index for the nearest neighbours. */
int metrics_chamfer_nc(const double *pa, const double *na, int n_a, const double *pb,
                       const double *nb, int n_b, double *cd, double *nc);

/* ---- nearest neighbours ------------------------------------------------------------------ */
/* A kd-tree over a fixed point set (exact nearest neighbour, Euclidean). Ties between equally
 * near points go to the smallest index, so the answer equals the brute-force one exactly. */
typedef struct metrics_kdtree metrics_kdtree_t;

/* Build over n >= 1 points pts (n, 3), which are copied. CNC_EINVAL if n < 1 or a coordinate is
 * not finite, CNC_ENOMEM on allocation failure. Free with metrics_kdtree_free. */
int metrics_kdtree_build(const double *pts, int n, metrics_kdtree_t **out);
/* Index of the point nearest to q; its squared distance in *d2 (may be NULL). Thread-safe. */
int metrics_kdtree_nearest(const metrics_kdtree_t *t, const double q[3], double *d2);
void metrics_kdtree_free(metrics_kdtree_t *t); /* NULL is fine */

/* The naive twin: index of the nearest of n points by brute force, smallest index on ties. */
int metrics_nearest_brute(const double *pts, int n, const double q[3], double *d2);

#endif
