/* kdtree.c — exact nearest neighbours for the Chamfer distance and normal consistency
 * (metrics.h; CNC-Net §4.2 needs, for each of 8,192 samples, the nearest sample on the other
 * surface: brute force is 67 M distance evaluations per direction, the tree a few hundred
 * thousand).
 *
 * The tree is implicit: the points are permuted so that every range [lo, hi) longer than a leaf
 * has its median (along the range's widest axis) at mid = (lo + hi) / 2, with the points before
 * mid not above it and the points after mid not below it on that axis. Only the split axis of
 * each such mid is stored. Building is O(n log n) with a deterministic quickselect (median of
 * three pivots, no randomness), so the tree — and every answer — depends on the points alone.
 */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "metrics/metrics.h"

#include <math.h>
#include <stdlib.h>

#define KD_LEAF 8 /* ranges this short are scanned linearly */

typedef struct {
    double p[3];
    int id; /* index in the caller's array */
} kd_point_t;

struct metrics_kdtree {
    int n;
    kd_point_t *pt;      /* permuted points */
    unsigned char *axis; /* split axis of the range whose median sits at this position */
};

static void kd_swap(kd_point_t *a, kd_point_t *b)
{
    kd_point_t t = *a;
    *a = *b;
    *b = t;
}

/* Rearrange pt[lo, hi) so that pt[k] holds the element of rank k - lo along axis ax, with no
 * larger element before it and no smaller one after it (Hoare partition; copes with ties). */
static void kd_select(kd_point_t *pt, int lo, int hi, int k, int ax)
{
    int l = lo, r = hi - 1;
    while (l < r) {
        /* Median-of-three pivot value: deterministic and safe on sorted input. */
        int m = l + (r - l) / 2;
        double a = pt[l].p[ax], b = pt[m].p[ax], c = pt[r].p[ax];
        double piv = a < b ? (b < c ? b : (a < c ? c : a)) : (a < c ? a : (b < c ? c : b));
        int i = l, j = r;
        while (i <= j) {
            while (pt[i].p[ax] < piv)
                i++;
            while (pt[j].p[ax] > piv)
                j--;
            if (i <= j) {
                kd_swap(&pt[i], &pt[j]);
                i++;
                j--;
            }
        }
        /* Now pt[l..j] <= piv <= pt[i..r] and j < i; elements between are == piv. */
        if (k <= j)
            r = j;
        else if (k >= i)
            l = i;
        else
            return;
    }
}

static void kd_build(metrics_kdtree_t *t, int lo, int hi)
{
    while (hi - lo > KD_LEAF) {
        double mn[3] = {INFINITY, INFINITY, INFINITY}, mx[3] = {-INFINITY, -INFINITY, -INFINITY};
        for (int i = lo; i < hi; i++)
            for (int a = 0; a < 3; a++) {
                double v = t->pt[i].p[a];
                mn[a] = v < mn[a] ? v : mn[a];
                mx[a] = v > mx[a] ? v : mx[a];
            }
        int ax = 0;
        for (int a = 1; a < 3; a++)
            if (mx[a] - mn[a] > mx[ax] - mn[ax])
                ax = a;
        int mid = lo + (hi - lo) / 2;
        kd_select(t->pt, lo, hi, mid, ax);
        t->axis[mid] = (unsigned char)ax;
        kd_build(t, lo, mid);
        lo = mid + 1; /* the right half iteratively: recursion depth stays log2(n) */
    }
}

int metrics_kdtree_build(const double *pts, int n, metrics_kdtree_t **out)
{
    *out = NULL;
    CNC_CHECK(pts && n >= 1, CNC_EINVAL, "kd-tree: need at least one point (got %d)", n);
    metrics_kdtree_t *t = cnc_calloc(1, sizeof *t);
    if (!t)
        return CNC_ENOMEM;
    t->n = n;
    t->pt = cnc_calloc((size_t)n, sizeof *t->pt);
    t->axis = cnc_calloc((size_t)n, 1);
    if (!t->pt || !t->axis) {
        metrics_kdtree_free(t);
        return CNC_ENOMEM;
    }
    for (int i = 0; i < n; i++) {
        for (int a = 0; a < 3; a++) {
            double v = pts[3 * (size_t)i + a];
            if (!isfinite(v)) {
                metrics_kdtree_free(t);
                return cnc_error_set(CNC_EINVAL, "kd-tree: point %d has a non-finite coordinate", i);
            }
            t->pt[i].p[a] = v;
        }
        t->pt[i].id = i;
    }
    kd_build(t, 0, n);
    *out = t;
    return 0;
}

void metrics_kdtree_free(metrics_kdtree_t *t)
{
    if (!t)
        return;
    free(t->pt);
    free(t->axis);
    free(t);
}

static inline double kd_d2(const double *a, const double *b)
{
    double x = a[0] - b[0], y = a[1] - b[1], z = a[2] - b[2];
    return x * x + y * y + z * z;
}

/* Keep the nearer point; on a tie the smaller caller index (the brute-force answer). */
static inline void kd_offer(const kd_point_t *p, const double q[3], double *best, int *bi)
{
    double d = kd_d2(p->p, q);
    if (*bi < 0 || d < *best || (d == *best && p->id < *bi)) {
        *best = d;
        *bi = p->id;
    }
}

static void kd_query(const metrics_kdtree_t *t, int lo, int hi, const double q[3], double *best,
                     int *bi)
{
    while (hi - lo > KD_LEAF) {
        int mid = lo + (hi - lo) / 2;
        int ax = t->axis[mid];
        kd_offer(&t->pt[mid], q, best, bi);
        double diff = q[ax] - t->pt[mid].p[ax];
        /* The near side first (it shrinks *best fastest); the far side only if the splitting
         * plane is not farther than the best so far — "<=", not "<", so ties are still seen. */
        int nlo = diff < 0 ? lo : mid + 1, nhi = diff < 0 ? mid : hi;
        int flo = diff < 0 ? mid + 1 : lo, fhi = diff < 0 ? hi : mid;
        kd_query(t, nlo, nhi, q, best, bi);
        if (diff * diff > *best)
            return;
        lo = flo;
        hi = fhi;
    }
    for (int i = lo; i < hi; i++)
        kd_offer(&t->pt[i], q, best, bi);
}

int metrics_kdtree_nearest(const metrics_kdtree_t *t, const double q[3], double *d2)
{
    double best = INFINITY;
    int bi = -1;
    kd_query(t, 0, t->n, q, &best, &bi);
    if (d2)
        *d2 = best;
    return bi;
}

int metrics_nearest_brute(const double *pts, int n, const double q[3], double *d2)
{
    double best = INFINITY;
    int bi = -1;
    for (int i = 0; i < n; i++) {
        double d = kd_d2(pts + 3 * (size_t)i, q);
        if (bi < 0 || d < best) { /* strict: the first (smallest) index wins a tie */
            best = d;
            bi = i;
        }
    }
    if (d2)
        *d2 = best;
    return bi;
}
