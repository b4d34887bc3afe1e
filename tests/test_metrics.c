/* test_metrics.c — the §4.2 metrics against values known in closed form:
 *  - IoU / F1 of hand-made occupancies with known counts;
 *  - the kd-tree against its brute-force twin (same index, same distance, ties included);
 *  - area-uniform sampling (face shares proportional to area, points on their faces, unit
 *    normals, reproducible per seed);
 *  - CD(A, A) = 0 and NC(A, A) = 1 exactly; IoU(A, A) = F1(A, A) = 1;
 *  - the Chamfer distance of two cubes offset by d along x against its closed form (derived
 *    below), both on dense samples and through metrics_eval at the paper's 8,192 points;
 *  - IoU / F1 of the offset cubes against the count of grid cell centres in each box. */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "mesh/mesh.h"
#include "metrics/metrics.h"
#include "testlib.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* An axis-aligned box [lo, hi] as 12 outward triangles. */
static void make_box(mesh_t *m, const double lo[3], const double hi[3])
{
    mesh_alloc(m, 8, 12);
    for (int v = 0; v < 8; v++)
        for (int a = 0; a < 3; a++)
            m->v[3 * v + a] = (v >> a) & 1 ? hi[a] : lo[a];
    /* Each face: the 4 corners with bit `a` fixed to `side`, split along one diagonal. */
    int t = 0;
    for (int a = 0; a < 3; a++)
        for (int side = 0; side < 2; side++) {
            int b = (a + 1) % 3, c = (a + 2) % 3;
            int base = side << a;
            int q[4] = {base, base | 1 << b, base | 1 << b | 1 << c, base | 1 << c};
            /* (e_b, e_c, e_a) is right-handed, so q is counter-clockwise seen from +a. */
            int tri[2][3] = {{q[0], q[1], q[2]}, {q[0], q[2], q[3]}};
            for (int k = 0; k < 2; k++) {
                if (side == 0) { /* seen from -a: reverse */
                    int s = tri[k][1];
                    tri[k][1] = tri[k][2];
                    tri[k][2] = s;
                }
                memcpy(m->t + 3 * t++, tri[k], sizeof tri[k]);
            }
        }
}

static double signed_volume(const mesh_t *m)
{
    double v = 0;
    for (int t = 0; t < m->nt; t++) {
        const double *a = m->v + 3 * m->t[3 * t], *b = m->v + 3 * m->t[3 * t + 1],
                     *c = m->v + 3 * m->t[3 * t + 2];
        v += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
              a[2] * (b[0] * c[1] - b[1] * c[0])) / 6.0;
    }
    return v;
}

static void test_iou_f1(void)
{
    /* a = {0,1,2,6}, b = {0,2,3}: |a∩b| = 2, |a∪b| = 5, |a| + |b| = 7. */
    const uint8_t a[8] = {1, 1, 1, 0, 0, 0, 1, 0}, b[8] = {1, 0, 1, 1, 0, 0, 0, 0};
    double iou, f1;
    metrics_iou_f1(a, b, 8, &iou, &f1);
    CHECK_NEAR(iou, 2.0 / 5.0, 1e-15, "IoU of known counts");
    CHECK_NEAR(f1, 4.0 / 7.0, 1e-15, "F1 of known counts");
    metrics_iou_f1(a, a, 8, &iou, &f1);
    CHECK(iou == 1.0 && f1 == 1.0, "IoU(A,A) %g, F1(A,A) %g", iou, f1);
    const uint8_t z[8] = {0}, w[8] = {0, 0, 0, 0, 0, 0, 0, 7}; /* nonzero counts as inside */
    metrics_iou_f1(a, z, 8, &iou, &f1);
    CHECK(iou == 0.0 && f1 == 0.0, "IoU against empty %g, F1 %g", iou, f1);
    metrics_iou_f1(z, z, 8, &iou, &f1);
    CHECK(iou == 1.0 && f1 == 1.0, "two empty occupancies: IoU %g, F1 %g", iou, f1);
    metrics_iou_f1(w, a, 8, &iou, &f1);
    CHECK(iou == 0.0, "disjoint: IoU %g", iou);
}

static void test_kdtree(void)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 7);
    /* Random points, and points on a coarse integer lattice (many exact ties). */
    for (int kind = 0; kind < 2; kind++) {
        int n = kind ? 3000 : 5000;
        double *p = malloc(3 * (size_t)n * sizeof *p);
        for (int i = 0; i < 3 * n; i++)
            p[i] = kind ? (double)cnc_rng_int(&rng, 0, 9) : cnc_rng_range(&rng, -1, 1);
        metrics_kdtree_t *t;
        CHECK(metrics_kdtree_build(p, n, &t) == 0, "%s", cnc_last_error());
        int mismatch = 0;
        for (int q = 0; q < 4000; q++) {
            double x[3];
            if (q % 4 == 0) /* exactly on a point */
                memcpy(x, p + 3 * (size_t)cnc_rng_int(&rng, 0, n - 1), sizeof x);
            else if (kind)
                for (int a = 0; a < 3; a++)
                    x[a] = 0.5 * cnc_rng_int(&rng, -2, 20); /* lattice and half-lattice */
            else
                for (int a = 0; a < 3; a++)
                    x[a] = cnc_rng_range(&rng, -1.5, 1.5);
            double dk, db;
            int ik = metrics_kdtree_nearest(t, x, &dk), ib = metrics_nearest_brute(p, n, x, &db);
            if (ik != ib || dk != db)
                mismatch++;
        }
        CHECK(mismatch == 0, "kd-tree vs brute force (%s points): %d of 4000 differ",
              kind ? "lattice" : "random", mismatch);
        metrics_kdtree_free(t);
        free(p);
    }
    /* A single point, and all points identical (the smallest index wins). */
    double one[3] = {1, 2, 3}, same[30];
    for (int i = 0; i < 30; i++)
        same[i] = one[i % 3];
    metrics_kdtree_t *t;
    CHECK(metrics_kdtree_build(one, 1, &t) == 0, "one point");
    double d2, q[3] = {1, 2, 4};
    CHECK(metrics_kdtree_nearest(t, q, &d2) == 0 && d2 == 1.0, "one point: d2 %g", d2);
    metrics_kdtree_free(t);
    CHECK(metrics_kdtree_build(same, 10, &t) == 0, "identical points");
    CHECK(metrics_kdtree_nearest(t, q, &d2) == 0, "identical points: smallest index");
    metrics_kdtree_free(t);
    double bad[3] = {0, NAN, 0};
    CHECK(metrics_kdtree_build(bad, 1, &t) == CNC_EINVAL, "NaN point accepted");
    CHECK(metrics_kdtree_build(one, 0, &t) == CNC_EINVAL, "zero points accepted");
}

static void test_sampling(void)
{
    /* Box 1 x 2 x 3: areas of the x, y, z face pairs are 2·6, 2·3, 2·2 of a total 22. */
    const double lo[3] = {0, 0, 0}, hi[3] = {1, 2, 3};
    mesh_t m = {0};
    make_box(&m, lo, hi);
    CHECK_NEAR(signed_volume(&m), 6.0, 1e-12, "test box is outward");
    const int n = 200000;
    double *p = malloc(3 * (size_t)n * sizeof *p), *nr = malloc(3 * (size_t)n * sizeof *nr);
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 42);
    CHECK(metrics_sample_surface(&m, n, &rng, p, nr) == 0, "%s", cnc_last_error());
    int count[3] = {0, 0, 0}, off = 0, badn = 0;
    double mean[3] = {0, 0, 0};
    for (int s = 0; s < n; s++) {
        int axis = -1;
        for (int a = 0; a < 3; a++) {
            double c = p[3 * s + a];
            mean[a] += c / n;
            if (c < lo[a] - 1e-12 || c > hi[a] + 1e-12)
                off++;
            if (fabs(nr[3 * s + a]) == 1.0)
                axis = a;
        }
        /* The normal is ±e_axis and the point lies on that face pair, on the outward side. */
        if (axis < 0) {
            badn++;
            continue;
        }
        count[axis]++;
        double c = p[3 * s + axis], want = nr[3 * s + axis] > 0 ? hi[axis] : lo[axis];
        if (fabs(c - want) > 1e-12)
            badn++;
    }
    CHECK(off == 0, "%d samples outside the box", off);
    CHECK(badn == 0, "%d samples whose normal does not match their face", badn);
    /* Binomial standard deviation sqrt(p(1-p)/n) <= 0.0012 for n = 200000: tolerance 5σ. */
    CHECK_NEAR(count[0] / (double)n, 12.0 / 22, 0.006, "share of samples on the x faces");
    CHECK_NEAR(count[1] / (double)n, 6.0 / 22, 0.006, "share of samples on the y faces");
    CHECK_NEAR(count[2] / (double)n, 4.0 / 22, 0.006, "share of samples on the z faces");
    /* Area-uniform on a box: the mean is the box centre (std of the mean < 0.005). */
    CHECK_NEAR(mean[0], 0.5, 0.01, "mean x");
    CHECK_NEAR(mean[1], 1.0, 0.01, "mean y");
    CHECK_NEAR(mean[2], 1.5, 0.02, "mean z");
    /* Uniform inside one face too: within the x = 1 face the mean of y² is (2²)/3. */
    double sy2 = 0;
    int nx1 = 0;
    for (int s = 0; s < n; s++)
        if (nr[3 * s] == 1.0) {
            sy2 += p[3 * s + 1] * p[3 * s + 1];
            nx1++;
        }
    CHECK_NEAR(sy2 / nx1, 4.0 / 3.0, 0.03, "E[y^2] on the x = 1 face");

    /* Reproducible: the same seed gives the same samples, another seed other samples. */
    double *p2 = malloc(3 * 1000 * sizeof *p2), *n2 = malloc(3 * 1000 * sizeof *n2);
    cnc_rng_seed(&rng, 42);
    metrics_sample_surface(&m, 1000, &rng, p2, n2);
    CHECK(memcmp(p2, p, 3 * 1000 * sizeof *p) == 0, "same seed, different samples");
    cnc_rng_seed(&rng, 43);
    metrics_sample_surface(&m, 1000, &rng, p2, n2);
    CHECK(memcmp(p2, p, 3 * 1000 * sizeof *p) != 0, "another seed, same samples");

    /* CD(A, A) = 0 and NC(A, A) = 1 exactly on identical samples. */
    double cd, nc;
    CHECK(metrics_chamfer_nc(p, nr, 20000, p, nr, 20000, &cd, &nc) == 0, "%s", cnc_last_error());
    CHECK(cd == 0.0, "CD(A, A) = %g", cd);
    CHECK(nc == 1.0, "NC(A, A) = %.17g", nc);

    /* Zero-area faces are never drawn; a mesh of nothing but is refused. */
    mesh_t flat = {0};
    mesh_alloc(&flat, 3, 1);
    flat.v[3] = 1; /* (0,0,0), (1,0,0), (0,0,0): degenerate */
    CHECK(metrics_sample_surface(&flat, 10, &rng, p2, n2) == CNC_EINVAL, "zero area accepted");
    mesh_free(&flat);
    free(p2);
    free(n2);
    free(p);
    free(nr);
    mesh_free(&m);
}

/* Closed form of the Chamfer distance between the surfaces of the unit cube A = [0,1]³ and
 * B = A + (d, 0, 0), 0 < d < 1/2, per unit area of A (then scaled by the side s: CD ∝ s²):
 *
 *   face x = 0 of A (area 1): the nearest point of ∂B is straight across on B's face x = d
 *       (any other face of B is at least as far), squared distance d²;
 *   face x = 1 of A (area 1): this face lies inside B; the nearest of B's faces is x = 1 + d at
 *       distance d, or a side face at distance m = min(y, 1-y, z, 1-z). With P(m > t) =
 *       (1-2t)², so density 4(1-2t):  ∫ min(d, m)² = d²(1-2d)² + ∫_0^d t² 4(1-2t) dt
 *                                                 = d² - 8d³/3 + 2d⁴;
 *   the four side faces (area 4): the part x >= d lies on ∂B (distance 0); the strip x < d is
 *       nearest to B's edge at x = d, distance d - x: 4 ∫_0^d (d-x)² dx = 4d³/3.
 *
 * Mean over A's area 6:  E_A = (2d² - 4d³/3 + 2d⁴) / 6 = d²/3 - 2d³/9 + d⁴/3, and B → A is the
 * same by symmetry (x ↦ 1 + d - x swaps A and B). So CD = 1000 · 2 · s² · E(d/s).
 *
 * The metric uses nearest SAMPLES, not the nearest surface point. For a query at distance h
 * from a face carrying samples of density ρ (a Poisson process locally), the nearest sample is
 * at h² + r² with P(r² > u) = exp(-πρu), so E[r²] = 1/(πρ): each direction's mean gains
 * 1/(πρ), ρ = n / area. (Near B's edges only part of the disc is available; that affects a
 * strip of area 4d, a few % of one small term, inside the tolerance.) */
static double cube_cd_closed(double s, double d, int n)
{
    double x = d / s;
    double e = x * x / 3 - 2 * x * x * x / 9 + x * x * x * x / 3;
    double rho = n / (6 * s * s);
    return 1000.0 * 2 * (s * s * e + 1.0 / (M_PI * rho));
}

static void test_chamfer_cubes(void)
{
    const double s = 1.0, d = 0.15;
    const double alo[3] = {0, 0, 0}, ahi[3] = {s, s, s};
    const double blo[3] = {d, 0, 0}, bhi[3] = {s + d, s, s};
    mesh_t a = {0}, b = {0};
    make_box(&a, alo, ahi);
    make_box(&b, blo, bhi);
    const int n = 200000;
    double *buf = malloc(12 * (size_t)n * sizeof *buf);
    double *pa = buf, *na = buf + 3 * n, *pb = buf + 6 * n, *nb = buf + 9 * n;
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 3);
    metrics_sample_surface(&a, n, &rng, pa, na);
    metrics_sample_surface(&b, n, &rng, pb, nb);
    double cd, nc, t0 = cnc_now();
    CHECK(metrics_chamfer_nc(pa, na, n, pb, nb, n, &cd, &nc) == 0, "%s", cnc_last_error());
    double want = cube_cd_closed(s, d, n);
    printf("cubes offset %.2f, %d samples each: CD %.5f, closed form %.5f (%.3f s)\n", d, n, cd,
           want, cnc_now() - t0);
    /* The per-point squared distance has std ~0.013 (it is d² on 1/6 of A, 0 on most of the
     * rest), so the mean of 2·200000 has relative std ~0.4%: tolerance 2%. */
    CHECK_NEAR(cd / want, 1.0, 0.02, "dense CD of offset cubes / closed form");
    /* Symmetric: swapping the roles gives the same figure (sums in another order only). */
    double cd2, nc2;
    metrics_chamfer_nc(pb, nb, n, pa, na, n, &cd2, &nc2);
    CHECK_NEAR(cd2, cd, 1e-9 * cd, "CD symmetric");
    CHECK_NEAR(nc2, nc, 1e-12, "NC symmetric");
    free(buf);
    mesh_free(&a);
    mesh_free(&b);
}

/* Cell centres -0.5 + (i + 0.5)/res inside [lo, hi]: counted directly. */
static int centres_in(double lo, double hi, int res)
{
    int c = 0;
    for (int i = 0; i < res; i++) {
        double x = -0.5 + (i + 0.5) / res;
        c += x > lo && x < hi;
    }
    return c;
}

static void test_eval(void)
{
    /* A part in mm far from the origin: eval normalises by the target's bbox. */
    const double s = 40.0, d = 6.0; /* d/s = 0.15 */
    const double alo[3] = {100, -20, 7}, ahi[3] = {100 + s, -20 + s, 7 + s};
    const double blo[3] = {100 + d, -20, 7}, bhi[3] = {100 + s + d, -20 + s, 7 + s};
    mesh_t a = {0}, b = {0};
    make_box(&a, alo, ahi);
    make_box(&b, blo, bhi);
    metrics_opts_t o;
    metrics_opts_default(&o);
    CHECK(o.res == 256 && o.n_points == 8192, "defaults are the paper's 256³ and 8k points");
    metrics_t r;
    double t0 = cnc_now();
    CHECK(metrics_eval(&a, &a, &o, &r) == 0, "%s", cnc_last_error());
    printf("eval cube vs itself: IoU %.6f F1 %.6f CD %.6f NC %.6f (%.3f s)\n", r.iou, r.f1, r.cd,
           r.nc, cnc_now() - t0);
    CHECK(r.iou == 1.0 && r.f1 == 1.0, "IoU(A,A) %.17g, F1(A,A) %.17g", r.iou, r.f1);
    CHECK(r.cd == 0.0, "CD(A,A) = %g", r.cd);
    CHECK(r.nc == 1.0, "NC(A,A) = %.17g", r.nc);

    CHECK(metrics_eval(&a, &b, &o, &r) == 0, "%s", cnc_last_error());
    printf("eval cube vs offset cube: IoU %.6f F1 %.6f CD %.6f NC %.6f\n", r.iou, r.f1, r.cd, r.nc);
    /* In the target's frame the cube has side sn = 1/sqrt(3) centred at 0, B is shifted by
     * d·sn/s. Occupancy of the cell centres factorises by axis, so IoU and F1 follow from
     * counts of centres per axis interval. */
    double sn = 1 / sqrt(3.0), sh = d / s * sn;
    int ca = centres_in(-sn / 2, sn / 2, 256), cb = centres_in(-sn / 2 + sh, sn / 2 + sh, 256);
    int ci = centres_in(-sn / 2 + sh, sn / 2, 256), cu = ca + cb - ci;
    CHECK_NEAR(r.iou, (double)ci / cu, 1e-12, "IoU of offset cubes vs centre counts");
    CHECK_NEAR(r.f1, 2.0 * ci / (ca + cb), 1e-12, "F1 of offset cubes vs centre counts");
    /* ... which is the continuous (1 - δ)/(1 + δ), 1 - δ to within a cell. */
    CHECK_NEAR(r.iou, (1 - d / s) / (1 + d / s), 0.01, "IoU vs (1-δ)/(1+δ)");
    /* 8192 samples: per-direction relative std ~2%, the bias term 1/(πρ) is ~3% of the
     * figure and included: tolerance 6%. */
    double want = cube_cd_closed(sn, sh, o.n_points);
    CHECK_NEAR(r.cd / want, 1.0, 0.06, "eval CD of offset cubes / closed form");
    CHECK(r.nc > 0.5 && r.nc < 1.0, "NC of offset cubes %g", r.nc);

    /* Reproducible; a coarser grid and fewer points are honoured. */
    metrics_t r2;
    metrics_eval(&a, &b, &o, &r2);
    CHECK(memcmp(&r, &r2, sizeof r) == 0, "eval is not reproducible");
    o.res = 64;
    o.n_points = 500;
    CHECK(metrics_eval(&a, &b, &o, &r2) == 0, "%s", cnc_last_error());
    ca = centres_in(-sn / 2, sn / 2, 64), cb = centres_in(-sn / 2 + sh, sn / 2 + sh, 64);
    ci = centres_in(-sn / 2 + sh, sn / 2, 64), cu = ca + cb - ci;
    CHECK_NEAR(r2.iou, (double)ci / cu, 1e-12, "IoU at 64³ vs centre counts");
    o.res = 0;
    CHECK(metrics_eval(&a, &b, &o, &r2) == CNC_EINVAL, "res 0 accepted");
    o.res = 64;
    o.n_points = 0;
    CHECK(metrics_eval(&a, &b, &o, &r2) == CNC_EINVAL, "0 points accepted");
    mesh_free(&a);
    mesh_free(&b);
}

int main(void)
{
    test_iou_f1();
    test_kdtree();
    test_sampling();
    test_chamfer_cubes();
    test_eval();
    return test_report("test_metrics");
}
