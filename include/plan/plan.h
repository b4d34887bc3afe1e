/* plan.h — plan files: the learned (or hand-written) operations that carve a part out of its
 * stock, as versioned JSON (schema: docs/plan-format.md).
 *
 * A plan holds the source mesh and its normalisation, the stock, the tool sets and the ordered
 * operations, each in normalised units (authoritative) and in mm (derived, for people and the
 * post-processor). plan_read validates everything and names the offending field.
 */
#ifndef PLAN_H
#define PLAN_H

#include "machine/machine.h"
#include "mesh/mesh.h"
#include "voxel/norm.h"

#define PLAN_FORMAT "cncnet-plan"
#define PLAN_VERSION 1
#define PLAN_MAX_TOOLS 16
#define PLAN_MAX_OPS 10000
#define PLAN_MAX_PATH 100000
#define PLAN_MAX_TOOL_NUMBER 99999 /* operations[i].tool: a library T number, 1..99999 */

/* Physical bounds (docs/plan-format.md, "Physical bounds"). plan_read and
 * plan_validate refuse any number outside them, naming the field:
 *  - the stock's reach: PLAN_REACH_DIAGONALS stock diagonals from the part centre. Every path
 *    and drill coordinate and every depth lies within ± the reach, and every tool radius is
 *    > 0 and at most the reach. (A cut that far out cannot touch the stock; a number beyond it
 *    is a unit or sign mistake, or garbage.)
 *  - normalization.center_mm and stock.size_mm: within ±PLAN_MAX_MM (1 km).
 *  - normalization.scale_per_mm in [PLAN_MIN_SCALE, PLAN_MAX_SCALE] per mm (a part diagonal of
 *    1 µm to 1 km), and such that the part (stock less allowance) is between PLAN_MIN_PART_DIAG
 *    and PLAN_MAX_PART_DIAG normalised units across (scale_per_mm = 1 / the part's diagonal).
 *  - rotation angles within ±PLAN_MAX_ANGLE radians (two turns: beyond is degrees in radians).
 *  - mm twins of normalised values (radius_mm, path_mm, ...), given together, agree to 1e-6. */
#define PLAN_REACH_DIAGONALS 4.0
#define PLAN_MAX_MM 1e6
#define PLAN_MIN_SCALE 1e-6
#define PLAN_MAX_SCALE 1e3
#define PLAN_MIN_PART_DIAG 0.1
#define PLAN_MAX_PART_DIAG 10.0
#define PLAN_MAX_ANGLE (4 * 3.14159265358979323846)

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

/* Append an operation (the path is copied; the rotation matrix is computed from theta; its
 * library tool number is 0: set ops[n_ops - 1].tool after the call to record one). */
int plan_add_op(plan_t *p, machine_op_type_t type, double theta_x, double theta_y, double radius,
                double depth, const double *path, int n_path);

/* Check a plan in memory (radii positive and in the tool set, finite numbers, path sizes, tool
 * numbers 0 or 1..PLAN_MAX_TOOL_NUMBER, and the physical bounds above). */
int plan_validate(const plan_t *p);

/* The stock's reach (normalised): PLAN_REACH_DIAGONALS stock diagonals. */
double plan_reach(const plan_t *p);

int plan_read(const char *path, plan_t *p);
int plan_write(const char *path, const plan_t *p);
void plan_free(plan_t *p);
/* A deep copy of src into dst (its operations and their paths; dst's own are not freed). 0 or
 * CNC_ENOMEM (dst then empty). */
int plan_copy(const plan_t *src, plan_t *dst);
/* Replace dst's operations by src's (both share normalisation, stock and tools); src is left
 * with none. */
void plan_take_ops(plan_t *dst, plan_t *src);

/* Stock size in mm (full extents). */
void plan_stock_size_mm(const plan_t *p, double size_mm[3]);

/* The machined part as a surface mesh in the part's own units and placement (mm): the carved
 * field on a lattice of `res` cells along the stock's longest side, extracted at 0. */
int plan_carve_mesh(const plan_t *p, int res, mesh_t *out_mm);

/* The carved field's occupancy (1 = material) at the cell centres of a grid given in the plan's
 * normalised frame. */
int plan_occupancy(const plan_t *p, const grid_t *g, uint8_t *inside);

#endif
