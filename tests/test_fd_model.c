/* test_fd_model.c — finite differences through the WHOLE model (issue 3 §4): encoder → LSTM →
 * every decoder → carving → L^M + L^D + L^S + L^C, in double precision (this file is built with
 * -DNN_DOUBLE) on a reduced-width configuration with a small w, at a random initialisation.
 * A sample of parameters from every part of the slab is perturbed by ±h and the central
 * difference of the total loss is compared with the analytic gradient. */
#include "gen.h"
#include "model.h"
#include "norm.h"
#include "cnc_error.h"
#include "cnc_util.h"
#include "testlib.h"

#include <stdlib.h>
#include <string.h>

/* Central differences of the total loss at N sampled parameters against the analytic gradient
 * in the slab (model_forward_backward has just filled it). */
static void fd_check(model_t *m, model_target_t *t, cnc_rng_t *rng, const char *label)
{
    size_t n = model_num_params(m);
    nn_real *p = model_params(m), *g = model_grads(m);
    nn_real *ga = malloc(n * sizeof *ga);
    memcpy(ga, g, n * sizeof *ga);
    int checked = 0, bad = 0, nonzero = 0;
    double worst = 0;
    for (int k = 0; k < (getenv("FD_N") ? atoi(getenv("FD_N")) : 100); k++) {
        size_t i = (size_t)(cnc_rng_u64(rng) % n);
        double h = 1e-6, pi = p[i];
        model_stats_t sp, sm;
        p[i] = pi + h;
        model_forward_backward(m, t, NULL, 1, &sp);
        p[i] = pi - h;
        model_forward_backward(m, t, NULL, 1, &sm);
        p[i] = pi;
        double fd = (sp.loss - sm.loss) / (2 * h);
        double err = fabs(fd - ga[i]) / fmax(1e-6, fabs(fd) + fabs(ga[i]));
        checked++;
        nonzero += fabs(ga[i]) > 1e-9;
        if (err > 1e-4 && fabs(fd - ga[i]) > 1e-8) {
            bad++;
            if (bad <= 10)
                printf("param %zu (of %zu): analytic %.10g fd %.10g\n", i, n, ga[i], fd);
        } else if (err > worst && fabs(fd) + fabs(ga[i]) > 1e-6)
            worst = err;
    }
    printf("%s: checked %d parameters (%d with nonzero gradient): worst relative error %.3g, %d disagree\n",
           label, checked, nonzero, worst, bad);
    CHECK(nonzero > checked / 3, "most sampled parameters receive gradient (%d)", nonzero);
    CHECK(bad <= checked / 50, "%d of %d gradients disagree with finite differences", bad, checked);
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
    }
    model_target_free(t);
    model_free(m);
    mesh_free(&part);
    return test_report("test_fd_model");
}
