/* pretrain.c — pretraining over a corpus, data-parallel over ranks (pretrain.h). */
#include "train/pretrain.h"
#include "mesh/mesh.h"
#include "plan/rough.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "voxel/norm.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* One part of this rank's shard: its roughing plan, made on the first visit. */
typedef struct {
    const char *path;
    int rough_done;
    machine_op_t *ops;
    int *slots, n_ops;
    machine_op_t *dops; /* the drilling warm start: one drill per hole (rough_drill_priors) */
    int *dslots, n_dops, drill_done;
} part_t;

/* The step's numbers summed over the parts and then over the ranks (one small all-reduce). */
enum { S_LOSS, S_LM, S_LD, S_LS, S_LC, S_IOU, S_NMILL, S_NDRILL, S_PARTS, S_FAIL, S_SIG, S_TIME,
       S_N };

typedef struct {
    model_t *m;
    dist_t *d;
    const pretrain_opts_t *o;
    part_t *parts;        /* this rank's shard */
    int n_parts;
    int *perm;            /* the shard's order in the current epoch */
    long perm_epoch;
    nn_real *acc;         /* the batch's summed gradient (batch > 1) */
    model_block_t *blocks;
    int n_blocks;
    int block_group[1024];
    pretrain_progress_t pr;
} pt_t;

/* The shard's order in epoch e: a seeded Fisher–Yates shuffle, a function of (seed, rank, e)
 * only, so that a resumed run takes the parts a continuous one would have taken. */
static void shard_order(pt_t *p, long e)
{
    cnc_rng_t r;
    cnc_rng_seed(&r, p->o->seed ^ (0x9e3779b97f4a7c15ULL * (uint64_t)(dist_rank(p->d) + 1)) ^
                         (0xd1b54a32d192ed03ULL * (uint64_t)(e + 1)));
    for (int i = 0; i < p->n_parts; i++)
        p->perm[i] = i;
    for (int i = p->n_parts - 1; i > 0; i--) {
        int j = cnc_rng_int(&r, 0, i), t = p->perm[i];
        p->perm[i] = p->perm[j];
        p->perm[j] = t;
    }
    p->perm_epoch = e;
}

/* Group a block name into its layer: "encoder.conv_1", "lstm.0", or the decoder ("mill_xy"). */
static void group_key(const char *name, char *key, size_t n)
{
    int keep = !strncmp(name, "encoder.", 8) || !strncmp(name, "lstm.", 5) ? 2 : 1;
    size_t i = 0;
    for (int dots = 0; name[i] && i + 1 < n; i++) {
        if (name[i] == '.' && ++dots == keep)
            break;
        key[i] = name[i];
    }
    key[i] = 0;
}

static int setup_groups(pt_t *p)
{
    static char names[PRETRAIN_MAX_GROUPS][48];
    p->n_blocks = model_param_blocks(p->m, NULL, 0);
    CNC_CHECK(p->n_blocks <= (int)(sizeof p->block_group / sizeof p->block_group[0]),
              CNC_EINTERNAL, "pretrain: %d parameter blocks", p->n_blocks);
    if (!(p->blocks = cnc_calloc((size_t)p->n_blocks, sizeof *p->blocks)))
        return CNC_ENOMEM;
    model_param_blocks(p->m, p->blocks, p->n_blocks);
    int ng = 0;
    for (int b = 0; b < p->n_blocks; b++) {
        char key[48];
        group_key(p->blocks[b].name, key, sizeof key);
        int g = 0;
        while (g < ng && strcmp(names[g], key))
            g++;
        if (g == ng) {
            CNC_CHECK(ng < PRETRAIN_MAX_GROUPS, CNC_EINTERNAL, "pretrain: over %d groups",
                      PRETRAIN_MAX_GROUPS);
            snprintf(names[ng++], sizeof names[0], "%s", key);
        }
        p->block_group[b] = g;
    }
    p->pr.n_groups = ng;
    for (int g = 0; g < ng; g++)
        p->pr.group_name[g] = names[g];
    return 0;
}

/* Read a part, normalise it, make its training target and (first visit) its roughing plan. */
static int load_part(pt_t *p, part_t *pt, model_target_t **out)
{
    const pretrain_opts_t *o = p->o;
    const model_config_t *c = model_config(p->m);
    mesh_read_opts_t ro;
    mesh_read_opts_default(&ro);
    ro.mm_per_unit = o->mm_per_unit;
    mesh_t part = {0};
    norm_t nm;
    int rc = mesh_read(pt->path, &ro, &part, NULL);
    if (rc == 0)
        rc = norm_from_mesh(&part, &nm);
    /* the holes are found in mm (the finder's tolerances are lengths), on the first visit */
    if (rc == 0 && o->warm && c->use_drill && !pt->drill_done) {
        rc = rough_drill_priors(&part, &nm, c->drill_radii, c->n_drill_tools, c->max_drill,
                                c->use_rot, NULL, &pt->dops, &pt->dslots, &pt->n_dops);
        pt->drill_done = rc == 0;
    }
    if (rc < 0) {
        mesh_free(&part);
        return rc;
    }
    norm_mesh_to_unit(&nm, &part);
    model_target_t *t = model_target_new(p->m, &part, nm.half);
    if (!t)
        rc = CNC_ENOMEM;
    if (rc == 0 && model_target_n_inside(t) == 0)
        rc = cnc_error_set(CNC_EINVAL, "%s: the mesh is not solid: no cell of the %d^3 grid is "
                                       "inside it (see cncnet info)",
                           pt->path, c->enc.res);
    if (rc == 0 && o->warm && c->use_mill && !pt->rough_done) {
        rough_opts_t rop;
        rough_opts_default(&rop);
        rop.cells = o->rough_cells;
        rop.max_ops = o->rough_ops;
        if (rop.max_ops + (c->use_drill ? c->max_drill : 0) > MODEL_MAX_STEPS)
            rop.max_ops = MODEL_MAX_STEPS - (c->use_drill ? c->max_drill : 0);
        rop.rotations = c->use_rot;
        rc = rough_plan(&part, nm.half, c->mill_radii, c->n_mill_tools, &rop, c->n_path, &pt->ops,
                        &pt->slots, &pt->n_ops);
        pt->rough_done = rc == 0;
    }
    if (rc == 0 && pt->rough_done)
        rc = model_target_set_prior(t, p->m, pt->ops, pt->slots, pt->n_ops);
    if (rc == 0 && pt->drill_done)
        rc = model_target_set_drill_prior(t, p->m, pt->dops, pt->dslots, pt->n_dops);
    mesh_free(&part);
    if (rc < 0) {
        model_target_free(t);
        return rc;
    }
    *out = t;
    return 0;
}

/* Every rank's parameter CRC-32 (all[r], dist_size entries), compared: the weights must be
 * identical everywhere. */
static int check_same_weights(pt_t *p, uint32_t *all)
{
    int n = dist_size(p->d);
    uint32_t crc = cnc_crc32(0, model_params(p->m), model_num_params(p->m) * sizeof(nn_real));
    CNC_TRY(dist_allgather_u32(p->d, crc, all));
    for (int r = 1; r < n; r++)
        CNC_CHECK(all[r] == all[0], CNC_EINTERNAL,
                  "the ranks' weights differ at iteration %ld: parameter CRC-32 %08x on rank 0, "
                  "%08x on rank %d",
                  model_iterations(p->m), all[0], all[r], r);
    return 0;
}

static int checkpoint(pt_t *p)
{
    int n = dist_size(p->d);
    uint32_t *all = cnc_calloc((size_t)n, sizeof *all);
    if (!all)
        return CNC_ENOMEM;
    int rc = check_same_weights(p, all);
    if (rc == 0) {
        int32_t saved = dist_rank(p->d) == 0 ? model_save(p->m, p->o->out, 1) : 0;
        /* every rank learns whether rank 0 wrote it: one that failed leaves, and the others
         * must not wait for it in the next all-reduce */
        int brc = dist_bcast(p->d, &saved, sizeof saved, 0);
        if (brc < 0)
            rc = brc;
        else if (saved < 0)
            rc = dist_rank(p->d) == 0 ? saved
                                      : cnc_error_set(CNC_EIO, "rank 0 could not write the "
                                                               "checkpoint %s (see its message)",
                                                      p->o->out);
    }
    if (rc == 0 && dist_rank(p->d) == 0 && p->o->note) {
        char line[1024];
        int k = snprintf(line, sizeof line, "checkpoint %s at iteration %ld; parameter CRC-32 "
                                            "by rank:",
                         p->o->out, model_iterations(p->m));
        for (int r = 0; r < n && k < (int)sizeof line - 12; r++)
            k += snprintf(line + k, sizeof line - (size_t)k, " %08x", all[r]);
        p->o->note(p->o->ctx, line);
    }
    free(all);
    return rc;
}

static void curve_header(const pt_t *p, FILE *f)
{
    fprintf(f, "iter,seconds,loss,loss_m,loss_d,loss_s,loss_c,train_iou,n_mill,n_drill,parts,"
               "grad_norm,clipped,lr");
    for (int g = 0; g < p->pr.n_groups; g++)
        fprintf(f, ",gn_%s", p->pr.group_name[g]);
    fputc('\n', f);
}

static void curve_line(const pt_t *p, FILE *f, int parts)
{
    const pretrain_progress_t *q = &p->pr;
    const model_stats_t *s = &q->mean;
    fprintf(f, "%ld,%.3f,%.6g,%.6g,%.6g,%.6g,%.6g,%.6f,%.2f,%.2f,%d,%.6g,%d,%.6g", q->iter,
            q->seconds, s->loss, s->lm, s->ld, s->ls, s->lc, s->iou, (double)s->n_mill,
            (double)s->n_drill, parts, q->grad_norm, q->clipped, q->lr);
    for (int g = 0; g < q->n_groups; g++)
        fprintf(f, ",%.6g", q->group_norm[g]);
    fputc('\n', f);
    fflush(f);
}

/* The mean gradient's norms (per group and global), then the clip: g ← g · clip / |g| when
 * |g| > clip (global-norm clipping, as torch.nn.utils.clip_grad_norm_). */
static void norms_and_clip(pt_t *p)
{
    nn_real *g = model_grads(p->m);
    double gs[PRETRAIN_MAX_GROUPS] = {0}, tot = 0;
    for (int b = 0; b < p->n_blocks; b++) {
        const nn_real *x = g + p->blocks[b].offset;
        double s = 0;
        for (size_t i = 0; i < p->blocks[b].count; i++)
            s += (double)x[i] * x[i];
        gs[p->block_group[b]] += s;
        tot += s;
    }
    for (int k = 0; k < p->pr.n_groups; k++)
        p->pr.group_norm[k] = sqrt(gs[k]);
    p->pr.grad_norm = sqrt(tot);
    p->pr.clipped = 0;
    if (p->o->clip > 0 && p->pr.grad_norm > p->o->clip) {
        nn_real f = (nn_real)(p->o->clip / p->pr.grad_norm);
        size_t n = model_num_params(p->m);
        for (size_t i = 0; i < n; i++)
            g[i] *= f;
        p->pr.clipped = 1;
    }
}

/* One step: the batch's parts on this rank, the all-reduces, the update. *stop_out: some rank
 * asked to stop before this step's update, 1 for the time limit, 2 for a signal (the step is
 * then not applied). Returns the global batch's part count. */
static int step(pt_t *p, int sig, int timeup, int *stop_out)
{
    const pretrain_opts_t *o = p->o;
    model_t *m = p->m;
    size_t np = model_num_params(m);
    double s[S_N] = {0};
    int rc = 0;
    s[S_SIG] = sig;
    s[S_TIME] = timeup;
    for (int b = 0; b < o->batch && !sig && !timeup; b++) {
        long pos = model_iterations(m) * o->batch + b; /* in this rank's stream of parts */
        long e = pos / p->n_parts;
        if (e != p->perm_epoch)
            shard_order(p, e);
        part_t *pt = &p->parts[p->perm[pos % p->n_parts]];
        model_target_t *t = NULL;
        model_stats_t st;
        if ((rc = load_part(p, pt, &t)) == 0)
            rc = model_forward_backward(m, t, NULL, 0, &st);
        model_target_free(t);
        if (rc < 0) {
            s[S_FAIL] = 1;
            break;
        }
        if (p->acc) {
            const nn_real *g = model_grads(m);
            for (size_t i = 0; i < np; i++)
                p->acc[i] += g[i];
        }
        s[S_LOSS] += st.loss;
        s[S_LM] += st.lm;
        s[S_LD] += st.ld;
        s[S_LS] += st.ls;
        s[S_LC] += st.lc;
        s[S_IOU] += st.iou;
        s[S_NMILL] += st.n_mill;
        s[S_NDRILL] += st.n_drill;
        s[S_PARTS] += 1;
    }
    /* every rank learns whether any failed or wants to stop before the big all-reduce, so that
     * none waits in it for a rank that has left */
    int rrc = dist_allreduce_sum(p->d, s, S_N, DIST_DOUBLE);
    if (rc < 0)
        return rc;
    CNC_TRY(rrc);
    CNC_CHECK(s[S_FAIL] == 0, CNC_EIO, "pretraining stopped: another rank failed (see its message)");
    *stop_out = s[S_SIG] > 0 ? 2 : s[S_TIME] > 0;
    if (*stop_out)
        return 0;
    nn_real *g = model_grads(m);
    if (p->acc) {
        memcpy(g, p->acc, np * sizeof *g);
        memset(p->acc, 0, np * sizeof *p->acc);
    }
    CNC_TRY(dist_allreduce_sum(p->d, g, np, sizeof(nn_real) == sizeof(float) ? DIST_FLOAT
                                                                                : DIST_DOUBLE));
    /* the mean over the global batch: its scale does not depend on how many ranks share it */
    nn_real inv = (nn_real)(1.0 / s[S_PARTS]);
    for (size_t i = 0; i < np; i++)
        g[i] *= inv;
    norms_and_clip(p);
    model_update(m);
    double k = s[S_PARTS];
    model_stats_t *mean = &p->pr.mean;
    memset(mean, 0, sizeof *mean);
    mean->loss = s[S_LOSS] / k;
    mean->lm = s[S_LM] / k;
    mean->ld = s[S_LD] / k;
    mean->ls = s[S_LS] / k;
    mean->lc = s[S_LC] / k;
    mean->iou = s[S_IOU] / k;
    mean->n_mill = (int)lround(s[S_NMILL] / k);
    mean->n_drill = (int)lround(s[S_NDRILL] / k);
    p->pr.lr = model_config(m)->lr *
               pow(model_config(m)->lr_decay,
                   (double)(model_config(m)->lr_step > 0
                                ? (model_iterations(m) - 1) / model_config(m)->lr_step
                                : 0));
    return (int)k;
}

int pretrain_run(model_t *m, dist_t *d, const pretrain_opts_t *o, pretrain_progress_t *last)
{
    pt_t p;
    memset(&p, 0, sizeof p);
    p.m = m;
    p.d = d;
    p.o = o;
    p.perm_epoch = -1;
    int rank = dist_rank(d), size = dist_size(d), rc = 0;
    CNC_CHECK(o->batch >= 1 && o->every >= 1, CNC_EINVAL, "pretrain: batch and every must be >= 1");
    CNC_CHECK(o->n_files >= size, CNC_EINVAL,
              "%d processes but only %d parts in the corpus: every rank needs a shard", size,
              o->n_files);
    for (int i = rank; i < o->n_files; i += size)
        p.n_parts++;
    p.parts = cnc_calloc((size_t)p.n_parts, sizeof *p.parts);
    p.perm = cnc_calloc((size_t)p.n_parts, sizeof *p.perm);
    if (o->batch > 1)
        p.acc = cnc_calloc(model_num_params(m), sizeof *p.acc);
    if (!p.parts || !p.perm || (o->batch > 1 && !p.acc)) {
        rc = CNC_ENOMEM;
        goto done;
    }
    for (int i = rank, k = 0; i < o->n_files; i += size)
        p.parts[k++].path = o->files[i];
    if ((rc = setup_groups(&p)) < 0)
        goto done;
    /* a new model starts exactly on the warm start's passes, as `plan` does */
    if (o->warm && model_iterations(m) == 0) {
        model_zero_mill_outputs(m);
        model_zero_drill_outputs(m);
    }
    { /* the same weights on every rank from the start (same seed, or the same checkpoint) */
        uint32_t *all = cnc_calloc((size_t)size, sizeof *all);
        rc = all ? check_same_weights(&p, all) : CNC_ENOMEM;
        free(all);
        if (rc < 0)
            goto done;
    }
    if (rank == 0 && o->curve)
        curve_header(&p, o->curve);
    double t0 = cnc_now();
    int stopped = 0;
    while (p.pr.done < o->iters) {
        int sig = o->stop && *o->stop;
        int timeup = rank == 0 && o->seconds > 0 && cnc_now() - t0 >= o->seconds;
        int k = step(&p, sig, timeup, &stopped);
        if (k < 0) {
            rc = k;
            goto done;
        }
        if (stopped)
            break;
        p.pr.done++;
        p.pr.iter = model_iterations(m);
        p.pr.seconds = cnc_now() - t0;
        if (rank == 0 && o->curve)
            curve_line(&p, o->curve, k);
        if (rank == 0 && o->progress)
            o->progress(o->ctx, &p.pr);
        if (p.pr.done % o->every == 0 && (rc = checkpoint(&p)) < 0)
            goto done;
    }
    if (p.pr.done % o->every != 0 || p.pr.done == 0)
        rc = checkpoint(&p);
    if (rc == 0 && stopped == 2) /* a signal on any rank: interrupted everywhere */
        rc = CNC_EINTR;
done:
    if (last)
        *last = p.pr;
    for (int i = 0; p.parts && i < p.n_parts; i++) {
        rough_ops_free(p.parts[i].ops, p.parts[i].n_ops);
        rough_ops_free(p.parts[i].dops, p.parts[i].n_dops);
        free(p.parts[i].dslots);
        free(p.parts[i].slots);
    }
    free(p.parts);
    free(p.perm);
    free(p.acc);
    free(p.blocks);
    return rc;
}
