/* test_rest.c — the post's rest stock (post/rest.h) against the exact machining model
 * (machine_eval_point, eq. 9): a known answer for one slot, then the property the post relies
 * on — the rest stock never says "air" where the exact model still has material — over random
 * tilted operations and random query paths; and bad inputs. */
#include "post/rest.h"
#include "machine/machine.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "testlib.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static const double I3[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};

/* The slot of test_slot cut in a fresh 2 x 2 x 2 stock of 0.05 cells (radius 0.5, tip at z = 0,
 * along x), recorded in the identity frame's column map too when `columns`; NULL (checked) on
 * failure. */
static rest_stock_t *slot_stock(int columns)
{
    const double half[3] = {1, 1, 1}, zero[3] = {0, 0, 0};
    rest_stock_t *rs = rest_stock_new(half, 0.05);
    CHECK(rs != NULL, "%s", cnc_last_error());
    if (!rs)
        return NULL;
    double path[4] = {-2, 0, 2, 0};
    machine_op_t op = {.type = MACHINE_OP_MILL, .radius = 0.5, .depth = 0, .n_path = 2,
                       .path = path};
    memcpy(op.R, I3, sizeof I3);
    CHECK(rest_stock_carve(rs, &op) == 0, "%s", cnc_last_error());
    if (columns) {
        CHECK(rest_stock_carve_columns(rs, I3, zero, 1, path, 2, 0.5, 0) == 0, "%s",
              cnc_last_error());
        CHECK(rest_stock_record_sweep(rs, I3, zero, 1, path, 2, 0.5, 0) == 0, "%s",
              cnc_last_error());
    }
    return rs;
}

/* A slot along x through the top half of a 2 x 2 x 2 stock: radius 0.5, tip at z = 0. */
static void test_slot(void)
{
    const double half[3] = {1, 1, 1}, zero[3] = {0, 0, 0};
    rest_stock_t *rs = rest_stock_new(half, 0.05);
    CHECK(rs != NULL, "%s", cnc_last_error());
    if (!rs)
        return;
    const long all = rest_stock_count(rs);
    CHECK(all == 40L * 40 * 40, "cells %ld", all);
    double path[4] = {-2, 0, 2, 0};
    machine_op_t op = {.type = MACHINE_OP_MILL, .radius = 0.5, .depth = 0, .n_path = 2,
                       .path = path};
    memcpy(op.R, I3, sizeof I3);
    CHECK(rest_stock_carve(rs, &op) == 0, "%s", cnc_last_error());
    const long left = rest_stock_count(rs);
    /* the slot holds 2 x (1 - 2 m) x (1 - m) whole cells' worth at most, and at least the
     * cells of a slot shrunk by one more cell */
    CHECK(left < all && left > all / 2, "cells left %ld of %ld", left, all);
    const double m = rest_stock_margin(rs);
    CHECK_NEAR(m, 0.5 * sqrt(3) * 0.05, 1e-12, "margin");
    double h[4];
    /* inside the slot, reach 0.2: the floor z = 0, raised at most by the margins */
    double in[4] = {-0.5, 0, 0.5, 0};
    CHECK(rest_stock_heights(rs, I3, zero, 1, in, 2, 0.2, h) == 0, "%s", cnc_last_error());
    CHECK(h[0] >= 0 && h[0] <= 3 * m + 0.05, "height in the slot %.4f (floor 0)", h[0]);
    /* beside it, reaching fresh stock: the top z = 1 */
    double out[4] = {-0.5, 0.6, 0.5, 0.6};
    CHECK(rest_stock_heights(rs, I3, zero, 1, out, 2, 0.2, h) == 0, "%s", cnc_last_error());
    CHECK(h[0] >= 1, "height beside the slot %.4f (top 1)", h[0]);
    /* a path off the stock has nothing under it */
    double off[4] = {3, 3, 4, 3};
    CHECK(rest_stock_heights(rs, I3, zero, 1, off, 2, 0.2, h) == 0, "%s", cnc_last_error());
    CHECK(h[0] == -INFINITY, "off the stock %.4f", h[0]);
    /* an output frame in mm (unit 10), shifted: the same answer scaled */
    const double M10[9] = {10, 0, 0, 0, 10, 0, 0, 0, 10}, c[3] = {5, 0, -20};
    double in10[4] = {0, 0, 10, 0};
    CHECK(rest_stock_heights(rs, M10, c, 10, in10, 2, 2, h) == 0, "%s", cnc_last_error());
    CHECK(h[0] >= -20 && h[0] <= -20 + 10 * (3 * m + 0.05), "scaled height %.4f", h[0]);
    /* bad inputs */
    double bad[4] = {0, NAN, 1, 0};
    CHECK(rest_stock_heights(rs, I3, zero, 1, bad, 2, 0.2, h) == CNC_EINVAL, "NaN point");
    CHECK(rest_stock_heights(rs, I3, zero, 0, in, 2, 0.2, h) == CNC_EINVAL, "unit 0");
    rest_stock_free(rs);
    CHECK(rest_stock_new((double[3]){1, 0, 1}, 0.1) == NULL, "zero half-extent");
    CHECK(rest_stock_new(half, NAN) == NULL, "NaN cell");
}

/* nops random milling operations (tilted about x when bit 0 of `it` is set, about y when bit
 * 1 is: both tests draw them in this order), radii in [r0, r1], depths in [d0, d1], four path
 * points in [-1, 1]^2 each, carved into rs in turn. */
static void random_ops(cnc_rng_t *rng, int it, int nops, double r0, double r1, double d0,
                       double d1, machine_op_t *ops, double (*paths)[8], rest_stock_t *rs)
{
    for (int k = 0; k < nops; k++) {
        machine_op_t *o = &ops[k];
        memset(o, 0, sizeof *o);
        o->type = MACHINE_OP_MILL;
        o->theta[0] = it & 1 ? cnc_rng_range(rng, -0.8, 0.8) : 0;
        o->theta[1] = it & 2 ? cnc_rng_range(rng, -0.8, 0.8) : 0;
        machine_rotation(o->theta[0], o->theta[1], o->R);
        o->radius = cnc_rng_range(rng, r0, r1);
        o->depth = cnc_rng_range(rng, d0, d1);
        o->n_path = 4;
        o->path = paths[k];
        for (int j = 0; j < 8; j++)
            paths[k][j] = cnc_rng_range(rng, -1, 1);
        CHECK(rest_stock_carve(rs, o) == 0, "%s", cnc_last_error());
    }
}

/* The exact model's highest material within `reach` of the segment q (frame w = R p, turned
 * back to the part frame p = R^T w), sampled: 25 points along it, a disc of 13 x 13 offsets,
 * z in steps of 0.01 from 1.3 down; -INFINITY where there is none. */
static double exact_top(const double half[3], const machine_op_t *ops, int nops,
                        const double *R, const double q[4], double reach)
{
    double top = -INFINITY;
    for (int a = 0; a <= 24; a++)
        for (int b = -6; b <= 6; b++)
            for (int cdx = -6; cdx <= 6; cdx++) {
                if (b * b + cdx * cdx > 36)
                    continue;
                const double u = a / 24.0;
                const double wx = q[0] + u * (q[2] - q[0]) + reach * b / 6.0;
                const double wy = q[1] + u * (q[3] - q[1]) + reach * cdx / 6.0;
                for (double wz = 1.3; wz > top && wz >= -1.3; wz -= 0.01) {
                    const double p[3] = {R[0] * wx + R[3] * wy + R[6] * wz,
                                         R[1] * wx + R[4] * wy + R[7] * wz,
                                         R[2] * wx + R[5] * wy + R[8] * wz};
                    if (machine_eval_point(half, ops, nops, p) < 0) {
                        top = wz;
                        break;
                    }
                }
            }
    return top;
}

/* The safety property: for random tilted ops carved in turn, the rest height over a random
 * query segment is at least the highest point the exact model still has material within the
 * reach, sampled finely. */
static void test_conservative(void)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 17);
    const double half[3] = {1.0, 0.7, 0.5};
    int worst_ok = 1, tested = 0;
    double worst = INFINITY;
    for (int it = 0; it < 6; it++) {
        rest_stock_t *rs = rest_stock_new(half, 0.04);
        CHECK(rs != NULL, "%s", cnc_last_error());
        if (!rs)
            return;
        machine_op_t ops[4];
        double paths[4][8];
        const int nops = 1 + it % 4;
        random_ops(&rng, it, nops, 0.1, 0.4, -0.4, 0.4, ops, paths, rs);
        /* queries in the frame of the last op (as the post asks for the next one) */
        const double *R = ops[nops - 1].R, zero[3] = {0, 0, 0};
        for (int qi = 0; qi < 12; qi++) {
            double q[4], h;
            for (int j = 0; j < 4; j++)
                q[j] = cnc_rng_range(&rng, -1, 1);
            const double reach = cnc_rng_range(&rng, 0.05, 0.3);
            CHECK(rest_stock_heights(rs, R, zero, 1, q, 2, reach, &h) == 0, "%s",
                  cnc_last_error());
            /* the exact top: points w within reach of the segment, every z */
            const double top = exact_top(half, ops, nops, R, q, reach);
            tested++;
            if (top > -INFINITY) {
                worst = fmin(worst, h - top);
                if (!(h >= top - 0.01)) /* the sampling step */
                    worst_ok = 0;
            }
        }
        rest_stock_free(rs);
    }
    CHECK(worst_ok, "a rest height %.4f below the exact material top", worst);
    CHECK(tested == 72, "queries %d", tested);
    printf("rest: %d queries, closest rest height above the exact top %.4f\n", tested, worst);
}

/* rest_stock_clearance: a known answer beside one slot, then the safety property the light
 * cuts rely on: the clearance never exceeds the exact model's nearest material above z. */
static void test_clearance(void)
{
    const double half[3] = {1, 1, 1}, zero[3] = {0, 0, 0};
    rest_stock_t *rs = slot_stock(0);
    if (!rs)
        return;
    const double slack = rest_stock_margin(rs) + 0.5 * 0.05 * 0.70710678118654752;
    double d;
    /* along y = 0.3 inside the slot, above z = 0.1: the slot's wall at y = 0.5, 0.2 away, less
     * the cells the carve could not call cut (one) and the slack */
    double in[4] = {-0.5, 0.3, 0.5, 0.3};
    CHECK(rest_stock_clearance(rs, I3, zero, 1, in, 2, 0.6, 0.1, &d) == 0, "%s", cnc_last_error());
    CHECK(d <= 0.2 + 1e-9 && d >= 0.2 - 0.05 - slack - 1e-9, "clearance in the slot %.4f (0.2)",
          d);
    /* the same, but only material above z = 1.5 counts: there is none */
    CHECK(rest_stock_clearance(rs, I3, zero, 1, in, 2, 0.6, 1.5, &d) == 0 && d == INFINITY,
          "nothing above the stock: %g", d);
    /* within a reach of 0.1 of the slot's middle there is no material above z = 0.1 ... */
    double mid[4] = {-0.5, 0, 0.5, 0};
    CHECK(rest_stock_clearance(rs, I3, zero, 1, mid, 2, 0.1, 0.1, &d) == 0 && d == INFINITY,
          "middle, short reach: %g", d);
    /* ... but below z = 0 the floor is everywhere: clearance 0 */
    CHECK(rest_stock_clearance(rs, I3, zero, 1, mid, 2, 0.1, -0.2, &d) == 0 && d == 0,
          "on the floor: %g", d);
    /* rest_stock_engagement: on the slot's middle line a cutter of radius 0.6 meets both walls
     * (0.5 away) at once, 2 x 0.1 at least; the one-sided figure is half that */
    double ae;
    CHECK(rest_stock_engagement(rs, I3, zero, 1, mid, 2, 0.6, 0.1, &ae) == 0 &&
              ae >= 2 * (0.6 - 0.5) - 1e-9 && ae <= 1.2,
          "both walls: engagement %.4f (>= 0.2)", ae);
    CHECK(rest_stock_clearance(rs, I3, zero, 1, mid, 2, 0.6, 0.1, &d) == 0 && ae > 0.6 - d,
          "both walls: engagement %.4f, one side %.4f", ae, 0.6 - d);
    CHECK(rest_stock_engagement(rs, I3, zero, 1, mid, 2, 0.6, 1.5, &ae) == 0 && ae == 0,
          "nothing above the stock: engagement %g", ae);
    double bad[4] = {0, NAN, 1, 0};
    CHECK(rest_stock_clearance(rs, I3, zero, 1, bad, 2, 0.1, 0, &d) == CNC_EINVAL, "NaN point");
    rest_stock_free(rs);

    /* Head-on (rest.c ENGAGE_CORNER_DEG): a slot ending at x = 0 (its round end reaches
     * x = 0.5); a cutter of radius 0.5 fed along it to x = 0.1 meets the end wall across its
     * whole width, 0.1 ahead: engagement near the diameter, not twice 0.5 - 0.4 */
    {
        rest_stock_t *r3 = rest_stock_new(half, 0.05);
        CHECK(r3 != NULL, "%s", cnc_last_error());
        double sp[4] = {-2, 0, 0, 0};
        machine_op_t so = {.type = MACHINE_OP_MILL, .radius = 0.5, .depth = 0, .n_path = 2,
                           .path = sp};
        memcpy(so.R, I3, sizeof I3);
        CHECK(r3 && rest_stock_carve(r3, &so) == 0, "%s", cnc_last_error());
        double to[4] = {-0.8, 0, 0.1, 0};
        CHECK(r3 && rest_stock_engagement(r3, I3, zero, 1, to, 2, 0.5, 0.1, &ae) == 0 &&
                  ae >= 0.8,
              "head-on into the slot's end: engagement %.4f (>= 0.8)", ae);
        /* the same cutter stopping well short of the end meets only the slot's walls */
        double sh[4] = {-1.5, 0, -0.8, 0};
        CHECK(r3 && rest_stock_engagement(r3, I3, zero, 1, sh, 2, 0.5, 0.1, &ae) == 0 &&
                  ae < 0.5,
              "short of the end: engagement %.4f (< 0.5)", ae);
        rest_stock_free(r3);
    }

    /* the property, over random tilted ops and queries */
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 23);
    const double h2[3] = {1.0, 0.7, 0.5};
    int ok = 1, tested = 0, found = 0;
    double worst = INFINITY;
    for (int it = 0; it < 6; it++) {
        rest_stock_t *r2 = rest_stock_new(h2, 0.04);
        CHECK(r2 != NULL, "%s", cnc_last_error());
        if (!r2)
            return;
        machine_op_t ops[4];
        double paths[4][8];
        const int nops = 1 + it % 4;
        random_ops(&rng, it, nops, 0.2, 0.5, -0.4, 0.3, ops, paths, r2);
        const double *R = ops[nops - 1].R;
        for (int qi = 0; qi < 10; qi++) {
            double q[4];
            for (int j = 0; j < 4; j++)
                q[j] = cnc_rng_range(&rng, -0.9, 0.9);
            const double reach = cnc_rng_range(&rng, 0.05, 0.4), z = cnc_rng_range(&rng, -0.5, 0.4);
            CHECK(rest_stock_clearance(r2, R, zero, 1, q, 2, reach, z, &d) == 0, "%s",
                  cnc_last_error());
            /* the exact nearest material above z within reach of the segment (sampled) */
            double near = INFINITY;
            for (int a = 0; a <= 24; a++)
                for (int b = -12; b <= 12; b++)
                    for (int c = -12; c <= 12; c++) {
                        if (b * b + c * c > 144)
                            continue;
                        const double u = a / 24.0, ox = reach * b / 12.0, oy = reach * c / 12.0;
                        const double wx = q[0] + u * (q[2] - q[0]) + ox;
                        const double wy = q[1] + u * (q[3] - q[1]) + oy;
                        const double dist = hypot(ox, oy);
                        if (!(dist < near))
                            continue;
                        for (double wz = z + 0.005; wz <= 1.3; wz += 0.02) {
                            const double p[3] = {R[0] * wx + R[3] * wy + R[6] * wz,
                                                 R[1] * wx + R[4] * wy + R[7] * wz,
                                                 R[2] * wx + R[5] * wy + R[8] * wz};
                            if (machine_eval_point(h2, ops, nops, p) < 0) {
                                near = dist;
                                break;
                            }
                        }
                    }
            tested++;
            if (near < INFINITY) {
                found++;
                worst = fmin(worst, near - d);
                /* the sampling step across (reach / 12) */
                if (!(d <= near + reach / 12 + 1e-9))
                    ok = 0;
            }
        }
        rest_stock_free(r2);
    }
    CHECK(ok, "a clearance %.4f beyond the exact nearest material", -worst);
    CHECK(tested == 60 && found > 20, "queries %d, %d with material", tested, found);
    printf("rest clearance: %d queries (%d with material), least margin %.4f\n", tested, found,
           worst);
}


/* Column maps (rest.h): a slot cut along x (radius 0.5, tip at z = 0) in the frame I3. The next
 * cutter on the same line, of radius 0.45, meets only the slot's floor: with the cut recorded in
 * the frame's column map the height is the floor's, where the grid alone must answer the
 * stock's top (the band of cells along the slot's walls lies within 0.45 plus its margins). The
 * wall itself is still seen by a reach that crosses it. */
static void test_columns(void)
{
    const double half[3] = {1, 1, 1}, zero[3] = {0, 0, 0};
    double path[4] = {-2, 0, 2, 0};
    double h[2], ae;
    double mid[4] = {-0.5, 0, 0.5, 0};
    for (int cols = 0; cols < 2; cols++) {
        rest_stock_t *rs = slot_stock(cols);
        if (!rs)
            return;
        CHECK(rest_stock_heights(rs, I3, zero, 1, mid, 2, 0.45, h) == 0, "%s", cnc_last_error());
        if (cols)
            CHECK(h[0] >= 0 && h[0] <= 3 * rest_stock_margin(rs), "with columns: height %.4f "
                  "(the floor, 0)", h[0]);
        else
            CHECK(h[0] >= 1, "grid alone: height %.4f (the band along the walls: 1)", h[0]);
        /* above the floor's margin nothing is engaged with columns; the grid sees the band */
        CHECK(rest_stock_engagement(rs, I3, zero, 1, mid, 2, 0.45, 0.2, &ae) == 0, "%s",
              cnc_last_error());
        if (cols)
            CHECK(ae < 0.05, "with columns: engagement %.4f (none)", ae);
        else
            CHECK(ae > 0.05, "grid alone: engagement %.4f (the band)", ae);
        /* a reach of 0.6 crosses the walls at 0.5: the stock's top, columns or not */
        CHECK(rest_stock_heights(rs, I3, zero, 1, mid, 2, 0.6, h) == 0 && h[0] >= 1,
              "across the walls: height %.4f (1)", h[0]);
        /* another frame (shifted) has no column map: the grid's answer, or with the cut's
         * swept path (recorded in I3's frame) the floor's, 0.25 there */
        const double c1[3] = {0, 0, 0.25};
        double mid1[4] = {-0.5, 0, 0.5, 0};
        CHECK(rest_stock_heights(rs, I3, c1, 1, mid1, 2, 0.45, h) == 0, "%s", cnc_last_error());
        if (cols)
            CHECK(fabs(h[0] - 0.25) < 1e-6, "other frame: height %.4f (the floor, 0.25)", h[0]);
        else
            CHECK(h[0] >= 1.25, "other frame: height %.4f (1.25)", h[0]);
        rest_stock_free(rs);
    }
    rest_stock_t *rs = rest_stock_new(half, 0.05);
    if (rs) {
        double bad[4] = {0, NAN, 1, 0};
        CHECK(rest_stock_carve_columns(rs, I3, zero, 1, bad, 2, 0.5, 0) == CNC_EINVAL,
              "NaN point");
        CHECK(rest_stock_carve_columns(rs, I3, zero, 1, path, 2, NAN, 0) == CNC_EINVAL, "NaN r");
        CHECK(rest_stock_carve_columns(rs, I3, zero, 0, path, 2, 0.5, 0) == CNC_EINVAL, "unit 0");
        rest_stock_free(rs);
    }
}

/* Swept paths (rest.h): the slot of slot_stock cut again along the same line by the same cutter
 * (radius 0.5, the reach of the cutter itself) sees nothing above the slot's floor, where the
 * bins alone must answer the stock's top (the slot's walls lie in the band the bins cannot
 * resolve along the sweep's edge). A path moved 0.01 towards the wall, or a reach 1e-4 wider,
 * meets the wall's material above the floor and sees the top again; so does the grid alone. A
 * frame shifted by 0.25 sees the floor there (the swept paths across frames). A pass along a
 * quarter of the slot (its pieces within one recorded segment) sees the floor; a path across
 * the slot (over its walls) sees the top. */
static void test_swept(void)
{
    const double zero[3] = {0, 0, 0};
    double same[4] = {-0.8, 0, 0.8, 0}, moved[4] = {-0.8, 0.01, 0.8, 0.01};
    double part[6] = {-0.5, 0, -0.25, 0, 0, 0}, across[4] = {0, -0.8, 0, 0.8};
    double h[2];
    for (int cols = 0; cols < 2; cols++) {
        rest_stock_t *rs = slot_stock(cols);
        if (!rs)
            return;
        const double m = rest_stock_margin(rs);
        CHECK(rest_stock_heights(rs, I3, zero, 1, same, 2, 0.5, h) == 0, "%s",
              cnc_last_error());
        if (cols)
            CHECK(h[0] <= 1e-6, "the same cut again: height %.4f (the floor, 0)", h[0]);
        else
            CHECK(h[0] >= 1, "the grid alone: height %.4f (the stock's top, 1)", h[0]);
        CHECK(rest_stock_heights(rs, I3, zero, 1, moved, 2, 0.5, h) == 0 && h[0] >= 1,
              "0.01 towards the wall: height %.4f (the top, 1)", h[0]);
        CHECK(rest_stock_heights(rs, I3, zero, 1, same, 2, 0.5001, h) == 0 && h[0] >= 1,
              "a reach 1e-4 wider: height %.4f (the top, 1)", h[0]);
        CHECK(rest_stock_heights(rs, I3, zero, 1, part, 3, 0.5, h) == 0, "%s",
              cnc_last_error());
        if (cols)
            CHECK(h[0] <= 1e-6 && h[1] <= 1e-6, "along a quarter: heights %.4f %.4f (0)", h[0],
                  h[1]);
        CHECK(rest_stock_heights(rs, I3, zero, 1, across, 2, 0.2, h) == 0 && h[0] >= 1,
              "across the slot: height %.4f (1)", h[0]);
        /* a frame shifted up by 0.25: the cut recorded in I3's frame holds this one's box too */
        const double c1[3] = {0, 0, 0.25};
        CHECK(rest_stock_heights(rs, I3, c1, 1, same, 2, 0.5, h) == 0, "%s", cnc_last_error());
        if (cols)
            CHECK(fabs(h[0] - 0.25) < 1e-6, "another frame: height %.4f (the floor, 0.25)", h[0]);
        else
            CHECK(h[0] >= 1.25 - m, "another frame: height %.4f (1.25)", h[0]);
        /* the slices: none above the floor's */
        uint64_t mk[1];
        CHECK(rest_stock_heights_sliced(rs, I3, zero, 1, same, 2, 0.5, -1, 1, h, mk) == 0,
              "%s", cnc_last_error());
        if (cols)
            CHECK(mk[0] == (mk[0] & rest_stock_slices(-1, 1, -INFINITY, 0)),
                  "slices above the floor: mask %016llx", (unsigned long long)mk[0]);
        rest_stock_free(rs);
    }
}

/* Swept paths across set-up orientations (rest.h): A, from the top (frame I3), clears the whole
 * upper half of a 2 x 2 x 2 stock (a slot of radius 1.2 along x, tip at z = 0). B looks from
 * the side (frame w = (x, -z, y): the tool along -y) along a segment whose reach of 0.2 just
 * touches A's floor: the box of what lies within its reach above any height is inside A's cut,
 * so nothing is left there (the stock's bottom in B's frame, -1), where the grid alone sees the
 * floor's cells within its margin at every height up to the stock's side (1). Moved 0.01 into
 * the floor, the same query must see that material all the way up. */
static void test_swept_frames(void)
{
    const double half[3] = {1, 1, 1}, zero[3] = {0, 0, 0};
    const double side[9] = {1, 0, 0, 0, 0, -1, 0, 1, 0};
    double path[4] = {-2, 0, 2, 0};
    for (int rec = 0; rec < 2; rec++) {
        rest_stock_t *rs = rest_stock_new(half, 0.05);
        CHECK(rs != NULL, "%s", cnc_last_error());
        if (!rs)
            return;
        machine_op_t op = {.type = MACHINE_OP_MILL, .radius = 1.2, .depth = 0, .n_path = 2,
                           .path = path};
        memcpy(op.R, I3, sizeof I3);
        CHECK(rest_stock_carve(rs, &op) == 0 &&
                  rest_stock_carve_columns(rs, I3, zero, 1, path, 2, 1.2, 0) == 0,
              "%s", cnc_last_error());
        if (rec)
            CHECK(rest_stock_record_sweep(rs, I3, zero, 1, path, 2, 1.2, 0) == 0, "%s",
                  cnc_last_error());
        double q[4] = {-0.5, -0.2, 0.5, -0.2}, h;
        CHECK(rest_stock_heights(rs, side, zero, 1, q, 2, 0.2, &h) == 0, "%s", cnc_last_error());
        if (rec)
            CHECK(h <= -1 + 1e-6, "from the side, on A's floor: height %.4f (-1: none)", h);
        else
            CHECK(h >= 1, "grid alone: height %.4f (the floor's band, 1)", h);
        double q2[4] = {-0.5, -0.19, 0.5, -0.19};
        CHECK(rest_stock_heights(rs, side, zero, 1, q2, 2, 0.2, &h) == 0 && h >= 1,
              "0.01 into the floor: height %.4f (1)", h);
        /* another set-up's cuts are not trusted (rest_stock_set_group): the grid's answer */
        rest_stock_set_group(rs, 2);
        CHECK(rest_stock_heights(rs, side, zero, 1, q, 2, 0.2, &h) == 0 && h >= 1,
              "set-up 2: height %.4f (the grid's, 1)", h);
        rest_stock_free(rs);
    }
    /* A's slot of radius 0.95 leaves the stock's last 0.05 (|y| > 0.95) above its floor: the
     * box from B's height up to the stock's face meets it, whatever the height */
    rest_stock_t *rs = rest_stock_new(half, 0.05);
    CHECK(rs != NULL, "%s", cnc_last_error());
    if (!rs)
        return;
    machine_op_t op = {.type = MACHINE_OP_MILL, .radius = 0.95, .depth = 0, .n_path = 2,
                       .path = path};
    memcpy(op.R, I3, sizeof I3);
    CHECK(rest_stock_carve(rs, &op) == 0 &&
              rest_stock_carve_columns(rs, I3, zero, 1, path, 2, 0.95, 0) == 0 &&
              rest_stock_record_sweep(rs, I3, zero, 1, path, 2, 0.95, 0) == 0,
          "%s", cnc_last_error());
    double q[4] = {-0.5, -0.2, 0.5, -0.2}, h;
    CHECK(rest_stock_heights(rs, side, zero, 1, q, 2, 0.2, &h) == 0 && h >= 0.95,
          "the slot 0.05 short of the stock's side: height %.4f (at least 0.95)", h);
    rest_stock_free(rs);
}

/* The quick kernels against their naive twins (rest_stock_set_naive): the same random cuts in
 * two stocks (with their column maps and swept paths in the cuts' own frames), one carved and
 * asked cell by cell and bin by bin, in the cuts' frames, quarter-turn frames (the tool along each grid
 * axis, turned about it), frames tilted by 1e-9 (the row filter's steepest case) and by a few
 * degrees: heights, slices and engagements equal to the bit. */
static void test_naive_twins(void)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 37);
    const double half[3] = {1.0, 0.7, 0.5}, zero[3] = {0, 0, 0};
    rest_stock_t *a = rest_stock_new(half, 0.03), *b = rest_stock_new(half, 0.03);
    CHECK(a && b, "%s", cnc_last_error());
    if (!a || !b) {
        rest_stock_free(a);
        rest_stock_free(b);
        return;
    }
    rest_stock_set_naive(b, 1);
    machine_op_t ops[6];
    double paths[6][8];
    random_ops(&rng, 3, 4, 0.1, 0.4, -0.3, 0.3, ops, paths, a);
    /* and two untilted ones: the carve column by column (the tool along a grid axis) */
    random_ops(&rng, 0, 2, 0.1, 0.4, -0.3, 0.3, ops + 4, paths + 4, a);
    /* the ops' own frames get column maps (the fine maps and their windows) and swept paths */
    for (int k = 0; k < 6; k++)
        for (int t = 0; t < 2; t++) {
            rest_stock_t *r = t ? b : a;
            CHECK((!t || rest_stock_carve(b, &ops[k]) == 0) &&
                      rest_stock_carve_columns(r, ops[k].R, zero, 1, ops[k].path, 4,
                                               ops[k].radius, ops[k].depth) == 0 &&
                      rest_stock_record_sweep(r, ops[k].R, zero, 1, ops[k].path, 4,
                                              ops[k].radius, ops[k].depth) == 0,
                  "%s", cnc_last_error());
        }
    /* frames: w = M p, M a rotation (and a unit of 2.5 for one) */
    double frames[12][9];
    int nf = 0;
    for (int k = 0; k < 4; k++)
        memcpy(frames[nf++], ops[k].R, sizeof ops[k].R);
    const double quarter[4][9] = {{1, 0, 0, 0, 1, 0, 0, 0, 1},
                                  {0, 1, 0, -1, 0, 0, 0, 0, 1},
                                  {1, 0, 0, 0, 0, -1, 0, 1, 0},
                                  {0, 0, 1, 0, 1, 0, -1, 0, 0}};
    for (int f = 0; f < 4; f++)
        memcpy(frames[nf++], quarter[f], sizeof quarter[f]);
    const double tilts[3] = {1e-9, 0.05, 0.6};
    for (int t = 0; t < 3; t++) {
        double R[9];
        machine_rotation(tilts[t], 0.5 * tilts[t], R);
        memcpy(frames[nf++], R, sizeof R);
    }
    for (int i = 0; i < 9; i++)
        frames[nf][i] = 2.5 * quarter[2][i];
    nf++;
    int same = 1, queries = 0, met = 0;
    for (int f = 0; f < nf; f++) {
        const double unit = f == nf - 1 ? 2.5 : 1;
        for (int qi = 0; qi < 6; qi++) {
            double q[8];
            for (int j = 0; j < 8; j++) /* in an op's frame, half the queries on its path */
                q[j] = f < 4 && qi % 2 ? ops[f].path[j] : unit * cnc_rng_range(&rng, -1, 1);
            const double reach = unit * cnc_rng_range(&rng, 0.05, 0.3);
            double ha[3], hb[3], ea[3], eb[3];
            uint64_t ma[3], mb[3];
            const double zlo = -unit, zhi = unit;
            CHECK(rest_stock_heights_sliced(a, frames[f], zero, unit, q, 4, reach, zlo, zhi, ha,
                                            ma) == 0 &&
                      rest_stock_heights_sliced(b, frames[f], zero, unit, q, 4, reach, zlo, zhi,
                                                hb, mb) == 0 &&
                      rest_stock_engagement_seg(a, frames[f], zero, unit, q, 4, reach, 0, ea) ==
                          0 &&
                      rest_stock_engagement_seg(b, frames[f], zero, unit, q, 4, reach, 0, eb) ==
                          0,
                  "%s", cnc_last_error());
            for (int s = 0; s < 3; s++) {
                same &= ha[s] == hb[s] && ma[s] == mb[s] && ea[s] == eb[s];
                met += ha[s] > -INFINITY;
            }
            queries++;
        }
    }
    CHECK(same, "the quick kernels' answers differ from the naive twins'");
    CHECK(rest_stock_count(a) == rest_stock_count(b), "cells left %ld, %ld by the naive carve",
          rest_stock_count(a), rest_stock_count(b));
    CHECK(queries == 6 * nf && met > 20, "%d queries, %d segments with material", queries, met);
    printf("rest naive twins: %d queries in %d frames, %d segments with material, all equal\n",
           queries, nf, met);
    rest_stock_free(a);
    rest_stock_free(b);
}

/* The safety property across orientations: random ops, each in its own tilted frame, carved
 * and recorded there; queries in every op's frame (along another op's path or at random) are
 * never below the exact model's material top within reach. */
static void test_swept_frames_conservative(void)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 31);
    const double half[3] = {1.0, 0.7, 0.5}, zero[3] = {0, 0, 0};
    int ok = 1, tested = 0, lower = 0;
    double worst = INFINITY;
    for (int it = 0; it < 8; it++) {
        rest_stock_t *rs = rest_stock_new(half, 0.04), *plain = rest_stock_new(half, 0.04);
        CHECK(rs && plain, "%s", cnc_last_error());
        if (!rs || !plain) {
            rest_stock_free(rs);
            rest_stock_free(plain);
            return;
        }
        machine_op_t ops[4];
        double paths[4][8];
        const int nops = 2 + it % 3;
        random_ops(&rng, 3, nops, 0.2, 0.9, -0.4, 0.3, ops, paths, plain);
        for (int k = 0; k < nops; k++) {
            CHECK(rest_stock_carve(rs, &ops[k]) == 0 &&
                      rest_stock_carve_columns(rs, ops[k].R, zero, 1, ops[k].path, 4,
                                               ops[k].radius, ops[k].depth) == 0 &&
                      rest_stock_record_sweep(rs, ops[k].R, zero, 1, ops[k].path, 4,
                                              ops[k].radius, ops[k].depth) == 0 &&
                      rest_stock_carve_columns(plain, ops[k].R, zero, 1, ops[k].path, 4,
                                               ops[k].radius, ops[k].depth) == 0,
                  "%s", cnc_last_error());
        }
        for (int qi = 0; qi < 12; qi++) {
            const double *R = ops[qi % nops].R;
            double q[4], h, hp;
            if (qi & 1)
                memcpy(q, ops[(qi / 2 + 1) % nops].path + 2 * (qi / 2 % 3), 4 * sizeof *q);
            else
                for (int j = 0; j < 4; j++)
                    q[j] = cnc_rng_range(&rng, -1, 1);
            const double reach = cnc_rng_range(&rng, 0.05, 0.3);
            CHECK(rest_stock_heights(rs, R, zero, 1, q, 2, reach, &h) == 0 &&
                      rest_stock_heights(plain, R, zero, 1, q, 2, reach, &hp) == 0,
                  "%s", cnc_last_error());
            lower += h < hp - 0.05;
            const double top = exact_top(half, ops, nops, R, q, reach);
            tested++;
            if (top > -INFINITY) {
                worst = fmin(worst, h - top);
                if (!(h >= top - 0.01))
                    ok = 0;
            }
        }
        rest_stock_free(rs);
        rest_stock_free(plain);
    }
    CHECK(ok, "a height with swept paths %.4f below the exact material top", worst);
    CHECK(tested == 96, "queries %d", tested);
    CHECK(lower > 0, "the swept paths never lowered a height (%d queries)", tested);
    printf("rest swept frames: %d queries, %d lower than without the records, closest above "
           "the exact top %.4f\n", tested, lower, worst);
}

/* The swept paths' skins (rest.h): the slot of slot_stock (radius 0.5, tip at z = 0) and a
 * cutter of radius 0.48 on a line 0.03 nearer one wall: its disc leaves the slot's sweep by a
 * ring x = 0.03 - (0.5 - 0.48) = 0.01 wide. Above the floor its engagement is at most the
 * ring's, max(2 x, the ring's chord 2 sqrt(R^2 - (R - x)^2)), and at least the 0.01 it truly
 * cuts from the wall; below the floor the bins' answer (more). rest_view_swept gives the floor
 * and x. */
static void test_swept_skin(void)
{
    const double zero[3] = {0, 0, 0};
    rest_stock_t *rs = slot_stock(1);
    if (!rs)
        return;
    double q[4] = {-0.6, 0.03, 0.6, 0.03}, ae, ae_low;
    const double R = 0.48, x = 0.01;
    const double ring = fmax(2 * x, 2 * sqrt(R * R - (R - x) * (R - x)));
    CHECK(fabs(rest_swept_ring_ae(R, x) - ring) < 1e-12 && rest_swept_ring_ae(R, 0) == 0 &&
              rest_swept_ring_ae(R, 2 * R) == 2 * R,
          "ring engagement %.6f (%.6f)", rest_swept_ring_ae(R, x), ring);
    CHECK(rest_stock_engagement(rs, I3, zero, 1, q, 2, R, 0.2, &ae) == 0 &&
              rest_stock_engagement(rs, I3, zero, 1, q, 2, R, -0.1, &ae_low) == 0,
          "%s", cnc_last_error());
    CHECK(ae <= ring + 1e-9 && ae >= x - 1e-9, "above the floor: engagement %.4f (%.4f at most, "
          "%.2f cut)", ae, ring, x);
    CHECK(ae_low > ring, "below the floor: engagement %.4f (the bins', above %.4f)", ae_low, ring);
    rest_view_t *v = NULL;
    CHECK(rest_view_new(rs, I3, zero, 1, q, 2, R, R, NAN, NAN, &v) == 0 && v, "%s",
          cnc_last_error());
    if (v) {
        double zs, xs;
        CHECK(rest_view_swept(v, 0.05, &zs, &xs) == 0 && fabs(zs) < 1e-12 &&
                  fabs(xs - x) < 1e-9,
              "skin: tip %.4f (0), ring %.6f (0.01)", zs, xs);
        CHECK(rest_view_swept(v, 0.005, &zs, &xs) == 0 && zs == INFINITY,
              "skin wider than emax: tip %g (none)", zs);
        rest_view_free(v);
    }
    rest_stock_free(rs);
}

/* The safety property with column maps: random ops in one frame, carved into the grid and the
 * frame's column map, random queries in that frame: the height is never below the exact
 * model's material top within reach, and never above the grid's own answer. */
static void test_columns_conservative(void)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 29);
    const double half[3] = {1.0, 0.7, 0.5}, zero[3] = {0, 0, 0};
    int ok = 1, lower = 0, tested = 0, not_above = 1;
    double worst = INFINITY;
    for (int it = 0; it < 6; it++) {
        rest_stock_t *rs = rest_stock_new(half, 0.04), *grid = rest_stock_new(half, 0.04);
        CHECK(rs && grid, "%s", cnc_last_error());
        if (!rs || !grid)
            return;
        machine_op_t ops[4];
        double paths[4][8];
        const int nops = 1 + it % 4;
        /* one frame for all: tilted as the first op draws it */
        random_ops(&rng, it, nops, 0.1, 0.4, -0.4, 0.4, ops, paths, rs);
        for (int k = 0; k < nops; k++) {
            memcpy(ops[k].R, ops[0].R, sizeof ops[0].R);
            memcpy(ops[k].theta, ops[0].theta, sizeof ops[0].theta);
        }
        rest_stock_free(rs);
        rs = rest_stock_new(half, 0.04);
        if (!rs)
            return;
        const double *R = ops[0].R;
        for (int k = 0; k < nops; k++) {
            CHECK(rest_stock_carve(rs, &ops[k]) == 0 && rest_stock_carve(grid, &ops[k]) == 0,
                  "%s", cnc_last_error());
            /* the machine frame is the output frame w = R p: the path and depth as they are */
            CHECK(rest_stock_carve_columns(rs, R, zero, 1, ops[k].path, 4, ops[k].radius,
                                           ops[k].depth) == 0 &&
                      rest_stock_record_sweep(rs, R, zero, 1, ops[k].path, 4, ops[k].radius,
                                              ops[k].depth) == 0,
                  "%s", cnc_last_error());
        }
        for (int qi = 0; qi < 12; qi++) {
            double q[4], h, hg;
            /* half the queries along an op's own path segment, where the band matters */
            if (qi & 1) {
                const double *pp = ops[qi % nops].path;
                memcpy(q, pp + 2 * (qi / 2 % 3), 4 * sizeof *q);
            } else
                for (int j = 0; j < 4; j++)
                    q[j] = cnc_rng_range(&rng, -1, 1);
            const double reach = cnc_rng_range(&rng, 0.05, 0.3);
            CHECK(rest_stock_heights(rs, R, zero, 1, q, 2, reach, &h) == 0 &&
                      rest_stock_heights(grid, R, zero, 1, q, 2, reach, &hg) == 0,
                  "%s", cnc_last_error());
            if (!(h <= hg))
                not_above = 0;
            lower += h < hg - 0.05;
            const double top = exact_top(half, ops, nops, R, q, reach);
            tested++;
            if (top > -INFINITY) {
                worst = fmin(worst, h - top);
                if (!(h >= top - 0.01))
                    ok = 0;
            }
        }
        rest_stock_free(rs);
        rest_stock_free(grid);
    }
    CHECK(ok, "a height with columns %.4f below the exact material top", worst);
    CHECK(not_above, "a height with columns above the grid's own");
    CHECK(lower > 0, "the column maps never lowered a height (%d queries)", tested);
    CHECK(tested == 72, "queries %d", tested);
    printf("rest columns: %d queries, %d lower than the grid's, closest above the exact top "
           "%.4f\n", tested, lower, worst);
}

/* One view (rest_view_new), asked for heights, then engagements at several levels, then heights
 * again, answers exactly as the one-off calls do, each of which builds its own maps (the
 * engagement's without slices, the view's with them): asking does not change the view. */
static void test_view(void)
{
    const double zero[3] = {0, 0, 0};
    rest_stock_t *rs = slot_stock(1);
    if (!rs)
        return;
    /* a zig-zag across the slot's wall */
    enum { N = 9 };
    double xy[2 * N];
    for (int i = 0; i < N; i++)
        xy[2 * i] = -0.8 + 0.2 * i, xy[2 * i + 1] = i % 2 ? 0.55 : 0.2;
    const double reach = 0.3, zlo = 0, zhi = 1;
    rest_view_t *v = NULL;
    CHECK(rest_view_new(rs, I3, zero, 1, xy, N, reach, reach, zlo, zhi, &v) == 0 && v, "%s",
          cnc_last_error());
    if (!v) {
        rest_stock_free(rs);
        return;
    }
    double h1[N - 1], h2[N - 1], h0[N - 1], e[N - 1], e0[N - 1];
    uint64_t m1[N - 1], m2[N - 1], m0[N - 1];
    CHECK(rest_view_heights(v, h1, m1) == 0, "heights");
    CHECK(rest_stock_heights_sliced(rs, I3, zero, 1, xy, N, reach, zlo, zhi, h0, m0) == 0,
          "one-off heights");
    int same = 1, met = 0;
    for (int s = 0; s < N - 1; s++)
        same &= h1[s] == h0[s] && m1[s] == m0[s];
    CHECK(same, "the view's heights and slices are the one-off call's");
    const double levels[3] = {0.6, 0.1, -0.2};
    for (int l = 0; l < 3; l++) {
        CHECK(rest_view_engagement(v, levels[l], e) == 0, "engagement");
        CHECK(rest_stock_engagement_seg(rs, I3, zero, 1, xy, N, reach, levels[l], e0) == 0,
              "one-off engagement");
        int eq = 1;
        for (int s = 0; s < N - 1; s++)
            eq &= e[s] == e0[s], met += e[s] > 0;
        CHECK(eq, "engagement at z = %g: the view's is the one-off call's", levels[l]);
    }
    CHECK(met > 0, "the path meets the wall somewhere (the comparison is not of zeros)");
    CHECK(rest_view_heights(v, h2, m2) == 0, "heights again");
    same = 1;
    for (int s = 0; s < N - 1; s++)
        same &= h2[s] == h1[s] && m2[s] == m1[s];
    CHECK(same, "the heights asked again are the same");
    rest_view_free(v);
    rest_view_free(NULL);
    rest_stock_free(rs);
}

int main(void)
{
    test_slot();
    test_conservative();
    test_clearance();
    test_columns();
    test_swept();
    test_swept_frames();
    test_swept_frames_conservative();
    test_naive_twins();
    test_swept_skin();
    test_columns_conservative();
    test_view();
    return test_report("test_rest");
}
