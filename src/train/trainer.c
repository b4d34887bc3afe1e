/* trainer.c — the per-part training loop (trainer.h). */
#include "trainer.h"
#include "cnc_error.h"
#include "cnc_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Replace best's operations by those of src (both share normalisation, stock and tools). */
static void plan_take_ops(plan_t *best, plan_t *src)
{
    for (int i = 0; i < best->n_ops; i++)
        free(best->ops[i].path);
    free(best->ops);
    best->ops = src->ops;
    best->n_ops = src->n_ops;
    src->ops = NULL;
    src->n_ops = 0;
}

int trainer_fit(model_t *m, model_target_t *t, plan_t *best, const trainer_opts_t *o,
                trainer_progress_t *pr)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, o->seed);
    memset(pr, 0, sizeof *pr);
    pr->best_iou = -1;
    pr->eta = -1;
    int every = o->eval_every > 0 ? o->eval_every : 1;
    double t0 = cnc_now();
    if (o->curve)
        fprintf(o->curve, "iter,seconds,loss,loss_m,loss_d,loss_s,loss_c,train_iou,n_mill,n_drill,"
                          "infer_iou,best_iou\n");
    int rc = 0;
    double slowest = 0, t_it = t0;
    for (long it = 0;; it++) {
        if (o->iters > 0 && it >= o->iters)
            break;
        /* the budget: stop when the next iteration (as long as the slowest so far) would end
         * past it, so that --time bounds the run, not just the start of its last iteration */
        if (o->iters <= 0 && o->seconds > 0 && cnc_now() - t0 + (it ? slowest : 0) >= o->seconds)
            break;
        if (o->iters <= 0 && o->seconds <= 0)
            break;
        if (o->stop && *o->stop) {
            rc = CNC_EINTR;
            break;
        }
        /* inference first, so iteration 0 judges the initial model too */
        if (it % every == 0) {
            plan_t cand = *best;
            cand.ops = NULL;
            cand.n_ops = 0;
            model_stats_t is;
            rc = model_infer(m, t, &cand, &is);
            if (rc < 0) {
                plan_free(&cand);
                break;
            }
            pr->infer_iou = is.iou;
            if (is.iou > pr->best_iou) {
                pr->best_iou = is.iou;
                pr->best_ops = cand.n_ops;
                plan_take_ops(best, &cand);
            }
            for (int i = 0; i < cand.n_ops; i++)
                free(cand.ops[i].path);
            free(cand.ops);
        }
        if (o->w_start > 0) { /* coarse-to-fine: a smooth σ first, the paper's w at the end */
            double frac = o->iters > 0 ? (double)it / (double)o->iters
                                       : (cnc_now() - t0) / (o->seconds > 0 ? o->seconds : 1);
            frac = frac > 1 ? 1 : frac;
            double w1 = model_config(m)->w;
            model_target_set_w(t, o->w_start * pow(w1 / o->w_start, frac));
        }
        rc = model_forward_backward(m, t, &rng, 0, &pr->train);
        if (rc < 0)
            break;
        model_update(m);
        pr->iter = it + 1;
        pr->seconds = cnc_now() - t0;
        slowest = fmax(slowest, cnc_now() - t_it);
        t_it = cnc_now();
        if (o->iters > 0)
            pr->eta = pr->seconds / pr->iter * (o->iters - pr->iter);
        else if (o->seconds > 0)
            pr->eta = o->seconds - pr->seconds;
        const model_stats_t *s = &pr->train;
        if (o->curve)
            fprintf(o->curve, "%ld,%.3f,%.6g,%.6g,%.6g,%.6g,%.6g,%.6f,%d,%d,%.6f,%.6f\n", pr->iter,
                    pr->seconds, s->loss, s->lm, s->ld, s->ls, s->lc, s->iou, s->n_mill,
                    s->n_drill, pr->infer_iou, pr->best_iou);
        if (o->curve)
            fflush(o->curve); /* so that the curve can be watched while training runs */
        if (o->progress)
            o->progress(o->ctx, pr);
    }
    /* a last inference, so the final weights are judged too */
    if (rc == 0 || rc == CNC_EINTR) {
        plan_t cand = *best;
        cand.ops = NULL;
        cand.n_ops = 0;
        model_stats_t is;
        if (model_infer(m, t, &cand, &is) == 0 && is.iou > pr->best_iou) {
            pr->best_iou = is.iou;
            pr->best_ops = cand.n_ops;
            plan_take_ops(best, &cand);
        }
        plan_free(&cand);
    }
    pr->seconds = cnc_now() - t0;
    return rc;
}
