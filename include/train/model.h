/* model.h — CNC-Net (paper §3.2–3.4): encoder → 2-layer LSTM → operation decoders → CSG, trained
 * self-supervised on one part (plan) or a corpus (train).
 *
 * One training iteration (model_forward_backward):
 *   S = stock; LSTM state = 0
 *   milling steps s = 1..m (m ≤ max_mill, stopping when an op changes fewer than stop_voxels
 *   voxels): V_{s−1} (eq. 8) → encoder → [feat, l, w, h] → LSTM → heads θ^M (π·tanh), R^M
 *   (softmax over the tool set · radii, or straight-through Gumbel), P^M (depth c_z from the
 *   LSTM features; (c_x, c_y) from the features and t = k/n_path) → carve (csg.h)
 *   L^M on S_m
 *   drilling steps s = m+1..m+d, the LSTM state carried on, heads θ^D, R^D, C^D
 *   L^T = L^M + L^D + L^S + L^C (eq. 14), each switchable
 *   backward through everything: the drilling losses reach the milling steps through the LSTM
 *   state (the reference code detaches them); the ROI voxels are data (no gradient).
 * Parameters, gradients, Adam moments are one slab each; activations one slab per step.
 */
#ifndef MODEL_H
#define MODEL_H

#include <stddef.h>
#include <stdint.h>
#include "train/csg.h"
#include "nn/encoder.h"
#include "mesh/mesh.h"
#include "nn/nn.h"
#include "plan/plan.h"

#define MODEL_MAX_TOOLS 16
#define MODEL_MAX_STEPS 128
/* added to a warm-start step's tool logit: softmax ~1 on the rough pass's tool at the start */
#define MODEL_PRIOR_LOGIT 10.0

typedef struct {
    encoder_config_t enc;   /* the encoder (its res is the training grid N) */
    int hidden;             /* LSTM hidden size (256) */
    int head_width;         /* decoder width (256) */
    int n_res;              /* ResNet blocks per decoder (5) */
    int n_path;             /* path samples t = 0, 1/n, ..., (n−1)/n (100) */
    int max_mill, max_drill;/* step caps (20, 20) */
    int stop_voxels;        /* stop a phase when an op changes fewer voxels (8) */
    int fixed_steps;        /* 1: always run max_mill + max_drill steps (tests) */
    double w;               /* σ(x) = tanh(w x) (1000) */
    int use_mill, use_drill, use_rot;        /* operation switches (tables 4, 5) */
    int loss_m, loss_d, loss_s, loss_c;      /* loss switches */
    int gumbel;             /* straight-through Gumbel tool choice in training (else softmax) */
    int chamfer_points;     /* L^C point cap (csg.h) */
    int n_mill_tools, n_drill_tools;
    double mill_radii[MODEL_MAX_TOOLS], drill_radii[MODEL_MAX_TOOLS]; /* normalised */
    double lr, beta1, beta2, eps, lr_decay; /* Adam (1e-4, 0.5, 0.999, 1e-8), lr × decay ... */
    long lr_step;                           /* ... every lr_step iterations (0.8, 10000) */
} model_config_t;

typedef struct {
    double loss, lm, ld, ls, lc; /* total and terms */
    double iou;                  /* training-grid IoU after all steps */
    int n_mill, n_drill;
    /* seconds spent by stage in this call (make bench's breakdown) */
    double t_encoder, t_lstm, t_heads, t_csg, t_backward_encoder, t_backward_rest;
} model_stats_t;

typedef struct model model_t;
/* A part as the model trains on it: the training grid over its stock, its labels. */
typedef struct model_target model_target_t;

void model_config_default(model_config_t *c);
int model_config_check(const model_config_t *c);

model_t *model_new(const model_config_t *c, uint64_t seed);
void model_free(model_t *m);
const model_config_t *model_config(const model_t *m);
size_t model_num_params(const model_t *m);
nn_real *model_params(model_t *m);
nn_real *model_grads(model_t *m);
long model_iterations(const model_t *m);
/* One named tensor of the parameter slab (the same layout serves the gradient slab and Adam's
 * moments): reals [offset, offset + count). */
typedef struct {
    char name[48];  /* e.g. "encoder.conv_1.weight", "lstm.1.w_hh", "mill_xy.block_0.fc1.bias" */
    size_t offset, count;
} model_block_t;
/* Fills b[0 .. min(n, max) − 1] with the slab's blocks in slab order and returns n, the number
 * of blocks: every encoder layer's weight and bias, both LSTM layers' w_ih, w_hh, b_ih, b_hh,
 * and every decoder's input layer, ResNet blocks (fc0, fc1) and output layer. The blocks tile
 * the slab: consecutive, without gaps, summing to model_num_params. b may be NULL (max 0). */
int model_param_blocks(const model_t *m, model_block_t *b, int max);

/* part_unit: the part mesh in normalised units (norm.h); half: stock half-extents (normalised). */
model_target_t *model_target_new(const model_t *m, const mesh_t *part_unit, const double half[3]);
void model_target_free(model_target_t *t);

/* Forward (and, unless no_backward, backward into the gradient slab, which is zeroed first).
 * rng drives Gumbel noise when the config asks for it (may be NULL otherwise). */
int model_forward_backward(model_t *m, model_target_t *t, cnc_rng_t *rng, int no_backward,
                           model_stats_t *st);
/* Warm start (rough.h): the milling phase becomes exactly n steps, step s outputting ops[s]
 * (rotation, depth, path of n_path points; tool slot slots[s], favoured by MODEL_PRIOR_LOGIT)
 * plus the heads' outputs, so the network learns corrections to a rough plan. The drilling
 * phase follows as usual. The ops are copied. */
int model_target_set_prior(model_target_t *t, const model_t *m, const machine_op_t *ops,
                           const int *slots, int n);
/* Drilling warm start (rough_drill_priors: one drill per hole of the part's mesh): the drilling
 * phase becomes exactly n steps (n <= max_drill; 0: no drilling step at all), drilling step d
 * outputting ops[d] (rotation, full-diameter depth, position (x, y) in its frame; tool slot
 * slots[d], favoured by MODEL_PRIOR_LOGIT) plus the drilling heads' outputs. Without it the
 * drilling phase is the paper's (up to max_drill steps of the network's own). Copied. */
int model_target_set_drill_prior(model_target_t *t, const model_t *m, const machine_op_t *ops,
                                 const int *slots, int n);
/* What the machine can do, for the training stage (docs/training.md, "What the learned plan may
 * do"): every step's depth is clamped, in training and in inference alike (the clamped depth
 * gets no gradient), to
 *     depth >= max(floor, min(top - reach[tool], warm-start depth))
 * top: the stock's top in the step's orientation; reach: the tool's stick-out (tip to holder,
 * normalised): the holder stays above the stock unless the warm-start pass, whose whole
 * assembly the roughing planner checked, went deeper; floor: for a tool axis within 45 degrees
 * of its set-up's vertical (set-up 2 for a tool axis pointing up the part's -Z), the tip's
 * lowest path point stays at or above floor_z (the vise jaws' top) in that set-up's frame
 * (set-up 2: the part turned 180 degrees about X). */
typedef struct {
    int use;
    double mill_reach[MODEL_MAX_TOOLS], drill_reach[MODEL_MAX_TOOLS]; /* normalised */
    double floor_z[2];  /* set-ups 1 and 2 (normalised, set-up frames); -1e30: none */
} model_limits_t;
int model_target_set_limits(model_target_t *t, const model_limits_t *lim);
/* Inference keeps a step only if it also removes no part material, checked exactly against
 * the part's triangles (a cut deeper than MODEL_GOUGE_TOL normalised units into the part):
 * the training grid is too coarse to see a tool grazing a wall. On by default. */
#define MODEL_GOUGE_TOL 1e-4
void model_target_set_gouge_check(model_target_t *t, int on);
/* The library tool number (tools.h) behind each tool slot, mill[k] for mill_radii[k] and
 * drill[k] for drill_radii[k] (NULL or 0: none): inference records the chosen slot's number in
 * each operation it appends (machine_op_t.tool), so that the post uses that very assembly
 * (e.g. the long-reach mill the roughing planner chose over a short one of the same radius)
 * rather than the nearest radius. Unset: every operation's tool is 0. */
int model_target_set_tool_numbers(model_target_t *t, const int *mill, int n_mill,
                                  const int *drill, int n_drill);
/* Inference steps refused so far because they would cut the part (the exact check). */
long model_target_gouges_refused(const model_target_t *t);
/* Cells of the training grid inside the part (0: the mesh encloses nothing). */
long model_target_n_inside(const model_target_t *t);
/* 1 if op cuts into the part: machine_op_gouges against the part's triangles, tolerance
 * MODEL_GOUGE_TOL. */
int model_target_op_gouges(const model_target_t *t, const machine_op_t *op);
/* Zero the last layer of the milling heads, so that a warm-started model starts exactly on the
 * rough plan (every gradient still reaches those layers). */
void model_zero_mill_outputs(model_t *m);
/* The same for the drilling heads (rotation, tool, position), for the drilling warm start. */
void model_zero_drill_outputs(model_t *m);
/* Set σ's w for this target's next iterations (the trainer's w schedule). */
void model_target_set_w(model_target_t *t, double w);
/* One Adam step over the whole slab (with the lr schedule). */
void model_update(model_t *m);
/* One inference step as the network decoded and carved it, for the caller's verdict. */
typedef struct {
    const machine_op_t *op; /* the decoded operation (its tool: the slot's library number); valid
                               during the call only */
    int step;               /* s, counted over both phases */
    int warm;               /* a warm-start milling step (model_target_set_prior) */
    double iou_kept;        /* training-grid IoU of the steps kept so far */
    double iou;             /* ... with this step carved too */
} model_step_t;
/* A verdict: 1 keeps the step, 0 drops it (its carving is undone, so later steps see the stock
 * without it), a negative CNC_E* code stops the inference with that code. */
typedef int (*model_judge_fn)(void *ctx, const model_step_t *s);
/* Inference: argmax tools, no noise; each step is carved and judged (judge NULL: all kept).
 * Returns the training-grid IoU of the kept steps in st. */
int model_infer_judged(model_t *m, model_target_t *t, model_judge_fn judge, void *ctx,
                       model_stats_t *st);
/* Inference with the planner's verdict (defined in trainer.c): appends the kept operations to
 * plan (NULL: none; its normalisation, stock and tool sets are already set) and returns the
 * training-grid IoU in st. An operation that would lower the training-grid IoU, or (unless
 * model_target_set_gouge_check turned it off) cut the part, is left out of the plan (and not
 * carved). */
int model_infer(model_t *m, model_target_t *t, plan_t *plan, model_stats_t *st);

/* ---- checkpoints (docs/checkpoint.md) ---------------------------------------------------------
 * "CNCNETCK" magic, format version, a JSON header (the configuration, the tool sets, the
 * parameter count, the iterations done, whether Adam's moments follow, the dtype), the
 * parameters, optionally Adam's m and v, and a CRC-32 of everything before it. Written
 * atomically. Version 1: float32 (what `train` writes, to resume); version 2: weights only, in
 * IEEE half precision (half the size: what is shipped, samples/pretrained.ckpt). */
#define MODEL_CKPT_VERSION 1
#define MODEL_CKPT_VERSION_FP16 2
int model_save(const model_t *m, const char *path, int with_adam);
/* A weights-only float16 checkpoint (version 2). A parameter beyond half precision's range
 * (65504) is refused (CNC_EINVAL, nothing written). max_abs_err (may be NULL): the largest
 * |half - original| over the parameters (the rounding, at most 2^-11 relative, 2^-25 absolute
 * below 2^-14). */
int model_save_fp16(const model_t *m, const char *path, double *max_abs_err);
/* What a loaded checkpoint held. */
typedef struct {
    int version;        /* MODEL_CKPT_VERSION or MODEL_CKPT_VERSION_FP16 */
    int fp16;           /* the weights were float16 */
    int has_adam;       /* Adam's moments were restored (only then can training resume) */
    long iterations;
    long long bytes;    /* the file's size */
} model_ckpt_info_t;
/* Load a checkpoint (either version) into a new model. A foreign, truncated or corrupted file,
 * an unknown version, a value that is not finite, or a header whose sizes disagree with the
 * file is refused with a message naming the file and the problem. info may be NULL. */
int model_load_info(const char *path, model_t **out, model_ckpt_info_t *info);
int model_load(const char *path, model_t **out);
/* 0 if the checkpoint's configuration can fine-tune with `want`'s tool sets and grid, else
 * CNC_EINVAL with the reason. */
int model_check_compatible(const model_t *m, const model_config_t *want);
/* Take want's run-time options (step caps and stop rule, w, switches, Gumbel, Adam settings),
 * keep the architecture, and restart the optimiser (fine-tuning from a checkpoint). */
int model_set_options(model_t *m, const model_config_t *want);

#endif
