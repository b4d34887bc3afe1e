/* test_conv.c — 3D convolution: the naive kernels against closed-form cases, the oneDNN layer
 * object against the naive kernels on small odd shapes, and the CAPRI-Net encoder's shapes and
 * exact properties (parameter count from the architecture table, zero in → zero out, positive
 * homogeneity of a bias-free LeakyReLU network). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "nn/encoder.h"
#include "nn/nn.h"
#include "testlib.h"

static nn_real *rnd(size_t n, cnc_rng_t *r)
{
    nn_real *a = malloc(n * sizeof *a);
    for (size_t i = 0; i < n; i++)
        a[i] = (nn_real)cnc_rng_range(r, -1, 1);
    return a;
}

/* max |a − b| / max |b|: the relative error of a whole array. */
static double rel_err(const nn_real *a, const nn_real *b, size_t n)
{
    double d = 0, m = 1e-30;
    for (size_t i = 0; i < n; i++) {
        d = fmax(d, fabs((double)a[i] - (double)b[i]));
        m = fmax(m, fabs((double)b[i]));
    }
    return d / m;
}

static int osz(int n, int K, int s, int p) { return (n + 2 * p - K) / s + 1; }

/* All-ones input and weights: each output is bias + the number of kernel taps that land inside
 * the input, a count we can write down per axis. */
static void test_naive_closed_form(void)
{
    const int Cin = 3, Cout = 2, D = 5, K = 3, s = 2, p = 1;
    const int Do = osz(D, K, s, p); /* (5 + 2 − 3)/2 + 1 = 3 */
    CHECK(Do == 3, "Do %d", Do);
    nn_real inp[3 * 125], w[2 * 3 * 27], b[2] = {0.5, -1}, out[2 * 27];
    for (int i = 0; i < 3 * 125; i++)
        inp[i] = 1;
    for (int i = 0; i < 2 * 3 * 27; i++)
        w[i] = 1;
    nn_conv3d_forward_naive(out, inp, w, b, 1, Cin, D, D, D, Cout, K, s, p);
    /* taps inside per axis: output 0 starts at −1 → 2 taps; 1 starts at 1 → 3; 2 starts at 3
     * → taps 3, 4 (5 is outside) → 2. */
    const int taps[3] = {2, 3, 2};
    for (int co = 0; co < Cout; co++)
        for (int d = 0; d < 3; d++)
            for (int h = 0; h < 3; h++)
                for (int ww = 0; ww < 3; ww++) {
                    double want = b[co] + Cin * taps[d] * taps[h] * taps[ww];
                    CHECK_NEAR(out[((co * 3 + d) * 3 + h) * 3 + ww], want, 1e-5, "ones conv");
                }

    /* Backward with dout = 1: db = #outputs, dw[k] = #outputs whose tap k is inside, dinp[i] =
     * Cout · #(output, tap) pairs hitting i. Check db and two dinp entries in closed form. */
    nn_real dout[2 * 27], dinp[3 * 125], dw[2 * 3 * 27], db[2] = {10, 20};
    for (int i = 0; i < 2 * 27; i++)
        dout[i] = 1;
    memset(dinp, 0, sizeof dinp);
    memset(dw, 0, sizeof dw);
    nn_conv3d_backward_naive(dinp, dw, db, dout, inp, w, 1, Cin, D, D, D, Cout, K, s, p);
    CHECK_NEAR(db[0], 10 + 27, 1e-6, "db accumulates");
    CHECK_NEAR(db[1], 20 + 27, 1e-6, "db accumulates");
    /* input index 0 on an axis is hit only by output 0 (tap 1); index 1 by outputs 0 (tap 2) and
     * 1 (tap 0): 1 and 2 hits per axis. */
    CHECK_NEAR(dinp[0], Cout * 1 * 1 * 1, 1e-6, "dinp corner");
    CHECK_NEAR(dinp[(1 * 5 + 1) * 5 + 1], Cout * 2 * 2 * 2, 1e-6, "dinp (1,1,1)");
    /* tap 0 on an axis is inside for outputs 1, 2 (positions 1, 3): 2; the centre tap for all 3 */
    CHECK_NEAR(dw[0], 2 * 2 * 2, 1e-6, "dw corner tap");
    CHECK_NEAR(dw[(1 * 3 + 1) * 3 + 1], 3 * 3 * 3, 1e-6, "dw centre tap");

    /* A centred delta kernel (K 3, stride 1, pad 1) reproduces its input channel exactly. */
    nn_real x[2 * 64], wd[1 * 2 * 27] = {0}, y[64];
    cnc_rng_t r;
    cnc_rng_seed(&r, 7);
    for (int i = 0; i < 2 * 64; i++)
        x[i] = (nn_real)cnc_rng_range(&r, -1, 1);
    wd[27 + 13] = 1; /* channel 1, centre */
    nn_conv3d_forward_naive(y, x, wd, NULL, 1, 2, 4, 4, 4, 1, 3, 1, 1);
    double e = 0;
    for (int i = 0; i < 64; i++)
        e = fmax(e, fabs(y[i] - x[64 + i]));
    CHECK(e == 0, "delta kernel off by %g", e);
}

/* The oneDNN layer against the naive kernels. */
static void test_dnnl_vs_naive(void)
{
    struct {
        int B, Cin, D, H, W, Cout, K, s, p;
    } cases[] = {
        {1, 1, 9, 8, 7, 5, 4, 2, 1},   {2, 3, 7, 6, 5, 17, 3, 1, 1}, {3, 5, 6, 7, 9, 4, 4, 2, 0},
        {1, 19, 5, 5, 5, 33, 3, 2, 1}, {2, 16, 8, 8, 8, 32, 4, 2, 1}, {1, 7, 4, 4, 4, 9, 4, 1, 0},
        {1, 2, 11, 3, 6, 3, 2, 1, 0},  {2, 32, 6, 6, 6, 16, 4, 2, 1},
    };
    cnc_rng_t r;
    cnc_rng_seed(&r, 42);
    for (size_t t = 0; t < sizeof cases / sizeof cases[0]; t++) {
        const int B = cases[t].B, Cin = cases[t].Cin, D = cases[t].D, H = cases[t].H,
                  W = cases[t].W, Cout = cases[t].Cout, K = cases[t].K, s = cases[t].s,
                  p = cases[t].p;
        const size_t ni = (size_t)B * Cin * D * H * W, nw = (size_t)Cout * Cin * K * K * K,
                     no = (size_t)B * Cout * osz(D, K, s, p) * osz(H, K, s, p) * osz(W, K, s, p);
        nn_real *x = rnd(ni, &r), *w = rnd(nw, &r), *b = rnd(Cout, &r), *g = rnd(no, &r);
        nn_real *o1 = calloc(no, sizeof *o1), *o2 = calloc(no, sizeof *o2);
        /* gradients start from the same nonzero values: backward must accumulate */
        nn_real *di1 = rnd(ni, &r), *dw1 = rnd(nw, &r), *db1 = rnd(Cout, &r);
        nn_real *di2 = malloc(ni * sizeof *di2), *dw2 = malloc(nw * sizeof *dw2),
                *db2 = malloc(Cout * sizeof *db2);
        memcpy(di2, di1, ni * sizeof *di2);
        memcpy(dw2, dw1, nw * sizeof *dw2);
        memcpy(db2, db1, Cout * sizeof *db2);

        nn_conv3d_t *c = nn_conv3d_new(B, Cin, D, H, W, Cout, K, s, p);
        CHECK(c != NULL, "case %zu: %s", t, cnc_last_error());
        if (c) {
            CHECK(nn_conv3d_forward(c, o1, x, w, b) == 0, "forward: %s", cnc_last_error());
            nn_conv3d_forward_naive(o2, x, w, b, B, Cin, D, H, W, Cout, K, s, p);
            double ef = rel_err(o1, o2, no);
            CHECK(ef < 1e-4, "case %zu forward rel err %g", t, ef);
            /* run the backward twice on one side and once with dout·2 on the other: also checks
             * that repeated calls accumulate and reuse the primitive's buffers correctly */
            CHECK(nn_conv3d_backward(c, di1, dw1, db1, g, x, w) == 0, "bwd: %s", cnc_last_error());
            CHECK(nn_conv3d_backward(c, di1, dw1, db1, g, x, w) == 0, "bwd: %s", cnc_last_error());
            for (size_t i = 0; i < no; i++)
                g[i] *= 2;
            nn_conv3d_backward_naive(di2, dw2, db2, g, x, w, B, Cin, D, H, W, Cout, K, s, p);
            double ei = rel_err(di1, di2, ni), ew = rel_err(dw1, dw2, nw),
                   eb = rel_err(db1, db2, Cout);
            CHECK(ei < 1e-4, "case %zu dinp rel err %g", t, ei);
            CHECK(ew < 1e-4, "case %zu dw rel err %g", t, ew);
            CHECK(eb < 1e-4, "case %zu db rel err %g", t, eb);
            /* dinp NULL (first layer): weights' gradients still accumulate */
            memcpy(dw2, dw1, nw * sizeof *dw2);
            CHECK(nn_conv3d_backward(c, NULL, dw1, NULL, g, x, w) == 0, "bwd: %s",
                  cnc_last_error());
            nn_conv3d_backward_naive(NULL, dw2, NULL, g, x, w, B, Cin, D, H, W, Cout, K, s, p);
            ew = rel_err(dw1, dw2, nw);
            CHECK(ew < 1e-4, "case %zu dw (no dinp) rel err %g", t, ew);
        }
        nn_conv3d_free(c);
        free(x), free(w), free(b), free(g), free(o1), free(o2);
        free(di1), free(dw1), free(db1), free(di2), free(dw2), free(db2);
    }
    /* The reordered-weights cache: while on, new values in the same weights array are ignored
     * until nn_conv3d_weights_changed — then the result matches the naive kernel again. */
    {
        const int B = 1, Cin = 16, D = 6, Cout = 16, K = 4, s = 2, p = 1, Do = 3;
        const size_t ni = (size_t)B * Cin * D * D * D, nw = (size_t)Cout * Cin * K * K * K,
                     no = (size_t)B * Cout * Do * Do * Do;
        nn_real *x = rnd(ni, &r), *w = rnd(nw, &r), *b = rnd(Cout, &r);
        nn_real *o1 = calloc(no, sizeof *o1), *o2 = calloc(no, sizeof *o2),
                *o3 = calloc(no, sizeof *o3);
        nn_conv3d_t *c = nn_conv3d_new(B, Cin, D, D, D, Cout, K, s, p);
        CHECK(c != NULL, "cache case: %s", cnc_last_error());
        if (c) {
            nn_conv3d_cache_weights(c, 1);
            CHECK(nn_conv3d_forward(c, o1, x, w, b) == 0, "forward: %s", cnc_last_error());
            for (size_t i = 0; i < nw; i++)
                w[i] *= 2;
            CHECK(nn_conv3d_forward(c, o2, x, w, b) == 0, "forward: %s", cnc_last_error());
            CHECK(rel_err(o2, o1, no) == 0, "cached weights were re-read (%g)",
                  rel_err(o2, o1, no));
            nn_conv3d_weights_changed(c);
            CHECK(nn_conv3d_forward(c, o2, x, w, b) == 0, "forward: %s", cnc_last_error());
            nn_conv3d_forward_naive(o3, x, w, b, B, Cin, D, D, D, Cout, K, s, p);
            CHECK(rel_err(o2, o3, no) < 1e-4, "after weights_changed: rel err %g",
                  rel_err(o2, o3, no));
        }
        nn_conv3d_free(c);
        free(x), free(w), free(b), free(o1), free(o2), free(o3);
    }
    /* a shape that cannot produce an output is refused with a message */
    nn_conv3d_t *bad = nn_conv3d_new(1, 1, 2, 2, 2, 1, 4, 1, 0);
    CHECK(bad == NULL && strstr(cnc_last_error(), "conv3d"), "bad shape accepted");
}

/* The real encoder: 6,949,600 parameters (reference-code table §2), 256 features; zero input
 * and zero biases give zero features; with zero biases the network is positively homogeneous
 * (every layer is linear and LeakyReLU(a·x) = a·LeakyReLU(x) for a > 0), so f(2x) = 2 f(x). */
static void test_encoder_real(void)
{
    encoder_config_t cfg;
    encoder_config_default(&cfg);
    CHECK(encoder_num_params(&cfg) == 6949600, "params %zu", encoder_num_params(&cfg));
    CHECK(encoder_feat_dim(&cfg) == 256, "feat dim %d", encoder_feat_dim(&cfg));
    encoder_t *e = encoder_new(&cfg);
    CHECK(e != NULL, "encoder_new: %s", cnc_last_error());
    if (!e)
        return;
    const size_t np = encoder_num_params(&cfg), na = encoder_num_acts(&cfg);
    const size_t nv = (size_t)64 * 64 * 64;
    nn_real *slab = calloc(np, sizeof *slab), *acts = calloc(na, sizeof *acts);
    nn_real *vox = calloc(nv, sizeof *vox), *f1 = calloc(256, sizeof *f1),
            *f2 = calloc(256, sizeof *f2);
    encoder_params_t p;
    encoder_point_params(&p, &cfg, slab);
    cnc_rng_t r;
    cnc_rng_seed(&r, 3);
    encoder_init_params(&p, &cfg, &r);
    /* Xavier bound of conv_2: sqrt(6 / (32·64 + 64·64)) */
    const double a2 = sqrt(6.0 / (32 * 64 + 64 * 64));
    double m2 = 0;
    for (size_t i = 0; i < (size_t)64 * 32 * 64; i++)
        m2 = fmax(m2, fabs(p.w[1][i]));
    CHECK(m2 <= a2 && m2 > 0.9 * a2, "conv_2 weights span %g of bound %g", m2, a2);
    CHECK(p.b[4][255] == 0 && p.b[0][0] == 0, "biases start at zero");

    CHECK(encoder_forward(e, &p, vox, f1, acts) == 0, "forward: %s", cnc_last_error());
    double mx = 0;
    for (int i = 0; i < 256; i++)
        mx = fmax(mx, fabs(f1[i]));
    CHECK(mx == 0, "zero voxels give %g", mx);

    for (size_t i = 0; i < nv; i++)
        vox[i] = (nn_real)(cnc_rng_uniform(&r) < 0.3);
    CHECK(encoder_forward(e, &p, vox, f1, acts) == 0, "forward: %s", cnc_last_error());
    for (size_t i = 0; i < nv; i++)
        vox[i] *= 2;
    CHECK(encoder_forward(e, &p, vox, f2, acts) == 0, "forward: %s", cnc_last_error());
    int nonzero = 0;
    double eh = 0, fm = 0;
    for (int i = 0; i < 256; i++) {
        nonzero += f1[i] != 0;
        eh = fmax(eh, fabs(f2[i] - 2 * f1[i]));
        fm = fmax(fm, fabs(f1[i]));
    }
    CHECK(nonzero == 256, "only %d of 256 features nonzero", nonzero);
    CHECK(eh <= 1e-4 * fm, "homogeneity: |f(2x) − 2f(x)| = %g (|f| %g)", eh, fm);

    /* the backward runs and writes finite gradients into every layer */
    nn_real *gslab = calloc(np, sizeof *gslab);
    encoder_params_t gp;
    encoder_point_params(&gp, &cfg, gslab);
    for (int i = 0; i < 256; i++)
        f2[i] = (nn_real)cnc_rng_range(&r, -1, 1);
    CHECK(encoder_backward(e, &p, f2, &gp, NULL, acts) == 0, "backward: %s", cnc_last_error());
    for (int l = 0; l < ENCODER_LAYERS; l++) {
        double s = 0;
        int finite = 1;
        for (size_t i = 0; i < encoder_layer_wsize(&cfg, l); i++) {
            s += fabs(gp.w[l][i]);
            finite &= isfinite(gp.w[l][i]);
        }
        CHECK(finite && s > 0, "layer %d weight gradient |.|₁ = %g", l, s);
    }
    free(gslab);
    free(slab), free(acts), free(vox), free(f1), free(f2);
    encoder_free(e);
    /* a grid the four stride-2 layers cannot halve evenly is refused */
    cfg.res = 40;
    CHECK(encoder_new(&cfg) == NULL && strstr(cnc_last_error(), "encoder"), "res 40 accepted");
}

int main(void)
{
    test_naive_closed_form();
    test_dnnl_vs_naive();
    test_encoder_real();
    return test_report("test_conv");
}
