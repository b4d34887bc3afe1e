/* encoder.h — the CAPRI-Net 3D-convolution encoder of CNC-Net (paper eqs. 7–8; reference code
 * networks/capri.py `Encoder`; docs/training.md "The network").
 *
 * Architecture (default configuration, input (B, 1, 64, 64, 64)):
 *   conv_1..conv_4: Conv3d 4³, stride 2, pad 1, widths 1→32→64→128→256 (64³ → 4³)
 *   conv_5:         Conv3d K = res/16 (4³ at 64³), stride 1, pad 0, 256→256 (→ 1³)
 *   every layer has a bias and is followed by LeakyReLU(0.01), the last one included;
 *   the output is viewed as (B, 256) features.
 * The input grid `res` and the five widths are configurable (the finite-difference test uses a
 * reduced one); `res` must be a multiple of 16 so the four stride-2 layers halve it exactly.
 *
 * Memory is the caller's, llm.c style: the parameters (and their gradients) live in the model's
 * single parameter (gradient) slab, placed by encoder_point_params; the activations one forward
 * call needs for its backward live in caller memory of encoder_num_acts() reals, so the caller
 * can keep one activation block per operation step of an iteration and run the backwards later.
 * The encoder_t object holds only the layer primitives (oneDNN in float builds) and the
 * backward's scratch: one object must not be used by two threads at once.
 */
#ifndef ENCODER_H
#define ENCODER_H

#include <stddef.h>

#include "util/cnc_util.h"
#include "nn/nn.h"

#define ENCODER_LAYERS 5

typedef struct {
    int batch;                  /* B, 1 in CNC-Net (one operation step at a time) */
    int res;                    /* input grid edge (64 in the paper); a multiple of 16 */
    int width[ENCODER_LAYERS];  /* output channels of conv_1..conv_5 (32 64 128 256 256) */
    double slope;               /* LeakyReLU negative slope (0.01), in [0, 1) */
} encoder_config_t;

/* Pointers into a parameter (or gradient) slab, in PyTorch state_dict order:
 * conv_1.weight (Cout, Cin, K, K, K), conv_1.bias (Cout), conv_2.weight, ... */
typedef struct {
    nn_real *w[ENCODER_LAYERS];
    nn_real *b[ENCODER_LAYERS];
} encoder_params_t;

typedef struct encoder encoder_t;

/* The paper's configuration: batch 1, 64³, widths 32 64 128 256 256, slope 0.01. */
void encoder_config_default(encoder_config_t *c);
/* 0, or CNC_EINVAL with a message naming the bad field. */
int encoder_config_check(const encoder_config_t *c);

int encoder_feat_dim(const encoder_config_t *c);                   /* width[4] (256) */
size_t encoder_layer_wsize(const encoder_config_t *c, int layer);  /* reals in w[layer] */
size_t encoder_num_params(const encoder_config_t *c);              /* 6,949,600 by default */
/* Points p at the encoder's parameters inside slab (encoder_num_params reals). */
void encoder_point_params(encoder_params_t *p, const encoder_config_t *c, nn_real *slab);
/* Xavier-uniform weights and zero biases, as the reference encoder (seeded, deterministic). */
void encoder_init_params(const encoder_params_t *p, const encoder_config_t *c, cnc_rng_t *rng);

/* Reals of activation memory one forward call fills and its backward reads: a copy of the input
 * and every layer's LeakyReLU output (about 1.65 M reals, 6.6 MB in float, at the default). */
size_t encoder_num_acts(const encoder_config_t *c);

/* Creates the five layers' primitives. NULL (with cnc_error_set) on a bad configuration or a
 * oneDNN failure. */
encoder_t *encoder_new(const encoder_config_t *c);
void encoder_free(encoder_t *e);
const encoder_config_t *encoder_config(const encoder_t *e);

/* vox (B, 1, res, res, res) → feat (B, width[4]); fills acts (encoder_num_acts reals). */
int encoder_forward(encoder_t *e, const encoder_params_t *p, const nn_real *vox, nn_real *feat,
                    nn_real *acts);
/* dfeat (B, width[4]): the gradient arriving at the features of the forward call that filled
 * acts. ACCUMULATES into the gradient slab through grads and into dvox (B, 1, res³) unless dvox
 * is NULL (the reference code detaches the ROI voxels, so CNC-Net passes NULL). */
int encoder_backward(encoder_t *e, const encoder_params_t *p, const nn_real *dfeat,
                     encoder_params_t *grads, nn_real *dvox, const nn_real *acts);

/* The reordered-weights cache of every layer (nn_conv3d_cache_weights; off by default). With it
 * on, call encoder_params_changed after every write into the encoder's parameters (Adam step,
 * checkpoint load), before the next forward/backward. */
void encoder_cache_weights(encoder_t *e, int on);
void encoder_params_changed(encoder_t *e);

#endif
