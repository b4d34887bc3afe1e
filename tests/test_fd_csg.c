/* test_fd_csg.c — finite-difference check of the differentiable carving and of every loss term
 * (csg.h): L^M, L^D, L^S, L^C with respect to every parameter of every operation (rotation
 * angles, radius, depth, path points), in double precision with a small w (smooth σ) so the
 * central differences are accurate, at random parameters away from the min/max kinks. */
#include "train/csg.h"
#include "util/cnc_util.h"
#include "testlib.h"

#include <stdlib.h>
#include <string.h>

#define NOPS 3
#define NP 5

static double *pts;
static float *labels;
static size_t npts;
static const double HALF[3] = {0.3, 0.2, 0.1};

typedef struct {
    machine_op_t op[NOPS];
    double path[NOPS][2 * NP];
} ops_t;

static void set_ops(ops_t *o, const double *x)
{
    /* x: per op theta(2), radius, depth, path(2 NP) */
    for (int s = 0; s < NOPS; s++) {
        const double *v = x + s * (4 + 2 * NP);
        machine_op_t *op = &o->op[s];
        memset(op, 0, sizeof *op);
        op->type = s == NOPS - 1 ? MACHINE_OP_DRILL : MACHINE_OP_MILL;
        op->theta[0] = v[0];
        op->theta[1] = v[1];
        op->radius = v[2];
        op->depth = v[3];
        op->n_path = op->type == MACHINE_OP_DRILL ? 1 : NP;
        memcpy(o->path[s], v + 4, sizeof o->path[s]);
        op->path = o->path[s];
        machine_op_update_rotation(op);
    }
}

/* Total loss and (optionally) its gradient with respect to x. */
static double total(csg_t *c, const double *x, double *gx)
{
    ops_t o;
    set_ops(&o, x);
    csg_reset(c);
    csg_grad_t g[NOPS];
    double gp[NOPS][2 * NP];
    memset(gp, 0, sizeof gp);
    for (int s = 0; s < NOPS; s++) {
        memset(&g[s], 0, sizeof g[s]);
        g[s].path = gp[s];
    }
    double L = 0;
    for (int s = 0; s < NOPS; s++) {
        csg_step_t st;
        /* all three step terms into one gradient per op: L = Σ (L^S + L^D + L^C) + L^M */
        csg_apply(c, s, &o.op[s], &st, &g[s], &g[s], &g[s]);
        L += st.ls + st.ld + st.lc;
        if (s == NOPS - 2) /* L^M after the milling steps */
            L += csg_loss_mill(c, o.op, g, 1.0);
    }
    if (gx)
        for (int s = 0; s < NOPS; s++) {
            double *v = gx + s * (4 + 2 * NP);
            v[0] = g[s].theta[0];
            v[1] = g[s].theta[1];
            v[2] = g[s].radius;
            v[3] = g[s].depth;
            for (int k = 0; k < 2 * NP; k++)
                v[4 + k] = gp[s][k];
        }
    return L;
}

int main(void)
{
    /* 14 x 10 x 6 points over the stock; the target is a stepped block */
    int nx = 14, ny = 10, nz = 6;
    npts = (size_t)nx * ny * nz;
    pts = malloc(npts * 3 * sizeof *pts);
    labels = malloc(npts * sizeof *labels);
    size_t i = 0;
    for (int a = 0; a < nx; a++)
        for (int b = 0; b < ny; b++)
            for (int k = 0; k < nz; k++, i++) {
                double p[3] = {-HALF[0] + (a + 0.5) * 2 * HALF[0] / nx,
                               -HALF[1] + (b + 0.5) * 2 * HALF[1] / ny,
                               -HALF[2] + (k + 0.5) * 2 * HALF[2] / nz};
                memcpy(pts + 3 * i, p, sizeof p);
                int in = p[2] < 0.0 || (p[0] < 0.05 && p[2] < 0.06);
                labels[i] = in ? -1.0f : 1.0f;
            }
    csg_config_t cfg = {.w = 8, .chamfer_points = 0};
    csg_t *c = csg_new(pts, labels, npts, HALF, &cfg);
    CHECK(c != NULL, "csg_new");
    int nx_ = NOPS * (4 + 2 * NP);
    double x[NOPS * (4 + 2 * NP)], g[NOPS * (4 + 2 * NP)], gtmp[NOPS * (4 + 2 * NP)];
    cnc_rng_t rng;
    int bad = 0, checked = 0;
    double worst = 0;
    for (int trial = 0; trial < 4; trial++) {
        cnc_rng_seed(&rng, 100 + trial);
        for (int s = 0; s < NOPS; s++) {
            double *v = x + s * (4 + 2 * NP);
            v[0] = cnc_rng_range(&rng, -0.6, 0.6);
            v[1] = cnc_rng_range(&rng, -0.6, 0.6);
            v[2] = cnc_rng_range(&rng, 0.05, 0.1);
            v[3] = cnc_rng_range(&rng, -0.05, 0.08);
            for (int k = 0; k < 2 * NP; k++)
                v[4 + k] = cnc_rng_range(&rng, -0.25, 0.25);
        }
        total(c, x, g);
        for (int k = 0; k < nx_; k++) {
            if (k % (4 + 2 * NP) >= 6 && k / (4 + 2 * NP) == NOPS - 1)
                continue; /* the drill uses only its first path point */
            double h = 1e-6, xk = x[k];
            x[k] = xk + h;
            double lp = total(c, x, gtmp);
            x[k] = xk - h;
            double lm = total(c, x, gtmp);
            x[k] = xk;
            double fd = (lp - lm) / (2 * h);
            double err = fabs(fd - g[k]) / fmax(1e-3, fabs(fd) + fabs(g[k]));
            checked++;
            if (err > 1e-4) {
                bad++;
                printf("trial %d param %d: analytic %.9g fd %.9g (rel %.2g)\n", trial, k, g[k], fd, err);
            } else if (err > worst)
                worst = err;
        }
    }
    printf("checked %d gradients, worst agreeing relative error %.3g, %d disagree\n", checked, worst, bad);
    /* a kink can fall inside ±h for a handful of parameters; more than that is a bug */
    CHECK(bad <= checked / 50, "%d of %d gradients disagree with finite differences", bad, checked);
    /* the loss terms are not trivially zero */
    csg_reset(c);
    ops_t o;
    set_ops(&o, x);
    csg_step_t st;
    csg_apply(c, 0, &o.op[0], &st, NULL, NULL, NULL);
    CHECK(st.changed > 0, "the first op carves something");
    csg_free(c);
    free(pts);
    free(labels);
    return test_report("test_fd_csg");
}
