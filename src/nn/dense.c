/* dense.c — the fully connected layers of CNC-Net (nn.h): linear, activations, the ResNet FC
 * block of the decoders, the LSTM cell, softmax / straight-through Gumbel and argmax.
 *
 * Every backward ACCUMULATES (+=), so a layer used at every operation sums its gradients; the
 * caller zeroes the gradient slab once per iteration.  Nothing here allocates: the decoders run at
 * every step with B = 100 path samples and must not touch the allocator in the hot loop.
 *
 * Float builds run the matrix products on OpenBLAS (cblas_sgemm, one GEMM per layer for the whole
 * batch of path samples); the double build (-DNN_DOUBLE, finite-difference tests) runs the naive
 * loops, which are also the reference the float tests compare sgemm against.
 */
#include "nn/nn.h"

#include <math.h>
#include <string.h>
#ifndef NN_DOUBLE
#include <cblas.h> /* note: pulls in <complex.h>, whose macro I forbids that name here */
#endif

/* ---- GEMM helpers ---------------------------------------------------------------------------
 * Three products cover every layer here, all row-major:
 *   NT: out (M, N; ld ldo) = beta·out + a (M, K) · b (N, K)ᵀ          (forward)
 *   NN: out (M, N)        += a (M, K) · b (K, N)                      (input gradient)
 *   TN: out (M, N)        += a (K, M)ᵀ · b (K, N)                     (weight gradient)
 * The leading dimension of the NT output lets the LSTM write its gate pre-activations straight
 * into its (B, 5H) cache. The naive NT sums each dot product in double. */
static void gemm_nt_naive(nn_real *out, int ldo, const nn_real *a, const nn_real *b, int M, int N,
                          int K, int beta_one)
{
#pragma omp parallel for collapse(2) schedule(static) if ((long)M * N * K > 65536)
    for (int i = 0; i < M; i++)
        for (int j = 0; j < N; j++) {
            const nn_real *ar = a + (size_t)i * K, *br = b + (size_t)j * K;
            double s = 0.0;
            for (int k = 0; k < K; k++) s += (double)ar[k] * (double)br[k];
            nn_real *o = out + (size_t)i * ldo + j;
            *o = (nn_real)(beta_one ? (double)*o + s : s);
        }
}

/* The two accumulating products run in i-k-j order (rows of b streamed contiguously, the inner
 * loop vectorises) and sum into the output directly: exact double in the double build, where
 * these loops are the real kernels; float in the float build, where they only serve as the
 * reference for sgemm (tests allow for the float rounding). Each thread owns whole output rows,
 * so the result does not depend on the thread count. */
static void gemm_nn_acc_naive(nn_real *out, const nn_real *a, const nn_real *b, int M, int N,
                              int K)
{
#pragma omp parallel for schedule(static) if ((long)M * N * K > 65536)
    for (int i = 0; i < M; i++) {
        nn_real *o = out + (size_t)i * N;
        for (int k = 0; k < K; k++) {
            nn_real aik = a[(size_t)i * K + k];
            const nn_real *br = b + (size_t)k * N;
            for (int j = 0; j < N; j++) o[j] += aik * br[j];
        }
    }
}

static void gemm_tn_acc_naive(nn_real *out, const nn_real *a, const nn_real *b, int M, int N,
                              int K)
{
#pragma omp parallel for schedule(static) if ((long)M * N * K > 65536)
    for (int i = 0; i < M; i++) {
        nn_real *o = out + (size_t)i * N;
        for (int k = 0; k < K; k++) {
            nn_real aki = a[(size_t)k * M + i];
            const nn_real *br = b + (size_t)k * N;
            for (int j = 0; j < N; j++) o[j] += aki * br[j];
        }
    }
}

#ifndef NN_DOUBLE
static void gemm_nt(nn_real *out, int ldo, const nn_real *a, const nn_real *b, int M, int N, int K,
                    int beta_one)
{
    if (M == 1) {
        /* one sample (the LSTM, the per-op heads): a matrix-vector product. beta = 0 is done
         * by zeroing, since some OpenBLAS versions scale y by 0 and keep a NaN already there. */
        if (!beta_one) memset(out, 0, (size_t)N * sizeof(nn_real));
        cblas_sgemv(CblasRowMajor, CblasNoTrans, N, K, 1.0f, b, K, a, 1, 1.0f, out, 1);
    } else
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, M, N, K, 1.0f, a, K, b, K,
                    beta_one ? 1.0f : 0.0f, out, ldo);
}
static void gemm_nn_acc(nn_real *out, const nn_real *a, const nn_real *b, int M, int N, int K)
{
    if (M == 1) /* dinp row = dout row · w, i.e. wᵀ · dout */
        cblas_sgemv(CblasRowMajor, CblasTrans, K, N, 1.0f, b, N, a, 1, 1.0f, out, 1);
    else
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, M, N, K, 1.0f, a, K, b, N, 1.0f,
                    out, N);
}
static void gemm_tn_acc(nn_real *out, const nn_real *a, const nn_real *b, int M, int N, int K)
{
    if (K == 1) /* one sample: the weight gradient is a rank-1 update */
        cblas_sger(CblasRowMajor, M, N, 1.0f, a, 1, b, 1, out, N);
    else
        cblas_sgemm(CblasRowMajor, CblasTrans, CblasNoTrans, M, N, K, 1.0f, a, M, b, N, 1.0f,
                    out, N);
}
#else
#define gemm_nt gemm_nt_naive
#define gemm_nn_acc gemm_nn_acc_naive
#define gemm_tn_acc gemm_tn_acc_naive
#endif

/* out rows (ld ldo) = b, the starting value of a forward GEMM with beta = 1. */
static void fill_bias(nn_real *out, int ldo, const nn_real *b, int B, int OC)
{
    for (int i = 0; i < B; i++) memcpy(out + (size_t)i * ldo, b, (size_t)OC * sizeof(nn_real));
}

/* db (OC) += Σ_b dout (B, OC); summed in the same order in every build (deterministic). */
static void bias_backward(nn_real *db, const nn_real *dout, int B, int OC)
{
    for (int i = 0; i < B; i++) {
        const nn_real *d = dout + (size_t)i * OC;
        for (int j = 0; j < OC; j++) db[j] += d[j];
    }
}

void nn_blas_set_threads(int n)
{
#ifndef NN_DOUBLE
    openblas_set_num_threads(n > 0 ? n : 1);
#endif
}

/* ---- fully connected ------------------------------------------------------------------------ */
void nn_linear_forward_naive(nn_real *out, const nn_real *inp, const nn_real *w, const nn_real *b,
                             int B, int C, int OC)
{
    if (b) fill_bias(out, OC, b, B, OC);
    gemm_nt_naive(out, OC, inp, w, B, OC, C, b != NULL);
}

void nn_linear_forward(nn_real *out, const nn_real *inp, const nn_real *w, const nn_real *b, int B,
                       int C, int OC)
{
    if (b) fill_bias(out, OC, b, B, OC);
    gemm_nt(out, OC, inp, w, B, OC, C, b != NULL);
}

void nn_linear_backward_naive(nn_real *dinp, nn_real *dw, nn_real *db, const nn_real *dout,
                              const nn_real *inp, const nn_real *w, int B, int C, int OC)
{
    if (dinp) gemm_nn_acc_naive(dinp, dout, w, B, C, OC);
    if (dw) gemm_tn_acc_naive(dw, dout, inp, OC, C, B);
    if (db) bias_backward(db, dout, B, OC);
}

void nn_linear_backward(nn_real *dinp, nn_real *dw, nn_real *db, const nn_real *dout,
                        const nn_real *inp, const nn_real *w, int B, int C, int OC)
{
    if (dinp) gemm_nn_acc(dinp, dout, w, B, C, OC);
    if (dw) gemm_tn_acc(dw, dout, inp, OC, C, B);
    if (db) bias_backward(db, dout, B, OC);
}

/* ---- activations ------------------------------------------------------------------------------
 * The derivative at exactly 0 is taken as 0 (ReLU) or slope (leaky), as PyTorch does. */
void nn_relu_forward(nn_real *out, const nn_real *inp, size_t n)
{
    for (size_t i = 0; i < n; i++) out[i] = inp[i] > 0 ? inp[i] : 0;
}

void nn_relu_backward(nn_real *dinp, const nn_real *dout, const nn_real *inp, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (inp[i] > 0) dinp[i] += dout[i];
}

void nn_leaky_forward(nn_real *out, const nn_real *inp, size_t n, nn_real slope)
{
    for (size_t i = 0; i < n; i++) out[i] = inp[i] > 0 ? inp[i] : slope * inp[i];
}

void nn_leaky_backward(nn_real *dinp, const nn_real *dout, const nn_real *inp, size_t n,
                       nn_real slope)
{
    for (size_t i = 0; i < n; i++) dinp[i] += inp[i] > 0 ? dout[i] : slope * dout[i];
}

void nn_scaled_tanh_forward(nn_real *out, const nn_real *inp, size_t n, nn_real scale)
{
    for (size_t i = 0; i < n; i++) out[i] = scale * tanh(inp[i]);
}

/* d(s·tanh x)/dx = s·(1 − tanh² x) = s − out²/s, from the cached output (scale ≠ 0). */
void nn_scaled_tanh_backward(nn_real *dinp, const nn_real *dout, const nn_real *out, size_t n,
                             nn_real scale)
{
    for (size_t i = 0; i < n; i++) {
        nn_real t = out[i] / scale;
        dinp[i] += dout[i] * scale * (1 - t * t);
    }
}

/* ---- ResNet FC block (reference ResnetBlockFC: x + fc1(relu(fc0(relu(x))))) ------------------- */
void nn_resblock_forward(nn_real *out, nn_real *cache, const nn_real *x, const nn_real *w0,
                         const nn_real *b0, const nn_real *w1, const nn_real *b1, int B, int C)
{
    size_t n = (size_t)B * C;
    nn_real *rx = cache, *h0 = cache + n, *rh0 = cache + 2 * n;
    nn_relu_forward(rx, x, n);
    nn_linear_forward(h0, rx, w0, b0, B, C, C);
    nn_relu_forward(rh0, h0, n);
    nn_linear_forward(out, rh0, w1, b1, B, C, C);
    for (size_t i = 0; i < n; i++) out[i] += x[i]; /* identity shortcut */
}

void nn_resblock_backward(nn_real *dx, nn_real *dw0, nn_real *db0, nn_real *dw1, nn_real *db1,
                          nn_real *scratch, const nn_real *dout, const nn_real *cache,
                          const nn_real *x, const nn_real *w0, const nn_real *w1, int B, int C)
{
    size_t n = (size_t)B * C;
    const nn_real *rx = cache, *h0 = cache + n, *rh0 = cache + 2 * n;
    nn_real *d_rh0 = scratch, *d_h0 = scratch + n;
    /* fc1 */
    memset(d_rh0, 0, n * sizeof(nn_real));
    nn_linear_backward(d_rh0, dw1, db1, dout, rh0, w1, B, C, C);
    /* inner ReLU */
    memset(d_h0, 0, n * sizeof(nn_real));
    nn_relu_backward(d_h0, d_rh0, h0, n);
    /* fc0: its input gradient reuses the first scratch half, now free */
    nn_real *d_rx = dx ? scratch : NULL;
    if (d_rx) memset(d_rx, 0, n * sizeof(nn_real));
    nn_linear_backward(d_rx, dw0, db0, d_h0, rx, w0, B, C, C);
    if (dx) {
        for (size_t i = 0; i < n; i++) dx[i] += dout[i]; /* shortcut */
        nn_relu_backward(dx, d_rx, x, n);
    }
}

/* ---- LSTM cell ----------------------------------------------------------------------------------
 * PyTorch nn.LSTM semantics (gate order i, f, g, o; two bias vectors), one time step. The
 * reference feeds one (1, 259) row per operation and carries (h, c) through every milling then
 * drilling step (reference-code §3). h_prev / c_prev NULL mean zeros, as PyTorch's hidden=None. */
static nn_real sigm(nn_real a) { return (nn_real)(1.0 / (1.0 + exp(-(double)a))); }

void nn_lstm_forward(nn_real *h, nn_real *c, nn_real *cache, const nn_real *x, const nn_real *h_prev,
                     const nn_real *c_prev, const nn_real *w_ih, const nn_real *w_hh,
                     const nn_real *b_ih, const nn_real *b_hh, int B, int NI, int H)
{
    int G = 4 * H, ld = 5 * H;
    /* pre-activations straight into the cache's first 4H columns of each row */
    int have = 0;
    if (b_ih) {
        fill_bias(cache, ld, b_ih, B, G);
        have = 1;
    }
    if (b_hh) {
        for (int r = 0; r < B; r++) {
            nn_real *row = cache + (size_t)r * ld;
            for (int j = 0; j < G; j++) row[j] = have ? row[j] + b_hh[j] : b_hh[j];
        }
        have = 1;
    }
    gemm_nt(cache, ld, x, w_ih, B, G, NI, have);
    if (h_prev) gemm_nt(cache, ld, h_prev, w_hh, B, G, H, 1);
    for (int r = 0; r < B; r++) {
        nn_real *row = cache + (size_t)r * ld;
        nn_real *gi = row, *gf = row + H, *gg = row + 2 * H, *go = row + 3 * H, *tc = row + 4 * H;
        const nn_real *cp = c_prev ? c_prev + (size_t)r * H : NULL;
        nn_real *hr = h + (size_t)r * H, *cr = c + (size_t)r * H;
        for (int j = 0; j < H; j++) {
            gi[j] = sigm(gi[j]);
            gf[j] = sigm(gf[j]);
            gg[j] = tanh(gg[j]);
            go[j] = sigm(go[j]);
            cr[j] = (cp ? gf[j] * cp[j] : 0) + gi[j] * gg[j];
            tc[j] = tanh(cr[j]);
            hr[j] = go[j] * tc[j];
        }
    }
}

void nn_lstm_backward(nn_real *dx, nn_real *dh_prev, nn_real *dc_prev, nn_real *dw_ih,
                      nn_real *dw_hh, nn_real *db_ih, nn_real *db_hh, nn_real *scratch,
                      const nn_real *dh, const nn_real *dc, const nn_real *cache,
                      const nn_real *x, const nn_real *h_prev, const nn_real *c_prev,
                      const nn_real *w_ih, const nn_real *w_hh, int B, int NI, int H)
{
    int G = 4 * H, ld = 5 * H;
    /* scratch (B, 4H) ← gradient of the gate pre-activations; dh or dc NULL mean zero. */
    for (int r = 0; r < B; r++) {
        const nn_real *row = cache + (size_t)r * ld;
        const nn_real *gi = row, *gf = row + H, *gg = row + 2 * H, *go = row + 3 * H,
                      *tc = row + 4 * H;
        const nn_real *dhr = dh ? dh + (size_t)r * H : NULL, *dcr = dc ? dc + (size_t)r * H : NULL;
        const nn_real *cp = c_prev ? c_prev + (size_t)r * H : NULL;
        nn_real *dcp = dc_prev ? dc_prev + (size_t)r * H : NULL;
        nn_real *s = scratch + (size_t)r * G;
        for (int j = 0; j < H; j++) {
            nn_real dhj = dhr ? dhr[j] : 0;
            /* c feeds h = o·tanh(c) and the carry: dc_total = dc + dh·o·(1 − tanh² c) */
            nn_real dct = (dcr ? dcr[j] : 0) + dhj * go[j] * (1 - tc[j] * tc[j]);
            nn_real cpj = cp ? cp[j] : 0;
            s[j] = dct * gg[j] * gi[j] * (1 - gi[j]);              /* i */
            s[H + j] = dct * cpj * gf[j] * (1 - gf[j]);            /* f */
            s[2 * H + j] = dct * gi[j] * (1 - gg[j] * gg[j]);      /* g */
            s[3 * H + j] = dhj * tc[j] * go[j] * (1 - go[j]);      /* o */
            if (dcp) dcp[j] += dct * gf[j];
        }
    }
    if (dx) gemm_nn_acc(dx, scratch, w_ih, B, NI, G);
    if (dw_ih) gemm_tn_acc(dw_ih, scratch, x, G, NI, B);
    if (db_ih) bias_backward(db_ih, scratch, B, G);
    if (db_hh) bias_backward(db_hh, scratch, B, G);
    if (dh_prev) gemm_nn_acc(dh_prev, scratch, w_hh, B, H, G);
    if (dw_hh && h_prev) gemm_tn_acc(dw_hh, scratch, h_prev, G, H, B); /* zero h_prev: no term */
}

/* ---- tool choice (CNC-Net §3.4; reference F.gumbel_softmax(tau, hard=True)) -------------------- */
void nn_softmax_forward(nn_real *probs, const nn_real *logits, int n)
{
    nn_real mx = logits[0];
    for (int i = 1; i < n; i++)
        if (logits[i] > mx) mx = logits[i];
    double s = 0.0;
    for (int i = 0; i < n; i++) {
        probs[i] = (nn_real)exp((double)(logits[i] - mx)); /* shifted: no overflow */
        s += probs[i];
    }
    for (int i = 0; i < n; i++) probs[i] = (nn_real)(probs[i] / s);
}

/* dlogits += p ⊙ (dp − ⟨dp, p⟩): the softmax Jacobian diag(p) − p pᵀ applied to dp. */
void nn_softmax_backward(nn_real *dlogits, const nn_real *dprobs, const nn_real *probs, int n)
{
    double dot = 0.0;
    for (int i = 0; i < n; i++) dot += (double)dprobs[i] * probs[i];
    for (int i = 0; i < n; i++) dlogits[i] += (nn_real)(probs[i] * (dprobs[i] - dot));
}

int nn_argmax(const nn_real *v, int n)
{
    int best = 0; /* first maximum wins, as torch.argmax */
    for (int i = 1; i < n; i++)
        if (v[i] > v[best]) best = i;
    return best;
}

/* Gumbel(0, 1) noise g = −log(−log u); u is drawn from the open interval (0, 1) (53 random
 * bits, offset by half a step) so that neither logarithm can see 0. */
static double gumbel_noise(cnc_rng_t *rng)
{
    double u = ((double)(cnc_rng_u64(rng) >> 11) + 0.5) * 0x1.0p-53;
    return -log(-log(u));
}

void nn_gumbel_forward(nn_real *hard, nn_real *probs, const nn_real *logits, int n, nn_real tau,
                       cnc_rng_t *rng)
{
    /* probs temporarily holds (logits + g)/tau, then its softmax in place */
    for (int i = 0; i < n; i++) probs[i] = (nn_real)((logits[i] + gumbel_noise(rng)) / tau);
    nn_softmax_forward(probs, probs, n);
    int k = nn_argmax(probs, n); /* = argmax(logits + g): softmax is monotone, tau > 0 */
    for (int i = 0; i < n; i++) hard[i] = i == k ? 1 : 0;
}

/* Straight-through: hard = one_hot − soft.detach() + soft, so the forward value is the one-hot
 * and the gradient is that of soft = softmax((logits + g)/tau): softmax backward, then 1/tau. */
void nn_gumbel_backward(nn_real *dlogits, const nn_real *dhard, const nn_real *probs, int n,
                        nn_real tau)
{
    double dot = 0.0;
    for (int i = 0; i < n; i++) dot += (double)dhard[i] * probs[i];
    for (int i = 0; i < n; i++) dlogits[i] += (nn_real)(probs[i] * (dhard[i] - dot) / tau);
}
