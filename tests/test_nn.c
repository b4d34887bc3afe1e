/* test_nn.c — the dense layers of nn.h in the float build: the OpenBLAS kernels against their
 * naive twins, closed-form values of each layer, softmax / Gumbel statistics, Adam against a
 * hand-computed update, and the initialisers' ranges. Prints the timing of a 256→256 linear
 * layer at B = 100 (the decoders' batch of path samples). Gradients themselves are checked by
 * finite differences in test_fd_nn.c. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "nn/nn.h"
#include "testlib.h"

static cnc_rng_t rng;

static nn_real *vec(size_t n) { return calloc(n ? n : 1, sizeof(nn_real)); }

static void fill(nn_real *x, size_t n, double lo, double hi)
{
    for (size_t i = 0; i < n; i++) x[i] = (nn_real)cnc_rng_range(&rng, lo, hi);
}

/* max |a − b| / max(max |b|, 1): float GEMMs differ from the double-summed naive loops by a few
 * ulps times the length of the dot products. */
static double rel_diff(const nn_real *a, const nn_real *b, size_t n)
{
    double md = 0, mb = 1;
    for (size_t i = 0; i < n; i++) {
        md = fmax(md, fabs((double)a[i] - b[i]));
        mb = fmax(mb, fabs((double)b[i]));
        if (!isfinite(a[i])) return INFINITY;
    }
    return md / mb;
}

/* ---- linear: sgemm vs naive ------------------------------------------------------------------ */
static void test_linear_vs_naive(int B, int C, int OC)
{
    size_t ni = (size_t)B * C, nw = (size_t)OC * C, no = (size_t)B * OC;
    nn_real *inp = vec(ni), *w = vec(nw), *b = vec(OC), *o1 = vec(no), *o2 = vec(no);
    nn_real *dout = vec(no), *di1 = vec(ni), *di2 = vec(ni), *dw1 = vec(nw), *dw2 = vec(nw);
    nn_real *db1 = vec(OC), *db2 = vec(OC);
    fill(inp, ni, -1, 1), fill(w, nw, -1, 1), fill(b, OC, -1, 1), fill(dout, no, -1, 1);
    /* non-zero starting gradients: backward must add to them */
    fill(di1, ni, -1, 1), fill(dw1, nw, -1, 1), fill(db1, OC, -1, 1);
    memcpy(di2, di1, ni * sizeof *di1), memcpy(dw2, dw1, nw * sizeof *dw1);
    memcpy(db2, db1, OC * sizeof *db1);
    double tol = 1e-5 * sqrt((double)(C > B ? C : B) + OC);

    nn_linear_forward(o1, inp, w, b, B, C, OC);
    nn_linear_forward_naive(o2, inp, w, b, B, C, OC);
    double e = rel_diff(o1, o2, no);
    CHECK(e < tol, "linear fwd B=%d C=%d OC=%d: rel diff %.3g", B, C, OC, e);
    /* without bias, on an output buffer full of NaN (beta = 0 must not read it) */
    for (size_t i = 0; i < no; i++) o1[i] = o2[i] = NAN;
    nn_linear_forward(o1, inp, w, NULL, B, C, OC);
    nn_linear_forward_naive(o2, inp, w, NULL, B, C, OC);
    e = rel_diff(o1, o2, no);
    CHECK(e < tol, "linear fwd no bias B=%d C=%d OC=%d: rel diff %.3g", B, C, OC, e);

    nn_linear_backward(di1, dw1, db1, dout, inp, w, B, C, OC);
    nn_linear_backward_naive(di2, dw2, db2, dout, inp, w, B, C, OC);
    double ei = rel_diff(di1, di2, ni), ew = rel_diff(dw1, dw2, nw), eb = rel_diff(db1, db2, OC);
    CHECK(ei < tol && ew < tol && eb < tol,
          "linear bwd B=%d C=%d OC=%d: rel diff dinp %.3g dw %.3g db %.3g", B, C, OC, ei, ew, eb);
    /* NULL gradients are skipped, the others unchanged in meaning */
    memcpy(dw2, dw1, nw * sizeof *dw1);
    nn_linear_backward(NULL, dw1, NULL, dout, inp, w, B, C, OC);
    nn_linear_backward_naive(NULL, dw2, NULL, dout, inp, w, B, C, OC);
    ew = rel_diff(dw1, dw2, nw);
    CHECK(ew < tol, "linear bwd dw only B=%d C=%d OC=%d: rel diff %.3g", B, C, OC, ew);
    printf("  linear B=%3d C=%3d OC=%3d: fwd %.2e  bwd dinp %.2e dw %.2e db %.2e\n", B, C, OC, e,
           ei, ew, eb);
    free(inp), free(w), free(b), free(o1), free(o2), free(dout), free(di1), free(di2), free(dw1);
    free(dw2), free(db1), free(db2);
}

/* A 2×3 → 2 case by hand: out = inp·wᵀ + b, dinp = dout·w, dw = doutᵀ·inp, db = Σ dout. */
static void test_linear_closed_form(void)
{
    const nn_real inp[6] = {1, 2, 3, -1, 0, 2}, w[6] = {1, 0, -1, 2, 1, 0}, b[2] = {0.5f, -1};
    nn_real out[4], dinp[6] = {0}, dw[6] = {0}, db[2] = {0};
    const nn_real dout[4] = {1, 2, -1, 0};
    nn_linear_forward(out, inp, w, b, 2, 3, 2);
    const double eo[4] = {1 - 3 + 0.5, 2 + 2 - 1, -1 - 2 + 0.5, -2 + 0 - 1};
    for (int i = 0; i < 4; i++) CHECK_NEAR(out[i], eo[i], 1e-6, "linear closed-form out");
    nn_linear_backward(dinp, dw, db, dout, inp, w, 2, 3, 2);
    const double edi[6] = {1 + 4, 2, -1, -1, 0, 1}, edw[6] = {1 + 1, 2, 3 - 2, 2, 4, 6};
    for (int i = 0; i < 6; i++) CHECK_NEAR(dinp[i], edi[i], 1e-6, "linear closed-form dinp");
    for (int i = 0; i < 6; i++) CHECK_NEAR(dw[i], edw[i], 1e-6, "linear closed-form dw");
    CHECK_NEAR(db[0], 0, 1e-6, "linear closed-form db0");
    CHECK_NEAR(db[1], 2, 1e-6, "linear closed-form db1");
}

/* ---- activations -------------------------------------------------------------------------------- */
static void test_activations(void)
{
    const nn_real x[4] = {-2, -0.5f, 0.25f, 3};
    nn_real o[4], d[4] = {1, 1, 1, 1};
    const nn_real g[4] = {1, 2, 3, 4};
    nn_relu_forward(o, x, 4);
    CHECK(o[0] == 0 && o[1] == 0 && o[2] == 0.25f && o[3] == 3, "relu forward");
    nn_relu_backward(d, g, x, 4); /* accumulates onto 1 */
    CHECK(d[0] == 1 && d[1] == 1 && d[2] == 4 && d[3] == 5, "relu backward accumulates");
    nn_leaky_forward(o, x, 4, 0.01f);
    CHECK_NEAR(o[0], -0.02, 1e-7, "leaky forward");
    CHECK_NEAR(o[3], 3, 0, "leaky forward positive");
    memset(d, 0, sizeof d);
    nn_leaky_backward(d, g, x, 4, 0.01f);
    CHECK_NEAR(d[1], 0.02, 1e-7, "leaky backward negative");
    CHECK_NEAR(d[2], 3, 0, "leaky backward positive");
    nn_scaled_tanh_forward(o, x, 4, (nn_real)M_PI);
    CHECK_NEAR(o[2], M_PI * tanh(0.25), 1e-6, "pi*tanh forward");
    memset(d, 0, sizeof d);
    nn_scaled_tanh_backward(d, g, o, 4, (nn_real)M_PI);
    double t = tanh(-0.5);
    CHECK_NEAR(d[1], 2 * M_PI * (1 - t * t), 1e-5, "pi*tanh backward");
}

/* The reference initialises fc1 to zero, so a fresh block is the identity; and with fc1 = 0 but
 * b1 = β the output is x + β. */
static void test_resblock_identity(void)
{
    enum { B = 4, C = 7 };
    nn_real x[B * C], w0[C * C], b0[C], w1[C * C] = {0}, b1[C] = {0}, out[B * C], cache[3 * B * C];
    fill(x, B * C, -1, 1), fill(w0, C * C, -1, 1), fill(b0, C, -1, 1);
    nn_resblock_forward(out, cache, x, w0, b0, w1, b1, B, C);
    double md = 0;
    for (int i = 0; i < B * C; i++) md = fmax(md, fabs(out[i] - x[i]));
    CHECK(md == 0, "resblock with fc1 = 0 is not the identity (%.3g)", md);
    for (int j = 0; j < C; j++) b1[j] = (nn_real)(0.1 * j);
    nn_resblock_forward(out, cache, x, w0, b0, w1, b1, B, C);
    md = 0;
    for (int i = 0; i < B * C; i++) md = fmax(md, fabs(out[i] - x[i] - 0.1 * (i % C)));
    CHECK(md < 1e-6, "resblock with fc1 = 0, b1 = beta: out - x - beta = %.3g", md);
}

/* ---- LSTM ----------------------------------------------------------------------------------------- */
static double sg(double a) { return 1 / (1 + exp(-a)); }

/* One unit, one input, written out gate by gate (PyTorch order i, f, g, o). */
static void test_lstm_closed_form(void)
{
    const nn_real wih[4] = {0.5f, -1, 2, 0.3f}, whh[4] = {0.1f, 0.2f, -0.3f, 0.4f};
    const nn_real bih[4] = {0.1f, 0.2f, 0.3f, 0.4f}, bhh[4] = {-0.2f, 0.1f, 0, 0.05f};
    const nn_real x = 0.7f, hp = -0.4f, cp = 0.9f;
    nn_real h, c, cache[5];
    nn_lstm_forward(&h, &c, cache, &x, &hp, &cp, wih, whh, bih, bhh, 1, 1, 1);
    double i = sg(0.5 * 0.7 + 0.1 * -0.4 + 0.1 - 0.2), f = sg(-0.7 + 0.2 * -0.4 + 0.2 + 0.1);
    double g = tanh(2 * 0.7 - 0.3 * -0.4 + 0.3), o = sg(0.3 * 0.7 + 0.4 * -0.4 + 0.4 + 0.05);
    double ce = f * 0.9 + i * g, he = o * tanh(ce);
    CHECK_NEAR(c, ce, 1e-6, "lstm closed-form c");
    CHECK_NEAR(h, he, 1e-6, "lstm closed-form h");
    CHECK_NEAR(cache[0], i, 1e-6, "lstm cache i");
    CHECK_NEAR(cache[1], f, 1e-6, "lstm cache f");
    CHECK_NEAR(cache[2], g, 1e-6, "lstm cache g");
    CHECK_NEAR(cache[3], o, 1e-6, "lstm cache o");
    CHECK_NEAR(cache[4], tanh(ce), 1e-6, "lstm cache tanh(c)");
}

/* A batch of rows (sgemm path) must equal the rows run one at a time (sgemv path), forward and
 * backward, at the reference's sizes (input 259, hidden 256). */
static void test_lstm_batch_vs_single(void)
{
    enum { B = 3, I = 259, H = 256, G = 4 * H };
    nn_real *x = vec(B * I), *hp = vec(B * H), *cp = vec(B * H), *wih = vec(G * I);
    nn_real *whh = vec(G * H), *bih = vec(G), *bhh = vec(G), *h = vec(B * H), *c = vec(B * H);
    nn_real *cache = vec(5 * B * H), *h1 = vec(H), *c1 = vec(H), *cache1 = vec(5 * H);
    fill(x, B * I, -1, 1), fill(hp, B * H, -1, 1), fill(cp, B * H, -1, 1);
    nn_init_uniform_fan(wih, G * I, H, &rng), nn_init_uniform_fan(whh, G * H, H, &rng);
    nn_init_uniform_fan(bih, G, H, &rng), nn_init_uniform_fan(bhh, G, H, &rng);
    nn_lstm_forward(h, c, cache, x, hp, cp, wih, whh, bih, bhh, B, I, H);
    nn_real *dh = vec(B * H), *dc = vec(B * H), *scr = vec(B * G);
    fill(dh, B * H, -1, 1), fill(dc, B * H, -1, 1);
    nn_real *dx = vec(B * I), *dhp = vec(B * H), *dcp = vec(B * H), *dwih = vec(G * I);
    nn_real *dwhh = vec(G * H), *dbih = vec(G), *dbhh = vec(G);
    nn_lstm_backward(dx, dhp, dcp, dwih, dwhh, dbih, dbhh, scr, dh, dc, cache, x, hp, cp, wih, whh,
                     B, I, H);
    nn_real *dx1 = vec(B * I), *dhp1 = vec(B * H), *dcp1 = vec(B * H), *dwih1 = vec(G * I);
    nn_real *dwhh1 = vec(G * H), *dbih1 = vec(G), *dbhh1 = vec(G);
    double ef = 0;
    for (int r = 0; r < B; r++) {
        nn_lstm_forward(h1, c1, cache1, x + r * I, hp + r * H, cp + r * H, wih, whh, bih, bhh, 1, I,
                        H);
        ef = fmax(ef, fmax(rel_diff(h1, h + r * H, H), rel_diff(c1, c + r * H, H)));
        nn_lstm_backward(dx1 + r * I, dhp1 + r * H, dcp1 + r * H, dwih1, dwhh1, dbih1, dbhh1, scr,
                         dh + r * H, dc + r * H, cache1, x + r * I, hp + r * H, cp + r * H, wih,
                         whh, 1, I, H);
    }
    double eb = fmax(fmax(rel_diff(dx1, dx, B * I), rel_diff(dhp1, dhp, B * H)),
                     fmax(rel_diff(dcp1, dcp, B * H), rel_diff(dwih1, dwih, G * I)));
    eb = fmax(eb, fmax(rel_diff(dwhh1, dwhh, G * H), rel_diff(dbih1, dbih, G)));
    CHECK(ef < 1e-5, "lstm batch vs single forward: %.3g", ef);
    CHECK(eb < 1e-5, "lstm batch vs single backward: %.3g", eb);
    printf("  lstm 259->256 batch vs single rows: fwd %.2e bwd %.2e\n", ef, eb);
    free(x), free(hp), free(cp), free(wih), free(whh), free(bih), free(bhh), free(h), free(c);
    free(cache), free(h1), free(c1), free(cache1), free(dh), free(dc), free(scr), free(dx);
    free(dhp), free(dcp), free(dwih), free(dwhh), free(dbih), free(dbhh), free(dx1), free(dhp1);
    free(dcp1), free(dwih1), free(dwhh1), free(dbih1), free(dbhh1);
}

/* ---- softmax, Gumbel, argmax ------------------------------------------------------------------------ */
static void test_softmax(void)
{
    /* softmax(log 1, log 2, log 3) = (1, 2, 3)/6 */
    const nn_real l[3] = {0, (nn_real)log(2.0), (nn_real)log(3.0)};
    nn_real p[3];
    nn_softmax_forward(p, l, 3);
    for (int i = 0; i < 3; i++) CHECK_NEAR(p[i], (i + 1) / 6.0, 1e-6, "softmax closed form");
    /* huge logits: shifted, no overflow */
    const nn_real big[2] = {1000, 1000 + (nn_real)log(3.0)};
    nn_softmax_forward(p, big, 2);
    CHECK_NEAR(p[0], 0.25, 1e-5, "softmax of large logits");
    CHECK_NEAR(p[1], 0.75, 1e-5, "softmax of large logits");
    nn_real lg[9], pr[9];
    for (int t = 0; t < 20; t++) {
        fill(lg, 9, -30, 30);
        nn_softmax_forward(pr, lg, 9);
        double s = 0;
        for (int i = 0; i < 9; i++) s += pr[i];
        CHECK_NEAR(s, 1, 1e-6, "softmax sums to 1");
    }
    const nn_real ties[4] = {1, 3, 3, 2};
    CHECK(nn_argmax(ties, 4) == 1, "argmax: the first of tied maxima");
}

/* Gumbel-max: argmax(logits + g) is distributed as softmax(logits), whatever tau. Each count is
 * checked within 5 binomial standard deviations. */
static void test_gumbel(void)
{
    enum { N = 4, DRAWS = 40000 };
    const nn_real logits[N] = {0.5f, -1, 1.2f, 0};
    nn_real p[N], hard[N], soft[N];
    nn_softmax_forward(p, logits, N);
    cnc_rng_t g;
    cnc_rng_seed(&g, 77);
    long count[N] = {0};
    int onehot_ok = 1, soft_ok = 1;
    for (int d = 0; d < DRAWS; d++) {
        nn_gumbel_forward(hard, soft, logits, N, d % 2 ? 1.0f : 0.5f, &g);
        int ones = 0, k = -1;
        double s = 0;
        for (int i = 0; i < N; i++) {
            if (hard[i] == 1) ones++, k = i;
            else if (hard[i] != 0) onehot_ok = 0;
            s += soft[i];
        }
        if (ones != 1 || k != nn_argmax(soft, N)) onehot_ok = 0;
        if (fabs(s - 1) > 1e-5) soft_ok = 0;
        if (k >= 0) count[k]++;
    }
    CHECK(onehot_ok, "gumbel: hard is not one-hot at the soft sample's argmax");
    CHECK(soft_ok, "gumbel: soft sample does not sum to 1");
    for (int i = 0; i < N; i++) {
        double f = (double)count[i] / DRAWS, sd = sqrt(p[i] * (1 - p[i]) / DRAWS);
        printf("  gumbel tool %d: frequency %.4f  softmax %.4f  (sd %.4f)\n", i, f, p[i], sd);
        CHECK(fabs(f - p[i]) < 5 * sd, "gumbel frequency %d: %.4f vs %.4f", i, f, p[i]);
    }
    /* the same seed gives the same draws */
    cnc_rng_t a, b;
    cnc_rng_seed(&a, 5), cnc_rng_seed(&b, 5);
    nn_real s1[N], s2[N];
    nn_gumbel_forward(hard, s1, logits, N, 1, &a);
    nn_gumbel_forward(hard, s2, logits, N, 1, &b);
    CHECK(memcmp(s1, s2, sizeof s1) == 0, "gumbel not deterministic for a seed");
}

/* ---- Adam --------------------------------------------------------------------------------------- */
static void test_adam(void)
{
    /* two steps by hand (PyTorch formula): p = 1, lr 0.1, betas (0.9, 0.999), eps 1e-8 */
    nn_adam_t a;
    nn_adam_init(&a, 0.1, 0.9, 0.999, 1e-8);
    nn_real p = 1, m = 0, v = 0, g = 0.5f;
    nn_adam_update(&a, &p, &g, &m, &v, 1);
    /* m = 0.05, v = 0.00025; m̂ = 0.5, sqrt(v̂) = 0.5 → p = 1 − 0.1·0.5/(0.5 + 1e-8) */
    CHECK_NEAR(m, 0.05, 1e-8, "adam m after step 1");
    CHECK_NEAR(v, 0.00025, 1e-10, "adam v after step 1");
    CHECK_NEAR(p, 1 - 0.1 * 0.5 / (0.5 + 1e-8), 1e-7, "adam p after step 1");
    g = -0.25f;
    nn_adam_update(&a, &p, &g, &m, &v, 1);
    double m2 = 0.9 * 0.05 - 0.1 * 0.25, v2 = 0.999 * 0.00025 + 0.001 * 0.0625;
    double p2 = 1 - 0.1 * 0.5 / (0.5 + 1e-8) -
                (0.1 / (1 - 0.81)) * m2 / (sqrt(v2) / sqrt(1 - 0.999 * 0.999) + 1e-8);
    CHECK(a.step == 2, "adam step count %ld", a.step);
    CHECK_NEAR(m, m2, 1e-8, "adam m after step 2");
    CHECK_NEAR(v, v2, 1e-10, "adam v after step 2");
    CHECK_NEAR(p, p2, 1e-6, "adam p after step 2");
    /* eps is added to sqrt(v̂), not inside it: a huge eps shrinks the step to lr·m̂/eps */
    nn_adam_init(&a, 1.0, 0.9, 0.999, 100.0);
    p = 0, m = 0, v = 0, g = 1;
    nn_adam_update(&a, &p, &g, &m, &v, 1);
    CHECK_NEAR(p, -1.0 / (1 + 100), 1e-6, "adam eps outside the root");

    /* convergence on f(p) = Σ a_i (p_i − c_i)² from 0, with the reference betas (0.5, 0.999) */
    enum { n = 10 };
    nn_real P[n] = {0}, M[n] = {0}, V[n] = {0}, G[n], A[n], Cc[n];
    fill(A, n, 0.1, 10), fill(Cc, n, -3, 3);
    nn_adam_init(&a, 0.05, 0.5, 0.999, 1e-8);
    for (int it = 0; it < 3000; it++) {
        for (int i = 0; i < n; i++) G[i] = 2 * A[i] * (P[i] - Cc[i]);
        if (it == 2000) a.lr = 0.005; /* a decayed rate settles the last oscillations */
        nn_adam_update(&a, P, G, M, V, n);
    }
    double md = 0;
    for (int i = 0; i < n; i++) md = fmax(md, fabs(P[i] - Cc[i]));
    CHECK(md < 1e-2, "adam on a quadratic: max |p - c| = %.3g after 3000 steps", md);
    printf("  adam quadratic: max |p - c| = %.2e after 3000 steps\n", md);
}

/* ---- initialisers ---------------------------------------------------------------------------------- */
static void test_init(void)
{
    enum { n = 200000 };
    nn_real *w = vec(n);
    cnc_rng_t r;
    cnc_rng_seed(&r, 3);
    nn_init_xavier(w, n, 64, 192, &r);
    double a = sqrt(6.0 / 256), s = 0, s2 = 0, mx = 0;
    for (int i = 0; i < n; i++) s += w[i], s2 += (double)w[i] * w[i], mx = fmax(mx, fabs(w[i]));
    CHECK(mx <= a, "xavier: |w| %.4g exceeds %.4g", mx, a);
    CHECK(mx > 0.99 * a, "xavier: range not filled (%.4g of %.4g)", mx, a);
    CHECK_NEAR(s2 / n, a * a / 3, 0.02 * a * a / 3, "xavier variance a^2/3");
    CHECK_NEAR(s / n, 0, 5 * a / sqrt(3.0 * n), "xavier mean");
    nn_init_uniform_fan(w, n, 256, &r);
    mx = 0, s2 = 0;
    for (int i = 0; i < n; i++) s2 += (double)w[i] * w[i], mx = fmax(mx, fabs(w[i]));
    CHECK(mx <= 1 / 16.0 && mx > 0.99 / 16, "fan-in uniform: max |w| %.4g vs 1/16", mx);
    CHECK_NEAR(s2 / n, 1 / (3.0 * 256), 0.02 / (3.0 * 256), "fan-in uniform variance");
    free(w);
}

int main(void)
{
    cnc_rng_seed(&rng, 42);
    printf("OpenBLAS kernels vs naive twins (relative difference):\n");
    const int sizes[][3] = {{1, 7, 5},     {1, 259, 256},   {3, 1, 1},    {100, 257, 13},
                            {100, 256, 256}, {100, 33, 129}, {17, 256, 4}, {100, 256, 1}};
    for (size_t s = 0; s < sizeof sizes / sizeof sizes[0]; s++)
        test_linear_vs_naive(sizes[s][0], sizes[s][1], sizes[s][2]);
    test_linear_closed_form();
    test_activations();
    test_resblock_identity();
    test_lstm_closed_form();
    test_lstm_batch_vs_single();
    test_softmax();
    test_gumbel();
    test_adam();
    test_init();
    return test_report("test_nn");
}
