/* model.c — CNC-Net: the network, one training iteration's forward and backward, inference
 * (model.h). Layers are nn.h / encoder.h; the carving and the losses are csg.h. Which inferred
 * steps a plan keeps is the planner's verdict (trainer.c, model_infer); the exact gouge check is
 * the machining model's (machine_op_gouges). */
#include "train/model.h"
#include "model_internal.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "voxel/voxel.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_RES 8

enum { H_MROT, H_MRAD, H_MXY, H_MZ, H_DROT, H_DRAD, H_DXYZ, N_HEADS };

/* A decoder: FC(in→W) + ReLU, n_res ResNet FC blocks of W, FC(W→out) (reference heads). */
typedef struct {
    nn_real *w_in, *b_in;
    nn_real *w0[MAX_RES], *b0[MAX_RES], *w1[MAX_RES], *b1[MAX_RES];
    nn_real *w_out, *b_out;
    int in, out;
} head_t;

typedef struct {
    encoder_params_t enc;
    nn_real *w_ih[2], *w_hh[2], *b_ih[2], *b_hh[2];
    head_t head[N_HEADS];
} params_t;

/* One operation step's activations, the tensors its backward reads: their offsets in reals into
 * the step's slab (as llm.c's ActivationTensors), computed once from the configuration
 * (act_layout), each rounded up to 16 reals. F: features, H: hidden, W: decoder width, T:
 * MODEL_MAX_TOOLS, np: n_path. */
typedef struct {
    size_t enc;                    /* encoder activations (encoder_num_acts) */
    size_t x;                      /* LSTM input: features and [l, w, h] (F + 3) */
    size_t h1, c1, k1;             /* LSTM layer 1: h, c (H), cache (5H) */
    size_t h2, c2, k2;             /* LSTM layer 2: h, c (H), cache (5H) */
    size_t hc[N_HEADS];            /* decoder caches (head_cache_size; B = np for the xy head) */
    size_t xin;                    /* xy decoder input: (h2, t) per path sample (np, H + 1) */
    size_t o_rot, theta;           /* rotation decoder output, π·tanh of it (2 each) */
    size_t logits, probs, hard;    /* tool decoder output, softmax, Gumbel one-hot (T each) */
    size_t o_pos;                  /* path (np, 2) or drill position (3) decoder output */
    size_t n;                      /* reals in the slab */
    /* the operation's numbers (doubles, a second slab) */
    size_t path;                   /* the operation's path (np, 2) */
    size_t gpath;                  /* the M, S, D, C gradients' paths (4, np, 2) */
    size_t nd;                     /* doubles in that slab */
} act_layout_t;

/* The backward's work memory (one slab, model.work): offsets in reals (work_layout). */
typedef struct {
    size_t d_cur, d_prev;          /* a decoder's backward: gradients at a layer's out, in (np, W) */
    size_t rs;                     /* the ResNet block's backward scratch (2, np, W) */
    size_t lstm;                   /* nn_lstm_backward's scratch (4H) */
    size_t dxin;                   /* the xy decoder's input gradient (np, H + 1) */
    size_t dh2p, dc2p, dh1p, dc1p; /* the recurrent gradients to the previous step (H each) */
    size_t dx;                     /* the LSTM input's gradient (F + 3) */
    size_t dpos;                   /* the path's (np, 2) or the drill position's (3) gradient */
    size_t carry;                  /* dh2, dc2, dh1, dc1 carried back over the steps (4H) */
    size_t n;
} work_layout_t;

/* What one operation step keeps for its backward: pointers into its two slabs. */
typedef struct {
    int type;
    nn_real *slab;                  /* act_layout_t.n reals */
    double *dslab;                  /* act_layout_t.nd doubles */
    nn_real *acts, *x, *h1, *c1, *k1, *h2, *c2, *k2, *hc[N_HEADS], *xin;
    nn_real *o_rot, *theta, *logits, *probs, *hard, *o_pos;
    int depth_clamped;              /* the machine's depth limit won: no depth gradient */
    machine_op_t op;
    double *path;
    csg_grad_t g[4];                /* M, S, D, C (their paths in dslab) */
} step_t;

struct model {
    model_config_t c;
    size_t n_params;
    nn_real *params, *grads, *m, *v;
    params_t P, G;
    nn_adam_t adam;
    long iters;
    encoder_t *enc;
    act_layout_t al;
    step_t steps[MODEL_MAX_STEPS];
    int steps_ready;
    work_layout_t wl;
    nn_real *work;     /* wl.n reals */
    nn_real *roi;      /* the encoder's input V_{s−1} (res³) ... */
    float *roi_f;      /* ... as csg_roi writes it */
    double tm[6];      /* stage timers of the current call */
};

struct model_target {
    double *pts;
    float *labels;
    size_t n;
    double half[3];
    csg_t *csg;
    /* warm start (rough.h): milling step s < n_prior outputs prior[s] + the heads' outputs */
    machine_op_t prior[MODEL_MAX_STEPS];
    int prior_slot[MODEL_MAX_STEPS];
    int n_prior;
    /* drilling warm start: drilling step d < n_dprior outputs dprior[d] + the heads' outputs;
     * once set (dprior_set), the drilling phase is exactly n_dprior steps */
    machine_op_t dprior[MODEL_MAX_STEPS];
    double dprior_xy[MODEL_MAX_STEPS][2];
    int dprior_slot[MODEL_MAX_STEPS];
    int n_dprior, dprior_set;
    /* the machine's limits (model_limits_t) and the exact gouge check */
    model_limits_t lim;
    double *tri;   /* (nt, 9) the part's triangles, normalised */
    int nt;
    int gouge_check;
    long gouges;
    /* the library tool number behind each slot (model_target_set_tool_numbers; 0: none) */
    int mill_tool[MODEL_MAX_TOOLS], drill_tool[MODEL_MAX_TOOLS];
};

/* ---- configuration --------------------------------------------------------------------------- */

void model_config_default(model_config_t *c)
{
    memset(c, 0, sizeof *c);
    encoder_config_default(&c->enc);
    c->hidden = 256;
    c->head_width = 256;
    c->n_res = 5;
    c->n_path = 100;
    c->max_mill = 20;
    c->max_drill = 20;
    c->stop_voxels = 8;
    c->w = 1000;
    c->use_mill = c->use_drill = c->use_rot = 1;
    c->loss_m = c->loss_d = c->loss_s = c->loss_c = 1;
    c->chamfer_points = 4096;
    static const double mr[] = {0.025, 0.05, 0.075, 0.1}, dr[] = {0.01, 0.02, 0.03, 0.04};
    c->n_mill_tools = c->n_drill_tools = 4;
    memcpy(c->mill_radii, mr, sizeof mr);
    memcpy(c->drill_radii, dr, sizeof dr);
    c->lr = 1e-4;
    c->beta1 = 0.5;
    c->beta2 = 0.999;
    c->eps = 1e-8;
    c->lr_decay = 0.8;
    c->lr_step = 10000;
}

int model_config_check(const model_config_t *c)
{
    CNC_TRY(encoder_config_check(&c->enc));
    CNC_CHECK(c->hidden >= 1 && c->head_width >= 1, CNC_EINVAL, "model: hidden and head width must be >= 1");
    CNC_CHECK(c->n_res >= 0 && c->n_res <= MAX_RES, CNC_EINVAL, "model: n_res must be 0..%d", MAX_RES);
    CNC_CHECK(c->n_path >= 2 && c->n_path <= 200, CNC_EINVAL, "model: n_path must be 2..200");
    CNC_CHECK(c->max_mill >= 0 && c->max_drill >= 0 && c->max_mill + c->max_drill <= MODEL_MAX_STEPS &&
                  c->max_mill + c->max_drill >= 1,
              CNC_EINVAL, "model: step caps must total 1..%d", MODEL_MAX_STEPS);
    CNC_CHECK(c->w > 0, CNC_EINVAL, "model: w must be > 0");
    CNC_CHECK(c->n_mill_tools >= 1 && c->n_mill_tools <= MODEL_MAX_TOOLS && c->n_drill_tools >= 1 &&
                  c->n_drill_tools <= MODEL_MAX_TOOLS,
              CNC_EINVAL, "model: 1..%d tools of each type", MODEL_MAX_TOOLS);
    for (int i = 0; i < c->n_mill_tools; i++)
        CNC_CHECK(c->mill_radii[i] > 0, CNC_EINVAL, "model: milling radius %g must be > 0", c->mill_radii[i]);
    for (int i = 0; i < c->n_drill_tools; i++)
        CNC_CHECK(c->drill_radii[i] > 0, CNC_EINVAL, "model: drilling radius %g must be > 0", c->drill_radii[i]);
    return 0;
}

const model_config_t *model_config(const model_t *m) { return &m->c; }
size_t model_num_params(const model_t *m) { return m->n_params; }
nn_real *model_params(model_t *m) { return m->params; }
nn_real *model_grads(model_t *m) { return m->grads; }
long model_iterations(const model_t *m) { return m->iters; }

/* ---- parameter layout: one slab ------------------------------------------------------------- */

typedef struct {
    nn_real *base;
    size_t off;
} cursor_t;

static nn_real *take(cursor_t *c, size_t n)
{
    nn_real *p = c->base ? c->base + c->off : NULL;
    c->off += n;
    return p;
}

static void layout_head(cursor_t *cu, head_t *h, int in, int out, int W, int nr)
{
    h->in = in;
    h->out = out;
    h->w_in = take(cu, (size_t)W * in);
    h->b_in = take(cu, (size_t)W);
    for (int k = 0; k < nr; k++) {
        h->w0[k] = take(cu, (size_t)W * W);
        h->b0[k] = take(cu, (size_t)W);
        h->w1[k] = take(cu, (size_t)W * W);
        h->b1[k] = take(cu, (size_t)W);
    }
    h->w_out = take(cu, (size_t)out * W);
    h->b_out = take(cu, (size_t)out);
}

/* Lay the parameters out in `slab` (NULL: just count). Returns the number of reals. */
static size_t layout(params_t *p, const model_config_t *c, nn_real *slab)
{
    cursor_t cu = {slab, 0};
    size_t ne = encoder_num_params(&c->enc);
    nn_real *e = take(&cu, ne);
    if (slab)
        encoder_point_params(&p->enc, &c->enc, e);
    int F = encoder_feat_dim(&c->enc), H = c->hidden, W = c->head_width, nr = c->n_res;
    for (int l = 0; l < 2; l++) {
        int in = l == 0 ? F + 3 : H;
        p->w_ih[l] = take(&cu, (size_t)4 * H * in);
        p->w_hh[l] = take(&cu, (size_t)4 * H * H);
        p->b_ih[l] = take(&cu, (size_t)4 * H);
        p->b_hh[l] = take(&cu, (size_t)4 * H);
    }
    layout_head(&cu, &p->head[H_MROT], H, 2, W, nr);
    layout_head(&cu, &p->head[H_MRAD], H, c->n_mill_tools, W, nr);
    layout_head(&cu, &p->head[H_MXY], H + 1, 2, W, nr);
    layout_head(&cu, &p->head[H_MZ], H, 1, W, nr);
    layout_head(&cu, &p->head[H_DROT], H, 2, W, nr);
    layout_head(&cu, &p->head[H_DRAD], H, c->n_drill_tools, W, nr);
    layout_head(&cu, &p->head[H_DXYZ], H, 3, W, nr);
    return cu.off;
}

/* ---- the slab's blocks (model_param_blocks) ------------------------------------------------------ */

static const char *const head_name[N_HEADS] = {"mill_rot", "mill_tool", "mill_xy", "mill_z",
                                               "drill_rot", "drill_tool", "drill_xyz"};

typedef struct {
    const nn_real *base;
    model_block_t *b;
    int n, max;
} blocks_t;

static void block_add(blocks_t *bl, const nn_real *p, size_t count, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static void block_add(blocks_t *bl, const nn_real *p, size_t count, const char *fmt, ...)
{
    if (bl->n < bl->max) {
        model_block_t *b = &bl->b[bl->n];
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(b->name, sizeof b->name, fmt, ap);
        va_end(ap);
        b->offset = (size_t)(p - bl->base);
        b->count = count;
    }
    bl->n++;
}

int model_param_blocks(const model_t *m, model_block_t *b, int max)
{
    const model_config_t *c = &m->c;
    const params_t *P = &m->P;
    blocks_t bl = {m->params, b, 0, b ? max : 0};
    int F = encoder_feat_dim(&c->enc), H = c->hidden, W = c->head_width;
    for (int l = 0; l < ENCODER_LAYERS; l++) {
        block_add(&bl, P->enc.w[l], encoder_layer_wsize(&c->enc, l), "encoder.conv_%d.weight", l + 1);
        block_add(&bl, P->enc.b[l], (size_t)c->enc.width[l], "encoder.conv_%d.bias", l + 1);
    }
    for (int l = 0; l < 2; l++) {
        int in = l == 0 ? F + 3 : H;
        block_add(&bl, P->w_ih[l], (size_t)4 * H * in, "lstm.%d.w_ih", l);
        block_add(&bl, P->w_hh[l], (size_t)4 * H * H, "lstm.%d.w_hh", l);
        block_add(&bl, P->b_ih[l], (size_t)4 * H, "lstm.%d.b_ih", l);
        block_add(&bl, P->b_hh[l], (size_t)4 * H, "lstm.%d.b_hh", l);
    }
    for (int h = 0; h < N_HEADS; h++) {
        const head_t *hd = &P->head[h];
        const char *nm = head_name[h];
        block_add(&bl, hd->w_in, (size_t)W * hd->in, "%s.fc_in.weight", nm);
        block_add(&bl, hd->b_in, (size_t)W, "%s.fc_in.bias", nm);
        for (int k = 0; k < c->n_res; k++) {
            block_add(&bl, hd->w0[k], (size_t)W * W, "%s.block_%d.fc0.weight", nm, k);
            block_add(&bl, hd->b0[k], (size_t)W, "%s.block_%d.fc0.bias", nm, k);
            block_add(&bl, hd->w1[k], (size_t)W * W, "%s.block_%d.fc1.weight", nm, k);
            block_add(&bl, hd->b1[k], (size_t)W, "%s.block_%d.fc1.bias", nm, k);
        }
        block_add(&bl, hd->w_out, (size_t)hd->out * W, "%s.fc_out.weight", nm);
        block_add(&bl, hd->b_out, (size_t)hd->out, "%s.fc_out.bias", nm);
    }
    return bl.n;
}

static void init_head(const head_t *h, int W, int nr, cnc_rng_t *rng)
{
    /* PyTorch's default Linear init; the blocks' second layer starts at zero (reference
     * ResnetBlockFC), so every decoder starts as FC → ReLU → FC */
    nn_init_uniform_fan(h->w_in, (size_t)W * h->in, h->in, rng);
    nn_init_uniform_fan(h->b_in, (size_t)W, h->in, rng);
    for (int k = 0; k < nr; k++) {
        nn_init_uniform_fan(h->w0[k], (size_t)W * W, W, rng);
        nn_init_uniform_fan(h->b0[k], (size_t)W, W, rng);
        memset(h->w1[k], 0, (size_t)W * W * sizeof(nn_real));
        nn_init_uniform_fan(h->b1[k], (size_t)W, W, rng);
    }
    nn_init_uniform_fan(h->w_out, (size_t)h->out * W, W, rng);
    nn_init_uniform_fan(h->b_out, (size_t)h->out, W, rng);
}

static size_t head_cache_size(const model_config_t *c, int B)
{
    return (size_t)(2 + 4 * c->n_res) * B * c->head_width;
}

/* ---- activation and work layouts ------------------------------------------------------------- */

/* Hands out n reals at *off (rounded up to 16) and returns their offset. */
static size_t place(size_t *off, size_t n)
{
    size_t at = *off;
    *off += (n + 15) / 16 * 16;
    return at;
}

static void act_layout(act_layout_t *a, const model_config_t *c)
{
    size_t F = (size_t)encoder_feat_dim(&c->enc), H = (size_t)c->hidden, np = (size_t)c->n_path;
    size_t T = MODEL_MAX_TOOLS, off = 0;
    a->enc = place(&off, encoder_num_acts(&c->enc));
    a->x = place(&off, F + 3);
    a->h1 = place(&off, H);
    a->c1 = place(&off, H);
    a->k1 = place(&off, 5 * H);
    a->h2 = place(&off, H);
    a->c2 = place(&off, H);
    a->k2 = place(&off, 5 * H);
    for (int h = 0; h < N_HEADS; h++)
        a->hc[h] = place(&off, head_cache_size(c, h == H_MXY ? (int)np : 1));
    a->xin = place(&off, np * (H + 1));
    a->o_rot = place(&off, 2);
    a->theta = place(&off, 2);
    a->logits = place(&off, T);
    a->probs = place(&off, T);
    a->hard = place(&off, T);
    a->o_pos = place(&off, 2 * np + 3);
    a->n = off;
    off = 0;
    a->path = place(&off, 2 * np);
    a->gpath = place(&off, 4 * 2 * np);
    a->nd = off;
}

static void work_layout(work_layout_t *w, const model_config_t *c)
{
    size_t F = (size_t)encoder_feat_dim(&c->enc), H = (size_t)c->hidden, np = (size_t)c->n_path;
    size_t W = (size_t)c->head_width, off = 0;
    w->d_cur = place(&off, np * W);
    w->d_prev = place(&off, np * W);
    w->rs = place(&off, 2 * np * W);
    w->lstm = place(&off, 4 * H);
    w->dxin = place(&off, np * (H + 1));
    w->dh2p = place(&off, H);
    w->dc2p = place(&off, H);
    w->dh1p = place(&off, H);
    w->dc1p = place(&off, H);
    w->dx = place(&off, F + 3);
    w->dpos = place(&off, 2 * np + 3);
    w->carry = place(&off, 4 * H);
    w->n = off;
}

/* ---- lifecycle --------------------------------------------------------------------------------- */

static void step_free(step_t *s)
{
    free(s->slab);
    free(s->dslab);
    memset(s, 0, sizeof *s);
}

void model_free(model_t *m)
{
    if (!m)
        return;
    for (int s = 0; s < MODEL_MAX_STEPS; s++)
        step_free(&m->steps[s]);
    encoder_free(m->enc);
    free(m->params);
    free(m->grads);
    free(m->m);
    free(m->v);
    free(m->roi);
    free(m->roi_f);
    free(m->work);
    free(m);
}

static int step_alloc(const act_layout_t *a, int np, step_t *s)
{
    s->slab = cnc_calloc(a->n, sizeof(nn_real));
    s->dslab = cnc_calloc(a->nd, sizeof(double));
    if (!s->slab || !s->dslab)
        return CNC_ENOMEM;
    nn_real *p = s->slab;
    s->acts = p + a->enc;
    s->x = p + a->x;
    s->h1 = p + a->h1;
    s->c1 = p + a->c1;
    s->k1 = p + a->k1;
    s->h2 = p + a->h2;
    s->c2 = p + a->c2;
    s->k2 = p + a->k2;
    for (int h = 0; h < N_HEADS; h++)
        s->hc[h] = p + a->hc[h];
    s->xin = p + a->xin;
    s->o_rot = p + a->o_rot;
    s->theta = p + a->theta;
    s->logits = p + a->logits;
    s->probs = p + a->probs;
    s->hard = p + a->hard;
    s->o_pos = p + a->o_pos;
    s->path = s->dslab + a->path;
    for (int k = 0; k < 4; k++)
        s->g[k].path = s->dslab + a->gpath + (size_t)k * np * 2;
    return 0;
}

model_t *model_new(const model_config_t *c, uint64_t seed)
{
    if (model_config_check(c) < 0)
        return NULL;
    model_t *m = cnc_calloc(1, sizeof *m);
    if (!m)
        return NULL;
    m->c = *c;
    m->n_params = layout(&m->P, c, NULL);
    m->params = cnc_calloc(m->n_params, sizeof(nn_real));
    m->grads = cnc_calloc(m->n_params, sizeof(nn_real));
    m->m = cnc_calloc(m->n_params, sizeof(nn_real));
    m->v = cnc_calloc(m->n_params, sizeof(nn_real));
    int H = c->hidden, W = c->head_width, F = encoder_feat_dim(&c->enc);
    size_t nvox = (size_t)c->enc.res * c->enc.res * c->enc.res;
    m->roi = cnc_calloc(nvox, sizeof(nn_real));
    m->roi_f = cnc_calloc(nvox, sizeof(float));
    act_layout(&m->al, c);
    work_layout(&m->wl, c);
    m->work = cnc_calloc(m->wl.n, sizeof(nn_real));
    m->enc = encoder_new(&c->enc);
    if (!m->params || !m->grads || !m->m || !m->v || !m->roi || !m->roi_f || !m->work || !m->enc) {
        model_free(m);
        return NULL;
    }
    layout(&m->P, c, m->params);
    layout(&m->G, c, m->grads);
    cnc_rng_t rng;
    cnc_rng_seed(&rng, seed);
    encoder_init_params(&m->P.enc, &c->enc, &rng);
    for (int l = 0; l < 2; l++) { /* PyTorch LSTM init: U(±1/sqrt(H)) for every tensor */
        int in = l == 0 ? F + 3 : H;
        nn_init_uniform_fan(m->P.w_ih[l], (size_t)4 * H * in, H, &rng);
        nn_init_uniform_fan(m->P.w_hh[l], (size_t)4 * H * H, H, &rng);
        nn_init_uniform_fan(m->P.b_ih[l], (size_t)4 * H, H, &rng);
        nn_init_uniform_fan(m->P.b_hh[l], (size_t)4 * H, H, &rng);
    }
    for (int h = 0; h < N_HEADS; h++)
        init_head(&m->P.head[h], W, c->n_res, &rng);
    nn_adam_init(&m->adam, c->lr, c->beta1, c->beta2, c->eps);
    return m;
}

/* ---- heads ------------------------------------------------------------------------------------ */

/* cache: h0 (B,W), a0 (B,W), then per block: cache (3,B,W), out (B,W). */
static void head_forward(const head_t *h, const model_config_t *c, nn_real *cache, const nn_real *x,
                         nn_real *out, int B)
{
    int W = c->head_width;
    size_t bw = (size_t)B * W;
    nn_real *h0 = cache, *a0 = cache + bw, *cur = a0;
    nn_linear_forward(h0, x, h->w_in, h->b_in, B, h->in, W);
    nn_relu_forward(a0, h0, bw);
    for (int k = 0; k < c->n_res; k++) {
        nn_real *bc = cache + 2 * bw + (size_t)k * 4 * bw, *bo = bc + 3 * bw;
        nn_resblock_forward(bo, bc, cur, h->w0[k], h->b0[k], h->w1[k], h->b1[k], B, W);
        cur = bo;
    }
    nn_linear_forward(out, cur, h->w_out, h->b_out, B, W, h->out);
}

/* dx (B, in) += ∂/∂x; parameter gradients into g. Uses the work slab's d_cur, d_prev, rs. */
static void head_backward(model_t *m, const head_t *h, const head_t *g, const nn_real *cache,
                          const nn_real *x, const nn_real *dout, nn_real *dx, int B)
{
    const model_config_t *c = &m->c;
    int W = c->head_width;
    size_t bw = (size_t)B * W;
    nn_real *d_cur = m->work + m->wl.d_cur, *d_prev = m->work + m->wl.d_prev, *rs = m->work + m->wl.rs;
    const nn_real *a0 = cache + bw;
    const nn_real *last = c->n_res ? cache + 2 * bw + (size_t)(c->n_res - 1) * 4 * bw + 3 * bw : a0;
    memset(d_cur, 0, bw * sizeof *d_cur);
    nn_linear_backward(d_cur, g->w_out, g->b_out, dout, last, h->w_out, B, W, h->out);
    for (int k = c->n_res - 1; k >= 0; k--) {
        const nn_real *bc = cache + 2 * bw + (size_t)k * 4 * bw;
        const nn_real *bin = k ? cache + 2 * bw + (size_t)(k - 1) * 4 * bw + 3 * bw : a0;
        memset(d_prev, 0, bw * sizeof *d_prev);
        nn_resblock_backward(d_prev, g->w0[k], g->b0[k], g->w1[k], g->b1[k], rs, d_cur, bc, bin,
                             h->w0[k], h->w1[k], B, W);
        nn_real *t = d_cur;
        d_cur = d_prev;
        d_prev = t;
    }
    memset(d_prev, 0, bw * sizeof *d_prev);
    nn_relu_backward(d_prev, d_cur, cache, bw); /* through the ReLU on h0 */
    nn_linear_backward(dx, g->w_in, g->b_in, d_prev, x, h->w_in, B, h->in, W);
}

/* ---- target ----------------------------------------------------------------------------------- */

model_target_t *model_target_new(const model_t *m, const mesh_t *part, const double half[3])
{
    model_target_t *t = cnc_calloc(1, sizeof *t);
    if (!t)
        return NULL;
    int N = m->c.enc.res;
    grid_t g;
    double lo[3] = {-half[0], -half[1], -half[2]}, hi[3] = {half[0], half[1], half[2]};
    if (grid_init_cube(&g, lo, hi, N) < 0)
        goto fail;
    t->n = grid_count(&g);
    t->pts = cnc_calloc(t->n * 3, sizeof *t->pts);
    t->labels = cnc_calloc(t->n, sizeof *t->labels);
    if (!t->pts || !t->labels)
        goto fail;
    grid_points(&g, t->pts);
    if (voxel_labels(part, &g, t->labels) < 0)
        goto fail;
    memcpy(t->half, half, sizeof t->half);
    t->nt = part->nt;
    t->tri = cnc_calloc((size_t)part->nt * 9 + 1, sizeof *t->tri);
    if (!t->tri)
        goto fail;
    for (int i = 0; i < part->nt; i++)
        for (int v = 0; v < 3; v++)
            memcpy(t->tri + 9 * (size_t)i + 3 * v, part->v + 3 * (size_t)part->t[3 * i + v],
                   3 * sizeof *t->tri);
    t->gouge_check = 1;
    csg_config_t cc = {.w = m->c.w, .chamfer_points = m->c.chamfer_points};
    t->csg = csg_new(t->pts, t->labels, t->n, half, &cc);
    if (!t->csg)
        goto fail;
    return t;
fail:
    model_target_free(t);
    return NULL;
}

void model_target_set_w(model_target_t *t, double w)
{
    csg_set_w(t->csg, w);
}

int model_target_set_prior(model_target_t *t, const model_t *m, const machine_op_t *ops,
                           const int *slots, int n)
{
    const model_config_t *c = &m->c;
    CNC_CHECK(n >= 0 && n + (c->use_drill ? c->max_drill : 0) <= MODEL_MAX_STEPS, CNC_EINVAL,
              "model: %d warm-start operations and %d drilling steps exceed %d steps", n,
              c->max_drill, MODEL_MAX_STEPS);
    for (int i = 0; i < n; i++) {
        CNC_CHECK(ops[i].type == MACHINE_OP_MILL && ops[i].n_path == c->n_path, CNC_EINVAL,
                  "model: warm-start operation %d must be a milling pass of %d points", i,
                  c->n_path);
        CNC_CHECK(slots[i] >= 0 && slots[i] < c->n_mill_tools, CNC_EINVAL,
                  "model: warm-start operation %d has tool slot %d of %d", i, slots[i],
                  c->n_mill_tools);
    }
    for (int i = 0; i < t->n_prior; i++)
        free(t->prior[i].path);
    t->n_prior = 0;
    for (int i = 0; i < n; i++) {
        t->prior[i] = ops[i];
        t->prior[i].path = cnc_calloc((size_t)2 * c->n_path, sizeof(double));
        if (!t->prior[i].path)
            return CNC_ENOMEM;
        memcpy(t->prior[i].path, ops[i].path, (size_t)2 * c->n_path * sizeof(double));
        t->prior_slot[i] = slots[i];
        t->n_prior = i + 1;
    }
    return 0;
}

int model_target_set_drill_prior(model_target_t *t, const model_t *m, const machine_op_t *ops,
                                 const int *slots, int n)
{
    const model_config_t *c = &m->c;
    CNC_CHECK(n >= 0 && n <= c->max_drill, CNC_EINVAL,
              "model: %d drilling warm-start operations, at most %d drilling steps", n,
              c->max_drill);
    for (int i = 0; i < n; i++) {
        CNC_CHECK(ops[i].type == MACHINE_OP_DRILL && ops[i].n_path == 1, CNC_EINVAL,
                  "model: drilling warm-start operation %d must be a drill at one point", i);
        CNC_CHECK(slots[i] >= 0 && slots[i] < c->n_drill_tools, CNC_EINVAL,
                  "model: drilling warm-start operation %d has tool slot %d of %d", i, slots[i],
                  c->n_drill_tools);
    }
    for (int i = 0; i < n; i++) {
        t->dprior[i] = ops[i];
        t->dprior_xy[i][0] = ops[i].path[0];
        t->dprior_xy[i][1] = ops[i].path[1];
        t->dprior[i].path = t->dprior_xy[i];
        t->dprior_slot[i] = slots[i];
    }
    t->n_dprior = n;
    t->dprior_set = 1;
    return 0;
}

static void zero_outputs(model_t *m, const int *hs, int n)
{
    int W = m->c.head_width;
    for (int k = 0; k < n; k++) {
        head_t *h = &m->P.head[hs[k]];
        memset(h->w_out, 0, (size_t)h->out * W * sizeof(nn_real));
        memset(h->b_out, 0, (size_t)h->out * sizeof(nn_real));
    }
}

void model_zero_mill_outputs(model_t *m)
{
    static const int hs[] = {H_MROT, H_MRAD, H_MXY, H_MZ};
    zero_outputs(m, hs, 4);
}

void model_zero_drill_outputs(model_t *m)
{
    static const int hs[] = {H_DROT, H_DRAD, H_DXYZ};
    zero_outputs(m, hs, 3);
}

void model_target_free(model_target_t *t)
{
    if (!t)
        return;
    for (int i = 0; i < t->n_prior; i++)
        free(t->prior[i].path);
    csg_free(t->csg);
    free(t->pts);
    free(t->labels);
    free(t->tri);
    free(t);
}

int model_target_set_limits(model_target_t *t, const model_limits_t *lim)
{
    if (lim)
        t->lim = *lim;
    else
        memset(&t->lim, 0, sizeof t->lim);
    return 0;
}

int model_target_set_tool_numbers(model_target_t *t, const int *mill, int n_mill,
                                  const int *drill, int n_drill)
{
    CNC_CHECK(n_mill >= 0 && n_mill <= MODEL_MAX_TOOLS && n_drill >= 0 &&
                  n_drill <= MODEL_MAX_TOOLS,
              CNC_EINVAL, "model: %d milling and %d drilling tool numbers (at most %d each)",
              n_mill, n_drill, MODEL_MAX_TOOLS);
    memset(t->mill_tool, 0, sizeof t->mill_tool);
    memset(t->drill_tool, 0, sizeof t->drill_tool);
    for (int k = 0; k < n_mill; k++)
        t->mill_tool[k] = mill ? mill[k] : 0;
    for (int k = 0; k < n_drill; k++)
        t->drill_tool[k] = drill ? drill[k] : 0;
    return 0;
}

void model_target_set_gouge_check(model_target_t *t, int on) { t->gouge_check = on; }
long model_target_gouges_refused(const model_target_t *t) { return t->gouges; }

long model_target_n_inside(const model_target_t *t)
{
    long n = 0;
    for (size_t i = 0; i < t->n; i++)
        n += t->labels[i] < 0;
    return n;
}

/* The exact check lives with the machining model (machine_op_gouges); the target holds the
 * part's triangles for it. */
int model_target_op_gouges(const model_target_t *t, const machine_op_t *op)
{
    return machine_op_gouges(op, t->tri, t->nt, MODEL_GOUGE_TOL);
}

int model_target_gouge_check_on(const model_target_t *t) { return t->gouge_check; }
void model_target_count_gouge(model_target_t *t) { t->gouges++; }

/* ---- one pass over the operation steps ---------------------------------------------------------- */

enum { RUN_TRAIN, RUN_EVAL, RUN_INFER };

/* The lowest depth the machine allows this step (model_limits_t). */
static double depth_limit(const model_target_t *t, const machine_op_t *op, int slot, int drill,
                          const machine_op_t *pr)
{
    const double *R = op->R;
    double top = 0;
    for (int a = 0; a < 3; a++)
        top += fabs(R[6 + a]) * t->half[a];
    double reach = drill ? t->lim.drill_reach[slot] : t->lim.mill_reach[slot];
    /* a drill's depth is its full diameter's; its point goes tip further (machine.h,
     * MACHINE_DRILL_TIP_RATIO), and the reach and the floor bound the point */
    const double tip = drill ? op->radius * MACHINE_DRILL_TIP_RATIO : 0;
    double zmin = reach > 0 ? top - reach + tip : -INFINITY;
    if (pr && !drill) /* a roughing pass, whose whole assembly the planner checked (a drilling
                       * prior's reach is not: rough_drill_priors) */
        zmin = fmin(zmin, pr->depth);
    /* the tool axis in the part frame is R's third row; its set-up: 2 when it points up -Z */
    double az = R[8];
    int setup = az < -0.5 ? 1 : 0;
    double sz = setup ? -1 : 1; /* the set-up's z is -part z in set-up 2 (180 deg about X) */
    double fz = t->lim.floor_z[setup];
    if (sz * az > 0.7071 && fz > -1e29) {
        /* tip p = R^T (x, y, depth): its set-up z sz * (R02 x + R12 y + R22 depth) >= fz */
        double worst = -INFINITY;
        for (int k = 0; k < op->n_path; k++) {
            double need =
                (fz * sz - R[2] * op->path[2 * k] - R[5] * op->path[2 * k + 1]) / R[8] + tip;
            worst = fmax(worst, need);
        }
        zmin = fmax(zmin, worst);
    }
    return zmin;
}

/* Forward one step: encoder, LSTM, heads, carve. prev: the previous step (NULL at the start). */
static int step_forward(model_t *m, model_target_t *t, int s, int k_phase, int type,
                        const step_t *prev, int mode, cnc_rng_t *rng, csg_step_t *cs)
{
    const model_config_t *c = &m->c;
    step_t *st = &m->steps[s];
    int F = encoder_feat_dim(&c->enc), H = c->hidden, np = c->n_path;
    int drill = type == MACHINE_OP_DRILL;
    st->type = type;
    /* V_{s−1} (eq. 8) → encoder */
    csg_roi(t->csg, m->roi_f);
    for (size_t i = 0; i < t->n; i++)
        m->roi[i] = m->roi_f[i];
    double t0 = cnc_now();
    CNC_TRY(encoder_forward(m->enc, &m->P.enc, m->roi, st->x, st->acts));
    double t1 = cnc_now();
    m->tm[0] += t1 - t0;
    for (int a = 0; a < 3; a++)
        st->x[F + a] = (nn_real)(2 * t->half[a]); /* the bounding-box size [l, w, h] */
    /* two LSTM layers, one time step (the first step's state is zero: NULL) */
    nn_lstm_forward(st->h1, st->c1, st->k1, st->x, prev ? prev->h1 : NULL, prev ? prev->c1 : NULL,
                    m->P.w_ih[0], m->P.w_hh[0], m->P.b_ih[0], m->P.b_hh[0], 1, F + 3, H);
    nn_lstm_forward(st->h2, st->c2, st->k2, st->h1, prev ? prev->h2 : NULL, prev ? prev->c2 : NULL,
                    m->P.w_ih[1], m->P.w_hh[1], m->P.b_ih[1], m->P.b_hh[1], 1, H, H);
    double t2 = cnc_now();
    m->tm[1] += t2 - t1;
    /* heads */
    const head_t *hd = m->P.head;
    int hr = drill ? H_DROT : H_MROT, hk = drill ? H_DRAD : H_MRAD;
    int ntools = drill ? c->n_drill_tools : c->n_mill_tools;
    const double *radii = drill ? c->drill_radii : c->mill_radii;
    /* a warm-start step: the heads' outputs are corrections to the rough operation (milling)
     * or to the hole's drill (drilling) */
    const machine_op_t *pr = !drill ? (s < t->n_prior ? &t->prior[s] : NULL)
                                    : (k_phase < t->n_dprior ? &t->dprior[k_phase] : NULL);
    const int pr_slot = !pr ? -1 : drill ? t->dprior_slot[k_phase] : t->prior_slot[s];
    if (c->use_rot) {
        head_forward(&hd[hr], c, st->hc[hr], st->h2, st->o_rot, 1);
        nn_scaled_tanh_forward(st->theta, st->o_rot, 2, (nn_real)M_PI);
    } else {
        st->theta[0] = st->theta[1] = 0;
    }
    head_forward(&hd[hk], c, st->hc[hk], st->h2, st->logits, 1);
    if (pr) /* the warm-start operation's tool, unless the head learns otherwise */
        st->logits[pr_slot] += (nn_real)MODEL_PRIOR_LOGIT;
    double radius = 0;
    int tool_no = 0; /* the library tool of the chosen slot (inference: argmax) */
    if (mode == RUN_INFER) {
        int k = nn_argmax(st->logits, ntools);
        radius = radii[k];
        tool_no = (drill ? t->drill_tool : t->mill_tool)[k];
    } else if (c->gumbel && rng) {
        nn_gumbel_forward(st->hard, st->probs, st->logits, ntools, 1, rng);
        for (int k = 0; k < ntools; k++)
            radius += st->hard[k] * radii[k];
    } else {
        nn_softmax_forward(st->probs, st->logits, ntools);
        for (int k = 0; k < ntools; k++)
            radius += st->probs[k] * radii[k];
    }
    double depth;
    int n_path;
    if (drill) {
        head_forward(&hd[H_DXYZ], c, st->hc[H_DXYZ], st->h2, st->o_pos, 1);
        st->path[0] = st->o_pos[0] + (pr ? pr->path[0] : 0);
        st->path[1] = st->o_pos[1] + (pr ? pr->path[1] : 0);
        depth = st->o_pos[2] + (pr ? pr->depth : 0);
        n_path = 1;
    } else {
        nn_real zc;
        head_forward(&hd[H_MZ], c, st->hc[H_MZ], st->h2, &zc, 1);
        depth = zc + (pr ? pr->depth : 0);
        for (int k = 0; k < np; k++) { /* (c_x, c_y) from the features and t = k / n */
            memcpy(st->xin + (size_t)k * (H + 1), st->h2, (size_t)H * sizeof(nn_real));
            st->xin[(size_t)k * (H + 1) + H] = (nn_real)k / np;
        }
        head_forward(&hd[H_MXY], c, st->hc[H_MXY], st->xin, st->o_pos, np);
        for (int k = 0; k < 2 * np; k++)
            st->path[k] = st->o_pos[k] + (pr ? pr->path[k] : 0);
        n_path = np;
    }
    machine_op_t *op = &st->op;
    memset(op, 0, sizeof *op);
    op->type = drill ? MACHINE_OP_DRILL : MACHINE_OP_MILL;
    op->theta[0] = st->theta[0] + (pr ? pr->theta[0] : 0);
    op->theta[1] = st->theta[1] + (pr ? pr->theta[1] : 0);
    op->radius = radius;
    op->depth = depth;
    op->n_path = n_path;
    op->path = st->path;
    op->tool = tool_no;
    machine_op_update_rotation(op);
    st->depth_clamped = 0;
    if (t->lim.use) { /* what the machine can reach (model_limits_t) */
        double zmin = depth_limit(t, op, nn_argmax(st->logits, ntools), drill, pr);
        if (op->depth < zmin) {
            op->depth = zmin;
            st->depth_clamped = 1;
        }
    }
    for (int k = 0; k < 4; k++) {
        memset(st->g[k].theta, 0, sizeof st->g[k].theta);
        st->g[k].radius = st->g[k].depth = 0;
        memset(st->g[k].path, 0, (size_t)np * 2 * sizeof(double));
    }
    int grads = mode == RUN_TRAIN;
    double t3 = cnc_now();
    m->tm[2] += t3 - t2;
    int rc = csg_apply(t->csg, s, op, cs, grads && c->loss_s ? &st->g[1] : NULL,
                     grads && c->loss_d ? &st->g[2] : NULL, grads && c->loss_c ? &st->g[3] : NULL);
    m->tm[3] += cnc_now() - t3;
    return rc;
}

/* Backward one step; dh2/dc2/dh1/dc1 carry the recurrent gradients (updated in place). */
static void step_backward(model_t *m, int s, const double sc[4], nn_real *dh2, nn_real *dc2,
                          nn_real *dh1, nn_real *dc1)
{
    const model_config_t *c = &m->c;
    step_t *st = &m->steps[s];
    const step_t *prev = s > 0 ? &m->steps[s - 1] : NULL;
    int F = encoder_feat_dim(&c->enc), H = c->hidden, np = c->n_path;
    int drill = st->type == MACHINE_OP_DRILL;
    const head_t *hd = m->P.head, *gd = m->G.head;
    /* dL/d(op parameters): M, S, D, C terms with their factors */
    double dth[2] = {0, 0}, dr = 0, dz = 0;
    nn_real *dpos = m->work + m->wl.dpos; /* (np, 2) or 3 */
    memset(dpos, 0, (size_t)(2 * np + 3) * sizeof *dpos);
    for (int k = 0; k < 4; k++) {
        if (sc[k] == 0)
            continue;
        const csg_grad_t *g = &st->g[k];
        dth[0] += sc[k] * g->theta[0];
        dth[1] += sc[k] * g->theta[1];
        dr += sc[k] * g->radius;
        dz += st->depth_clamped ? 0 : sc[k] * g->depth;
        for (int i = 0; i < 2 * st->op.n_path; i++)
            dpos[i] += (nn_real)(sc[k] * g->path[i]);
    }
    /* heads → dh2 */
    if (c->use_rot) {
        nn_real dt[2] = {(nn_real)dth[0], (nn_real)dth[1]}, dor[2] = {0, 0};
        nn_scaled_tanh_backward(dor, dt, st->theta, 2, (nn_real)M_PI);
        int hr = drill ? H_DROT : H_MROT;
        head_backward(m, &hd[hr], &gd[hr], st->hc[hr], st->h2, dor, dh2, 1);
    }
    int hk = drill ? H_DRAD : H_MRAD, ntools = drill ? c->n_drill_tools : c->n_mill_tools;
    const double *radii = drill ? c->drill_radii : c->mill_radii;
    nn_real dp[MODEL_MAX_TOOLS], dl[MODEL_MAX_TOOLS];
    for (int k = 0; k < ntools; k++) {
        dp[k] = (nn_real)(dr * radii[k]);
        dl[k] = 0;
    }
    if (c->gumbel)
        nn_gumbel_backward(dl, dp, st->probs, ntools, 1);
    else
        nn_softmax_backward(dl, dp, st->probs, ntools);
    head_backward(m, &hd[hk], &gd[hk], st->hc[hk], st->h2, dl, dh2, 1);
    if (drill) {
        dpos[2] = (nn_real)dz;
        head_backward(m, &hd[H_DXYZ], &gd[H_DXYZ], st->hc[H_DXYZ], st->h2, dpos, dh2, 1);
    } else {
        nn_real dzz = (nn_real)dz;
        head_backward(m, &hd[H_MZ], &gd[H_MZ], st->hc[H_MZ], st->h2, &dzz, dh2, 1);
        nn_real *dxin = m->work + m->wl.dxin;
        memset(dxin, 0, (size_t)np * (H + 1) * sizeof *dxin);
        head_backward(m, &hd[H_MXY], &gd[H_MXY], st->hc[H_MXY], st->xin, dpos, dxin, np);
        for (int k = 0; k < np; k++)
            for (int j = 0; j < H; j++)
                dh2[j] += dxin[(size_t)k * (H + 1) + j];
    }
    /* LSTM layer 2, then layer 1 (carrying dh, dc to the previous step) */
    nn_real *w = m->work;
    nn_real *dh2p = w + m->wl.dh2p, *dc2p = w + m->wl.dc2p, *dh1p = w + m->wl.dh1p;
    nn_real *dc1p = w + m->wl.dc1p, *dx = w + m->wl.dx, *ls = w + m->wl.lstm;
    memset(dh2p, 0, (size_t)H * sizeof *dh2p);
    memset(dc2p, 0, (size_t)H * sizeof *dc2p);
    memset(dh1p, 0, (size_t)H * sizeof *dh1p);
    memset(dc1p, 0, (size_t)H * sizeof *dc1p);
    memset(dx, 0, (size_t)(F + 3) * sizeof *dx);
    nn_lstm_backward(dh1, dh2p, dc2p, m->G.w_ih[1], m->G.w_hh[1], m->G.b_ih[1], m->G.b_hh[1], ls, dh2,
                     dc2, st->k2, st->h1, prev ? prev->h2 : NULL, prev ? prev->c2 : NULL,
                     m->P.w_ih[1], m->P.w_hh[1], 1, H, H);
    nn_lstm_backward(dx, dh1p, dc1p, m->G.w_ih[0], m->G.w_hh[0], m->G.b_ih[0], m->G.b_hh[0], ls, dh1,
                     dc1, st->k1, st->x, prev ? prev->h1 : NULL, prev ? prev->c1 : NULL,
                     m->P.w_ih[0], m->P.w_hh[0], 1, F + 3, H);
    /* encoder (the ROI voxels are data: no gradient to them) */
    double t0 = cnc_now();
    encoder_backward(m->enc, &m->P.enc, dx, &m->G.enc, NULL, st->acts);
    m->tm[4] += cnc_now() - t0;
    memcpy(dh2, dh2p, (size_t)H * sizeof *dh2);
    memcpy(dc2, dc2p, (size_t)H * sizeof *dc2);
    memcpy(dh1, dh1p, (size_t)H * sizeof *dh1);
    memcpy(dc1, dc1p, (size_t)H * sizeof *dc1);
}

/* Is the decoded operation exactly the warm-start one (every correction zero)? */
static int same_op(const machine_op_t *a, const machine_op_t *b)
{
    if (a->type != b->type || a->n_path != b->n_path || a->radius != b->radius ||
        a->depth != b->depth || a->theta[0] != b->theta[0] || a->theta[1] != b->theta[1])
        return 0;
    for (int i = 0; i < 2 * a->n_path; i++)
        if (a->path[i] != b->path[i])
            return 0;
    return 1;
}

/* Inference of a warm-start step (a roughing pass, or a hole's drill). On entry the carving
 * holds the decoded step (csg_save: the state before it) and cs its numbers. The operation it
 * corrects is carved too, and the one with the higher training-grid IoU is judged first (on a
 * tie the decoded one), then the other: a correction the judge refuses, one that moves a pass
 * that rested on a floor 1e-4 into it, falls back on the warm start's own operation instead of
 * losing the pass. (Without this one Adam step at any learning rate refused most of a plan's
 * passes: bracket's training-grid IoU 0.976 → 0.30–0.66 after one step at 3e-6 to 1e-4.)
 * alt receives the warm-start operation with its slot's radius and tool number; *chosen the
 * operation kept (NULL: none, the carving restored). Returns the verdict (1, 0, or CNC_E*). */
static int judge_prior(model_t *m, model_target_t *t, int s, int k, int drill, int warm,
                       double *iou_kept, csg_step_t *cs, machine_op_t *alt,
                       model_judge_fn judge, void *ctx, const machine_op_t **chosen)
{
    const model_config_t *c = &m->c;
    const machine_op_t *dec = &m->steps[s].op;
    const machine_op_t *pr = drill ? &t->dprior[k] : &t->prior[s];
    const int slot = drill ? t->dprior_slot[k] : t->prior_slot[s];
    *alt = *pr;
    alt->radius = (drill ? c->drill_radii : c->mill_radii)[slot];
    alt->tool = (drill ? t->drill_tool : t->mill_tool)[slot];
    machine_op_update_rotation(alt);
    if (t->lim.use) /* the machine's limits, as the decoded step's (step_forward) */
        alt->depth = fmax(alt->depth, depth_limit(t, alt, slot, drill, pr));
    const machine_op_t *cand[2] = {dec, NULL};
    double iou[2] = {csg_iou(t->csg), -1};
    csg_step_t cst[2] = {*cs, *cs};
    int n = 1, carved = 0; /* carved: the candidate the carving holds */
    if (!same_op(dec, alt)) {
        csg_restore(t->csg);
        CNC_TRY(csg_apply(t->csg, s, alt, &cst[1], NULL, NULL, NULL));
        cand[1] = alt;
        iou[1] = csg_iou(t->csg);
        n = 2;
        carved = 1;
    }
    const int first = n == 2 && iou[1] > iou[0]; /* the better first */
    for (int j = 0; j < n; j++) {
        const int i = j ? 1 - first : first;
        if (carved != i) {
            csg_restore(t->csg);
            CNC_TRY(csg_apply(t->csg, s, cand[i], &cst[i], NULL, NULL, NULL));
            carved = i;
        }
        model_step_t ms = {cand[i], s, warm, *iou_kept, iou[i]};
        int v = judge ? judge(ctx, &ms) : 1;
        if (v < 0)
            return v;
        if (v) {
            *iou_kept = iou[i];
            *cs = cst[i];
            *chosen = cand[i];
            return 1;
        }
    }
    csg_restore(t->csg);
    *chosen = NULL;
    return 0;
}

/* One pass over the steps. In inference (RUN_INFER) judge gives each carved step its verdict
 * (model_infer_judged): a dropped step's carving is undone, so L^M (eq. 10, on the carved state)
 * no longer sees it, and its S, D and C terms are left out of the sums. */
static int run(model_t *m, model_target_t *t, cnc_rng_t *rng, int mode, model_stats_t *stats,
               model_judge_fn judge, void *ctx)
{
    const model_config_t *c = &m->c;
    memset(stats, 0, sizeof *stats);
    memset(m->tm, 0, sizeof m->tm);
    int n_mill_steps = t->n_prior > 0 ? t->n_prior : c->max_mill;
    int n_steps = n_mill_steps + c->max_drill;
    CNC_CHECK(n_steps <= MODEL_MAX_STEPS, CNC_EINVAL, "model: %d steps exceed %d", n_steps,
              MODEL_MAX_STEPS);
    for (; m->steps_ready < n_steps; m->steps_ready++) /* allocated as first needed */
        CNC_TRY(step_alloc(&m->al, c->n_path, &m->steps[m->steps_ready]));
    if (mode == RUN_TRAIN)
        memset(m->grads, 0, m->n_params * sizeof *m->grads);
    csg_reset(t->csg);
    double iou_kept = mode == RUN_INFER ? csg_iou(t->csg) : 0; /* of the operations kept so far */
    int s = 0, nm = 0, nd = 0;
    double ls = 0, ld = 0, lc = 0, lm = 0;
    machine_op_t ops[MODEL_MAX_STEPS], alts[MODEL_MAX_STEPS];
    for (int phase = 0; phase < 2; phase++) {
        int type = phase ? MACHINE_OP_DRILL : MACHINE_OP_MILL;
        int cap = phase ? (c->use_drill ? (t->dprior_set ? t->n_dprior : c->max_drill) : 0)
                        : (c->use_mill ? n_mill_steps : 0);
        for (int k = 0; k < cap; k++, s++) {
            csg_step_t cs;
            if (mode == RUN_INFER) /* so that a dropped step can be undone */
                CNC_TRY(csg_save(t->csg));
            CNC_TRY(step_forward(m, t, s, k, type, s ? &m->steps[s - 1] : NULL, mode, rng, &cs));
            ops[s] = m->steps[s].op;
            /* warm: a warm-start milling pass (the judge keeps it unless it lowers the IoU);
             * a drilling warm-start step is judged as the network's own (it must raise it) */
            int warm = !phase && s < t->n_prior, keep = 1;
            int prior = warm || (phase && k < t->n_dprior);
            if (mode == RUN_INFER && prior) {
                const machine_op_t *ch = NULL;
                keep = judge_prior(m, t, s, k, phase, warm, &iou_kept, &cs, &alts[s], judge, ctx,
                                   &ch);
                if (keep < 0)
                    return keep;
                if (keep)
                    ops[s] = *ch;
            } else if (mode == RUN_INFER) {
                double iou = csg_iou(t->csg);
                model_step_t ms = {&m->steps[s].op, s, warm, iou_kept, iou};
                keep = judge ? judge(ctx, &ms) : 1;
                if (keep < 0)
                    return keep;
                if (keep)
                    iou_kept = iou;
                else
                    csg_restore(t->csg);
            }
            if (keep) {
                ls += cs.ls;
                ld += cs.ld;
                lc += cs.lc;
            }
            if (phase)
                nd++;
            else
                nm++;
            if (!prior && !c->fixed_steps && cs.changed < c->stop_voxels)
                break; /* this phase has stopped improving the occupancy */
        }
        if (phase == 0 && c->loss_m && nm > 0) {
            /* eq. 10 on S_m, its gradients to the winning milling ops (accumulated into the
             * steps' M-term gradients, which step_forward zeroed) */
            csg_grad_t gm[MODEL_MAX_STEPS];
            for (int k = 0; k < nm; k++)
                gm[k] = m->steps[k].g[0];
            lm = csg_loss_mill(t->csg, ops, mode == RUN_TRAIN ? gm : NULL, 1.0);
            for (int k = 0; k < nm && mode == RUN_TRAIN; k++)
                m->steps[k].g[0] = gm[k];
        }
    }
    int total = nm + nd;
    stats->n_mill = nm;
    stats->n_drill = nd;
    stats->lm = lm;
    stats->ls = c->loss_s ? ls : 0;
    stats->ld = c->loss_d && nd ? ld / nd : 0;
    stats->lc = c->loss_c && total ? lc / total : 0;
    stats->loss = stats->lm + stats->ls + stats->ld + stats->lc;
    stats->iou = csg_iou(t->csg);
    stats->t_encoder = m->tm[0];
    stats->t_lstm = m->tm[1];
    stats->t_heads = m->tm[2];
    stats->t_csg = m->tm[3];
    if (mode != RUN_TRAIN)
        return 0;
    double t_bw = cnc_now();
    int H = c->hidden;
    nn_real *carry = m->work + m->wl.carry;
    memset(carry, 0, (size_t)4 * H * sizeof *carry);
    for (int k = total - 1; k >= 0; k--) {
        int drill = m->steps[k].type == MACHINE_OP_DRILL;
        double sc[4] = {drill ? 0 : 1, 1, drill && nd ? 1.0 / nd : 0, 1.0 / total};
        step_backward(m, k, sc, carry, carry + H, carry + 2 * H, carry + 3 * H);
    }
    stats->t_backward_encoder = m->tm[4];
    stats->t_backward_rest = cnc_now() - t_bw - m->tm[4];
    return 0;
}

int model_forward_backward(model_t *m, model_target_t *t, cnc_rng_t *rng, int no_backward,
                           model_stats_t *st)
{
    return run(m, t, rng, no_backward ? RUN_EVAL : RUN_TRAIN, st, NULL, NULL);
}

/* model_infer, the planner's verdict on each step over this, is in trainer.c. */
int model_infer_judged(model_t *m, model_target_t *t, model_judge_fn judge, void *ctx,
                       model_stats_t *st)
{
    return run(m, t, NULL, RUN_INFER, st, judge, ctx);
}

void model_update(model_t *m)
{
    const model_config_t *c = &m->c;
    long k = c->lr_step > 0 ? m->iters / c->lr_step : 0;
    m->adam.lr = c->lr * pow(c->lr_decay, (double)k);
    nn_adam_update(&m->adam, m->params, m->grads, m->m, m->v, m->n_params);
    m->iters++;
}

/* ---- for checkpoint.c ------------------------------------------------------------------------ */

size_t model_slab_n(const model_t *m) { return m->n_params; }
nn_real *model_slab(model_t *m, int which) { return which == 0 ? m->params : which == 1 ? m->m : m->v; }
void model_set_iterations(model_t *m, long iters, long adam_step)
{
    m->iters = iters;
    m->adam.step = adam_step;
}
long model_adam_step(const model_t *m) { return m->adam.step; }

int model_set_options(model_t *m, const model_config_t *w)
{
    model_config_t c = m->c;
    c.max_mill = w->max_mill;
    c.max_drill = w->max_drill;
    c.stop_voxels = w->stop_voxels;
    c.fixed_steps = w->fixed_steps;
    c.w = w->w;
    c.use_mill = w->use_mill;
    c.use_drill = w->use_drill;
    c.use_rot = w->use_rot;
    c.loss_m = w->loss_m;
    c.loss_d = w->loss_d;
    c.loss_s = w->loss_s;
    c.loss_c = w->loss_c;
    c.gumbel = w->gumbel;
    c.chamfer_points = w->chamfer_points;
    c.lr = w->lr;
    c.beta1 = w->beta1;
    c.beta2 = w->beta2;
    c.eps = w->eps;
    c.lr_decay = w->lr_decay;
    c.lr_step = w->lr_step;
    CNC_TRY(model_config_check(&c));
    m->c = c;
    memset(m->m, 0, m->n_params * sizeof *m->m);
    memset(m->v, 0, m->n_params * sizeof *m->v);
    nn_adam_init(&m->adam, c.lr, c.beta1, c.beta2, c.eps);
    m->iters = 0;
    return 0;
}
