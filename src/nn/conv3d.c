/* conv3d.c — 3D convolution, forward and backward (the CAPRI-Net encoder's only layer type).
 *
 * Two implementations share one contract (include/nn.h):
 *  - nn_conv3d_*_naive: direct loops over plain NCDHW arrays. They are the reference that the
 *    oneDNN path is tested against, and the only path in double builds (-DNN_DOUBLE, used by the
 *    finite-difference tests; oneDNN has no f64 convolution).
 *  - nn_conv3d_t: in float builds, oneDNN 2.6 primitives (forward, backward-data,
 *    backward-weights) created once per layer shape with format_tag_any, so oneDNN picks its
 *    blocked layouts (nCdhw16c, OIdhw16i16o, ...) for its AVX-512 JIT kernels; our arrays stay
 *    plain NCDHW / OIDHW and are reordered at the edges of each call (the encoder's
 *    forward takes ~17 ms this way against ~30 ms with plain layouts). Exception: a layer with
 *    a 1³ output (conv_5) keeps plain weights, see conv_build.
 *  - One process-wide oneDNN stream: calls on layer objects must not run concurrently from
 *    several threads (each call is itself parallel through oneDNN's OpenMP).
 *
 * Backward ACCUMULATES (nn.h): oneDNN overwrites its diff buffers, so the diffs are computed in
 * oneDNN-owned buffers and added into ours by a reorder with a "sum" post-op (dst = src + dst),
 * which also converts the layout in the same pass.
 *
 * Determinism: every naive output element is owned by exactly one OpenMP thread and summed in a
 * fixed order; oneDNN's kernels are deterministic for a fixed thread count.
 */
#include <stdlib.h>
#include <string.h>

#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "nn/nn.h"

#ifndef NN_DOUBLE
#include <oneapi/dnnl/dnnl.h>
#include <pthread.h>
#endif

/* Output size of one axis (nn.h): (n + 2 pad − K) / stride + 1. */
static int conv_out_size(int n, int K, int stride, int pad)
{
    return (n + 2 * pad - K) / stride + 1;
}

/* ---- naive reference ------------------------------------------------------------------------- */

/* Threads only pay off above ~1e5 multiply-adds (the finite-difference tests run thousands of
 * tiny convolutions, where waking a team costs more than the work). */
#define CONV_PAR_MACS 100000.0

void nn_conv3d_forward_naive(nn_real *out, const nn_real *inp, const nn_real *w, const nn_real *b,
                             int B, int Cin, int D, int H, int W, int Cout, int K, int stride,
                             int pad)
{
    const int Do = conv_out_size(D, K, stride, pad), Ho = conv_out_size(H, K, stride, pad),
              Wo = conv_out_size(W, K, stride, pad);
    const size_t in_sp = (size_t)D * H * W, out_sp = (size_t)Do * Ho * Wo, k3 = (size_t)K * K * K;
    const int par = (double)B * Cout * out_sp * Cin * k3 > CONV_PAR_MACS;
#pragma omp parallel for collapse(2) schedule(static) if (par)
    for (int n = 0; n < B; n++)
        for (int co = 0; co < Cout; co++) {
            nn_real *o = out + ((size_t)n * Cout + co) * out_sp;
            for (int od = 0; od < Do; od++)
                for (int oh = 0; oh < Ho; oh++)
                    for (int ow = 0; ow < Wo; ow++) {
                        nn_real acc = b ? b[co] : 0;
                        for (int ci = 0; ci < Cin; ci++) {
                            const nn_real *ip = inp + ((size_t)n * Cin + ci) * in_sp;
                            const nn_real *wp = w + ((size_t)co * Cin + ci) * k3;
                            for (int kd = 0; kd < K; kd++) {
                                const int id = od * stride - pad + kd;
                                if (id < 0 || id >= D)
                                    continue;
                                for (int kh = 0; kh < K; kh++) {
                                    const int ih = oh * stride - pad + kh;
                                    if (ih < 0 || ih >= H)
                                        continue;
                                    const nn_real *row = ip + ((size_t)id * H + ih) * W;
                                    const nn_real *wrow = wp + ((size_t)kd * K + kh) * K;
                                    for (int kw = 0; kw < K; kw++) {
                                        const int iw = ow * stride - pad + kw;
                                        if (iw >= 0 && iw < W)
                                            acc += row[iw] * wrow[kw];
                                    }
                                }
                            }
                        }
                        o[((size_t)od * Ho + oh) * Wo + ow] = acc;
                    }
        }
}

void nn_conv3d_backward_naive(nn_real *dinp, nn_real *dw, nn_real *db, const nn_real *dout,
                              const nn_real *inp, const nn_real *w, int B, int Cin, int D, int H,
                              int W, int Cout, int K, int stride, int pad)
{
    const int Do = conv_out_size(D, K, stride, pad), Ho = conv_out_size(H, K, stride, pad),
              Wo = conv_out_size(W, K, stride, pad);
    const size_t in_sp = (size_t)D * H * W, out_sp = (size_t)Do * Ho * Wo, k3 = (size_t)K * K * K;
    const int par = (double)B * Cout * out_sp * Cin * k3 > CONV_PAR_MACS;

    /* db[co] += Σ_{n, o} dout[n, co, o] */
    if (db) {
#pragma omp parallel for schedule(static) if (par)
        for (int co = 0; co < Cout; co++) {
            nn_real acc = 0;
            for (int n = 0; n < B; n++) {
                const nn_real *g = dout + ((size_t)n * Cout + co) * out_sp;
                for (size_t i = 0; i < out_sp; i++)
                    acc += g[i];
            }
            db[co] += acc;
        }
    }

    /* dw[co, ci, k] += Σ_{n, o} dout[n, co, o] · inp[n, ci, o·stride − pad + k]; one thread owns
     * each (co, ci) kernel. */
    if (dw) {
#pragma omp parallel for collapse(2) schedule(static) if (par)
        for (int co = 0; co < Cout; co++)
            for (int ci = 0; ci < Cin; ci++) {
                nn_real *wg = dw + ((size_t)co * Cin + ci) * k3;
                for (int kd = 0; kd < K; kd++)
                    for (int kh = 0; kh < K; kh++)
                        for (int kw = 0; kw < K; kw++) {
                            nn_real acc = 0;
                            for (int n = 0; n < B; n++) {
                                const nn_real *g = dout + ((size_t)n * Cout + co) * out_sp;
                                const nn_real *ip = inp + ((size_t)n * Cin + ci) * in_sp;
                                for (int od = 0; od < Do; od++) {
                                    const int id = od * stride - pad + kd;
                                    if (id < 0 || id >= D)
                                        continue;
                                    for (int oh = 0; oh < Ho; oh++) {
                                        const int ih = oh * stride - pad + kh;
                                        if (ih < 0 || ih >= H)
                                            continue;
                                        const nn_real *row = ip + ((size_t)id * H + ih) * W;
                                        const nn_real *grow = g + ((size_t)od * Ho + oh) * Wo;
                                        for (int ow = 0; ow < Wo; ow++) {
                                            const int iw = ow * stride - pad + kw;
                                            if (iw >= 0 && iw < W)
                                                acc += grow[ow] * row[iw];
                                        }
                                    }
                                }
                            }
                            wg[((size_t)kd * K + kh) * K + kw] += acc;
                        }
            }
    }

    /* dinp[n, ci, i] += Σ_{co, o, k: o·stride − pad + k = i} dout[n, co, o] · w[co, ci, k]:
     * scattered from each output, one thread owning each (n, ci) slice so there is no race. */
    if (dinp) {
#pragma omp parallel for collapse(2) schedule(static) if (par)
        for (int n = 0; n < B; n++)
            for (int ci = 0; ci < Cin; ci++) {
                nn_real *dp = dinp + ((size_t)n * Cin + ci) * in_sp;
                for (int co = 0; co < Cout; co++) {
                    const nn_real *g = dout + ((size_t)n * Cout + co) * out_sp;
                    const nn_real *wp = w + ((size_t)co * Cin + ci) * k3;
                    for (int od = 0; od < Do; od++)
                        for (int oh = 0; oh < Ho; oh++)
                            for (int ow = 0; ow < Wo; ow++) {
                                const nn_real gv = g[((size_t)od * Ho + oh) * Wo + ow];
                                if (gv == 0)
                                    continue; /* exact: adds nothing */
                                for (int kd = 0; kd < K; kd++) {
                                    const int id = od * stride - pad + kd;
                                    if (id < 0 || id >= D)
                                        continue;
                                    for (int kh = 0; kh < K; kh++) {
                                        const int ih = oh * stride - pad + kh;
                                        if (ih < 0 || ih >= H)
                                            continue;
                                        nn_real *row = dp + ((size_t)id * H + ih) * W;
                                        const nn_real *wrow = wp + ((size_t)kd * K + kh) * K;
                                        for (int kw = 0; kw < K; kw++) {
                                            const int iw = ow * stride - pad + kw;
                                            if (iw >= 0 && iw < W)
                                                row[iw] += gv * wrow[kw];
                                        }
                                    }
                                }
                            }
                }
            }
    }
}

/* ---- the layer object ------------------------------------------------------------------------ */

#ifdef NN_DOUBLE

/* Double builds: the naive twin behind the same opaque API. */
struct nn_conv3d {
    int B, Cin, D, H, W, Cout, K, stride, pad;
};

#else

/* One oneDNN engine and stream for the process, created on first use (thread-safe). */
static pthread_once_t conv_once = PTHREAD_ONCE_INIT;
static dnnl_engine_t conv_engine;
static dnnl_stream_t conv_stream;
static dnnl_status_t conv_init_status = dnnl_success;

static void conv_init_engine(void)
{
    conv_init_status = dnnl_engine_create(&conv_engine, dnnl_cpu, 0);
    if (conv_init_status == dnnl_success)
        conv_init_status = dnnl_stream_create(&conv_stream, conv_engine, dnnl_stream_default_flags);
}

/* One tensor at a primitive's edge: the caller's plain array (`user`, handle set per call) and,
 * when the primitive wants another layout or the result must be added rather than written,
 * a oneDNN-owned buffer (`prim`) and the reorder between the two. */
typedef struct {
    dnnl_memory_t user;      /* plain layout, no buffer of its own */
    dnnl_memory_t prim;      /* the primitive's layout; == user when no reorder is needed */
    dnnl_primitive_t reorder; /* user→prim (inputs) or prim→user (outputs); NULL if none */
} conv_edge_t;

struct nn_conv3d {
    int B, Cin, D, H, W, Cout, K, stride, pad;
    dnnl_primitive_t fwd, bwd_data, bwd_weights;
    /* forward: src, weights, bias (plain), dst (written) */
    conv_edge_t f_src, f_w, f_dst;
    dnnl_memory_t f_bias;
    /* backward-data: diff_dst, weights in, diff_src accumulated */
    conv_edge_t d_ddst, d_w, d_dsrc;
    /* backward-weights: src, diff_dst in, diff_weights accumulated, diff_bias in a plain buffer */
    conv_edge_t w_src, w_ddst, w_dw;
    dnnl_memory_t w_db;
    int share_ddst; /* backward-weights takes diff_dst in the same layout as backward-data */
    /* Reordered-weights cache (opt-in, nn_conv3d_cache_weights): the weights array last
     * reordered for the forward / backward-data primitive, NULL when stale. */
    int wcache;
    const nn_real *f_w_cached, *d_w_cached;
};

#define DNNL_TRY(call, what)                                                                     \
    do {                                                                                         \
        dnnl_status_t st_ = (call);                                                              \
        if (st_ != dnnl_success) {                                                               \
            cnc_error_set(CNC_EINTERNAL, "conv3d.c:%d: oneDNN %s failed (status %d)", __LINE__,  \
                          what, (int)st_);                                                       \
            goto fail;                                                                           \
        }                                                                                        \
    } while (0)

static void edge_free(conv_edge_t *e)
{
    if (e->reorder)
        dnnl_primitive_destroy(e->reorder);
    if (e->prim && e->prim != e->user)
        dnnl_memory_destroy(e->prim);
    if (e->user)
        dnnl_memory_destroy(e->user);
    memset(e, 0, sizeof *e);
}

/* Builds an edge between the plain descriptor `plain` and the primitive's descriptor `pm`.
 * dir > 0: an input (user→prim); dir < 0: an output written (prim→user); dir == -2: an output
 * accumulated (prim→user with dst += src; always through a oneDNN buffer). */
static int edge_init(conv_edge_t *e, const dnnl_memory_desc_t *plain, const dnnl_memory_desc_t *pm,
                     int dir)
{
    dnnl_primitive_desc_t rpd = NULL;
    dnnl_primitive_attr_t attr = NULL;
    dnnl_post_ops_t po = NULL;
    memset(e, 0, sizeof *e);
    DNNL_TRY(dnnl_memory_create(&e->user, plain, conv_engine, DNNL_MEMORY_NONE), "memory_create");
    if (dir != -2 && dnnl_memory_desc_equal(plain, pm)) {
        e->prim = e->user;
        return 0;
    }
    DNNL_TRY(dnnl_memory_create(&e->prim, pm, conv_engine, DNNL_MEMORY_ALLOCATE),
             "memory_create");
    if (dir > 0) {
        DNNL_TRY(dnnl_reorder_primitive_desc_create(&rpd, plain, conv_engine, pm, conv_engine, NULL),
                 "reorder (in)");
    } else {
        if (dir == -2) {
            DNNL_TRY(dnnl_primitive_attr_create(&attr), "attr_create");
            DNNL_TRY(dnnl_post_ops_create(&po), "post_ops_create");
            DNNL_TRY(dnnl_post_ops_append_sum(po, 1.0f), "post_ops_append_sum");
            DNNL_TRY(dnnl_primitive_attr_set_post_ops(attr, po), "attr_set_post_ops");
        }
        DNNL_TRY(dnnl_reorder_primitive_desc_create(&rpd, pm, conv_engine, plain, conv_engine, attr),
                 "reorder (out)");
    }
    DNNL_TRY(dnnl_primitive_create(&e->reorder, rpd), "reorder create");
    dnnl_primitive_desc_destroy(rpd);
    if (po)
        dnnl_post_ops_destroy(po);
    if (attr)
        dnnl_primitive_attr_destroy(attr);
    return 0;
fail:
    if (rpd)
        dnnl_primitive_desc_destroy(rpd);
    if (po)
        dnnl_post_ops_destroy(po);
    if (attr)
        dnnl_primitive_attr_destroy(attr);
    edge_free(e);
    return CNC_EINTERNAL;
}

/* Points the edge at the caller's array and, for an input, runs the reorder into oneDNN's
 * layout. */
static int edge_in(conv_edge_t *e, const nn_real *data)
{
    DNNL_TRY(dnnl_memory_set_data_handle(e->user, (void *)data), "set_data_handle");
    if (e->reorder) {
        dnnl_exec_arg_t args[2] = {{DNNL_ARG_FROM, e->user}, {DNNL_ARG_TO, e->prim}};
        DNNL_TRY(dnnl_primitive_execute(e->reorder, conv_stream, 2, args), "reorder execute");
    }
    return 0;
fail:
    return CNC_EINTERNAL;
}

/* Moves an output from oneDNN's layout into the caller's array (written or accumulated). */
static int edge_out(conv_edge_t *e, nn_real *data)
{
    DNNL_TRY(dnnl_memory_set_data_handle(e->user, data), "set_data_handle");
    if (e->reorder) {
        dnnl_exec_arg_t args[2] = {{DNNL_ARG_FROM, e->prim}, {DNNL_ARG_TO, e->user}};
        DNNL_TRY(dnnl_primitive_execute(e->reorder, conv_stream, 2, args), "reorder execute");
    }
    return 0;
fail:
    return CNC_EINTERNAL;
}

static const dnnl_memory_desc_t *pd_md(const_dnnl_primitive_desc_t pd, dnnl_query_t q)
{
    return dnnl_primitive_desc_query_md(pd, q, 0);
}

/* Creates the three primitives and their edges. */
static int conv_build(nn_conv3d_t *c)
{
    dnnl_primitive_desc_t fpd = NULL, dpd = NULL, wpd = NULL;
    const int Do = conv_out_size(c->D, c->K, c->stride, c->pad),
              Ho = conv_out_size(c->H, c->K, c->stride, c->pad),
              Wo = conv_out_size(c->W, c->K, c->stride, c->pad);
    dnnl_dims_t src_dims = {c->B, c->Cin, c->D, c->H, c->W};
    dnnl_dims_t w_dims = {c->Cout, c->Cin, c->K, c->K, c->K};
    dnnl_dims_t b_dims = {c->Cout};
    dnnl_dims_t dst_dims = {c->B, c->Cout, Do, Ho, Wo};
    dnnl_dims_t strides = {c->stride, c->stride, c->stride};
    dnnl_dims_t pad_l = {c->pad, c->pad, c->pad};
    /* Symmetric padding as PyTorch's Conv3d; oneDNN's floor division then gives our Do. */
    dnnl_dims_t pad_r = {c->pad, c->pad, c->pad};
    dnnl_memory_desc_t src_any, w_any, dst_any, b_md, src_plain, w_plain, dst_plain;
    dnnl_convolution_desc_t cd;

    DNNL_TRY(dnnl_memory_desc_init_by_tag(&src_any, 5, src_dims, dnnl_f32, dnnl_format_tag_any),
             "md");
    /* Weights: oneDNN's blocked layout, except where the output has at most 8 points (conv_5,
     * 1³): there the layer is a matrix-vector product, the weights are touched once per call,
     * and the reorders in and out (2.4 + 2.7 + 3.7 ms for conv_5's 4.2 M weights, against
     * 0.4–1.3 ms of arithmetic) would dominate; oneDNN's GEMM kernels take plain weights. */
    const int plain_w = (long)c->B * Do * Ho * Wo <= 8;
    DNNL_TRY(dnnl_memory_desc_init_by_tag(&w_any, 5, w_dims, dnnl_f32,
                                          plain_w ? dnnl_oidhw : dnnl_format_tag_any),
             "md");
    DNNL_TRY(dnnl_memory_desc_init_by_tag(&dst_any, 5, dst_dims, dnnl_f32, dnnl_format_tag_any),
             "md");
    DNNL_TRY(dnnl_memory_desc_init_by_tag(&b_md, 1, b_dims, dnnl_f32, dnnl_x), "md");
    DNNL_TRY(dnnl_memory_desc_init_by_tag(&src_plain, 5, src_dims, dnnl_f32, dnnl_ncdhw), "md");
    DNNL_TRY(dnnl_memory_desc_init_by_tag(&w_plain, 5, w_dims, dnnl_f32, dnnl_oidhw), "md");
    DNNL_TRY(dnnl_memory_desc_init_by_tag(&dst_plain, 5, dst_dims, dnnl_f32, dnnl_ncdhw), "md");

    /* forward (training: the backward primitives take it as their hint) */
    DNNL_TRY(dnnl_convolution_forward_desc_init(&cd, dnnl_forward_training,
                                                dnnl_convolution_direct, &src_any, &w_any, &b_md,
                                                &dst_any, strides, pad_l, pad_r),
             "convolution_forward_desc_init");
    DNNL_TRY(dnnl_primitive_desc_create(&fpd, &cd, NULL, conv_engine, NULL), "forward pd");
    DNNL_TRY(dnnl_primitive_create(&c->fwd, fpd), "forward create");
    if (edge_init(&c->f_src, &src_plain, pd_md(fpd, dnnl_query_src_md), 1) < 0 ||
        edge_init(&c->f_w, &w_plain, pd_md(fpd, dnnl_query_weights_md), 1) < 0 ||
        edge_init(&c->f_dst, &dst_plain, pd_md(fpd, dnnl_query_dst_md), -1) < 0)
        goto fail;
    DNNL_TRY(dnnl_memory_create(&c->f_bias, &b_md, conv_engine, DNNL_MEMORY_NONE), "bias memory");

    /* backward-data */
    DNNL_TRY(dnnl_convolution_backward_data_desc_init(&cd, dnnl_convolution_direct, &src_any,
                                                      &w_any, &dst_any, strides, pad_l, pad_r),
             "convolution_backward_data_desc_init");
    DNNL_TRY(dnnl_primitive_desc_create(&dpd, &cd, NULL, conv_engine, fpd), "backward-data pd");
    DNNL_TRY(dnnl_primitive_create(&c->bwd_data, dpd), "backward-data create");
    if (edge_init(&c->d_ddst, &dst_plain, pd_md(dpd, dnnl_query_diff_dst_md), 1) < 0 ||
        edge_init(&c->d_w, &w_plain, pd_md(dpd, dnnl_query_weights_md), 1) < 0 ||
        edge_init(&c->d_dsrc, &src_plain, pd_md(dpd, dnnl_query_diff_src_md), -2) < 0)
        goto fail;

    /* backward-weights (with bias) */
    DNNL_TRY(dnnl_convolution_backward_weights_desc_init(&cd, dnnl_convolution_direct, &src_any,
                                                         &w_any, &b_md, &dst_any, strides, pad_l,
                                                         pad_r),
             "convolution_backward_weights_desc_init");
    DNNL_TRY(dnnl_primitive_desc_create(&wpd, &cd, NULL, conv_engine, fpd), "backward-weights pd");
    DNNL_TRY(dnnl_primitive_create(&c->bwd_weights, wpd), "backward-weights create");
    c->share_ddst = dnnl_memory_desc_equal(pd_md(wpd, dnnl_query_diff_dst_md),
                                           pd_md(dpd, dnnl_query_diff_dst_md));
    if (edge_init(&c->w_src, &src_plain, pd_md(wpd, dnnl_query_src_md), 1) < 0 ||
        (!c->share_ddst &&
         edge_init(&c->w_ddst, &dst_plain, pd_md(wpd, dnnl_query_diff_dst_md), 1) < 0) ||
        edge_init(&c->w_dw, &w_plain, pd_md(wpd, dnnl_query_diff_weights_md), -2) < 0)
        goto fail;
    DNNL_TRY(dnnl_memory_create(&c->w_db, &b_md, conv_engine, DNNL_MEMORY_ALLOCATE),
             "diff bias memory");

    dnnl_primitive_desc_destroy(fpd);
    dnnl_primitive_desc_destroy(dpd);
    dnnl_primitive_desc_destroy(wpd);
    return 0;
fail:
    if (fpd)
        dnnl_primitive_desc_destroy(fpd);
    if (dpd)
        dnnl_primitive_desc_destroy(dpd);
    if (wpd)
        dnnl_primitive_desc_destroy(wpd);
    return CNC_EINTERNAL;
}

#endif /* NN_DOUBLE */

nn_conv3d_t *nn_conv3d_new(int B, int Cin, int D, int H, int W, int Cout, int K, int stride,
                           int pad)
{
    if (B < 1 || Cin < 1 || D < 1 || H < 1 || W < 1 || Cout < 1 || K < 1 || stride < 1 ||
        pad < 0 || pad >= K || D + 2 * pad < K || H + 2 * pad < K || W + 2 * pad < K) {
        cnc_error_set(CNC_EINVAL,
                      "conv3d: bad layer shape B=%d Cin=%d D=%d H=%d W=%d Cout=%d K=%d stride=%d "
                      "pad=%d",
                      B, Cin, D, H, W, Cout, K, stride, pad);
        return NULL;
    }
    nn_conv3d_t *c = cnc_calloc(1, sizeof *c);
    if (!c) {
        cnc_error_set(CNC_ENOMEM, "conv3d: out of memory for a layer object");
        return NULL;
    }
    c->B = B, c->Cin = Cin, c->D = D, c->H = H, c->W = W, c->Cout = Cout, c->K = K;
    c->stride = stride, c->pad = pad;
#ifndef NN_DOUBLE
    pthread_once(&conv_once, conv_init_engine);
    if (conv_init_status != dnnl_success) {
        cnc_error_set(CNC_EINTERNAL, "conv3d: oneDNN CPU engine could not be created (status %d)",
                      (int)conv_init_status);
        free(c);
        return NULL;
    }
    if (conv_build(c) < 0) {
        nn_conv3d_free(c);
        return NULL;
    }
#endif
    return c;
}

void nn_conv3d_free(nn_conv3d_t *c)
{
    if (!c)
        return;
#ifndef NN_DOUBLE
    conv_edge_t *edges[] = {&c->f_src, &c->f_w,  &c->f_dst, &c->d_ddst, &c->d_w,
                            &c->d_dsrc, &c->w_src, &c->w_ddst, &c->w_dw};
    for (size_t i = 0; i < sizeof edges / sizeof edges[0]; i++)
        edge_free(edges[i]);
    if (c->f_bias)
        dnnl_memory_destroy(c->f_bias);
    if (c->w_db)
        dnnl_memory_destroy(c->w_db);
    if (c->fwd)
        dnnl_primitive_destroy(c->fwd);
    if (c->bwd_data)
        dnnl_primitive_destroy(c->bwd_data);
    if (c->bwd_weights)
        dnnl_primitive_destroy(c->bwd_weights);
#endif
    free(c);
}

int nn_conv3d_forward(nn_conv3d_t *c, nn_real *out, const nn_real *inp, const nn_real *w,
                      const nn_real *b)
{
#ifdef NN_DOUBLE
    nn_conv3d_forward_naive(out, inp, w, b, c->B, c->Cin, c->D, c->H, c->W, c->Cout, c->K,
                            c->stride, c->pad);
    return 0;
#else
    CNC_CHECK(b, CNC_EINVAL, "conv3d: the oneDNN path needs a bias array");
    CNC_TRY(edge_in(&c->f_src, inp));
    if (!c->f_w.reorder || !c->wcache || c->f_w_cached != w) {
        CNC_TRY(edge_in(&c->f_w, w));
        c->f_w_cached = c->wcache ? w : NULL;
    }
    DNNL_TRY(dnnl_memory_set_data_handle(c->f_bias, (void *)b), "set_data_handle");
    DNNL_TRY(dnnl_memory_set_data_handle(c->f_dst.user, out), "set_data_handle");
    {
        dnnl_exec_arg_t args[4] = {{DNNL_ARG_SRC, c->f_src.prim},
                                   {DNNL_ARG_WEIGHTS, c->f_w.prim},
                                   {DNNL_ARG_BIAS, c->f_bias},
                                   {DNNL_ARG_DST, c->f_dst.prim}};
        DNNL_TRY(dnnl_primitive_execute(c->fwd, conv_stream, 4, args), "forward execute");
    }
    CNC_TRY(edge_out(&c->f_dst, out));
    DNNL_TRY(dnnl_stream_wait(conv_stream), "stream_wait");
    return 0;
fail:
    return CNC_EINTERNAL;
#endif
}

int nn_conv3d_backward(nn_conv3d_t *c, nn_real *dinp, nn_real *dw, nn_real *db,
                       const nn_real *dout, const nn_real *inp, const nn_real *w)
{
#ifdef NN_DOUBLE
    nn_conv3d_backward_naive(dinp, dw, db, dout, inp, w, c->B, c->Cin, c->D, c->H, c->W, c->Cout,
                             c->K, c->stride, c->pad);
    return 0;
#else
    CNC_TRY(edge_in(&c->d_ddst, dout));
    if (dinp) {
        if (!c->d_w.reorder || !c->wcache || c->d_w_cached != w) {
            CNC_TRY(edge_in(&c->d_w, w));
            c->d_w_cached = c->wcache ? w : NULL;
        }
        dnnl_exec_arg_t args[3] = {{DNNL_ARG_DIFF_DST, c->d_ddst.prim},
                                   {DNNL_ARG_WEIGHTS, c->d_w.prim},
                                   {DNNL_ARG_DIFF_SRC, c->d_dsrc.prim}};
        DNNL_TRY(dnnl_primitive_execute(c->bwd_data, conv_stream, 3, args),
                 "backward-data execute");
        CNC_TRY(edge_out(&c->d_dsrc, dinp)); /* dinp += diff_src */
    }
    if (dw || db) {
        const conv_edge_t *ddst = c->share_ddst ? &c->d_ddst : &c->w_ddst;
        if (!c->share_ddst)
            CNC_TRY(edge_in(&c->w_ddst, dout));
        CNC_TRY(edge_in(&c->w_src, inp));
        dnnl_exec_arg_t args[4] = {{DNNL_ARG_SRC, c->w_src.prim},
                                   {DNNL_ARG_DIFF_DST, ddst->prim},
                                   {DNNL_ARG_DIFF_WEIGHTS, c->w_dw.prim},
                                   {DNNL_ARG_DIFF_BIAS, c->w_db}};
        DNNL_TRY(dnnl_primitive_execute(c->bwd_weights, conv_stream, 4, args),
                 "backward-weights execute");
        if (dw)
            CNC_TRY(edge_out(&c->w_dw, dw)); /* dw += diff_weights */
        DNNL_TRY(dnnl_stream_wait(conv_stream), "stream_wait");
        if (db) {
            void *h = NULL;
            DNNL_TRY(dnnl_memory_get_data_handle(c->w_db, &h), "get_data_handle");
            const float *g = h;
            for (int co = 0; co < c->Cout; co++)
                db[co] += g[co];
        }
    }
    DNNL_TRY(dnnl_stream_wait(conv_stream), "stream_wait");
    return 0;
fail:
    return CNC_EINTERNAL;
#endif
}

void nn_conv3d_cache_weights(nn_conv3d_t *c, int on)
{
#ifndef NN_DOUBLE
    c->wcache = on != 0;
    c->f_w_cached = c->d_w_cached = NULL;
#else
    (void)c, (void)on;
#endif
}

void nn_conv3d_weights_changed(nn_conv3d_t *c)
{
#ifndef NN_DOUBLE
    c->f_w_cached = c->d_w_cached = NULL;
#else
    (void)c;
#endif
}
