/* nn.h — the network's layers as forward/backward pairs over flat arrays (llm.c style).
 *
 * Conventions (every function):
 *  - Arguments go outputs, caches, inputs, parameters, sizes. Shapes are in the comments,
 *    row-major, batch first.
 *  - Backward functions ACCUMULATE (+=) into parameter gradients and input gradients, so a layer
 *    used several times (the heads at every operation, the encoder at every step) sums its
 *    gradients; the caller zeroes the gradient slab once per iteration. A NULL input-gradient
 *    pointer means "not needed".
 *  - Scalar type nn_real is float, or double when built with -DNN_DOUBLE (the finite-difference
 *    tests compile the layers again in double precision). Optimised kernels (OpenBLAS, oneDNN)
 *    are used only in float builds; every one keeps a *_naive twin that the tests compare
 *    against and that the double build uses.
 *  - No allocation inside forward/backward unless stated (oneDNN primitives are created once).
 */
#ifndef NN_H
#define NN_H

#include <stddef.h>
#include <stdint.h>
#include "util/cnc_util.h"

#ifdef NN_DOUBLE
typedef double nn_real;
#else
typedef float nn_real;
#endif

/* ---- fully connected ------------------------------------------------------------------------ */
/* out (B, OC) = inp (B, C) · w (OC, C)ᵀ + b (OC); b may be NULL. */
void nn_linear_forward(nn_real *out, const nn_real *inp, const nn_real *w, const nn_real *b, int B,
                       int C, int OC);
void nn_linear_forward_naive(nn_real *out, const nn_real *inp, const nn_real *w, const nn_real *b,
                             int B, int C, int OC);
/* dinp (B, C) += dout · w;  dw (OC, C) += doutᵀ · inp;  db (OC) += Σ_b dout. */
void nn_linear_backward(nn_real *dinp, nn_real *dw, nn_real *db, const nn_real *dout,
                        const nn_real *inp, const nn_real *w, int B, int C, int OC);
void nn_linear_backward_naive(nn_real *dinp, nn_real *dw, nn_real *db, const nn_real *dout,
                              const nn_real *inp, const nn_real *w, int B, int C, int OC);

/* Threads OpenBLAS may use (its own pthreads pool, separate from OpenMP); a no-op in double
 * builds. The dense layers' GEMMs are small (256×256 at B = 100 is 6.5 MFLOP), and a threaded
 * OpenBLAS call spins its workers after returning, which steals the cores from the OpenMP
 * carving kernel that follows. On our loaded 2-core machine one thread was as fast as two or
 * faster for these sizes (tests/test_nn.c prints both); the trainer should call this once. */
void nn_blas_set_threads(int n);

/* ---- activations (n elements) ------------------------------------------------------------------ */
void nn_relu_forward(nn_real *out, const nn_real *inp, size_t n);
void nn_relu_backward(nn_real *dinp, const nn_real *dout, const nn_real *inp, size_t n);
void nn_leaky_forward(nn_real *out, const nn_real *inp, size_t n, nn_real slope);
void nn_leaky_backward(nn_real *dinp, const nn_real *dout, const nn_real *inp, size_t n,
                       nn_real slope);
/* out = scale · tanh(inp) (the angle heads: π·tanh) */
void nn_scaled_tanh_forward(nn_real *out, const nn_real *inp, size_t n, nn_real scale);
void nn_scaled_tanh_backward(nn_real *dinp, const nn_real *dout, const nn_real *out, size_t n,
                             nn_real scale);

/* ---- ResNet FC block (CNC-Net decoders; reference ResnetBlockFC) ----------------------------
 * out = x + fc1(relu(fc0(relu(x)))), x (B, C), fc0/fc1 (C, C) with biases.
 * cache is (3, B, C): relu(x), fc0 output, relu(fc0 output). */
void nn_resblock_forward(nn_real *out, nn_real *cache, const nn_real *x, const nn_real *w0,
                         const nn_real *b0, const nn_real *w1, const nn_real *b1, int B, int C);
/* scratch is (2, B, C) of caller-owned memory (no allocation inside). */
void nn_resblock_backward(nn_real *dx, nn_real *dw0, nn_real *db0, nn_real *dw1, nn_real *db1,
                          nn_real *scratch, const nn_real *dout, const nn_real *cache,
                          const nn_real *x, const nn_real *w0, const nn_real *w1, int B, int C);

/* ---- LSTM cell (one time step, one layer; PyTorch gate order i, f, g, o) -------------------------
 * gates (B, 4H) = x (B, I) · w_ih (4H, I)ᵀ + b_ih + h_prev (B, H) · w_hh (4H, H)ᵀ + b_hh
 * i, f, o = σ(.), g = tanh(.);  c = f ⊙ c_prev + i ⊙ g;  h = o ⊙ tanh(c).
 * cache (B, 5H): activated i, f, g, o and tanh(c). */
void nn_lstm_forward(nn_real *h, nn_real *c, nn_real *cache, const nn_real *x, const nn_real *h_prev,
                     const nn_real *c_prev, const nn_real *w_ih, const nn_real *w_hh,
                     const nn_real *b_ih, const nn_real *b_hh, int B, int I, int H);
/* dh, dc: gradients arriving at this step's outputs (dc includes the next step's carry).
 * Accumulates into dx, dh_prev, dc_prev (any may be NULL) and the parameter gradients.
 * scratch is (B, 4H) caller-owned. */
void nn_lstm_backward(nn_real *dx, nn_real *dh_prev, nn_real *dc_prev, nn_real *dw_ih,
                      nn_real *dw_hh, nn_real *db_ih, nn_real *db_hh, nn_real *scratch,
                      const nn_real *dh, const nn_real *dc, const nn_real *cache,
                      const nn_real *x, const nn_real *h_prev, const nn_real *c_prev,
                      const nn_real *w_ih, const nn_real *w_hh, int B, int I, int H);

/* ---- tool choice (CNC-Net §3.4: softmax over the tool set times the radii) ---------------------
 * probs (n) = softmax(logits).  Straight-through Gumbel (reference code option): hard (n) is the
 * one-hot of argmax(logits + g), g ~ Gumbel(0, 1) from rng; its backward is the softmax's
 * backward of (logits + g)/tau (soft in `probs`). */
void nn_softmax_forward(nn_real *probs, const nn_real *logits, int n);
void nn_softmax_backward(nn_real *dlogits, const nn_real *dprobs, const nn_real *probs, int n);
void nn_gumbel_forward(nn_real *hard, nn_real *probs, const nn_real *logits, int n, nn_real tau,
                       cnc_rng_t *rng);
void nn_gumbel_backward(nn_real *dlogits, const nn_real *dhard, const nn_real *probs, int n,
                        nn_real tau);
int nn_argmax(const nn_real *v, int n);

/* ---- 3D convolution (the CAPRI-Net encoder) ---------------------------------------------------
 * inp (B, Cin, D, H, W), w (Cout, Cin, K, K, K), b (Cout), out (B, Cout, Do, Ho, Wo) with
 * Do = (D + 2 pad − K) / stride + 1 (likewise Ho, Wo). */
void nn_conv3d_forward_naive(nn_real *out, const nn_real *inp, const nn_real *w, const nn_real *b,
                             int B, int Cin, int D, int H, int W, int Cout, int K, int stride,
                             int pad);
void nn_conv3d_backward_naive(nn_real *dinp, nn_real *dw, nn_real *db, const nn_real *dout,
                              const nn_real *inp, const nn_real *w, int B, int Cin, int D, int H,
                              int W, int Cout, int K, int stride, int pad);

/* A convolution layer with its optimised kernels (oneDNN in float builds, the naive twin in
 * double builds). Opaque; created once per layer shape (NULL with cnc_error_set on a bad shape
 * or a oneDNN failure); forward/backward return 0 or a negative CNC_E* code. The layers share
 * one oneDNN stream: do not call them from several threads at once (each call is parallel). */
typedef struct nn_conv3d nn_conv3d_t;
nn_conv3d_t *nn_conv3d_new(int B, int Cin, int D, int H, int W, int Cout, int K, int stride,
                           int pad);
void nn_conv3d_free(nn_conv3d_t *c);
int nn_conv3d_forward(nn_conv3d_t *c, nn_real *out, const nn_real *inp, const nn_real *w,
                      const nn_real *b);
/* dinp may be NULL (first layer). Accumulates into dinp, dw, db. */
int nn_conv3d_backward(nn_conv3d_t *c, nn_real *dinp, nn_real *dw, nn_real *db,
                       const nn_real *dout, const nn_real *inp, const nn_real *w);
/* Opt-in cache of the weights reordered into oneDNN's layout (off by default). While on, a
 * forward or backward call given the same weights pointer as the previous one reuses the
 * reordered copy, so the caller MUST call nn_conv3d_weights_changed after writing into the
 * weights (an optimiser step, a checkpoint load, a test's perturbation). Saves ~3 ms per
 * encoder step at 64³ when the weights are fixed over an iteration's 2–40 steps.
 * No-ops in double builds. */
void nn_conv3d_cache_weights(nn_conv3d_t *c, int on);
void nn_conv3d_weights_changed(nn_conv3d_t *c);

/* ---- Adam (one loop over the whole parameter slab) -------------------------------------------- */
typedef struct {
    double lr, beta1, beta2, eps;
    long step; /* number of updates done (bias correction) */
} nn_adam_t;
void nn_adam_init(nn_adam_t *a, double lr, double beta1, double beta2, double eps);
void nn_adam_update(nn_adam_t *a, nn_real *params, const nn_real *grads, nn_real *m, nn_real *v,
                    size_t n);

/* ---- initialisation (seeded) ----------------------------------------------------------------- */
/* Xavier-uniform for w (fan_in, fan_out given), as the reference encoder. */
void nn_init_xavier(nn_real *w, size_t n, int fan_in, int fan_out, cnc_rng_t *rng);
/* PyTorch's default Linear/LSTM init: U(−1/sqrt(fan_in), 1/sqrt(fan_in)). */
void nn_init_uniform_fan(nn_real *w, size_t n, int fan_in, cnc_rng_t *rng);

#endif
