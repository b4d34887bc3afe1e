/* machfile.c — machine files (machfile.h): parser, table rotation, and the 3+2 index solver. */
#include "machfile.h"
#include "cnc_error.h"
#include "cnc_util.h"
#include "post/post_internal.h"

#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#define DEG (180.0 / M_PI)

void machfile_default(machfile_t *m)
{
    memset(m, 0, sizeof *m);
    snprintf(m->name, sizeof m->name, "generic-trunnion-AB");
    snprintf(m->path, sizeof m->path, "(built-in)");
    m->order_ab = 1;
    for (int a = 0; a < MF_AXES; a++)
        m->has_axis[a] = 1;
    m->sign[0] = m->sign[1] = 1;
    m->pivot_at_part = 1;
    m->lim[MF_X][0] = m->lim[MF_Y][0] = m->lim[MF_Z][0] = -500;
    m->lim[MF_X][1] = m->lim[MF_Y][1] = m->lim[MF_Z][1] = 500;
    m->lim[MF_A][0] = -120;
    m->lim[MF_A][1] = 120;
    m->lim[MF_B][0] = -360;
    m->lim[MF_B][1] = 360;
    m->rapid_xyz = 10000;
    m->rapid_ab = 5400;
    m->tool_change_s = 6;
    m->index_s = 2;
    m->clearance_mm = 5;
    m->rapid_clear_mm = 2;
}

static int mf_err(const char *name, int ln, const char *key, const char *msg)
{
    return cnc_error_set(CNC_EFORMAT, "%s:%d: %s: %s", name, ln, key, msg);
}

int machfile_parse(const char *text, const char *name, machfile_t *m)
{
    machfile_default(m);
    snprintf(m->path, sizeof m->path, "%s", name);
    const char *pos = text;
    char line[1024];
    int ln = 0;
    static const char *lim_keys[MF_AXES] = {"x_limits", "y_limits", "z_limits", "a_limits",
                                            "b_limits"};
    while (postio_next_line(&pos, line, sizeof line)) {
        ln++;
        char *tok[16];
        int nt = postio_split(line, tok, 16);
        if (nt == 0)
            continue;
        const char *k = tok[0];
        double v[3];
        int nv = 0;
        for (int i = 1; i < nt && i < 4; i++)
            if (postio_num(tok[i], &v[i - 1]) == 0)
                nv = i;
            else
                break;
        int lim = -1;
        for (int a = 0; a < MF_AXES; a++)
            if (!strcmp(k, lim_keys[a]))
                lim = a;
        if (!strcmp(k, "name")) {
            if (nt != 2)
                return mf_err(name, ln, k, "expected one word");
            snprintf(m->name, sizeof m->name, "%s", tok[1]);
        } else if (!strcmp(k, "kinematics")) {
            if (nt != 2 || strcmp(tok[1], "table-table"))
                return mf_err(name, ln, k, "only 'table-table' is supported");
        } else if (!strcmp(k, "order")) {
            if (nt != 2 || (strcmp(tok[1], "AB") && strcmp(tok[1], "BA")))
                return mf_err(name, ln, k, "expected AB (A carries B) or BA (B carries A)");
            m->order_ab = !strcmp(tok[1], "AB");
        } else if (!strcmp(k, "axes")) {
            if (nt != 2 || strncmp(tok[1], "XYZ", 3) ||
                (strcmp(tok[1] + 3, "") && strcmp(tok[1] + 3, "A") && strcmp(tok[1] + 3, "B") &&
                 strcmp(tok[1] + 3, "AB")))
                return mf_err(name, ln, k, "expected XYZ, XYZA, XYZB or XYZAB");
            m->has_axis[MF_A] = strchr(tok[1] + 3, 'A') != NULL;
            m->has_axis[MF_B] = strchr(tok[1] + 3, 'B') != NULL;
        } else if (!strcmp(k, "a_sign") || !strcmp(k, "b_sign")) {
            if (nt != 2 || nv != 1 || (v[0] != 1 && v[0] != -1))
                return mf_err(name, ln, k, "expected 1 or -1");
            m->sign[k[0] == 'b'] = v[0];
        } else if (!strcmp(k, "pivot")) {
            if (nt == 2 && !strcmp(tok[1], "part-centre"))
                m->pivot_at_part = 1;
            else if (nt == 4 && nv == 3) {
                m->pivot_at_part = 0;
                memcpy(m->pivot, v, sizeof m->pivot);
            } else
                return mf_err(name, ln, k, "expected 'part-centre' or three numbers X Y Z (mm)");
        } else if (lim >= 0) {
            if (nt != 3 || nv != 2 || !(v[0] < v[1]))
                return mf_err(name, ln, k, "expected two numbers MIN MAX with MIN < MAX");
            m->lim[lim][0] = v[0];
            m->lim[lim][1] = v[1];
        } else {
            static const struct {
                const char *key;
                size_t off;
                double lo;
            } nums[] = {
                {"rapid_xyz", offsetof(machfile_t, rapid_xyz), 1e-9},
                {"rapid_ab", offsetof(machfile_t, rapid_ab), 1e-9},
                {"tool_change_s", offsetof(machfile_t, tool_change_s), 0},
                {"index_s", offsetof(machfile_t, index_s), 0},
                {"clearance_mm", offsetof(machfile_t, clearance_mm), 0},
                {"rapid_clearance_mm", offsetof(machfile_t, rapid_clear_mm), 0},
            };
            size_t i;
            for (i = 0; i < sizeof nums / sizeof nums[0]; i++)
                if (!strcmp(k, nums[i].key))
                    break;
            if (i == sizeof nums / sizeof nums[0])
                return cnc_error_set(CNC_EFORMAT, "%s:%d: unknown key '%s'", name, ln, k);
            if (nt != 2 || nv != 1 || v[0] < nums[i].lo)
                return mf_err(name, ln, k, nums[i].lo > 0 ? "expected one number > 0"
                                                          : "expected one number >= 0");
            *(double *)((char *)m + nums[i].off) = v[0];
        }
    }
    for (int a = MF_A; a <= MF_B; a++)
        if (!m->has_axis[a])
            m->lim[a][0] = m->lim[a][1] = 0;
    return 0;
}

int machfile_read(const char *path, machfile_t *m)
{
    char *text = NULL;
    CNC_TRY(postio_read_text(path, &text));
    int rc = machfile_parse(text, path, m);
    free(text);
    return rc;
}

static void mat_mul(const double A[9], const double B[9], double C[9])
{
    double T[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            T[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
    memcpy(C, T, sizeof T);
}

void machfile_table_rotation(const machfile_t *m, double a_deg, double b_deg, double Rt[9])
{
    /* The workpiece turns by alpha = -sign·A about X and beta = -sign·B about Y (machfile.h). */
    double al = -m->sign[0] * a_deg / DEG, be = -m->sign[1] * b_deg / DEG;
    double ca = cos(al), sa = sin(al), cb = cos(be), sb = sin(be);
    const double Rx[9] = {1, 0, 0, 0, ca, -sa, 0, sa, ca};
    const double Ry[9] = {cb, 0, sb, 0, 1, 0, -sb, 0, cb};
    if (m->order_ab)
        mat_mul(Rx, Ry, Rt);
    else
        mat_mul(Ry, Rx, Rt);
}

/* The in-limit representative of angle v (mod 360) nearest to 0, or NAN if none. */
static double wrap_in(double v, const double lim[2])
{
    double best = NAN;
    for (int k = -3; k <= 3; k++) {
        double w = v + 360.0 * k;
        if (w >= lim[0] - 1e-9 && w <= lim[1] + 1e-9 && (isnan(best) || fabs(w) < fabs(best)))
            best = w;
    }
    return best;
}

int machfile_solve_index(const machfile_t *m, const double R[9], double ab[2], double *phi)
{
    /* The tool axis in the part frame is t = R^T e_z, the third row of R (machining-model.md);
     * the table must bring it onto +Z: Rt t = e_z. Two solutions per order (see docs/posts.md
     * "Kinematics"). */
    const double tx = R[6], ty = R[7], tz = R[8];
    double sol[2][2]; /* (alpha, beta) radians */
    if (m->order_ab) {
        /* Rx(al)·Ry(be)·t = e_z  ⇔  Ry(be)·t = (0, sin al, cos al). */
        double al = asin(fmax(-1, fmin(1, ty))), be = atan2(-tx, tz);
        sol[0][0] = al, sol[0][1] = be;
        sol[1][0] = M_PI - al, sol[1][1] = be + M_PI;
    } else {
        /* Ry(be)·Rx(al)·t = e_z  ⇔  Rx(al)·t = (−sin be, 0, cos be). */
        double be = asin(fmax(-1, fmin(1, -tx))), al = atan2(ty, tz);
        sol[0][0] = al, sol[0][1] = be;
        sol[1][0] = al + M_PI, sol[1][1] = M_PI - be;
    }
    int found = 0;
    double best = INFINITY, near[2] = {0, 0}, nearcost = INFINITY;
    for (int s = 0; s < 2; s++) {
        double A = -m->sign[0] * sol[s][0] * DEG, B = -m->sign[1] * sol[s][1] * DEG;
        /* Normalise to (-180, 180] first, so the out-of-limit report is readable. */
        A = remainder(A, 360.0);
        B = remainder(B, 360.0);
        if (fabs(A) < 1e-9)
            A = 0;
        if (fabs(B) < 1e-9)
            B = 0;
        double wa = wrap_in(A, m->lim[MF_A]), wb = wrap_in(B, m->lim[MF_B]);
        if (!m->has_axis[MF_A])
            wa = fabs(A) < 1e-7 ? 0 : NAN;
        if (!m->has_axis[MF_B])
            wb = fabs(B) < 1e-7 ? 0 : NAN;
        if (fabs(A) + fabs(B) < nearcost) {
            nearcost = fabs(A) + fabs(B);
            near[0] = A, near[1] = B;
        }
        if (isnan(wa) || isnan(wb))
            continue;
        double cost = fabs(wa) + fabs(wb);
        if (cost < best - 1e-9) {
            best = cost;
            ab[0] = wa, ab[1] = wb;
            found = 1;
        }
    }
    if (!found) {
        ab[0] = near[0], ab[1] = near[1];
        return cnc_error_set(CNC_EINVAL,
                             "needs A=%.3f B=%.3f, outside %s's limits (A %g..%g, B %g..%g%s)",
                             near[0], near[1], m->name, m->lim[MF_A][0], m->lim[MF_A][1],
                             m->lim[MF_B][0], m->lim[MF_B][1],
                             m->has_axis[MF_A] && m->has_axis[MF_B] ? "" : "; missing axis");
    }
    /* The residual Rt·R^T fixes e_z, so it is a rotation about Z by phi (the cutter is symmetric
     * about its axis, so it is absorbed into the path). */
    double Rt[9], RT[9], M[9];
    machfile_table_rotation(m, ab[0], ab[1], Rt);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            RT[3 * i + j] = R[3 * j + i];
    mat_mul(Rt, RT, M);
    if (fabs(M[8] - 1) > 1e-6)
        return cnc_error_set(CNC_EINTERNAL, "index solver: residual tilt %.3g", M[8] - 1);
    *phi = atan2(M[3], M[0]);
    return 0;
}
