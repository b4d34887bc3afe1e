/* trainer.c — the per-part training loop (trainer.h). */
#include "train/trainer.h"
#include "model_internal.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* ---- the planner's verdict on each inferred step ---------------------------------------------- */

typedef struct {
    model_target_t *t;
    plan_t *plan; /* NULL: judge only */
} keep_ctx_t;

/* A written plan keeps a step only if it cuts no part material, exactly against the triangles
 * (the grid cannot see a tool grazing a wall), and does not lower the training-grid IoU; a
 * step of the network's own (not a warm-start pass) must raise it: an untrained drilling
 * decoder's first guess, a hole where the part has none at a compound angle, cut nothing the
 * grid could see and cost a tool change and a cycle (the hole stage drills the part's holes).
 * A kept step is appended to the plan with the library tool of its slot. */
static int keep_step(void *ctx, const model_step_t *s)
{
    keep_ctx_t *k = ctx;
    if (!(s->iou >= s->iou_kept) || (!s->warm && !(s->iou > s->iou_kept)))
        return 0; /* a NaN IoU is no improvement either */
    if (model_target_gouge_check_on(k->t) && model_target_op_gouges(k->t, s->op)) {
        model_target_count_gouge(k->t);
        return 0;
    }
    if (k->plan) {
        const machine_op_t *op = s->op;
        CNC_TRY(plan_add_op(k->plan, op->type, op->theta[0], op->theta[1], op->radius, op->depth,
                            op->path, op->n_path));
        k->plan->ops[k->plan->n_ops - 1].tool = op->tool;
    }
    return 1;
}

int model_infer(model_t *m, model_target_t *t, plan_t *plan, model_stats_t *st)
{
    keep_ctx_t k = {t, plan};
    return model_infer_judged(m, t, keep_step, &k, st);
}

/* ---- the training loop -------------------------------------------------------------------------- */

/* One inference of the current weights: keep its plan in best if it beats the best IoU. */
static int judge(model_t *m, model_target_t *t, plan_t *best, trainer_progress_t *pr)
{
    plan_t cand = *best;
    cand.ops = NULL;
    cand.n_ops = 0;
    model_stats_t is;
    double t0 = cnc_now();
    int rc = model_infer(m, t, &cand, &is);
    if (rc == 0) {
        pr->infer_iou = is.iou;
        if (is.iou > pr->best_iou) {
            pr->best_iou = is.iou;
            pr->best_ops = cand.n_ops;
            plan_take_ops(best, &cand);
        }
    }
    plan_free(&cand);
    pr->infer_seconds = fmax(pr->infer_seconds, cnc_now() - t0);
    return rc;
}

void trainer_curve_header(FILE *curve)
{
    fprintf(curve, "iter,seconds,loss,loss_m,loss_d,loss_s,loss_c,train_iou,n_mill,n_drill,"
                   "infer_iou,best_iou\n");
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
    /* the deadline: the earlier of o->deadline and t0 + o->seconds (--iters wins over both) */
    double deadline = 0;
    if (o->iters <= 0) {
        if (o->seconds > 0)
            deadline = t0 + o->seconds;
        if (o->deadline > 0 && (deadline == 0 || o->deadline < deadline))
            deadline = o->deadline;
    }
    double span = deadline > 0 ? deadline - t0 : 0; /* for the w schedule */
    if (o->curve)
        trainer_curve_header(o->curve);
    int rc = 0, judged = 0; /* judged: the current weights have had their inference */
    /* The first inference carves each warm-start step once (its corrections are zero); one
     * after a training step carves it twice (judge_prior): until one is measured, the
     * deadline checks take twice the first. */
    int infer_measured = 0;
    for (long it = 0;; it++) {
        if (o->iters > 0 && it >= o->iters)
            break;
        if (o->iters <= 0 && deadline <= 0)
            break; /* no budget: the initial inference only */
        /* no time left for even this iteration's inference: the one after the loop judges the
         * weights (the previous step was only started if both fitted) */
        const double infer_est = pr->infer_seconds * (infer_measured ? 1 : 2);
        if (deadline > 0 && it > 0 && cnc_now() + infer_est > deadline) {
            pr->cut = 1;
            pr->next_estimate = infer_est + pr->step_seconds;
            break;
        }
        if (o->stop && *o->stop) {
            rc = CNC_EINTR;
            break;
        }
        /* inference first, so iteration 0 judges the initial model too (with a warm start,
         * the roughing plan: it always runs, else there would be no plan) */
        if (it % every == 0) {
            if ((rc = judge(m, t, best, pr)) < 0)
                break;
            judged = 1;
            infer_measured = it > 0;
            if (it == 0)
                pr->first_iou = pr->infer_iou;
            if (it == 0 && o->first && (rc = plan_copy(best, o->first)) < 0)
                break;
        }
        /* the budget: no step starts that (as long as the slowest so far, or before the first,
         * its estimate) would end, with the inference after it, past the deadline */
        if (deadline > 0) {
            double est = pr->step_seconds > 0
                             ? pr->step_seconds
                             : (o->step_estimate > 0 ? o->step_estimate
                                                     : TRAINER_STEP_PER_INFER * pr->infer_seconds);
            const double ie = pr->infer_seconds * (infer_measured ? 1 : 2);
            if (cnc_now() + est + ie > deadline) {
                pr->cut = 1;
                pr->next_estimate = est + ie;
                break;
            }
        }
        if (o->w_start > 0) { /* coarse-to-fine: a smooth σ first, the paper's w at the end */
            double frac = o->iters > 0 ? (double)it / (double)o->iters
                                       : (cnc_now() - t0) / (span > 0 ? span : 1);
            frac = frac > 1 ? 1 : frac;
            double w1 = model_config(m)->w;
            model_target_set_w(t, o->w_start * pow(w1 / o->w_start, frac));
        }
        double ts = cnc_now();
        rc = model_forward_backward(m, t, &rng, 0, &pr->train);
        if (rc < 0)
            break;
        model_update(m);
        judged = 0;
        pr->step_seconds = fmax(pr->step_seconds, cnc_now() - ts);
        pr->iter = it + 1;
        pr->seconds = cnc_now() - t0;
        if (o->iters > 0)
            pr->eta = pr->seconds / pr->iter * (o->iters - pr->iter);
        else if (deadline > 0)
            pr->eta = fmax(0, deadline - cnc_now());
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
    /* an interrupt that came while the loop was ending for another reason (the budget, the
     * iterations) is still an interrupt: exit 130, as documented (train.sh under make asan on
     * a loaded machine had the budget's break first and exit 0) */
    if (rc == 0 && o->stop && *o->stop)
        rc = CNC_EINTR;
    /* a last inference, so the final weights are judged too (unless they just were) */
    if ((rc == 0 || rc == CNC_EINTR) && !judged) {
        (void)judge(m, t, best, pr); /* a failure keeps the best plan so far */
    }
    pr->seconds = cnc_now() - t0;
    return rc;
}
