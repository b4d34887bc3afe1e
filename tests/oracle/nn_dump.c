/* nn_dump.c — writes one linear layer and one LSTM cell step of nn.h (float build), with their
 * weights, inputs, outputs and gradients of L = Σ r ⊙ out, as "name count v1 v2 ..." lines, for
 * tests/oracle/torch_nn.py to recompute with PyTorch (tests/cli/nn_torch.sh). */
#include <stdio.h>
#include <stdlib.h>

#include "nn/nn.h"

static cnc_rng_t rng;

static void fill(nn_real *x, int n)
{
    for (int i = 0; i < n; i++) x[i] = (nn_real)cnc_rng_range(&rng, -1, 1);
}

static void put(FILE *f, const char *name, const nn_real *x, int n)
{
    fprintf(f, "%s %d", name, n);
    for (int i = 0; i < n; i++) fprintf(f, " %.9g", (double)x[i]);
    fprintf(f, "\n");
}

int main(int argc, char **argv)
{
    if (argc != 2) return 2;
    FILE *f = fopen(argv[1], "w");
    if (!f) return 3;
    cnc_rng_seed(&rng, 99);
    enum { B = 2, C = 6, OC = 3, I = 5, H = 4, G = 4 * H };
    nn_real inp[B * C], w[OC * C], b[OC], out[B * OC], r[B * OC];
    nn_real dinp[B * C] = {0}, dw[OC * C] = {0}, db[OC] = {0};
    fill(inp, B * C), fill(w, OC * C), fill(b, OC), fill(r, B * OC);
    nn_linear_forward(out, inp, w, b, B, C, OC);
    nn_linear_backward(dinp, dw, db, r, inp, w, B, C, OC);
    put(f, "lin_inp", inp, B * C), put(f, "lin_w", w, OC * C), put(f, "lin_b", b, OC);
    put(f, "lin_r", r, B * OC), put(f, "lin_out", out, B * OC), put(f, "lin_dinp", dinp, B * C);
    put(f, "lin_dw", dw, OC * C), put(f, "lin_db", db, OC);

    nn_real x[B * I], hp[B * H], cp[B * H], wih[G * I], whh[G * H], bih[G], bhh[G];
    nn_real h[B * H], c[B * H], cache[5 * B * H], rh[B * H], rc[B * H], scr[B * G];
    nn_real dx[B * I] = {0}, dhp[B * H] = {0}, dcp[B * H] = {0}, dwih[G * I] = {0};
    nn_real dwhh[G * H] = {0}, dbih[G] = {0}, dbhh[G] = {0};
    fill(x, B * I), fill(hp, B * H), fill(cp, B * H), fill(wih, G * I), fill(whh, G * H);
    fill(bih, G), fill(bhh, G), fill(rh, B * H), fill(rc, B * H);
    nn_lstm_forward(h, c, cache, x, hp, cp, wih, whh, bih, bhh, B, I, H);
    nn_lstm_backward(dx, dhp, dcp, dwih, dwhh, dbih, dbhh, scr, rh, rc, cache, x, hp, cp, wih, whh,
                     B, I, H);
    put(f, "x", x, B * I), put(f, "hp", hp, B * H), put(f, "cp", cp, B * H);
    put(f, "wih", wih, G * I), put(f, "whh", whh, G * H), put(f, "bih", bih, G);
    put(f, "bhh", bhh, G), put(f, "rh", rh, B * H), put(f, "rc", rc, B * H);
    put(f, "h", h, B * H), put(f, "c", c, B * H), put(f, "dx", dx, B * I);
    put(f, "dhp", dhp, B * H), put(f, "dcp", dcp, B * H), put(f, "dwih", dwih, G * I);
    put(f, "dwhh", dwhh, G * H), put(f, "dbih", dbih, G), put(f, "dbhh", dbhh, G);
    return fclose(f) == 0 ? 0 : 3;
}
