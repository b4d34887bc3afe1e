/* csg.c — differentiable carving and the CNC-Net losses on the training grid (csg.h). */
#include "train/csg.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <omp.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    short op;   /* winning operation, −1 for the stock */
    char term;  /* 0 lateral, 1 depth */
    int seg;
    float u;
} winner_t;

struct csg {
    size_t n;
    const double *pts;
    float *labels;
    double half[3];
    double w, tau;
    int chamfer_points;
    double *S;       /* clamped field */
    winner_t *win;
    double *S_saved; /* csg_save */
    winner_t *win_saved;
    size_t n_in;     /* |V0−| */
    double lo[3], hi[3]; /* bounding box of the points */
};

static inline double clampd(double v, double t)
{
    return v < -t ? -t : (v > t ? t : v);
}

csg_t *csg_new(const double *pts, const float *labels, size_t n, const double half[3],
               const csg_config_t *cfg)
{
    if (!(cfg->w > 0)) {
        cnc_error_set(CNC_EINVAL, "csg: w must be > 0");
        return NULL;
    }
    csg_t *c = cnc_calloc(1, sizeof *c);
    if (!c)
        return NULL;
    c->n = n;
    c->pts = pts;
    c->labels = cnc_calloc(n, sizeof *c->labels);
    c->S = cnc_calloc(n, sizeof *c->S);
    c->win = cnc_calloc(n, sizeof *c->win);
    if (!c->labels || !c->S || !c->win) {
        csg_free(c);
        return NULL;
    }
    memcpy(c->labels, labels, n * sizeof *labels);
    memcpy(c->half, half, sizeof c->half);
    c->w = cfg->w;
    c->tau = 20.0 / cfg->w; /* tanh(20) is 1 and its derivative ~1e-17 */
    c->chamfer_points = cfg->chamfer_points;
    for (size_t i = 0; i < n; i++) {
        c->n_in += labels[i] < 0;
        for (int a = 0; a < 3; a++) {
            c->lo[a] = i ? fmin(c->lo[a], pts[3 * i + a]) : pts[a];
            c->hi[a] = i ? fmax(c->hi[a], pts[3 * i + a]) : pts[a];
        }
    }
    csg_reset(c);
    return c;
}

void csg_free(csg_t *c)
{
    if (!c)
        return;
    free(c->labels);
    free(c->S);
    free(c->win);
    free(c->S_saved);
    free(c->win_saved);
    free(c);
}

void csg_reset(csg_t *c)
{
    for (size_t i = 0; i < c->n; i++) {
        c->S[i] = clampd(machine_stock_eval(c->half, c->pts + 3 * i), c->tau);
        c->win[i].op = -1;
    }
}

int csg_save(csg_t *c)
{
    if (!c->S_saved) {
        c->S_saved = cnc_calloc(c->n, sizeof *c->S_saved);
        c->win_saved = cnc_calloc(c->n, sizeof *c->win_saved);
        if (!c->S_saved || !c->win_saved)
            return cnc_error_set(CNC_ENOMEM, "csg: out of memory");
    }
    memcpy(c->S_saved, c->S, c->n * sizeof *c->S);
    memcpy(c->win_saved, c->win, c->n * sizeof *c->win);
    return 0;
}

void csg_restore(csg_t *c)
{
    if (!c->S_saved)
        return;
    memcpy(c->S, c->S_saved, c->n * sizeof *c->S);
    memcpy(c->win, c->win_saved, c->n * sizeof *c->win);
}

void csg_set_w(csg_t *c, double w)
{
    if (w > 0) {
        c->w = w;
        c->tau = 20.0 / w;
    }
}

const double *csg_field(const csg_t *c)
{
    return c->S;
}

/* ---- gradients of O with respect to an operation's parameters --------------------------------- */

/* dR/dθx and dR/dθy of R = Ry(θy)·Rx(θx), row-major. */
static void rotation_derivs(const double th[2], double dRx[9], double dRy[9])
{
    double cx = cos(th[0]), sx = sin(th[0]), cy = cos(th[1]), sy = sin(th[1]);
    /* R = [cy, sy sx, sy cx; 0, cx, −sx; −sy, cy sx, cy cx] */
    double a[9] = {0, sy * cx, -sy * sx, 0, -sx, -cx, 0, cy * cx, -cy * sx};
    double b[9] = {-sy, cy * sx, cy * cx, 0, 0, 0, -cy, -sy * sx, -sy * cx};
    memcpy(dRx, a, sizeof a);
    memcpy(dRy, b, sizeof b);
}

/* Parameter-gradient accumulator, one per thread: theta(2), radius, depth, path(2 n). */
#define G_TH 0
#define G_R 2
#define G_D 3
#define G_P 4

/* Add g · ∂O/∂params at point p (with its hit) into acc. */
static void add_op_grad(double *acc, double g, const machine_op_t *op, const double dRx[9],
                        const double dRy[9], const double p[3], const machine_hit_t *h)
{
    double dq[3] = {0, 0, 0}; /* ∂O/∂q */
    if (h->term == 1) {
        acc[G_D] += g; /* O = c_z − q_z */
        dq[2] = -1;
    } else {
        const double *a = op->path + 2 * h->seg;
        const double *b = op->n_path > 1 ? a + 2 : a;
        double u = op->n_path > 1 ? h->u : 0;
        double ex = h->q[0] - ((1 - u) * a[0] + u * b[0]);
        double ey = h->q[1] - ((1 - u) * a[1] + u * b[1]);
        /* O = |q_xy − cp|² − r², cp = (1−u) a + u b; u is the minimiser, so ∂/∂u drops out */
        double *pa = acc + G_P + 2 * h->seg;
        pa[0] += g * -2 * (1 - u) * ex;
        pa[1] += g * -2 * (1 - u) * ey;
        if (op->n_path > 1) {
            pa[2] += g * -2 * u * ex;
            pa[3] += g * -2 * u * ey;
        }
        acc[G_R] += g * -2 * op->radius;
        dq[0] = 2 * ex;
        dq[1] = 2 * ey;
    }
    for (int r = 0; r < 3; r++) {
        if (dq[r] == 0)
            continue;
        double qx = dRx[3 * r] * p[0] + dRx[3 * r + 1] * p[1] + dRx[3 * r + 2] * p[2];
        double qy = dRy[3 * r] * p[0] + dRy[3 * r + 1] * p[1] + dRy[3 * r + 2] * p[2];
        acc[G_TH] += g * dq[r] * qx;
        acc[G_TH + 1] += g * dq[r] * qy;
    }
}

static void grad_flush(csg_grad_t *g, const double *acc, int n_path)
{
    if (!g)
        return;
    g->theta[0] += acc[G_TH];
    g->theta[1] += acc[G_TH + 1];
    g->radius += acc[G_R];
    g->depth += acc[G_D];
    for (int k = 0; k < 2 * n_path; k++)
        g->path[k] += acc[G_P + k];
}

/* ---- one step ---------------------------------------------------------------------------------- */

/* 2-D Chamfer (squared) between the tool-tip points C (the path samples, or the drill point) and
 * the rotated xy of the remaining points, with gradients to C and to θ through R. */
static double chamfer_step(const csg_t *c, const machine_op_t *op, const size_t *idx, size_t nv,
                           const double dRx[9], const double dRy[9], double *acc)
{
    int nc = op->n_path;
    if (nv == 0 || nc == 0)
        return 0;
    double *vr = malloc(nv * 2 * sizeof *vr);
    double *best_c = malloc((size_t)nc * sizeof *best_c);
    size_t *arg_c = malloc((size_t)nc * sizeof *arg_c);
    if (!vr || !best_c || !arg_c) {
        free(vr);
        free(best_c);
        free(arg_c);
        return 0;
    }
    for (size_t i = 0; i < nv; i++) {
        const double *p = c->pts + 3 * idx[i];
        vr[2 * i] = op->R[0] * p[0] + op->R[1] * p[1] + op->R[2] * p[2];
        vr[2 * i + 1] = op->R[3] * p[0] + op->R[4] * p[1] + op->R[5] * p[2];
    }
    for (int k = 0; k < nc; k++) {
        best_c[k] = INFINITY;
        arg_c[k] = 0;
    }
    double sum_v = 0;
    /* v → nearest c, and c → nearest v, in one sweep over the points */
    for (size_t i = 0; i < nv; i++) {
        double bd = INFINITY;
        int bk = 0;
        for (int k = 0; k < nc; k++) {
            double dx = vr[2 * i] - op->path[2 * k], dy = vr[2 * i + 1] - op->path[2 * k + 1];
            double d2 = dx * dx + dy * dy;
            if (d2 < bd) {
                bd = d2;
                bk = k;
            }
            if (d2 < best_c[k]) {
                best_c[k] = d2;
                arg_c[k] = i;
            }
        }
        sum_v += bd;
        /* gradient of (1/nv) |v_r − c_bk|²: to c and to θ through v_r = (R v)_xy */
        double gx = 2 * (vr[2 * i] - op->path[2 * bk]) / (double)nv;
        double gy = 2 * (vr[2 * i + 1] - op->path[2 * bk + 1]) / (double)nv;
        acc[G_P + 2 * bk] -= gx;
        acc[G_P + 2 * bk + 1] -= gy;
        const double *p = c->pts + 3 * idx[i];
        acc[G_TH] += gx * (dRx[0] * p[0] + dRx[1] * p[1] + dRx[2] * p[2]) +
                     gy * (dRx[3] * p[0] + dRx[4] * p[1] + dRx[5] * p[2]);
        acc[G_TH + 1] += gx * (dRy[0] * p[0] + dRy[1] * p[1] + dRy[2] * p[2]) +
                         gy * (dRy[3] * p[0] + dRy[4] * p[1] + dRy[5] * p[2]);
    }
    double sum_c = 0;
    for (int k = 0; k < nc; k++) {
        size_t i = arg_c[k];
        sum_c += best_c[k];
        double gx = 2 * (op->path[2 * k] - vr[2 * i]) / nc;
        double gy = 2 * (op->path[2 * k + 1] - vr[2 * i + 1]) / nc;
        acc[G_P + 2 * k] += gx;
        acc[G_P + 2 * k + 1] += gy;
        const double *p = c->pts + 3 * idx[i];
        acc[G_TH] -= gx * (dRx[0] * p[0] + dRx[1] * p[1] + dRx[2] * p[2]) +
                     gy * (dRx[3] * p[0] + dRx[4] * p[1] + dRx[5] * p[2]);
        acc[G_TH + 1] -= gx * (dRy[0] * p[0] + dRy[1] * p[1] + dRy[2] * p[2]) +
                         gy * (dRy[3] * p[0] + dRy[4] * p[1] + dRy[5] * p[2]);
    }
    free(vr);
    free(best_c);
    free(arg_c);
    return sum_c / nc + sum_v / (double)nv;
}

int csg_apply(csg_t *c, int s, const machine_op_t *op, csg_step_t *out, csg_grad_t *gS,
              csg_grad_t *gD, csg_grad_t *gC)
{
    CNC_CHECK(s >= 0 && s < CSG_MAX_OPS, CNC_EINVAL, "csg: operation index %d out of range", s);
    memset(out, 0, sizeof *out);
    const int is_drill = op->type == MACHINE_OP_DRILL;
    const size_t n = c->n;
    const double w = c->w, tau = c->tau;
    double dRx[9], dRy[9];
    rotation_derivs(op->theta, dRx, dRy);
    machine_reach_t *rx = machine_reach_new(op, tau);
    if (!rx)
        return cnc_error_set(CNC_ENOMEM, "csg: out of memory");
    double blo[3], bhi[3];
    machine_reach_bounds(op, rx, c->lo, c->hi, blo, bhi);

    /* |V+_{s−1}|: material remaining outside the target, before this step */
    long n_roi = 0;
    for (size_t i = 0; i < n; i++)
        n_roi += c->S[i] < 0 && c->labels[i] > 0;
    out->roi_before = n_roi;

    /* L^C on the remaining points (taken evenly when there are more than chamfer_points) */
    int na = G_P + 2 * op->n_path;
    double *accC = cnc_calloc((size_t)na, sizeof *accC);
    if (!accC) {
        machine_reach_free(rx);
        return CNC_ENOMEM;
    }
    if (n_roi > 0) { /* the value always; the gradient only when gC asks for it */
        size_t stride = 1, nv = 0;
        if (c->chamfer_points > 0 && (size_t)n_roi > (size_t)c->chamfer_points)
            stride = ((size_t)n_roi + c->chamfer_points - 1) / c->chamfer_points;
        size_t *idx = malloc(((size_t)n_roi / stride + 1) * sizeof *idx);
        if (idx) {
            size_t r = 0;
            for (size_t i = 0; i < n; i++)
                if (c->S[i] < 0 && c->labels[i] > 0 && r++ % stride == 0)
                    idx[nv++] = i;
            out->lc = chamfer_step(c, op, idx, nv, dRx, dRy, accC);
            free(idx);
        }
    }

    /* one pass over the points: L^S and L^D with their gradients, and the carving itself */
    int nt = omp_get_max_threads();
    double *accS = cnc_calloc((size_t)nt * na, sizeof *accS);
    double *accD = cnc_calloc((size_t)nt * na, sizeof *accD);
    double *sums = cnc_calloc((size_t)nt * 4, sizeof *sums); /* ls, ld, n_roi seen, changed */
    if (!accS || !accD || !sums) {
        free(accS);
        free(accD);
        free(sums);
        free(accC);
        machine_reach_free(rx);
        return CNC_ENOMEM;
    }
    const double inv_in = c->n_in ? 1.0 / (double)c->n_in : 0;
    const double inv_roi = n_roi ? 1.0 / (double)n_roi : 0;
#pragma omp parallel num_threads(nt)
    {
        int t = omp_get_thread_num();
        double *aS = accS + (size_t)t * na, *aD = accD + (size_t)t * na, *sm = sums + 4 * t;
#pragma omp for schedule(static)
        for (long long ii = 0; ii < (long long)n; ii++) {
            size_t i = (size_t)ii;
            const double *p = c->pts + 3 * i;
            int in_box = p[0] >= blo[0] && p[0] <= bhi[0] && p[1] >= blo[1] && p[1] <= bhi[1] &&
                         p[2] >= blo[2] && p[2] <= bhi[2];
            double o;
            machine_hit_t h;
            int near = in_box && machine_op_eval_band(op, rx, p, &o, &h);
            int inside = c->labels[i] < 0, roi = c->S[i] < 0 && c->labels[i] > 0;
            if (!near) {
                /* O ≥ tau: σ(O) = 1, no gradient; L^D still pays (1 + 1)² on the ROI */
                if (roi && is_drill)
                    sm[1] += 4 * inv_roi;
                continue;
            }
            double sg = tanh(w * o), ds = w * (1 - sg * sg);
            if (inside) { /* eq. 12: the tool must stay out of the target */
                sm[0] += (sg - 1) * (sg - 1) * inv_in;
                if (gS)
                    add_op_grad(aS, 2 * (sg - 1) * ds * inv_in, op, dRx, dRy, p, &h);
            }
            if (roi && is_drill) { /* eq. 11: the drill should cover what is left */
                sm[1] += (sg + 1) * (sg + 1) * inv_roi;
                if (gD)
                    add_op_grad(aD, 2 * (sg + 1) * ds * inv_roi, op, dRx, dRy, p, &h);
            }
            /* eq. 9: S ← max(S, −O), clamped; remember the winner for L^M's backward */
            double v = clampd(-o, tau);
            if (v > c->S[i]) {
                if ((c->S[i] < 0) != (v < 0))
                    sm[3] += 1;
                c->S[i] = v;
                c->win[i].op = (short)s;
                c->win[i].term = (char)h.term;
                c->win[i].seg = h.seg;
                c->win[i].u = (float)h.u;
            }
        }
    }
    /* reduce in thread order: reproducible for a given thread count */
    double accS1[G_P + 2 * 200 + 8], accD1[G_P + 2 * 200 + 8];
    double *rS = na <= (int)(sizeof accS1 / sizeof *accS1) ? accS1 : cnc_calloc((size_t)na, sizeof *rS);
    double *rD = na <= (int)(sizeof accD1 / sizeof *accD1) ? accD1 : cnc_calloc((size_t)na, sizeof *rD);
    if (rS && rD) {
        memset(rS, 0, (size_t)na * sizeof *rS);
        memset(rD, 0, (size_t)na * sizeof *rD);
        for (int t = 0; t < nt; t++) {
            for (int k = 0; k < na; k++) {
                rS[k] += accS[(size_t)t * na + k];
                rD[k] += accD[(size_t)t * na + k];
            }
            out->ls += sums[4 * t];
            out->ld += sums[4 * t + 1];
            out->changed += (long)sums[4 * t + 3];
        }
        if (gS)
            grad_flush(gS, rS, op->n_path);
        if (is_drill && gD)
            grad_flush(gD, rD, op->n_path);
        if (gC)
            grad_flush(gC, accC, op->n_path);
    }
    if (!is_drill)
        out->ld = 0;
    if (rS != accS1)
        free(rS);
    if (rD != accD1)
        free(rD);
    free(accS);
    free(accD);
    free(sums);
    free(accC);
    machine_reach_free(rx);
    return 0;
}

double csg_loss_mill(const csg_t *c, const machine_op_t *ops, csg_grad_t *grads, double scale)
{
    const double w = c->w, inv = 1.0 / (double)c->n;
    double loss = 0;
    int n_ops = 0;
    for (size_t i = 0; i < c->n; i++)
        n_ops = c->win[i].op >= n_ops ? c->win[i].op + 1 : n_ops;
    double (*dR)[18] = cnc_calloc((size_t)n_ops + 1, sizeof *dR);
    if (!dR)
        return NAN;
    for (int s = 0; s < n_ops && grads; s++)
        rotation_derivs(ops[s].theta, dR[s], dR[s] + 9);
    /* serial over points: the gradients scatter to different operations */
    for (size_t i = 0; i < c->n; i++) {
        double sg = tanh(w * c->S[i]), e = sg - c->labels[i];
        loss += e * e * inv;
        const winner_t *wn = &c->win[i];
        if (wn->op < 0 || !grads || fabs(c->S[i]) >= c->tau)
            continue;
        const machine_op_t *op = &ops[wn->op];
        const double *dRx = dR[wn->op], *dRy = dR[wn->op] + 9;
        machine_hit_t h;
        const double *p = c->pts + 3 * i;
        h.term = wn->term;
        h.seg = wn->seg;
        h.u = wn->u;
        for (int r = 0; r < 3; r++)
            h.q[r] = op->R[3 * r] * p[0] + op->R[3 * r + 1] * p[1] + op->R[3 * r + 2] * p[2];
        /* S = −O at the winner: dL/dO = −dL/dS */
        double g = -2 * e * w * (1 - sg * sg) * inv * scale;
        double acc[G_P + 2 * 200 + 8];
        int na = G_P + 2 * op->n_path;
        if (na > (int)(sizeof acc / sizeof *acc))
            continue; /* paths longer than 200 points are not trained (the model uses 100) */
        memset(acc, 0, (size_t)na * sizeof *acc);
        add_op_grad(acc, g, op, dRx, dRy, p, &h);
        grad_flush(&grads[wn->op], acc, op->n_path);
    }
    free(dR);
    return loss;
}

void csg_roi(const csg_t *c, float *roi)
{
    for (size_t i = 0; i < c->n; i++)
        roi[i] = c->S[i] < 0 && c->labels[i] > 0 ? 1.0f : -1.0f;
}

double csg_iou(const csg_t *c)
{
    size_t inter = 0, uni = 0;
    for (size_t i = 0; i < c->n; i++) {
        int a = c->S[i] < 0, b = c->labels[i] < 0;
        inter += a && b;
        uni += a || b;
    }
    return uni ? (double)inter / (double)uni : 1.0;
}
