/* test_fd_conv.c — central finite differences (double precision, -DNN_DOUBLE) against the
 * hand-written backward passes of the 3D convolution and of the whole CAPRI-Net encoder on a
 * reduced configuration (32³ input, widths 2 4 4 4 4, a 2³ final kernel).
 *
 * The loss is L = Σ r ⊙ output for a fixed random r, so dL/doutput = r. Convolution is linear,
 * and the encoder is piecewise linear (LeakyReLU), so a central difference is exact up to
 * rounding inside one linear piece: a coordinate whose ±h evaluations change the sign of any
 * activation (a LeakyReLU kink crossed) is skipped and counted. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "nn/encoder.h"
#include "nn/nn.h"
#include "testlib.h"

/* h for the convolution alone (linear: any h is exact) and for the encoder (piecewise linear:
 * larger h cuts the rounding in L's difference, the kink check guards the linearity). */
static const double H = 1e-2, H_ENC = 1e-4, TOL = 1e-6;
static double worst; /* largest relative error seen, for the summary line */

/* |a − n| relative to the larger magnitude, floored at 1e-4: L's rounding (~1e-15) over 2h
 * (~1e-4) is ~1e-11 absolute, so a gradient below 1e-4 is held to an absolute 1e-10 instead
 * (its relative error would only measure rounding). */
static void check_grad(double analytic, double numeric, const char *what, size_t i)
{
    const double m = fmax(1e-4, fmax(fabs(analytic), fabs(numeric)));
    const double e = fabs(analytic - numeric) / m;
    if (e > worst)
        worst = e;
    CHECK(e < TOL, "%s[%zu]: analytic %.12g numeric %.12g (rel %.3g)", what, i, analytic, numeric,
          e);
}

static void fill(nn_real *a, size_t n, double lo, double hi, cnc_rng_t *r)
{
    for (size_t i = 0; i < n; i++)
        a[i] = cnc_rng_range(r, lo, hi);
}

static double dot(const nn_real *a, const nn_real *b, size_t n)
{
    double s = 0;
    for (size_t i = 0; i < n; i++)
        s += a[i] * b[i];
    return s;
}

static int osz(int n, int K, int s, int p) { return (n + 2 * p - K) / s + 1; }

/* ---- one convolution: every input, weight and bias element ---------------------------------- */
typedef struct {
    int B, Cin, D, Hh, W, Cout, K, s, p;
    nn_real *x, *w, *b, *rr, *out;
    size_t no;
} conv_fd_t;

/* Central difference of L in element i of a (one of c->x, c->w, c->b). */
static double conv_fd(conv_fd_t *c, nn_real *a, size_t i)
{
    const nn_real keep = a[i];
    double l[2];
    for (int k = 0; k < 2; k++) {
        a[i] = keep + (k ? -H : H);
        nn_conv3d_forward_naive(c->out, c->x, c->w, c->b, c->B, c->Cin, c->D, c->Hh, c->W,
                                c->Cout, c->K, c->s, c->p);
        l[k] = dot(c->out, c->rr, c->no);
    }
    a[i] = keep;
    return (l[0] - l[1]) / (2 * H);
}

static void fd_conv(int B, int Cin, int D, int Hh, int W, int Cout, int K, int s, int p,
                    cnc_rng_t *r)
{
    conv_fd_t c = {B, Cin, D, Hh, W, Cout, K, s, p, NULL, NULL, NULL, NULL, NULL, 0};
    const size_t ni = (size_t)B * Cin * D * Hh * W, nw = (size_t)Cout * Cin * K * K * K;
    c.no = (size_t)B * Cout * osz(D, K, s, p) * osz(Hh, K, s, p) * osz(W, K, s, p);
    c.x = malloc(ni * sizeof *c.x), c.w = malloc(nw * sizeof *c.w);
    c.b = malloc(Cout * sizeof *c.b), c.rr = malloc(c.no * sizeof *c.rr);
    c.out = malloc(c.no * sizeof *c.out);
    nn_real *dx = calloc(ni, sizeof *dx), *dw = calloc(nw, sizeof *dw),
            *db = calloc(Cout, sizeof *db);
    fill(c.x, ni, -1, 1, r), fill(c.w, nw, -1, 1, r), fill(c.b, Cout, -1, 1, r);
    fill(c.rr, c.no, -1, 1, r);
    nn_conv3d_backward_naive(dx, dw, db, c.rr, c.x, c.w, B, Cin, D, Hh, W, Cout, K, s, p);
    for (size_t i = 0; i < ni; i++)
        check_grad(dx[i], conv_fd(&c, c.x, i), "conv dinp", i);
    for (size_t i = 0; i < nw; i++)
        check_grad(dw[i], conv_fd(&c, c.w, i), "conv dw", i);
    for (int i = 0; i < Cout; i++)
        check_grad(db[i], conv_fd(&c, c.b, (size_t)i), "conv db", (size_t)i);
    free(c.x), free(c.w), free(c.b), free(c.rr), free(c.out), free(dx), free(dw), free(db);
}

/* ---- the reduced encoder: a sample of input voxels and of every layer's parameters ---------- */
typedef struct {
    encoder_t *e;
    encoder_params_t p;
    nn_real *vox, *feat, *acts, *rr;
    unsigned char *sign0; /* activation signs at the unperturbed point */
    size_t nact, nin;
    int nf;
} enc_fd_t;

/* L at the current parameters and input; *same = 1 when no activation changed sign. */
static double enc_loss(enc_fd_t *f, int *same)
{
    CHECK(encoder_forward(f->e, &f->p, f->vox, f->feat, f->acts) == 0, "forward: %s",
          cnc_last_error());
    *same = 1;
    for (size_t i = f->nin; i < f->nact; i++)
        if ((f->acts[i] > 0) != f->sign0[i])
            *same = 0;
    return dot(f->feat, f->rr, (size_t)f->nf);
}

static double enc_fd(enc_fd_t *f, nn_real *a, size_t i, int *ok)
{
    const nn_real keep = a[i];
    int s1, s2;
    a[i] = keep + H_ENC;
    const double lp = enc_loss(f, &s1);
    a[i] = keep - H_ENC;
    const double lm = enc_loss(f, &s2);
    a[i] = keep;
    *ok = s1 && s2;
    return (lp - lm) / (2 * H_ENC);
}

static void fd_encoder(cnc_rng_t *r)
{
    encoder_config_t cfg = {.batch = 1, .res = 32, .width = {2, 4, 4, 4, 4}, .slope = 0.01};
    enc_fd_t f = {0};
    f.e = encoder_new(&cfg);
    CHECK(f.e != NULL, "encoder_new: %s", cnc_last_error());
    if (!f.e)
        return;
    const size_t np = encoder_num_params(&cfg);
    /* 2·64+2 + 4·2·64+4 + 2·(4·4·64+4) + 4·4·8+4 */
    CHECK(np == 130 + 516 + 1028 + 1028 + 132, "reduced encoder has %zu parameters", np);
    f.nin = (size_t)32 * 32 * 32;
    f.nact = encoder_num_acts(&cfg);
    f.nf = encoder_feat_dim(&cfg);
    nn_real *slab = calloc(np, sizeof *slab), *gslab = calloc(np, sizeof *gslab);
    f.vox = malloc(f.nin * sizeof *f.vox);
    f.feat = malloc((size_t)f.nf * sizeof *f.feat);
    f.rr = malloc((size_t)f.nf * sizeof *f.rr);
    f.acts = malloc(f.nact * sizeof *f.acts);
    f.sign0 = malloc(f.nact);
    nn_real *dvox = calloc(f.nin, sizeof *dvox);
    encoder_params_t g;
    encoder_point_params(&f.p, &cfg, slab);
    encoder_point_params(&g, &cfg, gslab);
    /* He-uniform weights, U(±sqrt(6 / fan_in)), keep the activations O(1) through the five
     * layers (Xavier's shrink them to ~1e-3 here, where rounding in L swamps the differences and
     * many sit near a kink); nonzero biases so their gradients mean something. */
    for (int l = 0; l < ENCODER_LAYERS; l++) {
        const size_t nw = encoder_layer_wsize(&cfg, l);
        const double a = sqrt(6.0 * cfg.width[l] / (double)nw);
        fill(f.p.w[l], nw, -a, a, r);
        fill(f.p.b[l], (size_t)cfg.width[l], -0.1, 0.1, r);
    }
    fill(f.vox, f.nin, 0, 1, r);
    fill(f.rr, (size_t)f.nf, -1, 1, r);

    CHECK(encoder_forward(f.e, &f.p, f.vox, f.feat, f.acts) == 0, "forward: %s", cnc_last_error());
    for (size_t i = 0; i < f.nact; i++)
        f.sign0[i] = f.acts[i] > 0;
    /* the analytic gradients first: the FD evaluations below overwrite acts */
    CHECK(encoder_backward(f.e, &f.p, f.rr, &g, dvox, f.acts) == 0, "backward: %s",
          cnc_last_error());

    int checked = 0, skipped = 0, ok;
    for (int k = 0; k < 120; k++) {
        const size_t i = (size_t)cnc_rng_int(r, 0, (int)f.nin - 1);
        const double n = enc_fd(&f, f.vox, i, &ok);
        if (!ok) {
            skipped++;
            continue;
        }
        check_grad(dvox[i], n, "encoder dvox", i);
        checked++;
    }
    for (int l = 0; l < ENCODER_LAYERS; l++) {
        const size_t nw = encoder_layer_wsize(&cfg, l);
        for (int k = 0; k < 40; k++) {
            const size_t i = (size_t)cnc_rng_int(r, 0, (int)nw - 1);
            const double n = enc_fd(&f, f.p.w[l], i, &ok);
            if (!ok) {
                skipped++;
                continue;
            }
            check_grad(g.w[l][i], n, "encoder dw", i);
            checked++;
        }
        for (int i = 0; i < cfg.width[l]; i++) {
            const double n = enc_fd(&f, f.p.b[l], (size_t)i, &ok);
            if (!ok) {
                skipped++;
                continue;
            }
            check_grad(g.b[l][i], n, "encoder db", (size_t)i);
            checked++;
        }
    }
    printf("encoder: %d coordinates checked, %d skipped at LeakyReLU kinks\n", checked, skipped);
    CHECK(checked >= 9 * (checked + skipped) / 10, "too many kinks: %d of %d skipped", skipped,
          checked + skipped);

    /* backward accumulates: a second call doubles every gradient */
    nn_real *g1 = malloc(np * sizeof *g1);
    memcpy(g1, gslab, np * sizeof *g1);
    CHECK(encoder_forward(f.e, &f.p, f.vox, f.feat, f.acts) == 0, "forward: %s", cnc_last_error());
    CHECK(encoder_backward(f.e, &f.p, f.rr, &g, NULL, f.acts) == 0, "backward: %s",
          cnc_last_error());
    double e2 = 0;
    for (size_t i = 0; i < np; i++)
        e2 = fmax(e2, fabs(gslab[i] - 2 * g1[i]));
    CHECK(e2 < 1e-12, "second backward did not accumulate (max |g2 − 2 g1| = %g)", e2);
    free(g1);

    free(slab), free(gslab), free(f.vox), free(f.feat), free(f.rr), free(f.acts), free(f.sign0);
    free(dvox);
    encoder_free(f.e);
}

int main(void)
{
    CHECK(sizeof(nn_real) == sizeof(double), "built without -DNN_DOUBLE");
    cnc_rng_t r;
    cnc_rng_seed(&r, 2024);
    fd_conv(2, 3, 5, 4, 6, 2, 3, 2, 1, &r); /* stride 2, pad 1, odd sizes */
    fd_conv(1, 2, 4, 4, 4, 3, 4, 2, 1, &r); /* the encoder's 4³/2/1 layer */
    fd_conv(1, 2, 5, 5, 5, 2, 2, 1, 0, &r); /* stride 1, pad 0 */
    fd_conv(2, 2, 3, 3, 3, 3, 3, 1, 1, &r); /* stride 1, pad 1, batch 2 */
    printf("conv3d: worst relative error %.3g (tolerance %g)\n", worst, TOL);
    worst = 0;
    fd_encoder(&r);
    printf("encoder: worst relative error %.3g (tolerance %g)\n", worst, TOL);
    return test_report("test_fd_conv");
}
