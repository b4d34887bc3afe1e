/* encoder.c — the CAPRI-Net 3D-convolution encoder (CNC-Net eqs. 7–8; reference code
 * networks/capri.py `Encoder`): four 4³ stride-2 convolutions and one "collapse" convolution
 * whose kernel covers the remaining grid, each followed by LeakyReLU. See include/encoder.h.
 *
 * Activation memory per forward call (caller's): [input copy | y_1 | y_2 | y_3 | y_4 | y_5],
 * y_l the LeakyReLU output of layer l. Only the outputs are kept: for a slope ≥ 0 the
 * LeakyReLU output has the sign of its input, so y > 0 ⇔ x > 0 gives the derivative
 * (1 or slope) without storing the pre-activations, halving the memory per step.
 */
#include <stdlib.h>
#include <string.h>

#include "util/cnc_error.h"
#include "nn/encoder.h"

struct encoder {
    encoder_config_t cfg;
    nn_conv3d_t *conv[ENCODER_LAYERS];
    size_t in_size;                 /* B · res³ */
    size_t out_size[ENCODER_LAYERS]; /* reals in y_l */
    nn_real *grad, *delta;           /* backward scratch, each max_l out_size[l] */
};

/* Shape of layer l: input channels, input grid edge, kernel, stride, pad. */
static void layer_shape(const encoder_config_t *c, int l, int *cin, int *edge, int *K, int *stride,
                        int *pad)
{
    *cin = l == 0 ? 1 : c->width[l - 1];
    *edge = c->res >> l;
    if (l < ENCODER_LAYERS - 1) {
        *K = 4, *stride = 2, *pad = 1;
    } else { /* conv_5: the kernel spans what is left (4³ at 64³), output 1³ */
        *K = c->res / 16, *stride = 1, *pad = 0;
    }
}

/* Grid edge after layer l. */
static int layer_out_edge(const encoder_config_t *c, int l)
{
    return l < ENCODER_LAYERS - 1 ? c->res >> (l + 1) : 1;
}

void encoder_config_default(encoder_config_t *c)
{
    static const int w[ENCODER_LAYERS] = {32, 64, 128, 256, 256};
    c->batch = 1;
    c->res = 64;
    memcpy(c->width, w, sizeof w);
    c->slope = 0.01;
}

int encoder_config_check(const encoder_config_t *c)
{
    CNC_CHECK(c->batch >= 1 && c->batch <= 4096, CNC_EINVAL, "encoder: batch %d out of [1, 4096]",
              c->batch);
    CNC_CHECK(c->res >= 16 && c->res <= 1024 && c->res % 16 == 0, CNC_EINVAL,
              "encoder: input grid %d is not a multiple of 16 in [16, 1024] (the four stride-2 "
              "layers halve it exactly)",
              c->res);
    for (int l = 0; l < ENCODER_LAYERS; l++)
        CNC_CHECK(c->width[l] >= 1 && c->width[l] <= 65536, CNC_EINVAL,
                  "encoder: width of conv_%d is %d, not in [1, 65536]", l + 1, c->width[l]);
    CNC_CHECK(c->slope >= 0 && c->slope < 1, CNC_EINVAL,
              "encoder: LeakyReLU slope %g not in [0, 1)", c->slope);
    return 0;
}

int encoder_feat_dim(const encoder_config_t *c)
{
    return c->width[ENCODER_LAYERS - 1];
}

size_t encoder_layer_wsize(const encoder_config_t *c, int l)
{
    int cin, edge, K, s, p;
    layer_shape(c, l, &cin, &edge, &K, &s, &p);
    return (size_t)c->width[l] * cin * K * K * K;
}

size_t encoder_num_params(const encoder_config_t *c)
{
    size_t n = 0;
    for (int l = 0; l < ENCODER_LAYERS; l++)
        n += encoder_layer_wsize(c, l) + (size_t)c->width[l];
    return n;
}

void encoder_point_params(encoder_params_t *p, const encoder_config_t *c, nn_real *slab)
{
    for (int l = 0; l < ENCODER_LAYERS; l++) {
        p->w[l] = slab;
        slab += encoder_layer_wsize(c, l);
        p->b[l] = slab;
        slab += c->width[l];
    }
}

void encoder_init_params(const encoder_params_t *p, const encoder_config_t *c, cnc_rng_t *rng)
{
    for (int l = 0; l < ENCODER_LAYERS; l++) {
        int cin, edge, K, s, pad;
        layer_shape(c, l, &cin, &edge, &K, &s, &pad);
        const int k3 = K * K * K;
        /* torch.nn.init.xavier_uniform_ on a conv weight: fan_in = Cin·K³, fan_out = Cout·K³ */
        nn_init_xavier(p->w[l], encoder_layer_wsize(c, l), cin * k3, c->width[l] * k3, rng);
        memset(p->b[l], 0, (size_t)c->width[l] * sizeof(nn_real));
    }
}

static size_t layer_out_size(const encoder_config_t *c, int l)
{
    const size_t e = (size_t)layer_out_edge(c, l);
    return (size_t)c->batch * c->width[l] * e * e * e;
}

size_t encoder_num_acts(const encoder_config_t *c)
{
    size_t n = (size_t)c->batch * c->res * c->res * c->res;
    for (int l = 0; l < ENCODER_LAYERS; l++)
        n += layer_out_size(c, l);
    return n;
}

encoder_t *encoder_new(const encoder_config_t *c)
{
    if (encoder_config_check(c) < 0)
        return NULL;
    encoder_t *e = cnc_calloc(1, sizeof *e);
    if (!e)
        return NULL;
    e->cfg = *c;
    e->in_size = (size_t)c->batch * c->res * c->res * c->res;
    size_t max_out = 0;
    for (int l = 0; l < ENCODER_LAYERS; l++) {
        int cin, edge, K, s, p;
        layer_shape(c, l, &cin, &edge, &K, &s, &p);
        e->out_size[l] = layer_out_size(c, l);
        if (e->out_size[l] > max_out)
            max_out = e->out_size[l];
        e->conv[l] = nn_conv3d_new(c->batch, cin, edge, edge, edge, c->width[l], K, s, p);
        if (!e->conv[l])
            goto fail;
    }
    e->grad = cnc_calloc(max_out, sizeof(nn_real));
    e->delta = cnc_calloc(max_out, sizeof(nn_real));
    if (!e->grad || !e->delta)
        goto fail;
    return e;
fail:
    encoder_free(e);
    return NULL;
}

void encoder_free(encoder_t *e)
{
    if (!e)
        return;
    for (int l = 0; l < ENCODER_LAYERS; l++)
        nn_conv3d_free(e->conv[l]);
    free(e->grad);
    free(e->delta);
    free(e);
}

const encoder_config_t *encoder_config(const encoder_t *e)
{
    return &e->cfg;
}

int encoder_forward(encoder_t *e, const encoder_params_t *p, const nn_real *vox, nn_real *feat,
                    nn_real *acts)
{
    const nn_real slope = (nn_real)e->cfg.slope;
    memcpy(acts, vox, e->in_size * sizeof(nn_real));
    const nn_real *x = acts;
    nn_real *y = acts + e->in_size;
    for (int l = 0; l < ENCODER_LAYERS; l++) {
        CNC_TRY(nn_conv3d_forward(e->conv[l], y, x, p->w[l], p->b[l]));
        const size_t n = e->out_size[l];
#pragma omp parallel for schedule(static) if (n > 65536)
        for (size_t i = 0; i < n; i++)
            if (y[i] < 0)
                y[i] *= slope; /* LeakyReLU after every layer, the last included (§2) */
        x = y;
        y += n;
    }
    memcpy(feat, x, e->out_size[ENCODER_LAYERS - 1] * sizeof(nn_real));
    return 0;
}

int encoder_backward(encoder_t *e, const encoder_params_t *p, const nn_real *dfeat,
                     encoder_params_t *grads, nn_real *dvox, const nn_real *acts)
{
    const nn_real slope = (nn_real)e->cfg.slope;
    /* y_l's offset in acts, and the input of layer l (acts itself for l = 0) */
    const nn_real *ys[ENCODER_LAYERS];
    const nn_real *y = acts + e->in_size;
    for (int l = 0; l < ENCODER_LAYERS; l++) {
        ys[l] = y;
        y += e->out_size[l];
    }
    const nn_real *g = dfeat; /* gradient at y_l */
    for (int l = ENCODER_LAYERS - 1; l >= 0; l--) {
        const size_t n = e->out_size[l];
        const nn_real *yl = ys[l];
        nn_real *delta = e->delta;
        /* through the LeakyReLU: y > 0 ⇔ pre-activation > 0 (slope ≥ 0) */
#pragma omp parallel for schedule(static) if (n > 65536)
        for (size_t i = 0; i < n; i++)
            delta[i] = yl[i] > 0 ? g[i] : slope * g[i];
        nn_real *dx = NULL;
        if (l > 0) {
            dx = e->grad;
            memset(dx, 0, e->out_size[l - 1] * sizeof(nn_real));
        } else {
            dx = dvox;
        }
        CNC_TRY(nn_conv3d_backward(e->conv[l], dx, grads->w[l], grads->b[l], delta,
                                   l > 0 ? ys[l - 1] : acts, p->w[l]));
        g = e->grad;
    }
    return 0;
}

void encoder_cache_weights(encoder_t *e, int on)
{
    for (int l = 0; l < ENCODER_LAYERS; l++)
        nn_conv3d_cache_weights(e->conv[l], on);
}

void encoder_params_changed(encoder_t *e)
{
    for (int l = 0; l < ENCODER_LAYERS; l++)
        nn_conv3d_weights_changed(e->conv[l]);
}
