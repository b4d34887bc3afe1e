/* encoder_timing.c — times the CAPRI-Net encoder at the paper's configuration (64³, widths
 * 32 64 128 256 256): oneDNN forward and backward (data + weights, no input gradient, as in
 * training) and, optionally, the naive kernels once. Not part of `make bench` (the lead's
 * tests/bench/bench.c); build and run by hand:
 *   make B=build-x build-x/libcncnet.a
 *   cc -std=c11 -D_POSIX_C_SOURCE=200809L -O2 -fopenmp -Iinclude -o /tmp/enc_timing \
 *      tests/bench/encoder_timing.c build-x/libcncnet.a -ldnnl -lopenblas -lOpenMeshTools \
 *      -lOpenMeshCore -lcjson -lstdc++ -lm
 *   OMP_NUM_THREADS=2 /tmp/enc_timing REPS NAIVE(0/1) WEIGHT_CACHE(0/1)
 * Process CPU time is printed beside wall time: on a shared machine the single-thread CPU
 * time is the figure that survives other processes' load. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "cnc_error.h"
#include "cnc_util.h"
#include "encoder.h"
#include "nn.h"

/* CPU time of this process: with one thread, immune to other processes' preemption */
static double cpu_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static void naive_fwd(const encoder_config_t *c, const encoder_params_t *p, const nn_real *vox,
                      nn_real *acts)
{
    const nn_real *x = vox;
    nn_real *y = acts;
    int cin = 1, e = c->res;
    for (int l = 0; l < 5; l++) {
        int K = l < 4 ? 4 : e, s = l < 4 ? 2 : 1, pad = l < 4 ? 1 : 0;
        int eo = (e + 2 * pad - K) / s + 1;
        nn_conv3d_forward_naive(y, x, p->w[l], p->b[l], 1, cin, e, e, e, c->width[l], K, s, pad);
        size_t n = (size_t)c->width[l] * eo * eo * eo;
        for (size_t i = 0; i < n; i++)
            if (y[i] < 0) y[i] *= 0.01f;
        x = y, y += n, cin = c->width[l], e = eo;
    }
}

static void naive_bwd(const encoder_config_t *c, const encoder_params_t *p, encoder_params_t *g,
                      const nn_real *vox, const nn_real *acts, nn_real *b1, nn_real *b2)
{
    /* backward with the leaky handled like the encoder; inputs of each layer from acts */
    const nn_real *ins[5];
    int cins[5], es[5];
    const nn_real *x = vox;
    const nn_real *y = acts;
    int cin = 1, e = c->res;
    size_t outn[5];
    const nn_real *outs[5];
    for (int l = 0; l < 5; l++) {
        int K = l < 4 ? 4 : e, s = l < 4 ? 2 : 1, pad = l < 4 ? 1 : 0;
        int eo = (e + 2 * pad - K) / s + 1;
        ins[l] = x, cins[l] = cin, es[l] = e;
        outn[l] = (size_t)c->width[l] * eo * eo * eo;
        outs[l] = y;
        x = y, y += outn[l], cin = c->width[l], e = eo;
    }
    for (size_t i = 0; i < 256; i++) b1[i] = 1;
    for (int l = 4; l >= 0; l--) {
        for (size_t i = 0; i < outn[l]; i++) b2[i] = outs[l][i] > 0 ? b1[i] : 0.01f * b1[i];
        int K = l < 4 ? 4 : es[l], s = l < 4 ? 2 : 1, pad = l < 4 ? 1 : 0;
        if (l > 0) memset(b1, 0, (size_t)cins[l] * es[l] * es[l] * es[l] * sizeof *b1);
        nn_conv3d_backward_naive(l > 0 ? b1 : NULL, g->w[l], g->b[l], b2, ins[l], p->w[l], 1,
                                 cins[l], es[l], es[l], es[l], c->width[l], K, s, pad);
    }
}

int main(int argc, char **argv)
{
    int reps = argc > 1 ? atoi(argv[1]) : 20, do_naive = argc > 2 ? atoi(argv[2]) : 1;
    encoder_config_t cfg;
    encoder_config_default(&cfg);
    encoder_t *e = encoder_new(&cfg);
    if (!e) { fprintf(stderr, "%s\n", cnc_last_error()); return 1; }
    size_t np = encoder_num_params(&cfg), na = encoder_num_acts(&cfg), nv = 64 * 64 * 64;
    nn_real *slab = calloc(np, sizeof *slab), *gslab = calloc(np, sizeof *gslab);
    nn_real *acts = calloc(na, sizeof *acts), *vox = calloc(nv, sizeof *vox);
    nn_real feat[256], dfeat[256];
    encoder_params_t p, g;
    encoder_point_params(&p, &cfg, slab);
    encoder_point_params(&g, &cfg, gslab);
    cnc_rng_t r;
    cnc_rng_seed(&r, 1);
    encoder_init_params(&p, &cfg, &r);
    for (size_t i = 0; i < nv; i++) vox[i] = cnc_rng_uniform(&r) < 0.4;
    for (int i = 0; i < 256; i++) dfeat[i] = 1;
    if (argc > 3 && atoi(argv[3]))
        encoder_cache_weights(e, 1);
    encoder_forward(e, &p, vox, feat, acts); /* warm-up (JIT, first touch) */
    encoder_backward(e, &p, dfeat, &g, NULL, acts);
    double fmin = 1e9, bmin = 1e9, fsum = 0, bsum = 0, cf = 1e9, cb = 1e9;
    for (int k = 0; k < reps; k++) {
        double c0 = cpu_now(), t0 = cnc_now();
        encoder_forward(e, &p, vox, feat, acts);
        double c1 = cpu_now(), t1 = cnc_now();
        encoder_backward(e, &p, dfeat, &g, NULL, acts);
        double c2 = cpu_now(), t2 = cnc_now();
        cf = c1 - c0 < cf ? c1 - c0 : cf;
        cb = c2 - c1 < cb ? c2 - c1 : cb;
        fmin = t1 - t0 < fmin ? t1 - t0 : fmin;
        bmin = t2 - t1 < bmin ? t2 - t1 : bmin;
        fsum += t1 - t0, bsum += t2 - t1;
    }
    printf("oneDNN encoder 64^3: forward min %.1f ms mean %.1f ms; backward (data+weights) min %.1f ms mean %.1f ms\n",
           fmin * 1e3, fsum / reps * 1e3, bmin * 1e3, bsum / reps * 1e3);
    printf("  process CPU time (all threads): forward min %.1f ms, backward min %.1f ms\n", cf * 1e3,
           cb * 1e3);
    if (do_naive) {
        nn_real *b1 = calloc(1 << 21, sizeof *b1), *b2 = calloc(1 << 21, sizeof *b2);
        double c0 = cpu_now(), t0 = cnc_now();
        naive_fwd(&cfg, &p, vox, acts + nv);
        double c1 = cpu_now(), t1 = cnc_now();
        naive_bwd(&cfg, &p, &g, vox, acts + nv, b1, b2);
        double c2 = cpu_now(), t2 = cnc_now();
        printf("naive encoder 64^3: forward %.1f ms (CPU %.1f); backward %.1f ms (CPU %.1f)\n",
               (t1 - t0) * 1e3, (c1 - c0) * 1e3, (t2 - t1) * 1e3, (c2 - c1) * 1e3);
        free(b1), free(b2);
    }
    free(slab), free(gslab), free(acts), free(vox);
    encoder_free(e);
    return 0;
}
