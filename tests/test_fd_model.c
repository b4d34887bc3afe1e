/* test_fd_model.c — finite differences through the WHOLE model (docs/training.md, "Checked by
 * finite differences"): encoder → LSTM → every decoder → carving → L^M + L^D + L^S + L^C
 * (eqs. 10–14), in double precision (this file is built with -DNN_DOUBLE) on a reduced-width
 * configuration with a small w, at a random initialisation. Parameters from every block of the
 * slab are perturbed by ±h and the central difference of the total loss is compared with the
 * analytic gradient. FD_N: random parameters per block besides its first and last (2);
 * FD_VERBOSE: a line per block; FD_H: the step h (1e-6). */
#include "gen/gen.h"
#include "train/model.h"
#include "voxel/norm.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "testlib.h"

#include <stdlib.h>
#include <string.h>

/* The central difference of the total loss at parameter i (the loss is evaluated without a
 * backward, so the analytic gradient in ga stays as it was). */
static double fd_at(model_t *m, model_target_t *t, size_t i)
{
    nn_real *p = model_params(m);
    double h = getenv("FD_H") ? atof(getenv("FD_H")) : 1e-6, pi = p[i];
    model_stats_t sp, sm;
    p[i] = pi + h;
    model_forward_backward(m, t, NULL, 1, &sp);
    p[i] = pi - h;
    model_forward_backward(m, t, NULL, 1, &sm);
    p[i] = pi;
    return (sp.loss - sm.loss) / (2 * h);
}

/* Central differences against the analytic gradient (model_forward_backward has just filled the
 * gradient slab) at parameters of EVERY block of the slab (model_param_blocks): the first and
 * the last of each block, FD_N (default 2) more drawn at random inside it and the one with the
 * largest analytic gradient, so that a wrong gradient in a small block (a bias, an output layer)
 * cannot hide. No disagreement is allowed: a pair agrees when the relative error is at most 1e-4
 * or the absolute one at most 1e-8 (gradients near zero, where the ±h difference of a loss of
 * about 5 is at the level of rounding; the encoder's gradients, about 1e-6, often agree only so).
 *
 * Where the loss is not differentiable: the stop rule is a step function (fixed_steps avoids
 * it); the ROI volumes fed to the encoder are binary (csg_roi) and taken as data, which is exact
 * wherever ±h flips no cell, and the carving's min/max (docs/training.md, "Subgradients") has
 * kinks: h = 1e-6 crosses none here (FD_H=1e-4 does, and the encoder's blocks then disagree);
 * the machine's depth clamp (model_limits_t) is off. */
static void fd_check(model_t *m, model_target_t *t, cnc_rng_t *rng, const char *label)
{
    size_t n = model_num_params(m);
    nn_real *g = model_grads(m);
    nn_real *ga = malloc(n * sizeof *ga);
    memcpy(ga, g, n * sizeof *ga);
    int nb = model_param_blocks(m, NULL, 0);
    model_block_t *b = malloc((size_t)nb * sizeof *b);
    CHECK(b && model_param_blocks(m, b, nb) == nb, "model_param_blocks");
    if (!b) {
        free(ga);
        return;
    }
    /* the blocks tile the slab: in order, without gaps or overlaps */
    size_t end = 0;
    for (int k = 0; k < nb; k++) {
        CHECK(b[k].offset == end && b[k].count > 0, "block %s at %zu (expected %zu)", b[k].name,
              b[k].offset, end);
        end = b[k].offset + b[k].count;
    }
    CHECK(end == n, "the blocks cover %zu of %zu parameters", end, n);
    int n_rand = getenv("FD_N") ? atoi(getenv("FD_N")) : 2;
    int checked = 0, bad = 0, nonzero = 0;
    double worst = 0;
    size_t *idx = malloc((size_t)(3 + (n_rand > 0 ? n_rand : 0)) * sizeof *idx);
    CHECK(idx != NULL, "malloc");
    for (int k = 0; k < nb; k++) {
        /* the block's first and last parameters, distinct random ones from inside it, and the
         * one with the largest analytic gradient (so that a block whose sampled parameters all
         * happen to get none, e.g. kernel taps that only ever see padding, is still checked
         * where it gets some) */
        size_t cnt = b[k].count, rmax = 0;
        const nn_real *gb = ga + b[k].offset;
        for (size_t r = 1; r < cnt; r++)
            if (fabs(gb[r]) > fabs(gb[rmax]))
                rmax = r;
        int ni = 0;
        if (cnt <= (size_t)(2 + n_rand)) {
            for (size_t r = 0; r < cnt; r++)
                idx[ni++] = r;
        } else {
            idx[ni++] = 0;
            idx[ni++] = cnt - 1;
            while (ni < 2 + n_rand) {
                size_t r = 1 + (size_t)(cnc_rng_u64(rng) % (cnt - 2)), d = 2;
                while (d < (size_t)ni && idx[d] != r)
                    d++;
                if (d == (size_t)ni)
                    idx[ni++] = r;
            }
            int d = 0;
            while (d < ni && idx[d] != rmax)
                d++;
            if (d == ni)
                idx[ni++] = rmax;
        }
        int bchecked = 0, bnonzero = 0, bbad = 0, babs = 0;
        double bworst = 0, bmax = 0;
        for (int j = 0; j < ni; j++) {
            size_t r = idx[j], i = b[k].offset + r;
            double fd = fd_at(m, t, i);
            double err = fabs(fd - ga[i]) / fmax(1e-6, fabs(fd) + fabs(ga[i]));
            bchecked++;
            bnonzero += fabs(ga[i]) > 1e-9;
            bmax = fmax(bmax, fabs(ga[i]));
            if (err > 1e-4 && fabs(fd - ga[i]) > 1e-8) {
                bbad++;
                printf("  %s[%zu] (parameter %zu): analytic %.10g fd %.10g\n", b[k].name, r, i,
                       ga[i], fd);
            } else {
                babs += err > 1e-4; /* agreed within 1e-8 only */
                if (err > bworst && fabs(fd) + fabs(ga[i]) > 1e-6)
                    bworst = err;
            }
        }
        if (getenv("FD_VERBOSE") || bbad)
            printf("  %-28s %5zu: %d checked, %d nonzero (max |g| %.2g), worst %.3g, %d within 1e-8 only, %d disagree\n",
                   b[k].name, b[k].count, bchecked, bnonzero, bmax, bworst, babs, bbad);
        checked += bchecked;
        nonzero += bnonzero;
        bad += bbad;
        worst = fmax(worst, bworst);
    }
    printf("%s: %d blocks, checked %d parameters (%d with nonzero gradient): worst relative error %.3g, %d disagree\n",
           label, nb, checked, nonzero, worst, bad);
    CHECK(nonzero > checked / 3, "most sampled parameters receive gradient (%d)", nonzero);
    CHECK(bad == 0, "%d of %d gradients disagree with finite differences", bad, checked);
    free(idx);
    free(b);
    free(ga);
}

int main(void)
{
    model_config_t c;
    model_config_default(&c);
    c.enc.res = 16;
    int widths[5] = {2, 3, 3, 4, 4};
    memcpy(c.enc.width, widths, sizeof widths);
    c.hidden = 5;
    c.head_width = 6;
    c.n_res = 2;
    c.n_path = 4;
    c.max_mill = 2;
    c.max_drill = 1;
    c.fixed_steps = 1; /* the stop rule is a step function of the parameters */
    c.w = 6;           /* smooth σ so that ±h differences are accurate */
    c.chamfer_points = 0;
    if (getenv("FD_TERMS")) { const char *e = getenv("FD_TERMS"); c.loss_m = !!strchr(e, 'M'); c.loss_d = !!strchr(e, 'D'); c.loss_s = !!strchr(e, 'S'); c.loss_c = !!strchr(e, 'C'); }
    if (getenv("FD_NOROT")) c.use_rot = 0;
    if (getenv("FD_NODRILL")) c.use_drill = 0;
    model_t *m = model_new(&c, 11);
    CHECK(m != NULL, "model_new: %s", cnc_last_error());
    if (!m)
        return test_report("test_fd_model");
    /* the part: a stepped block, normalised */
    mesh_t part = {0};
    CHECK(gen_part("step", 2, &part) == 0, "gen");
    norm_t nm;
    norm_from_mesh(&part, &nm);
    norm_mesh_to_unit(&nm, &part);
    model_target_t *t = model_target_new(m, &part, nm.half);
    CHECK(t != NULL, "target: %s", cnc_last_error());
    size_t n = model_num_params(m);
    nn_real *p = model_params(m);
    /* small random perturbation of the zero-initialised blocks so every path carries gradient */
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 5);
    for (size_t i = 0; i < n; i++)
        p[i] += 0.05 * (cnc_rng_uniform(&rng) - 0.5);
    model_stats_t st;
    CHECK(model_forward_backward(m, t, NULL, 0, &st) == 0, "forward/backward: %s", cnc_last_error());
    printf("params %zu, loss %.6f (M %.4f D %.4f S %.4f C %.4f), %d + %d steps\n", n, st.loss, st.lm,
           st.ld, st.ls, st.lc, st.n_mill, st.n_drill);
    CHECK(st.n_mill == 2 && st.n_drill == 1, "fixed steps");
    CHECK(st.lm > 0 && st.ls >= 0 && st.lc > 0, "the loss terms are live");
    fd_check(m, t, &rng, "from scratch");
    /* a warm start (rough.h): two milling passes the heads' outputs are added to; the gradients
     * are the same functions of the parameters, only the operating point moves */
    {
        double pa[8] = {-0.2, -0.1, -0.05, 0.0, 0.05, 0.05, 0.15, 0.1};
        double pb[8] = {0.1, -0.2, 0.1, -0.1, 0.12, 0.0, 0.1, 0.15};
        machine_op_t pr[2];
        memset(pr, 0, sizeof pr);
        for (int k = 0; k < 2; k++) {
            pr[k].type = MACHINE_OP_MILL;
            pr[k].theta[0] = k ? M_PI / 2 : 0;
            pr[k].radius = c.mill_radii[k];
            pr[k].depth = k ? 0.05 : 0.1;
            pr[k].n_path = 4;
            pr[k].path = k ? pb : pa;
            machine_op_update_rotation(&pr[k]);
        }
        int slots[2] = {0, 1};
        CHECK(model_target_set_prior(t, m, pr, slots, 2) == 0, "prior: %s", cnc_last_error());
        CHECK(model_forward_backward(m, t, NULL, 0, &st) == 0, "forward/backward: %s",
              cnc_last_error());
        CHECK(st.n_mill == 2 && st.n_drill == 1, "warm-start steps");
        fd_check(m, t, &rng, "warm start");
        /* and a drilling warm start (rough_drill_priors): the drill's rotation, position and
         * depth are the prior's plus the drilling heads' outputs, its tool favoured */
        if (c.use_drill) {
            double xy[2] = {0.08, -0.05};
            machine_op_t dp;
            memset(&dp, 0, sizeof dp);
            dp.type = MACHINE_OP_DRILL;
            dp.theta[1] = 0.3;
            dp.radius = c.drill_radii[2];
            dp.depth = 0.02;
            dp.n_path = 1;
            dp.path = xy;
            machine_op_update_rotation(&dp);
            int ds = 2;
            CHECK(model_target_set_drill_prior(t, m, &dp, &ds, 1) == 0, "drill prior: %s",
                  cnc_last_error());
            CHECK(model_forward_backward(m, t, NULL, 0, &st) == 0, "forward/backward: %s",
                  cnc_last_error());
            CHECK(st.n_mill == 2 && st.n_drill == 1 && st.ld > 0, "drilling warm-start steps");
            fd_check(m, t, &rng, "drilling warm start");
            /* a part without holes: no drilling step at all */
            CHECK(model_target_set_drill_prior(t, m, NULL, NULL, 0) == 0, "no drill prior");
            CHECK(model_forward_backward(m, t, NULL, 0, &st) == 0 && st.n_drill == 0,
                  "no drilling step without a hole (%d)", st.n_drill);
            /* more drills than drilling steps is refused */
            machine_op_t two[2] = {dp, dp};
            int ds2[2] = {2, 2};
            CHECK(model_target_set_drill_prior(t, m, two, ds2, 2) == CNC_EINVAL,
                  "two drills for one drilling step refused");
        }
    }
    model_target_free(t);
    model_free(m);
    mesh_free(&part);
    return test_report("test_fd_model");
}
