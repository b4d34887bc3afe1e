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
/* The same, and each sample's triangle in face[0..n) (may be NULL). */
int metrics_sample_surface_faces(const mesh_t *m, int n, cnc_rng_t *rng, double *pts, double *nrm,
                                 int *face);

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

/* ---- where the material is left (src/metrics/left.c, docs/metrics.md "Material left") ----
 * On a grid over the target's bounding box (the stock), in the target's units (mm):
 *  - the stock-alone IoU (the part against its uncut stock) and the six-direction reachability
 *    bound: the IoU a cutter of vanishing radius could reach coming along ±X, ±Y or ±Z (a
 *    stock cell is removable when its column toward one of the six sides holds no part);
 *  - for a result: the volume it leaves (result cells outside the part) and over-cuts, that
 *    volume by the kind of surface it is left on (METRICS_LEFT_*), and the thickness of the
 *    material left, sampled on the result's surface (max and 95th percentile, over all of it
 *    and over the cells some axis approach reaches).
 * The classes, first match wins: undercuts (no axis approach reaches the cell); narrow (the air
 * gap holding the cell along some axis is narrower than tool_d_mm: small holes and slots);
 * corners (within corner_r_mm of the part along both axes across an approach that reaches the
 * cell: inside corners under the tool's radius); floors (the nearest face's normal within
 * angled_deg of an axis and the cell reached from that side: seen end-on); walls (the face
 * parallel, within angled_deg, to an axis the cell is reached along, whatever its azimuth: cut
 * by the side of a cutter; or axis-aligned but reached only from the side); angled (the rest:
 * faces a six-direction cutter meets at a slant). */
enum {
    METRICS_LEFT_FLOOR = 0,
    METRICS_LEFT_WALL,
    METRICS_LEFT_ANGLED,
    METRICS_LEFT_NARROW,
    METRICS_LEFT_CORNER,
    METRICS_LEFT_UNDERCUT,
    METRICS_LEFT_N
};

typedef struct {
    int res;            /* cells along the stock's longest side (default 256), >= 8 on the others */
    int n_points;       /* result surface samples for the thickness (default 100000) */
    int n_surface;      /* target surface samples for the nearest face (default 400000) */
    double tool_d_mm;   /* the smallest mill's diameter (default 3): narrower gaps are "narrow" */
    double corner_r_mm; /* inside corners within this of two faces (<= 0: tool_d_mm / 2) */
    double angled_deg;  /* the tolerance of "end-on" and "parallel" to an axis (default 10) */
    uint64_t seed;      /* sampling seed (default 1) */
} metrics_left_opts_t;

typedef struct {
    double cell_mm[3];
    double part_mm3, stock_mm3, bound_mm3; /* volumes on the grid */
    double stock_iou, bound_iou;           /* the part against the stock / the reachable bound */
    double left_mm3, over_mm3;             /* result outside the part / part outside the result */
    double class_mm3[METRICS_LEFT_N];      /* left_mm3 by kind of surface */
    double left_max_mm, left_p95_mm;       /* material left on the result's surface */
    double left_p95_reach_mm;              /* the same over reachable cells only */
    double over_max_mm;                    /* deepest over-cut on the result's surface */
} metrics_left_t;

void metrics_left_opts_default(metrics_left_opts_t *o);
/* The bounds of target, and with result (may be NULL: bounds only) where its material is left.
 * CNC_EINVAL for an empty mesh or a bad option, CNC_ENOMEM. Reproducible for a seed. */
int metrics_left(const mesh_t *target, const mesh_t *result, const metrics_left_opts_t *o,
                 metrics_left_t *out);
/* Signed distance from each of n points pts (n, 3) to the mesh's surface, + outside along the
 * nearest triangle's outward normal: exact, by triangles bucketed on a grid searched in growing
 * shells (naive = 0), or by every triangle for every point (naive = 1, the twin tests compare
 * against). CNC_EINVAL for an empty mesh, CNC_ENOMEM. */
int metrics_mesh_distance(const mesh_t *m, const double *pts, int n, int naive, double *sd);
/* "floors", "walls", "angled", "narrow", "corners", "undercuts". */
const char *metrics_left_class_name(int k);

#endif
