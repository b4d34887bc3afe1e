/* csg.h — the differentiable carving of the training stage: the CSG step of CNC-Net §3.3
 * (eq. 9) on the training grid, the losses of §3.4 (eqs. 10–13) and their gradients with
 * respect to every operation's parameters (rotation, radius, depth, path points).
 *
 * The carving state S is kept clamped to [−tau, tau] with tau = 20 / w: beyond it
 * σ(x) = tanh(w·x) is ±1 and σ'(x) underflows, so clamping changes no loss value and no
 * gradient, and each operation only has to visit the points within its reach (machine.h).
 * Subgradients of the min/max: each point's gradient goes to the winning operation, segment
 * and branch (lateral or depth term) only.
 *
 * Terms, per operation s with tool field O_s evaluated at the rotated points R_s v:
 *   L^M = 1/|V0| Σ_v (σ(S_m(v)) − V0(v))²                 (eq. 10, after the milling steps)
 *   L^D = 1/d Σ_s 1/|V+_{s−1}| Σ_{v∈V+_{s−1}} (σ(O_s) + 1)²  (eq. 11, drilling steps)
 *   L^S = 1/|V0−| Σ_s Σ_{v∈V0−} (σ(O_s) − 1)²               (eq. 12, every step)
 *   L^C = 1/(m+d) Σ_s Chamfer²(C_s^xy, (R_s V+_{s−1})_xy)    (eq. 13, every step)
 * csg_apply returns each step's raw per-step value and gradient; the caller applies the 1/d
 * and 1/(m+d) factors once the number of steps is known. */
#ifndef CSG_H
#define CSG_H

#include <stddef.h>
#include "machine/machine.h"

typedef struct {
    double w;               /* σ(x) = tanh(w·x); 1000 in the paper */
    int chamfer_points;     /* L^C uses at most this many V+ points, taken evenly (0 = all) */
} csg_config_t;

/* The gradient of a loss term with respect to one operation's parameters. */
typedef struct {
    double theta[2];
    double radius;
    double depth;
    double *path; /* (n_path, 2), caller-owned; accumulated */
} csg_grad_t;

typedef struct {
    double ls, ld, lc; /* this step's L^S, L^D (drill only), L^C values */
    long changed;      /* points whose material sign changed */
    long roi_before;   /* |V+_{s−1}| */
} csg_step_t;

typedef struct csg csg_t;

/* pts (n, 3) in the part frame (normalised), labels (n) ±1 (eq. 7), half = stock half-extents. */
csg_t *csg_new(const double *pts, const float *labels, size_t n, const double half[3],
               const csg_config_t *cfg);
void csg_free(csg_t *c);
/* Back to the stock: S = S_0. */
void csg_reset(csg_t *c);
/* Carve operation number s (0-based, below CSG_MAX_OPS), compute its step terms, and accumulate
 * their gradients into gS, gD, gC (each may be NULL when that gradient is not wanted; gD is used
 * only for drills). The values in `out` are computed either way. */
int csg_apply(csg_t *c, int s, const machine_op_t *op, csg_step_t *out, csg_grad_t *gS,
              csg_grad_t *gD, csg_grad_t *gC);
/* L^M at the current state. Its gradient times `scale` is accumulated into grads[s] of the
 * operation s that wins at each point (ops are the operations applied so far, by index). */
double csg_loss_mill(const csg_t *c, const machine_op_t *ops, csg_grad_t *grads, double scale);
/* V_s of eq. 8: +1 where material remains outside the target, −1 elsewhere (n values). */
void csg_roi(const csg_t *c, float *roi);
/* Keep a copy of the carving state; csg_restore goes back to it (inference drops an
 * operation that makes the plan worse). */
int csg_save(csg_t *c);
void csg_restore(csg_t *c);
/* Training-grid IoU of the carved material against the target. */
double csg_iou(const csg_t *c);
/* Change w (and the band tau = 20 / w) for the next steps: a w schedule. */
void csg_set_w(csg_t *c, double w);
/* The clamped field (n values), for tests. */
const double *csg_field(const csg_t *c);
#define CSG_MAX_OPS 128

#endif
