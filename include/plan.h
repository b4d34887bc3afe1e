/* plan.h — plan files: the learned (or hand-written) operations that carve a part out of its
 * stock, as versioned JSON (schema: docs/plan-format.md).
 *
 * A plan holds the source mesh and its normalisation, the stock, the tool sets and the ordered
 * operations, each in normalised units (authoritative) and in mm (derived, for people and the
 * post-processor). plan_read validates everything and names the offending field.
 */
#ifndef PLAN_H
#define PLAN_H

#include "machine.h"
#include "mesh.h"
#include "norm.h"

#define PLAN_FORMAT "cncnet-plan"
#define PLAN_VERSION 1
#define PLAN_MAX_TOOLS 16
#define PLAN_MAX_OPS 10000
#define PLAN_MAX_PATH 100000

typedef struct {
    char source[1024];      /* source mesh path as given ("" if none) */
    double mm_per_unit;     /* the source file's units */
    norm_t norm;            /* the part's normalisation (norm.h) */
    double allowance_mm;    /* stock allowance added on every side of the bounding box */
    double stock_half[3];   /* stock half-extents, normalised (bbox half + allowance) */
    int n_mill_tools, n_drill_tools;
    double mill_radii[PLAN_MAX_TOOLS];  /* normalised */
    double drill_radii[PLAN_MAX_TOOLS]; /* normalised */
    int n_ops;
    machine_op_t *ops;      /* owned; each op owns its path */
} plan_t;

/* The paper's default tool sets (normalised radii): milling {0.025, 0.05, 0.075, 0.1},
 * drilling {0.01, 0.02, 0.03, 0.04}. */
void plan_default_tools(plan_t *p);

/* Set up an empty plan for a part: normalisation from the mesh, stock = bbox + allowance,
 * default tools. */
int plan_init_for_mesh(plan_t *p, const mesh_t *part_mm, const char *source, double mm_per_unit,
                       double allowance_mm);

/* Append an operation (the path is copied; the rotation matrix is computed from theta). */
int plan_add_op(plan_t *p, machine_op_type_t type, double theta_x, double theta_y, double radius,
                double depth, const double *path, int n_path);

/* Check a plan in memory (radii positive and in the tool set, finite numbers, path sizes). */
int plan_validate(const plan_t *p);

int plan_read(const char *path, plan_t *p);
int plan_write(const char *path, const plan_t *p);
void plan_free(plan_t *p);

/* Stock size in mm (full extents). */
void plan_stock_size_mm(const plan_t *p, double size_mm[3]);

/* The machined part as a surface mesh in the part's own units and placement (mm): the carved
 * field on a lattice of `res` cells along the stock's longest side, extracted at 0. */
int plan_carve_mesh(const plan_t *p, int res, mesh_t *out_mm);

/* The carved field's occupancy (1 = material) at the cell centres of a grid given in the plan's
 * normalised frame. */
int plan_occupancy(const plan_t *p, const grid_t *g, uint8_t *inside);

#endif
