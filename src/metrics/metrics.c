/* metrics.c — the evaluation protocol of CNC-Net §4.2 (docs/metrics.md).
 *
 *  1. Both meshes are normalised by the TARGET's transform (norm.h: bbox centre to the origin,
 *     unit bbox diagonal), so the result is judged in the target's frame and a result that is
 *     shifted or scaled is penalised instead of being re-fitted.
 *  2. IoU = |A∩B| / |A∪B| and F1 = 2|A∩B| / (|A| + |B|) (the volumetric Dice score) over the
 *     inside/outside of the 256³ cell centres of [-0.5, 0.5]³ (voxel_inside).
 *  3. 8,192 points per surface, uniform by area, each with its face normal. The two surfaces are
 *     sampled with the same seed, so identical meshes give identical samples and CD = 0 exactly.
 *  4. CD = 1000 (mean_a min_b |a-b|² + mean_b min_a |a-b|²), squared distances as in the
 *     reference's get_chamfer_distance, ×1000 as the paper says.
 *  5. NC = ½ (mean_a |n_a · n_nn(a)| + mean_b |n_b · n_nn(b)|).
 * Nearest neighbours come from a kd-tree (kdtree.c); the queries run in parallel but each one
 * writes its own slot and the sums run serially in index order, so the figures do not depend on
 * the number of threads.
 */
#include "metrics/metrics.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "voxel/norm.h"
#include "voxel/voxel.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define METRICS_MAX_POINTS 10000000 /* 10 M samples: 480 MB of points and normals per shape */

void metrics_opts_default(metrics_opts_t *o)
{
    o->res = 256;     /* §4.2: 256³ voxels of [-0.5, 0.5]³ */
    o->n_points = 8192; /* §4.2: "8k points", following CAPRI-Net */
    o->seed = 1;
}

void metrics_iou_f1(const uint8_t *a, const uint8_t *b, size_t n, double *iou, double *f1)
{
    size_t inter = 0, uni = 0, na = 0, nb = 0;
    /* Integer sums: the reduction order cannot change the result. */
#pragma omp parallel for reduction(+ : inter, uni, na, nb) schedule(static)
    for (size_t i = 0; i < n; i++) {
        int x = a[i] != 0, y = b[i] != 0;
        inter += (size_t)(x & y);
        uni += (size_t)(x | y);
        na += (size_t)x;
        nb += (size_t)y;
    }
    /* Two empty occupancies are identical: call that a perfect score rather than 0/0. */
    *iou = uni ? (double)inter / (double)uni : 1.0;
    *f1 = (na + nb) ? 2.0 * (double)inter / (double)(na + nb) : 1.0;
}

/* Cross product of the triangle's edges (twice its area times the unit normal). */
static void tri_cross(const mesh_t *m, int t, double c[3])
{
    const double *a = m->v + 3 * (size_t)m->t[3 * (size_t)t];
    const double *b = m->v + 3 * (size_t)m->t[3 * (size_t)t + 1];
    const double *d = m->v + 3 * (size_t)m->t[3 * (size_t)t + 2];
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double w[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
    c[0] = u[1] * w[2] - u[2] * w[1];
    c[1] = u[2] * w[0] - u[0] * w[2];
    c[2] = u[0] * w[1] - u[1] * w[0];
}

int metrics_sample_surface(const mesh_t *m, int n, cnc_rng_t *rng, double *pts, double *nrm)
{
    return metrics_sample_surface_faces(m, n, rng, pts, nrm, NULL);
}

int metrics_sample_surface_faces(const mesh_t *m, int n, cnc_rng_t *rng, double *pts, double *nrm,
                                 int *face)
{
    CNC_CHECK(m && rng && pts && nrm, CNC_EINVAL, "sample: NULL argument");
    CNC_CHECK(n >= 1 && n <= METRICS_MAX_POINTS, CNC_EINVAL,
              "sample: point count %d must be in 1..%d", n, METRICS_MAX_POINTS);
    CNC_CHECK(m->nt > 0 && m->nv > 0, CNC_EINVAL, "sample: the mesh has no triangles");
    for (size_t i = 0; i < 3 * (size_t)m->nt; i++)
        CNC_CHECK(m->t[i] >= 0 && m->t[i] < m->nv, CNC_EINVAL,
                  "sample: triangle %zu uses vertex %d of %d", i / 3, m->t[i], m->nv);

    /* Cumulative area table: face f owns [cum[f-1], cum[f]). Zero-area faces own an empty
     * interval and are never drawn. */
    double *cum = cnc_calloc((size_t)m->nt, sizeof *cum);
    if (!cum)
        return CNC_ENOMEM;
    double total = 0;
    int last = -1; /* the last face with positive area (a guard for u rounding up to total) */
    for (int f = 0; f < m->nt; f++) {
        double c[3];
        tri_cross(m, f, c);
        double a = 0.5 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
        if (a > 0)
            last = f;
        total += a;
        cum[f] = total;
    }
    if (!(total > 0) || !isfinite(total)) {
        free(cum);
        return cnc_error_set(CNC_EINVAL, "sample: the surface has zero (or non-finite) area");
    }
    for (int s = 0; s < n; s++) {
        /* The face: the first f with cum[f] > u, u uniform in [0, total) — probability
         * proportional to area. */
        double u = cnc_rng_uniform(rng) * total;
        int lo = 0, hi = m->nt - 1;
        while (lo < hi) {
            int mid = lo + (hi - lo) / 2;
            if (cum[mid] > u)
                hi = mid;
            else
                lo = mid + 1;
        }
        int f = cum[lo] > u ? lo : last;
        /* Uniform in the triangle: with s = sqrt(r1), (1-s, s(1-r2), s r2) are barycentric
         * coordinates with constant density (Osada et al. 2002, "Shape distributions" eq. 1). */
        double r1 = cnc_rng_uniform(rng), r2 = cnc_rng_uniform(rng);
        double sq = sqrt(r1), w0 = 1 - sq, w1 = sq * (1 - r2), w2 = sq * r2;
        const double *a = m->v + 3 * (size_t)m->t[3 * (size_t)f];
        const double *b = m->v + 3 * (size_t)m->t[3 * (size_t)f + 1];
        const double *c = m->v + 3 * (size_t)m->t[3 * (size_t)f + 2];
        double cr[3];
        tri_cross(m, f, cr);
        double len = sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
        for (int x = 0; x < 3; x++) {
            pts[3 * (size_t)s + x] = w0 * a[x] + w1 * b[x] + w2 * c[x];
            nrm[3 * (size_t)s + x] = cr[x] / len;
        }
        if (face)
            face[s] = f;
    }
    free(cum);
    return 0;
}

/* One direction: for each p in P its nearest q in the tree over Q; returns the mean squared
 * distance and the mean |cos| between the normals. */
static int one_way(const double *pp, const double *pn, int np, const double *qp, const double *qn,
                   int nq, double *mean_d2, double *mean_cos)
{
    metrics_kdtree_t *t;
    CNC_TRY(metrics_kdtree_build(qp, nq, &t));
    double *d2 = cnc_calloc((size_t)np, sizeof *d2);
    int *nn = cnc_calloc((size_t)np, sizeof *nn);
    if (!d2 || !nn) {
        free(d2);
        free(nn);
        metrics_kdtree_free(t);
        return CNC_ENOMEM;
    }
#pragma omp parallel for schedule(dynamic, 256)
    for (int i = 0; i < np; i++)
        nn[i] = metrics_kdtree_nearest(t, pp + 3 * (size_t)i, &d2[i]);
    double sd = 0, sc = 0;
    for (int i = 0; i < np; i++) { /* serial, in index order: reproducible sums */
        const double *a = pn + 3 * (size_t)i, *b = qn + 3 * (size_t)nn[i];
        double c = fabs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
        sd += d2[i];
        sc += c > 1 ? 1 : c; /* rounding of unit vectors can give 1 + 1e-16 */
    }
    *mean_d2 = sd / np;
    *mean_cos = sc / np;
    free(d2);
    free(nn);
    metrics_kdtree_free(t);
    return 0;
}

int metrics_chamfer_nc(const double *pa, const double *na, int n_a, const double *pb,
                       const double *nb, int n_b, double *cd, double *nc)
{
    CNC_CHECK(pa && na && pb && nb && cd && nc, CNC_EINVAL, "chamfer: NULL argument");
    CNC_CHECK(n_a >= 1 && n_b >= 1, CNC_EINVAL, "chamfer: empty point set (%d, %d points)", n_a,
              n_b);
    double dab, dba, cab, cba;
    CNC_TRY(one_way(pa, na, n_a, pb, nb, n_b, &dab, &cab));
    CNC_TRY(one_way(pb, nb, n_b, pa, na, n_a, &dba, &cba));
    *cd = 1000.0 * (dab + dba); /* §4.2: "all CD values are multiplied by 1,000" */
    *nc = 0.5 * (cab + cba);
    return 0;
}

/* A deep copy of a mesh (the caller's meshes are const; normalisation works in place). */
static int mesh_copy(const mesh_t *src, mesh_t *dst)
{
    memset(dst, 0, sizeof *dst);
    CNC_TRY(mesh_alloc(dst, src->nv, src->nt));
    memcpy(dst->v, src->v, (size_t)src->nv * 3 * sizeof *dst->v);
    memcpy(dst->t, src->t, (size_t)src->nt * 3 * sizeof *dst->t);
    return 0;
}

int metrics_eval(const mesh_t *target, const mesh_t *result, const metrics_opts_t *o,
                 metrics_t *out)
{
    CNC_CHECK(target && result && o && out, CNC_EINVAL, "eval: NULL argument");
    CNC_CHECK(o->res >= 1 && o->res <= VOXEL_MAX_N, CNC_EINVAL,
              "eval: resolution %d must be in 1..%d", o->res, VOXEL_MAX_N);
    CNC_CHECK(o->n_points >= 1 && o->n_points <= METRICS_MAX_POINTS, CNC_EINVAL,
              "eval: point count %d must be in 1..%d", o->n_points, METRICS_MAX_POINTS);
    CNC_CHECK(target->nt > 0, CNC_EINVAL, "eval: the target mesh has no triangles");
    CNC_CHECK(result->nt > 0, CNC_EINVAL, "eval: the result mesh has no triangles");

    mesh_t t = {0}, r = {0};
    uint8_t *in_t = NULL, *in_r = NULL;
    double *buf = NULL;
    int rc;
    norm_t nt;
    grid_t g;
    if ((rc = norm_from_mesh(target, &nt)) < 0 || (rc = mesh_copy(target, &t)) < 0 ||
        (rc = mesh_copy(result, &r)) < 0)
        goto done;
    /* Both in the TARGET's frame (§4.2). */
    norm_mesh_to_unit(&nt, &t);
    norm_mesh_to_unit(&nt, &r);

    /* Volumetric: IoU and F1 over the res³ cell centres of [-0.5, 0.5]³. */
    const double lo[3] = {-0.5, -0.5, -0.5}, hi[3] = {0.5, 0.5, 0.5};
    if ((rc = grid_init_cube(&g, lo, hi, o->res)) < 0)
        goto done;
    size_t cells = grid_count(&g);
    in_t = cnc_calloc(cells, 1);
    in_r = cnc_calloc(cells, 1);
    if (!in_t || !in_r) {
        rc = CNC_ENOMEM;
        goto done;
    }
    if ((rc = voxel_inside(&t, &g, in_t)) < 0 || (rc = voxel_inside(&r, &g, in_r)) < 0)
        goto done;
    metrics_iou_f1(in_t, in_r, cells, &out->iou, &out->f1);

    /* Surface: the same seed for both shapes (identical meshes → identical samples). */
    size_t np = (size_t)o->n_points;
    buf = cnc_calloc(12 * np, sizeof *buf);
    if (!buf) {
        rc = CNC_ENOMEM;
        goto done;
    }
    double *pt = buf, *ntm = buf + 3 * np, *pr = buf + 6 * np, *nr = buf + 9 * np;
    cnc_rng_t rng;
    cnc_rng_seed(&rng, o->seed);
    if ((rc = metrics_sample_surface(&t, o->n_points, &rng, pt, ntm)) < 0)
        goto done;
    cnc_rng_seed(&rng, o->seed);
    if ((rc = metrics_sample_surface(&r, o->n_points, &rng, pr, nr)) < 0)
        goto done;
    rc = metrics_chamfer_nc(pr, nr, o->n_points, pt, ntm, o->n_points, &out->cd, &out->nc);

done:
    free(buf);
    free(in_t);
    free(in_r);
    mesh_free(&t);
    mesh_free(&r);
    return rc < 0 ? rc : 0;
}
