/* test_fd_nn.c — finite-difference checks of every dense layer's backward pass (nn.h), compiled
 * with -DNN_DOUBLE so nn_real is double (the Makefile's test_fd_% rule).
 *
 * For each layer a random scalar loss L = Σ r ⊙ out is formed (r fixed random weights), so the
 * gradient arriving at the layer's output is r itself. Every analytic gradient is compared with
 * the central difference (L(p + h) − L(p − h)) / 2h for every element of every input and
 * parameter. The backward is called TWICE on zeroed buffers and the result halved: a backward
 * that overwrote instead of accumulating (nn.h's contract) would come out at half and fail.
 * Inputs of ReLU-like layers are kept away from their kinks so that p ± h stays on one side.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "nn/nn.h"
#include "testlib.h"

#define FD_H 1e-5
#define FD_TOL 1e-6 /* max relative error allowed in double precision */

static cnc_rng_t rng;

static void fill(nn_real *x, size_t n, double lo, double hi)
{
    for (size_t i = 0; i < n; i++) x[i] = (nn_real)cnc_rng_range(&rng, lo, hi);
}

/* Values of magnitude in [0.1, 1] with a random sign: away from the ReLU/leaky kink at 0. */
static void fill_off_zero(nn_real *x, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        double m = cnc_rng_range(&rng, 0.1, 1.0);
        x[i] = (nn_real)(cnc_rng_uniform(&rng) < 0.5 ? -m : m);
    }
}

static nn_real *vec(size_t n) { return calloc(n ? n : 1, sizeof(nn_real)); }

static double dot(const nn_real *a, const nn_real *b, size_t n)
{
    double s = 0;
    for (size_t i = 0; i < n; i++) s += (double)a[i] * b[i];
    return s;
}

/* A loss as a function of whatever arrays the context holds. */
typedef double (*loss_fn)(void *ctx);

/* Compares analytic2/2 (the gradient accumulated by two backward calls) with central differences
 * of f with respect to every element of x; prints and returns the max relative error. */
static double fd_check(const char *layer, const char *what, loss_fn f, void *ctx, nn_real *x,
                       size_t n, const nn_real *analytic2)
{
    double max_rel = 0, max_abs = 0, max_g = 0;
    for (size_t i = 0; i < n; i++) {
        nn_real keep = x[i];
        x[i] = keep + FD_H;
        double lp = f(ctx);
        x[i] = keep - FD_H;
        double lm = f(ctx);
        x[i] = keep;
        double num = (lp - lm) / (2 * FD_H), ana = analytic2[i] / 2;
        double ad = fabs(num - ana);
        /* relative to the gradient's size, floored so that a zero gradient is judged absolutely */
        double rel = ad / fmax(fmax(fabs(num), fabs(ana)), 1e-3);
        if (ad > max_abs) max_abs = ad;
        if (rel > max_rel) max_rel = rel;
        if (fabs(ana) > max_g) max_g = fabs(ana);
    }
    printf("  %-10s %-8s n=%4zu  maxdiff %.3e  maxrel %.3e  (max |grad| %.3g)\n", layer, what, n,
           max_abs, max_rel, max_g);
    CHECK(max_rel < FD_TOL, "%s d%s: max relative error %.3e", layer, what, max_rel);
    CHECK(max_g > 0, "%s d%s: gradient identically zero (test would be vacuous)", layer, what);
    return max_rel;
}

/* ---- linear ----------------------------------------------------------------------------------- */
typedef struct {
    int B, C, OC;
    nn_real *inp, *w, *b, *out, *r;
} lin_ctx;

static double lin_loss(void *p)
{
    lin_ctx *c = p;
    nn_linear_forward(c->out, c->inp, c->w, c->b, c->B, c->C, c->OC);
    return dot(c->r, c->out, (size_t)c->B * c->OC);
}

static void test_linear(void)
{
    lin_ctx c = {.B = 3, .C = 5, .OC = 4};
    size_t ni = (size_t)c.B * c.C, nw = (size_t)c.OC * c.C, no = (size_t)c.B * c.OC;
    c.inp = vec(ni), c.w = vec(nw), c.b = vec(c.OC), c.out = vec(no), c.r = vec(no);
    fill(c.inp, ni, -1, 1), fill(c.w, nw, -1, 1), fill(c.b, c.OC, -1, 1), fill(c.r, no, -1, 1);
    nn_real *di = vec(ni), *dw = vec(nw), *db = vec(c.OC);
    lin_loss(&c);
    for (int k = 0; k < 2; k++) nn_linear_backward(di, dw, db, c.r, c.inp, c.w, c.B, c.C, c.OC);
    fd_check("linear", "inp", lin_loss, &c, c.inp, ni, di);
    fd_check("linear", "w", lin_loss, &c, c.w, nw, dw);
    fd_check("linear", "b", lin_loss, &c, c.b, c.OC, db);
    free(c.inp), free(c.w), free(c.b), free(c.out), free(c.r), free(di), free(dw), free(db);
}

/* ---- activations -------------------------------------------------------------------------------- */
typedef struct {
    int kind; /* 0 relu, 1 leaky, 2 scaled tanh */
    nn_real param;
    size_t n;
    nn_real *x, *out, *r;
} act_ctx;

static double act_loss(void *p)
{
    act_ctx *c = p;
    if (c->kind == 0) nn_relu_forward(c->out, c->x, c->n);
    if (c->kind == 1) nn_leaky_forward(c->out, c->x, c->n, c->param);
    if (c->kind == 2) nn_scaled_tanh_forward(c->out, c->x, c->n, c->param);
    return dot(c->r, c->out, c->n);
}

static void test_activation(int kind, nn_real param, const char *name)
{
    act_ctx c = {.kind = kind, .param = param, .n = 24};
    c.x = vec(c.n), c.out = vec(c.n), c.r = vec(c.n);
    if (kind == 2)
        fill(c.x, c.n, -2, 2);
    else
        fill_off_zero(c.x, c.n);
    fill(c.r, c.n, -1, 1);
    nn_real *dx = vec(c.n);
    act_loss(&c);
    for (int k = 0; k < 2; k++) {
        if (kind == 0) nn_relu_backward(dx, c.r, c.x, c.n);
        if (kind == 1) nn_leaky_backward(dx, c.r, c.x, c.n, param);
        if (kind == 2) nn_scaled_tanh_backward(dx, c.r, c.out, c.n, param);
    }
    fd_check(name, "x", act_loss, &c, c.x, c.n, dx);
    free(c.x), free(c.out), free(c.r), free(dx);
}

/* ---- ResNet FC block ------------------------------------------------------------------------------ */
typedef struct {
    int B, C;
    nn_real *x, *w0, *b0, *w1, *b1, *out, *cache, *r;
} res_ctx;

static double res_loss(void *p)
{
    res_ctx *c = p;
    nn_resblock_forward(c->out, c->cache, c->x, c->w0, c->b0, c->w1, c->b1, c->B, c->C);
    return dot(c->r, c->out, (size_t)c->B * c->C);
}

static void test_resblock(void)
{
    res_ctx c = {.B = 3, .C = 6};
    size_t n = (size_t)c.B * c.C, nw = (size_t)c.C * c.C;
    c.x = vec(n), c.w0 = vec(nw), c.b0 = vec(c.C), c.w1 = vec(nw), c.b1 = vec(c.C);
    c.out = vec(n), c.cache = vec(3 * n), c.r = vec(n);
    fill_off_zero(c.x, n), fill(c.w0, nw, -1, 1), fill(c.b0, c.C, -0.5, 0.5);
    /* fc1 non-zero here (the reference zero-initialises it, which would hide fc0's gradients) */
    fill(c.w1, nw, -1, 1), fill(c.b1, c.C, -0.5, 0.5), fill(c.r, n, -1, 1);
    res_loss(&c);
    /* the inner pre-activations must be away from the ReLU kink too */
    double minabs = 1e9;
    for (size_t i = 0; i < n; i++) minabs = fmin(minabs, fabs(c.cache[n + i]));
    CHECK(minabs > 1e-4, "resblock: a hidden pre-activation %.3g sits on the ReLU kink", minabs);
    nn_real *dx = vec(n), *dw0 = vec(nw), *db0 = vec(c.C), *dw1 = vec(nw), *db1 = vec(c.C);
    nn_real *scratch = vec(2 * n);
    for (int k = 0; k < 2; k++)
        nn_resblock_backward(dx, dw0, db0, dw1, db1, scratch, c.r, c.cache, c.x, c.w0, c.w1, c.B,
                             c.C);
    fd_check("resblock", "x", res_loss, &c, c.x, n, dx);
    fd_check("resblock", "w0", res_loss, &c, c.w0, nw, dw0);
    fd_check("resblock", "b0", res_loss, &c, c.b0, c.C, db0);
    fd_check("resblock", "w1", res_loss, &c, c.w1, nw, dw1);
    fd_check("resblock", "b1", res_loss, &c, c.b1, c.C, db1);
    /* dx = NULL must still give the same parameter gradients */
    nn_real *dw0b = vec(nw);
    nn_resblock_backward(NULL, dw0b, NULL, NULL, NULL, scratch, c.r, c.cache, c.x, c.w0, c.w1, c.B,
                         c.C);
    double md = 0;
    for (size_t i = 0; i < nw; i++) md = fmax(md, fabs(2 * dw0b[i] - dw0[i]));
    CHECK(md < 1e-12, "resblock: dw0 with dx=NULL differs by %.3g", md);
    free(c.x), free(c.w0), free(c.b0), free(c.w1), free(c.b1), free(c.out), free(c.cache);
    free(c.r), free(dx), free(dw0), free(db0), free(dw1), free(db1), free(scratch), free(dw0b);
}

/* ---- LSTM cell ------------------------------------------------------------------------------------ */
typedef struct {
    int B, I, H;
    nn_real *x, *hp, *cp, *wih, *whh, *bih, *bhh, *h, *c, *cache, *rh, *rc;
} lstm_ctx;

static double lstm_loss(void *p)
{
    lstm_ctx *s = p;
    nn_lstm_forward(s->h, s->c, s->cache, s->x, s->hp, s->cp, s->wih, s->whh, s->bih, s->bhh, s->B,
                    s->I, s->H);
    size_t n = (size_t)s->B * s->H;
    return dot(s->rh, s->h, n) + dot(s->rc, s->c, n); /* through both outputs */
}

static void test_lstm(void)
{
    lstm_ctx s = {.B = 2, .I = 3, .H = 4};
    size_t nx = (size_t)s.B * s.I, nh = (size_t)s.B * s.H, G = 4 * (size_t)s.H;
    s.x = vec(nx), s.hp = vec(nh), s.cp = vec(nh), s.wih = vec(G * s.I), s.whh = vec(G * s.H);
    s.bih = vec(G), s.bhh = vec(G), s.h = vec(nh), s.c = vec(nh), s.cache = vec(5 * nh);
    s.rh = vec(nh), s.rc = vec(nh);
    fill(s.x, nx, -1, 1), fill(s.hp, nh, -1, 1), fill(s.cp, nh, -1, 1);
    fill(s.wih, G * s.I, -0.8, 0.8), fill(s.whh, G * s.H, -0.8, 0.8);
    fill(s.bih, G, -0.5, 0.5), fill(s.bhh, G, -0.5, 0.5);
    fill(s.rh, nh, -1, 1), fill(s.rc, nh, -1, 1);
    nn_real *dx = vec(nx), *dhp = vec(nh), *dcp = vec(nh), *dwih = vec(G * s.I),
            *dwhh = vec(G * s.H), *dbih = vec(G), *dbhh = vec(G), *scr = vec(G * s.B);
    lstm_loss(&s);
    for (int k = 0; k < 2; k++)
        nn_lstm_backward(dx, dhp, dcp, dwih, dwhh, dbih, dbhh, scr, s.rh, s.rc, s.cache, s.x, s.hp,
                         s.cp, s.wih, s.whh, s.B, s.I, s.H);
    fd_check("lstm", "x", lstm_loss, &s, s.x, nx, dx);
    fd_check("lstm", "h_prev", lstm_loss, &s, s.hp, nh, dhp);
    fd_check("lstm", "c_prev", lstm_loss, &s, s.cp, nh, dcp);
    fd_check("lstm", "w_ih", lstm_loss, &s, s.wih, G * s.I, dwih);
    fd_check("lstm", "w_hh", lstm_loss, &s, s.whh, G * s.H, dwhh);
    fd_check("lstm", "b_ih", lstm_loss, &s, s.bih, G, dbih);
    fd_check("lstm", "b_hh", lstm_loss, &s, s.bhh, G, dbhh);

    /* h_prev = c_prev = NULL is PyTorch's hidden=None: exactly the zero state */
    nn_real *h0 = vec(nh), *c0 = vec(nh), *cache0 = vec(5 * nh);
    memset(s.hp, 0, nh * sizeof(nn_real)), memset(s.cp, 0, nh * sizeof(nn_real));
    lstm_loss(&s);
    nn_lstm_forward(h0, c0, cache0, s.x, NULL, NULL, s.wih, s.whh, s.bih, s.bhh, s.B, s.I, s.H);
    double md = 0;
    for (size_t i = 0; i < nh; i++) md = fmax(md, fmax(fabs(h0[i] - s.h[i]), fabs(c0[i] - s.c[i])));
    CHECK(md < 1e-15, "lstm: NULL state differs from the zero state by %.3g", md);
    free(h0), free(c0), free(cache0);
    free(s.x), free(s.hp), free(s.cp), free(s.wih), free(s.whh), free(s.bih), free(s.bhh);
    free(s.h), free(s.c), free(s.cache), free(s.rh), free(s.rc);
    free(dx), free(dhp), free(dcp), free(dwih), free(dwhh), free(dbih), free(dbhh), free(scr);
}

/* Two chained steps (the state carried from one operation to the next), loss on both steps' h and
 * the last c: the carry gradients dh_prev/dc_prev of step 2 feed step 1's backward. */
typedef struct {
    int B, I, H;
    nn_real *x1, *x2, *wih, *whh, *bih, *bhh, *h1, *c1, *h2, *c2, *k1, *k2, *r1, *r2, *rc;
} chain_ctx;

static double chain_loss(void *p)
{
    chain_ctx *s = p;
    nn_lstm_forward(s->h1, s->c1, s->k1, s->x1, NULL, NULL, s->wih, s->whh, s->bih, s->bhh, s->B,
                    s->I, s->H);
    nn_lstm_forward(s->h2, s->c2, s->k2, s->x2, s->h1, s->c1, s->wih, s->whh, s->bih, s->bhh, s->B,
                    s->I, s->H);
    size_t n = (size_t)s->B * s->H;
    return dot(s->r1, s->h1, n) + dot(s->r2, s->h2, n) + dot(s->rc, s->c2, n);
}

static void test_lstm_chain(void)
{
    chain_ctx s = {.B = 1, .I = 3, .H = 5};
    size_t nx = (size_t)s.B * s.I, nh = (size_t)s.B * s.H, G = 4 * (size_t)s.H;
    s.x1 = vec(nx), s.x2 = vec(nx), s.wih = vec(G * s.I), s.whh = vec(G * s.H), s.bih = vec(G);
    s.bhh = vec(G), s.h1 = vec(nh), s.c1 = vec(nh), s.h2 = vec(nh), s.c2 = vec(nh);
    s.k1 = vec(5 * nh), s.k2 = vec(5 * nh), s.r1 = vec(nh), s.r2 = vec(nh), s.rc = vec(nh);
    fill(s.x1, nx, -1, 1), fill(s.x2, nx, -1, 1), fill(s.wih, G * s.I, -0.8, 0.8);
    fill(s.whh, G * s.H, -0.8, 0.8), fill(s.bih, G, -0.5, 0.5), fill(s.bhh, G, -0.5, 0.5);
    fill(s.r1, nh, -1, 1), fill(s.r2, nh, -1, 1), fill(s.rc, nh, -1, 1);
    chain_loss(&s);
    nn_real *dx1 = vec(nx), *dx2 = vec(nx), *dwih = vec(G * s.I), *dwhh = vec(G * s.H);
    nn_real *dbih = vec(G), *dbhh = vec(G), *scr = vec(G * s.B), *dh1 = vec(nh), *dc1 = vec(nh);
    for (int k = 0; k < 2; k++) {
        memset(dh1, 0, nh * sizeof(nn_real)), memset(dc1, 0, nh * sizeof(nn_real));
        nn_lstm_backward(dx2, dh1, dc1, dwih, dwhh, dbih, dbhh, scr, s.r2, s.rc, s.k2, s.x2, s.h1,
                         s.c1, s.wih, s.whh, s.B, s.I, s.H);
        for (size_t i = 0; i < nh; i++) dh1[i] += s.r1[i]; /* step 1's own output */
        nn_lstm_backward(dx1, NULL, NULL, dwih, dwhh, dbih, dbhh, scr, dh1, dc1, s.k1, s.x1, NULL,
                         NULL, s.wih, s.whh, s.B, s.I, s.H);
    }
    fd_check("lstm x2", "x1", chain_loss, &s, s.x1, nx, dx1);
    fd_check("lstm x2", "x2", chain_loss, &s, s.x2, nx, dx2);
    fd_check("lstm x2", "w_ih", chain_loss, &s, s.wih, G * s.I, dwih);
    fd_check("lstm x2", "w_hh", chain_loss, &s, s.whh, G * s.H, dwhh);
    fd_check("lstm x2", "b_ih", chain_loss, &s, s.bih, G, dbih);
    free(s.x1), free(s.x2), free(s.wih), free(s.whh), free(s.bih), free(s.bhh), free(s.h1);
    free(s.c1), free(s.h2), free(s.c2), free(s.k1), free(s.k2), free(s.r1), free(s.r2), free(s.rc);
    free(dx1), free(dx2), free(dwih), free(dwhh), free(dbih), free(dbhh), free(scr), free(dh1);
    free(dc1);
}

/* ---- softmax and straight-through Gumbel ------------------------------------------------------ */
typedef struct {
    int n, gumbel;
    nn_real tau;
    uint64_t seed;
    nn_real *logits, *probs, *hard, *r;
} sm_ctx;

static double sm_loss(void *p)
{
    sm_ctx *c = p;
    if (c->gumbel) {
        cnc_rng_t g; /* the same noise at every evaluation */
        cnc_rng_seed(&g, c->seed);
        nn_gumbel_forward(c->hard, c->probs, c->logits, c->n, c->tau, &g);
    } else {
        nn_softmax_forward(c->probs, c->logits, c->n);
    }
    return dot(c->r, c->probs, (size_t)c->n); /* the soft sample: what the gradient follows */
}

static void test_softmax(int gumbel)
{
    sm_ctx c = {.n = 5, .gumbel = gumbel, .tau = (nn_real)0.7, .seed = 1234};
    c.logits = vec(c.n), c.probs = vec(c.n), c.hard = vec(c.n), c.r = vec(c.n);
    fill(c.logits, c.n, -2, 2), fill(c.r, c.n, -1, 1);
    nn_real *dl = vec(c.n);
    sm_loss(&c);
    for (int k = 0; k < 2; k++) {
        if (gumbel)
            nn_gumbel_backward(dl, c.r, c.probs, c.n, c.tau);
        else
            nn_softmax_backward(dl, c.r, c.probs, c.n);
    }
    fd_check(gumbel ? "gumbel ST" : "softmax", "logits", sm_loss, &c, c.logits, c.n, dl);
    if (gumbel) {
        int k = nn_argmax(c.probs, c.n), ones = 0;
        for (int i = 0; i < c.n; i++) ones += c.hard[i] == 1;
        CHECK(ones == 1 && c.hard[k] == 1, "gumbel: hard is not the one-hot of argmax(probs)");
    }
    free(c.logits), free(c.probs), free(c.hard), free(c.r), free(dl);
}

int main(void)
{
    cnc_rng_seed(&rng, 20240611);
    printf("finite differences (double, h = %g), max relative error < %g:\n", FD_H, FD_TOL);
    test_linear();
    test_activation(0, 0, "relu");
    test_activation(1, (nn_real)0.01, "leaky.01");
    test_activation(1, (nn_real)0.3, "leaky.3");
    test_activation(2, (nn_real)M_PI, "pi*tanh");
    test_resblock();
    test_lstm();
    test_lstm_chain();
    test_softmax(0);
    test_softmax(1);
    return test_report("test_fd_nn");
}
