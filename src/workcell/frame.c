/* frame.c — the set-up frame (workcell.h): where the stock sits on the table, where the work zero
 * and the rotary pivot are, and the clearance heights the post and the simulator share. */
#include "workcell/workcell.h"
#include "util/cnc_error.h"

#include <math.h>
#include <string.h>

int workcell_frame_init(workcell_frame_t *f, const machfile_t *m, const double stock_mm[3],
                        const double work_zero[3])
{
    memset(f, 0, sizeof *f);
    for (int a = 0; a < 3; a++) {
        CNC_CHECK(isfinite(stock_mm[a]) && stock_mm[a] > 0, CNC_EINVAL,
                  "stock size %g mm must be positive", stock_mm[a]);
        CNC_CHECK(isfinite(work_zero[a]), CNC_EINVAL, "work zero %g mm is not finite",
                  work_zero[a]);
        f->stock[a] = stock_mm[a];
    }
    /* The stock is centred on the part centre (plan-format.md), so with the work zero at the
     * stock's top centre the part centre is H/2 below it. */
    f->c0[0] = -work_zero[0], f->c0[1] = -work_zero[1];
    f->c0[2] = -0.5 * stock_mm[2] - work_zero[2];
    if (m->pivot_at_part)
        memcpy(f->pivot, f->c0, sizeof f->pivot);
    else
        memcpy(f->pivot, m->pivot, sizeof f->pivot);
    return 0;
}

void workcell_frame_place(const workcell_frame_t *f, const double Rt[9], const double x[3],
                          double w[3])
{
    const double *P = f->pivot;
    const double v[3] = {f->c0[0] + x[0] - P[0], f->c0[1] + x[1] - P[1], f->c0[2] + x[2] - P[2]};
    for (int i = 0; i < 3; i++)
        w[i] = Rt[3 * i] * v[0] + Rt[3 * i + 1] * v[1] + Rt[3 * i + 2] * v[2] + P[i];
}

/* The farthest point from the pivot of a box lo..hi given relative to the part centre. */
static double box_reach2(const workcell_frame_t *f, const double lo[3], const double hi[3])
{
    double r2 = 0;
    for (int k = 0; k < 8; k++) {
        double d2 = 0;
        for (int a = 0; a < 3; a++) {
            const double x = f->c0[a] + ((k >> a) & 1 ? hi[a] : lo[a]) - f->pivot[a];
            d2 += x * x;
        }
        r2 = fmax(r2, d2);
    }
    return r2;
}

double workcell_index_height(const workcell_frame_t *f, const machfile_t *m)
{
    /* Everything that turns with the table and stands over its middle stays inside the sphere
     * about the pivot through its farthest corner: the stock, and the workholding on it (the
     * vise's jaws and body, a fixture plate). The jaws stand beside the stock, so an index that
     * turns them up (A-90 lifts the +Y jaw a jaw's thickness above the turned stock's top)
     * needs the tool above their sphere too, not only the stock's. The table itself is left to
     * the simulator's swept check: a disc under the vise, it turns away from the spindle's
     * column over the part instead of into it (docs/posts.md "Clearance heights"). */
    const double half[3] = {0.5 * f->stock[0], 0.5 * f->stock[1], 0.5 * f->stock[2]};
    const double lo[3] = {-half[0], -half[1], -half[2]};
    double r2 = box_reach2(f, lo, half);
    mf_solid_t s[MF_MAX_SOLIDS];
    const int n = machfile_keepout(m, half, s);
    for (int i = 0; i < n; i++)
        if (s[i].what == MF_KEEP_FIXTURE)
            r2 = fmax(r2, box_reach2(f, s[i].lo, s[i].hi));
    return f->pivot[2] + sqrt(r2) + m->clearance_mm;
}

double workcell_rapid_height(const workcell_frame_t *f, const machfile_t *m, double s0_deg,
                             double s1_deg)
{
    double Rt[9], top = -INFINITY;
    machfile_table_rotation(m, s0_deg, s1_deg, Rt);
    for (int k = 0; k < 8; k++) {
        double x[3], w[3];
        for (int a = 0; a < 3; a++)
            x[a] = ((k >> a) & 1 ? 0.5 : -0.5) * f->stock[a];
        workcell_frame_place(f, Rt, x, w);
        top = fmax(top, w[2]);
    }
    return top + m->rapid_clear_mm;
}
