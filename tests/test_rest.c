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
#include <stdlib.h>
#include <string.h>

static const double I3[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};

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
        for (int k = 0; k < nops; k++) {
            machine_op_t *o = &ops[k];
            memset(o, 0, sizeof *o);
            o->type = MACHINE_OP_MILL;
            o->theta[0] = it & 1 ? cnc_rng_range(&rng, -0.8, 0.8) : 0;
            o->theta[1] = it & 2 ? cnc_rng_range(&rng, -0.8, 0.8) : 0;
            machine_rotation(o->theta[0], o->theta[1], o->R);
            o->radius = cnc_rng_range(&rng, 0.1, 0.4);
            o->depth = cnc_rng_range(&rng, -0.4, 0.4);
            o->n_path = 4;
            o->path = paths[k];
            for (int j = 0; j < 8; j++)
                paths[k][j] = cnc_rng_range(&rng, -1, 1);
            CHECK(rest_stock_carve(rs, o) == 0, "%s", cnc_last_error());
        }
        /* queries in the frame of the last op (as the post asks for the next one) */
        const double *R = ops[nops - 1].R, zero[3] = {0, 0, 0};
        for (int qi = 0; qi < 12; qi++) {
            double q[4], h;
            for (int j = 0; j < 4; j++)
                q[j] = cnc_rng_range(&rng, -1, 1);
            const double reach = cnc_rng_range(&rng, 0.05, 0.3);
            CHECK(rest_stock_heights(rs, R, zero, 1, q, 2, reach, &h) == 0, "%s",
                  cnc_last_error());
            /* the exact top: points w within reach of the segment, every z, turned back to the
             * part frame p = R^T w */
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

int main(void)
{
    test_slot();
    test_conservative();
    return test_report("test_rest");
}
