/* runner.c — the controller's run: replays the dry-run simulator's timeline (sim.h,
 * sim_result_t.move_end_s: rapids at the machine's rapid rate, feeds at F, tool changes and
 * index moves at the machine file's times, dwells) on the controller's clock, publishing the
 * line and the interpolated position (modbus_internal.h). */
#include "modbus_internal.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void runner_init(runner_t *r, const gc_prog_t *prog, const double *t_end, const double home[5])
{
    memset(r, 0, sizeof *r);
    r->prog = prog;
    r->t_end = t_end;
    memcpy(r->pos, home, sizeof r->pos);
    memcpy(r->from, home, sizeof r->from);
}

static int is_motion(const gc_move_t *m)
{
    return m->kind == GC_TRAVERSE || m->kind == GC_FEED || m->kind == GC_ARC;
}

/* Position a fraction f (0..1) along move m that starts at a[]. Arcs by their angle, as the
 * simulator cuts them (sim.c: centre c[] in the plane's axes, signed turns). */
static void interp(const gc_move_t *m, const double a[5], double f, double out[5])
{
    for (int k = 0; k < 5; k++)
        out[k] = a[k] + (m->p[k] - a[k]) * f;
    if (m->kind != GC_ARC || m->plane < 17 || m->plane > 19)
        return;
    static const int ax[3][3] = {{0, 1, 2}, {2, 0, 1}, {1, 2, 0}};
    const int *pa = ax[m->plane - 17];
    double sx = a[pa[0]] - m->c[0], sy = a[pa[1]] - m->c[1];
    double ex = m->p[pa[0]] - m->c[0], ey = m->p[pa[1]] - m->c[1];
    double r1 = hypot(sx, sy), r2 = hypot(ex, ey), a0 = atan2(sy, sx);
    double dth = atan2(ey, ex) - a0;
    int tn = abs(m->turns);
    if (m->turns > 0)
        while (dth <= 1e-12)
            dth += 2 * M_PI;
    else
        while (dth >= -1e-12)
            dth -= 2 * M_PI;
    double sw = dth + (m->turns > 0 ? 1 : -1) * 2 * M_PI * (tn > 1 ? tn - 1 : 0);
    double th = a0 + f * sw, rr = r1 + f * (r2 - r1);
    out[pa[0]] = m->c[0] + rr * cos(th);
    out[pa[1]] = m->c[1] + rr * sin(th);
}

int runner_advance(runner_t *r, double dt)
{
    if (r->status != RUN_ACTIVE)
        return r->status;
    r->clock += dt;
    const gc_prog_t *p = r->prog;
    while (r->mi < p->n) {
        const gc_move_t *m = &p->m[r->mi];
        r->line = (uint32_t)m->line;
        if (r->stop_err && r->stop_line > 0 && m->line >= r->stop_line) {
            r->line = (uint32_t)r->stop_line;
            return r->status = RUN_ERROR; /* the machine stops at the line that fails */
        }
        double t0 = r->mi > 0 ? r->t_end[r->mi - 1] : 0, t1 = r->t_end[r->mi];
        if (r->clock < t1) {
            /* inside this move: time-proportional position (constant speed along the path) */
            if (is_motion(m))
                interp(m, r->from, t1 > t0 ? (r->clock - t0) / (t1 - t0) : 1, r->pos);
            return RUN_ACTIVE;
        }
        if (is_motion(m)) {
            memcpy(r->pos, m->p, sizeof r->pos);
            memcpy(r->from, m->p, sizeof r->from);
        }
        r->mi++;
        if (m->kind == GC_STOP) {
            r->clock = t1; /* the pause does not count toward the program's clock */
            return r->status = RUN_PAUSED;
        }
        if (m->kind == GC_END)
            break;
    }
    if (r->stop_err)
        return r->status = RUN_ERROR; /* a finding about the whole program: at its end */
    return r->status = RUN_DONE;
}
