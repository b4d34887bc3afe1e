/* machfile.c — machine files (machfile.h): parser, table rotation, the 3+2 index solver and
 * reachability, workholding keep-outs. */
#include "workcell/workcell.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "util/cnc_text.h"

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define DEG (180.0 / M_PI)

void machfile_default(machfile_t *m)
{
    memset(m, 0, sizeof *m);
    /* A table-table A/C trunnion, the commonest 5-axis table build: the part sits on a C rotary
     * table that an A trunnion tilts. The C table always holds the part from below, so a tilt of
     * at most 120° (past horizontal by 30°, the usual A travel of such trunnions) never hangs the
     * part upside down over its vise; the bottom face needs a second set-up. */
    snprintf(m->name, sizeof m->name, "generic-trunnion-AC");
    snprintf(m->path, sizeof m->path, "(built-in)");
    m->order_ab = 1; /* A carries C */
    for (int a = 0; a < MF_AXES; a++)
        m->has_axis[a] = 1;
    m->sign[0] = m->sign[1] = 1;
    m->pivot_at_part = 1;
    m->lim[MF_X][0] = m->lim[MF_Y][0] = m->lim[MF_Z][0] = -500;
    m->lim[MF_X][1] = m->lim[MF_Y][1] = m->lim[MF_Z][1] = 500;
    m->lim[MF_A][0] = -120;
    m->lim[MF_A][1] = 120;
    m->lim[MF_B][0] = -360; /* slot 1: C */
    m->lim[MF_B][1] = 360;
    m->rapid_xyz = 10000;
    m->rapid_ab = 5400;
    /* A link at depth over space the program has cleared is a G1 (straight on every control,
     * where a G0 may dogleg) at a "high feed", half the rapid rate as CAM systems default to. */
    m->link_feed = 5000;
    m->tool_change_s = 6;
    m->spindle_max_rpm = 24000; /* a high-speed SK40 spindle */
    m->index_s = 2;
    m->clearance_mm = 5;
    m->rapid_clear_mm = 2;
    m->rot_letter[0] = 'A';
    m->rot_letter[1] = 'C';
    m->rot_about[0] = 0;
    m->rot_about[1] = 2;
    /* A 125 mm machine vise on parallels (catalogue: 125 mm jaws, 40 mm high, 25 mm thick),
     * gripping the bottom 5 mm of the stock, on a 250 mm C table. */
    m->fix.kind = MF_FIX_VISE;
    m->fix.jaw_width = 125;
    m->fix.jaw_height = 40;
    m->fix.jaw_thickness = 25;
    m->fix.grip_depth = 5;
    m->fix.vise_height = 100;
    m->fix.plate_height = 20;
    m->fix.plate_margin = 10;
    m->fix.table_diameter = 250;
    m->fix.table_thickness = 60;
    m->flip_axis = 0;
    m->spindle_nose_d = 120;
    m->spindle_nose_len = 150;
}

double machfile_grip(const machfile_t *m, const double h[3])
{
    if (m->fix.kind != MF_FIX_VISE)
        return 0;
    /* a thin stock stands on parallels with at most its bottom half in the jaws, so that the two
     * set-ups between them reach all of it: a 5 mm grip of a 4.8 mm plate would leave nothing
     * to machine from either side */
    return fmin(m->fix.grip_depth, h[2]);
}

int machfile_keepout(const machfile_t *m, const double h[3], mf_solid_t *s)
{
    int n = 0;
    const mf_fixture_t *f = &m->fix;
    double bottom = -h[2], table_top = bottom;
    if (f->kind == MF_FIX_VISE) {
        double hx = 0.5 * f->jaw_width, jy = h[1] + f->jaw_thickness;
        const double grip = machfile_grip(m, h);
        /* The jaws, from the vise body up to the grip above the stock's bottom. */
        for (int side = -1; side <= 1; side += 2) {
            mf_solid_t *j = &s[n++];
            memset(j, 0, sizeof *j);
            j->shape = MF_SOLID_BOX;
            j->what = MF_KEEP_FIXTURE;
            j->lo[0] = -hx, j->hi[0] = hx;
            j->lo[1] = side < 0 ? -jy : h[1];
            j->hi[1] = side < 0 ? -h[1] : jy;
            j->lo[2] = fmax(bottom - (f->jaw_height - grip), bottom - f->vise_height);
            j->hi[2] = bottom + grip;
            snprintf(j->name, sizeof j->name, side < 0 ? "vise jaw (-Y)" : "vise jaw (+Y)");
        }
        mf_solid_t *b = &s[n++];
        memset(b, 0, sizeof *b);
        b->shape = MF_SOLID_BOX;
        b->what = MF_KEEP_FIXTURE;
        b->lo[0] = -hx, b->hi[0] = hx;
        b->lo[1] = -jy, b->hi[1] = jy;
        b->lo[2] = bottom - f->vise_height, b->hi[2] = bottom;
        snprintf(b->name, sizeof b->name, "vise body");
        table_top = bottom - f->vise_height;
    } else if (f->kind == MF_FIX_PLATE) {
        mf_solid_t *b = &s[n++];
        memset(b, 0, sizeof *b);
        b->shape = MF_SOLID_BOX;
        b->what = MF_KEEP_FIXTURE;
        for (int a = 0; a < 2; a++)
            b->lo[a] = -h[a] - f->plate_margin, b->hi[a] = h[a] + f->plate_margin;
        b->lo[2] = bottom - f->plate_height, b->hi[2] = bottom;
        snprintf(b->name, sizeof b->name, "fixture plate");
        table_top = bottom - f->plate_height;
    } else {
        table_top = bottom - f->vise_height;
    }
    /* A floating stock (fixture none) stands on nothing: no table under it either. */
    if (f->kind == MF_FIX_NONE)
        return n;
    mf_solid_t *t = &s[n++];
    memset(t, 0, sizeof *t);
    t->shape = MF_SOLID_CYL;
    t->what = MF_KEEP_TABLE;
    t->r = 0.5 * f->table_diameter;
    t->lo[0] = t->lo[1] = -t->r, t->hi[0] = t->hi[1] = t->r;
    t->lo[2] = table_top - f->table_thickness, t->hi[2] = table_top;
    snprintf(t->name, sizeof t->name, "table");
    return n;
}

double machfile_floor_z(const machfile_t *m, const double h[3])
{
    return -h[2] + machfile_grip(m, h);
}

void machfile_setup_rotation(const machfile_t *m, int setup, double Rs[9])
{
    static const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const double FX[9] = {1, 0, 0, 0, -1, 0, 0, 0, -1}; /* 180° about X */
    static const double FY[9] = {-1, 0, 0, 0, 1, 0, 0, 0, -1}; /* 180° about Y */
    memcpy(Rs, setup <= 1 ? I : m->flip_axis == 1 ? FY : FX, sizeof I);
}

static int mf_err(const char *name, int ln, const char *key, const char *msg)
{
    return cnc_error_set(CNC_EFORMAT, "%s:%d: %s: %s", name, ln, key, msg);
}

/* The rotary part of `axes` and the slot letters it gives. Slots stay in letter order and a
 * 4-axis machine keeps the letter of its missing slot, so that p[3], p[4] mean the same letters
 * as on the 5-axis machine it is a part of (XYZA, XYZB: A/B; XYZC: A/C). */
static const struct {
    const char *suffix;
    char l0, l1;
    int has0, has1;
} axes_forms[] = {
    {"", 'A', 'B', 0, 0},   {"A", 'A', 'B', 1, 0},  {"B", 'A', 'B', 0, 1}, {"C", 'A', 'C', 0, 1},
    {"AB", 'A', 'B', 1, 1}, {"AC", 'A', 'C', 1, 1}, {"BC", 'B', 'C', 1, 1},
};

/* The numeric keys: where they go, and what is physically possible (> lo, or >= lo when
 * !strict). Workholding sizes must be positive: a zero-thick jaw or table is no solid at all;
 * only the plate margin may be 0 (a plate exactly the stock's size). */
static const struct {
    const char *key;
    size_t off;
    double lo;
    int strict;
} mf_nums[] = {
    {"rapid_xyz", offsetof(machfile_t, rapid_xyz), 0, 1},
    {"rapid_ab", offsetof(machfile_t, rapid_ab), 0, 1},
    {"link_feed", offsetof(machfile_t, link_feed), 0, 0},
    {"tool_change_s", offsetof(machfile_t, tool_change_s), 0, 0},
    {"spindle_max_rpm", offsetof(machfile_t, spindle_max_rpm), 0, 1},
    {"index_s", offsetof(machfile_t, index_s), 0, 0},
    {"clearance_mm", offsetof(machfile_t, clearance_mm), 0, 0},
    {"rapid_clearance_mm", offsetof(machfile_t, rapid_clear_mm), 0, 0},
    {"jaw_width", offsetof(machfile_t, fix.jaw_width), 0, 1},
    {"jaw_height", offsetof(machfile_t, fix.jaw_height), 0, 1},
    {"jaw_thickness", offsetof(machfile_t, fix.jaw_thickness), 0, 1},
    {"grip_depth", offsetof(machfile_t, fix.grip_depth), 0, 1},
    {"vise_height", offsetof(machfile_t, fix.vise_height), 0, 1},
    {"plate_height", offsetof(machfile_t, fix.plate_height), 0, 1},
    {"plate_margin", offsetof(machfile_t, fix.plate_margin), 0, 0},
    {"table_diameter", offsetof(machfile_t, fix.table_diameter), 0, 1},
    {"table_thickness", offsetof(machfile_t, fix.table_thickness), 0, 1},
    {"spindle_nose_diameter", offsetof(machfile_t, spindle_nose_d), 0, 1},
    {"spindle_nose_length", offsetof(machfile_t, spindle_nose_len), 0, 1},
};
enum { N_NUMS = sizeof mf_nums / sizeof mf_nums[0] };

static int num_index(const char *k)
{
    for (int i = 0; i < N_NUMS; i++)
        if (!strcmp(k, mf_nums[i].key))
            return i;
    return -1;
}

/* "XYZ" and the rotary letters the machine has, for messages. */
static const char *axes_text(const machfile_t *m, char buf[8])
{
    int n = snprintf(buf, 8, "XYZ");
    for (int k = 0; k < 2; k++)
        if (m->has_axis[MF_A + k])
            buf[n++] = m->rot_letter[k];
    buf[n] = 0;
    return buf;
}

/* The later of two keys' lines (0: neither given), and its key. */
static int later(int la, const char *ka, int lb, const char *kb, const char **k)
{
    *k = la >= lb ? ka : kb;
    return la >= lb ? la : lb;
}

int machfile_parse(const char *text, const char *name, machfile_t *m)
{
    machfile_default(m);
    snprintf(m->path, sizeof m->path, "%s", name);
    const char *pos = text;
    char line[1024];
    int ln = 0;
    /* The per-letter keys (a_limits, c_sign, ...) are kept by letter and mapped onto the slots at
     * the end: `axes`, which decides the slots, may come after them. */
    int lim_line[3] = {0, 0, 0}, sign_line[3] = {0, 0, 0}, order_line = 0;
    double lim_v[3][2] = {{0, 0}, {0, 0}, {0, 0}}, sign_v[3] = {1, 1, 1};
    char order[2] = {0, 0};
    int num_line[N_NUMS] = {0};
    static const char *xyz_keys[3] = {"x_limits", "y_limits", "z_limits"};
    while (cnc_text_next_line(&pos, line, sizeof line)) {
        ln++;
        char *tok[16];
        int nt = cnc_text_split(line, tok, 16);
        if (nt == 0)
            continue;
        const char *k = tok[0];
        double v[3];
        int nv = 0;
        for (int i = 1; i < nt && i < 4; i++)
            if (cnc_text_num(tok[i], &v[i - 1]) == 0)
                nv = i;
            else
                break;
        int xyz = -1, rot = -1; /* x/y/z_limits; a/b/c_limits or _sign: the letter 0..2 */
        for (int a = 0; a < 3; a++)
            if (!strcmp(k, xyz_keys[a]))
                xyz = a;
        if (k[0] >= 'a' && k[0] <= 'c' && (!strcmp(k + 1, "_limits") || !strcmp(k + 1, "_sign")))
            rot = k[0] - 'a';
        int ni = num_index(k);
        if (!strcmp(k, "name")) {
            if (nt != 2)
                return mf_err(name, ln, k, "expected one word");
            snprintf(m->name, sizeof m->name, "%s", tok[1]);
        } else if (!strcmp(k, "kinematics")) {
            if (nt != 2 || strcmp(tok[1], "table-table"))
                return mf_err(name, ln, k, "only 'table-table' is supported");
        } else if (!strcmp(k, "order")) {
            const char *o = nt == 2 ? tok[1] : "";
            if (strlen(o) != 2 || o[0] < 'A' || o[0] > 'C' || o[1] < 'A' || o[1] > 'C' ||
                o[0] == o[1])
                return mf_err(name, ln, k,
                              "expected AB, BA, AC, CA, BC or CB (the first letter carries the "
                              "second)");
            order[0] = o[0], order[1] = o[1], order_line = ln;
        } else if (!strcmp(k, "axes")) {
            size_t f, nf = sizeof axes_forms / sizeof axes_forms[0];
            for (f = 0; f < nf; f++)
                if (nt == 2 && !strncmp(tok[1], "XYZ", 3) && !strcmp(tok[1] + 3, axes_forms[f].suffix))
                    break;
            if (f == nf)
                return mf_err(name, ln, k,
                              "expected XYZAC, XYZBC, XYZAB, XYZA, XYZB, XYZC or XYZ");
            m->rot_letter[0] = axes_forms[f].l0, m->rot_letter[1] = axes_forms[f].l1;
            m->rot_about[0] = axes_forms[f].l0 - 'A', m->rot_about[1] = axes_forms[f].l1 - 'A';
            m->has_axis[MF_A] = axes_forms[f].has0, m->has_axis[MF_B] = axes_forms[f].has1;
        } else if (rot >= 0 && k[1] == '_' && k[2] == 's') {
            if (nt != 2 || nv != 1 || (v[0] != 1 && v[0] != -1))
                return mf_err(name, ln, k, "expected 1 or -1");
            sign_v[rot] = v[0], sign_line[rot] = ln;
        } else if (rot >= 0) {
            if (nt == 2 && !strcmp(tok[1], "continuous")) {
                lim_v[rot][0] = -MF_CONTINUOUS, lim_v[rot][1] = MF_CONTINUOUS;
            } else if (nt != 3 || nv != 2 || !(v[0] < v[1])) {
                return mf_err(name, ln, k,
                              "expected two numbers MIN MAX with MIN < MAX (degrees), or "
                              "'continuous'");
            } else if (v[0] > 0 || v[1] < 0) {
                /* Programs start and end with the rotaries at 0 (and a machine homes there). */
                return mf_err(name, ln, k, "expected MIN <= 0 <= MAX: the axis must reach 0");
            } else {
                lim_v[rot][0] = v[0], lim_v[rot][1] = v[1];
            }
            lim_line[rot] = ln;
        } else if (!strcmp(k, "pivot")) {
            if (nt == 2 && !strcmp(tok[1], "part-centre"))
                m->pivot_at_part = 1;
            else if (nt == 4 && nv == 3) {
                m->pivot_at_part = 0;
                memcpy(m->pivot, v, sizeof m->pivot);
            } else
                return mf_err(name, ln, k, "expected 'part-centre' or three numbers X Y Z (mm)");
        } else if (xyz >= 0) {
            if (nt != 3 || nv != 2 || !(v[0] < v[1]))
                return mf_err(name, ln, k, "expected two numbers MIN MAX with MIN < MAX");
            m->lim[xyz][0] = v[0];
            m->lim[xyz][1] = v[1];
        } else if (!strcmp(k, "fixture")) {
            static const char *kinds[] = {"vise", "plate", "none"}; /* mf_fixture_kind_t order */
            int f = -1;
            for (int i = 0; i < 3 && nt == 2; i++)
                if (!strcmp(tok[1], kinds[i]))
                    f = i;
            if (f < 0)
                return mf_err(name, ln, k, "expected vise, plate or none");
            m->fix.kind = (mf_fixture_kind_t)f;
        } else if (!strcmp(k, "flip_axis")) {
            if (nt != 2 || (strcmp(tok[1], "X") && strcmp(tok[1], "Y")))
                return mf_err(name, ln, k,
                              "expected X or Y (the part axis the hand flip of set-up 2 turns "
                              "about)");
            m->flip_axis = tok[1][0] == 'Y';
        } else if (ni >= 0) {
            /* Every size, rate and time has a physical ceiling too: nothing on a machine tool
             * is 10 km long, takes a day, or moves faster than 1e6 per minute. */
            if (nt == 2 && nv == 1 && v[0] > 1e6)
                return mf_err(name, ln, k, "expected a number at most 1e+06");
            if (nt != 2 || nv != 1 || (mf_nums[ni].strict ? !(v[0] > mf_nums[ni].lo)
                                                          : !(v[0] >= mf_nums[ni].lo)))
                return mf_err(name, ln, k, mf_nums[ni].strict ? "expected one number > 0"
                                                              : "expected one number >= 0");
            /* the fastest spindles made turn about 100,000 rev/min (air-bearing micro
             * spindles); a number past that is a typing error */
            if (!strcmp(k, "spindle_max_rpm") && v[0] > 200000)
                return mf_err(name, ln, k, "expected rev/min in (0, 200000]");
            *(double *)((char *)m + mf_nums[ni].off) = v[0];
            num_line[ni] = ln;
        } else {
            return cnc_error_set(CNC_EFORMAT, "%s:%d: unknown key '%s'", name, ln, k);
        }
    }

    /* The per-letter keys onto the slots; a letter the machine does not have is an error (its
     * limits or sign would silently mean nothing). */
    char ax[8];
    for (int l = 0; l < 3; l++) {
        int slot = -1;
        for (int s = 0; s < 2; s++)
            if (m->has_axis[MF_A + s] && m->rot_letter[s] == 'A' + l)
                slot = s;
        const char *suffix = NULL; /* the later of the letter's two keys is named */
        int kl = later(lim_line[l], "_limits", sign_line[l], "_sign", &suffix);
        if (kl && slot < 0) {
            char kb[16];
            snprintf(kb, sizeof kb, "%c%s", 'a' + l, suffix);
            char msg[96];
            snprintf(msg, sizeof msg, "the machine has no %c axis (axes %s)", 'A' + l,
                     axes_text(m, ax));
            return mf_err(name, kl, kb, msg);
        }
        if (lim_line[l])
            m->lim[MF_A + slot][0] = lim_v[l][0], m->lim[MF_A + slot][1] = lim_v[l][1];
        if (sign_line[l])
            m->sign[slot] = sign_v[l];
    }
    if (order_line) {
        /* The order must name the machine's two rotary axes; with one (or none) it only has to
         * name that one, and means nothing. */
        int n_has = m->has_axis[MF_A] + m->has_axis[MF_B], ok = 1;
        for (int s = 0; s < 2; s++)
            if (m->has_axis[MF_A + s] && order[0] != m->rot_letter[s] && order[1] != m->rot_letter[s])
                ok = 0;
        if (!ok) {
            char msg[160];
            if (n_has == 2)
                snprintf(msg, sizeof msg,
                         "%c%c: the machine's rotary axes are %c and %c (axes %s): expected %c%c "
                         "(%c carries %c) or %c%c",
                         order[0], order[1], m->rot_letter[0], m->rot_letter[1], axes_text(m, ax),
                         m->rot_letter[0], m->rot_letter[1], m->rot_letter[0], m->rot_letter[1],
                         m->rot_letter[1], m->rot_letter[0]);
            else
                snprintf(msg, sizeof msg, "%c%c does not name the machine's rotary axis %c (axes %s)",
                         order[0], order[1], m->rot_letter[m->has_axis[MF_A] ? 0 : 1],
                         axes_text(m, ax));
            return mf_err(name, order_line, "order", msg);
        }
        /* `order AC`: the first letter (slot 0) carries the second. */
        m->order_ab = n_has < 2 || order[0] == m->rot_letter[0];
    }

    const char *key;
    /* A link feed past the rapid rate is not a feed the axes have. */
    const int ll = num_line[num_index("link_feed")], lr = num_line[num_index("rapid_xyz")];
    if (!ll && m->link_feed > m->rapid_xyz)
        m->link_feed = m->rapid_xyz; /* the default, on a machine slower than it */
    if (m->link_feed > m->rapid_xyz) {
        int l = later(ll, "link_feed", lr, "rapid_xyz", &key);
        char msg[128];
        snprintf(msg, sizeof msg, "link_feed %g mm/min must be at most rapid_xyz %g mm/min",
                 m->link_feed, m->rapid_xyz);
        return mf_err(name, l, key, msg);
    }

    /* Workholding that cannot be built. The jaws must stand above the grip (a grip as deep as the
     * jaws leaves nothing holding the part's side), and their part below the stock sits inside
     * the vise body: deeper, they would go through the table. */
    int lj = num_line[num_index("jaw_height")], lg = num_line[num_index("grip_depth")],
        lvh = num_line[num_index("vise_height")];
    if (!(m->fix.grip_depth < m->fix.jaw_height)) {
        int l = later(lg, "grip_depth", lj, "jaw_height", &key);
        char msg[128];
        snprintf(msg, sizeof msg, "grip_depth %g mm must be less than jaw_height %g mm",
                 m->fix.grip_depth, m->fix.jaw_height);
        return mf_err(name, l, key, msg);
    }
    if (m->fix.jaw_height - m->fix.grip_depth > m->fix.vise_height) {
        int l = later(lg, "grip_depth", lj, "jaw_height", &key);
        l = later(l, key, lvh, "vise_height", &key);
        char msg[160];
        snprintf(msg, sizeof msg,
                 "the jaws reach %g mm below the stock (jaw_height - grip_depth), more than "
                 "vise_height %g mm: they would go through the table",
                 m->fix.jaw_height - m->fix.grip_depth, m->fix.vise_height);
        return mf_err(name, l, key, msg);
    }
    for (int a = MF_A; a <= MF_B; a++)
        if (!m->has_axis[a])
            m->lim[a][0] = m->lim[a][1] = 0;
    return 0;
}

int machfile_read(const char *path, machfile_t *m)
{
    char *text = NULL;
    CNC_TRY(cnc_text_read(path, &text));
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

/* The right-handed rotation by ang (radians) about machine axis k (0 X, 1 Y, 2 Z). */
static void axis_rot(int k, double ang, double R[9])
{
    double c = cos(ang), s = sin(ang);
    int i = (k + 1) % 3, j = (k + 2) % 3; /* (i, j, k) cyclic: Rz has -s at (x, y) */
    memset(R, 0, 9 * sizeof R[0]);
    R[4 * k] = 1;
    R[4 * i] = R[4 * j] = c;
    R[3 * i + j] = -s;
    R[3 * j + i] = s;
}

void machfile_table_rotation(const machfile_t *m, double a_deg, double b_deg, double Rt[9])
{
    /* Slot k turns the workpiece by -sign[k]·s_k about rot_about[k]; the carrier's rotation is
     * applied last (machfile.h). For A/B this is exactly the former Rx(α)·Ry(β) / Ry(β)·Rx(α). */
    double R0[9], R1[9];
    axis_rot(m->rot_about[0], -m->sign[0] * a_deg / DEG, R0);
    axis_rot(m->rot_about[1], -m->sign[1] * b_deg / DEG, R1);
    if (m->order_ab)
        mat_mul(R0, R1, Rt);
    else
        mat_mul(R1, R0, Rt);
}

/* The in-limit representative of angle v (mod 360) nearest to 0, or NAN if none. One within
 * 1e-9° of a limit is taken onto the limit, so that a direction exactly at the end of travel is
 * reached and the angle returned is never outside the limits. */
static double wrap_in(double v, const double lim[2])
{
    double best = NAN;
    for (int k = -3; k <= 3; k++) {
        double w = v + 360.0 * k;
        if (w >= lim[0] - 1e-9 && w <= lim[1] + 1e-9) {
            w = fmin(fmax(w, lim[0]), lim[1]);
            /* A tie (±180) goes to the lower angle, whatever the sign of a zero upstream. */
            if (isnan(best) || fabs(w) < fabs(best) || (fabs(w) == fabs(best) && w < best))
                best = w;
        }
    }
    return best;
}

/* Tolerances of the solver: a missing axis accepts |angle| below ANG_TOL degrees (1.7e-10 rad,
 * far below any machine's resolution), and a direction counts as square to an axis below
 * DIR_TOL. */
#define ANG_TOL 1e-8
#define DIR_TOL 1e-10

/* The candidate solutions of Rc(g)·Rd(e)·t = e_z for unit t, where Rc turns about the carrier's
 * machine axis and Rd about the carried one (workpiece angles, radians). Writing w(g) = Rc(-g) e_z,
 * the carried rotation must take t to w(g), so both have the same component along the carried
 * axis v: v·w(g) = t_v, which fixes g (two solutions), and then e turns t's part square to v onto
 * w's. free[] marks an angle that does not matter (t along v: any e; carrier about Z: any g); it
 * is set to 0 and resolved against the limits by the caller. *exact is 0 when no angles reach t
 * at all (a carrier about Z cannot tilt, so the carried axis alone must do it); the candidate then
 * is the nearest. Returns the number of candidates (1 or 2), angles in [carrier, carried]. */
static int candidates(const machfile_t *m, const double t[3], double ang[2][2], int fr[2][2],
                      int *exact)
{
    int kc = m->order_ab ? 0 : 1, kd = 1 - kc;
    int c = m->rot_about[kc], v = m->rot_about[kd];
    double s = t[v], tp[3];
    for (int i = 0; i < 3; i++)
        tp[i] = i == v ? 0 : t[i];
    double tpn = sqrt(tp[0] * tp[0] + tp[1] * tp[1] + tp[2] * tp[2]);
    double g[2];
    int n, gfree = 0;
    *exact = 1;
    if (c == 2) {
        /* The carrier turns about the spindle: w = e_z whatever g, and v (X or Y) is square to
         * e_z, so t must be square to v. */
        g[0] = 0, n = 1, gfree = 1;
        *exact = fabs(s) <= DIR_TOL;
    } else {
        /* w(g) = e_z cos g − (e_c × e_z) sin g, so v·w = P cos g + Q sin g with (P, Q) a unit
         * vector (v ⊥ c); cos(g − g0) = t_v. acos(t_v) as atan2(|t_p|, t_v) keeps its precision
         * near the poles. */
        double P = v == 2 ? 1 : 0, Q = c == 0 ? (v == 1 ? 1 : 0) : (v == 0 ? -1 : 0);
        double g0 = atan2(Q, P), a = atan2(tpn, s);
        g[0] = g0 + a, g[1] = g0 - a, n = 2;
    }
    for (int i = 0; i < n; i++) {
        double Rc[9];
        axis_rot(c, -g[i], Rc);
        double w[3] = {Rc[2], Rc[5], Rc[8]}, wp[3];
        for (int j = 0; j < 3; j++)
            wp[j] = j == v ? 0 : w[j];
        double e = 0;
        int efree = tpn < 1e-12;
        if (!efree) {
            double cr[3] = {tp[1] * wp[2] - tp[2] * wp[1], tp[2] * wp[0] - tp[0] * wp[2],
                            tp[0] * wp[1] - tp[1] * wp[0]};
            e = atan2(cr[v], tp[0] * wp[0] + tp[1] * wp[1] + tp[2] * wp[2]);
        }
        ang[i][kc] = g[i], fr[i][kc] = gfree;
        ang[i][kd] = e, fr[i][kd] = efree;
    }
    return n;
}

/* The in-limit slot angles nearest 0, 0 that bring unit t onto the spindle. Returns 1 (ab[] set),
 * 0 (none within the limits, or none at all: *exact 0), or CNC_EINVAL for a machine whose two
 * axes turn about the same machine axis. near[] receives the solution nearest 0, 0 ignoring the
 * limits (normalised to (-180, 180]), for messages. */
static int solve_dir(const machfile_t *m, const double t[3], double ab[2], double near[2],
                     int *exact)
{
    if (m->rot_about[0] == m->rot_about[1] || m->rot_about[0] < 0 || m->rot_about[0] > 2 ||
        m->rot_about[1] < 0 || m->rot_about[1] > 2)
        return cnc_error_set(CNC_EINVAL, "%s: its rotary axes must turn about two different "
                                         "machine axes", m->name);
    double ang[2][2];
    int fr[2][2];
    int n = candidates(m, t, ang, fr, exact);
    int found = 0;
    double best = INFINITY, nearcost = INFINITY;
    near[0] = near[1] = 0;
    for (int i = 0; i < n; i++) {
        double cmd[2], w[2];
        for (int k = 0; k < 2; k++) {
            const double *lim = m->lim[MF_A + k];
            if (fr[i][k]) {
                /* Any angle will do: the one in the limits nearest 0. */
                cmd[k] = 0;
                w[k] = m->has_axis[MF_A + k] ? fmin(fmax(0, lim[0]), lim[1]) : 0;
                continue;
            }
            /* Command = -sign · workpiece angle; normalised to (-180, 180] first, so the
             * out-of-limit report is readable. */
            double A = remainder(-m->sign[k] * ang[i][k] * DEG, 360.0);
            if (fabs(A) < 1e-9)
                A = 0;
            cmd[k] = A;
            if (m->has_axis[MF_A + k])
                w[k] = wrap_in(A, lim);
            else
                w[k] = fabs(A) < ANG_TOL ? 0 : NAN;
        }
        if (fabs(cmd[0]) + fabs(cmd[1]) < nearcost) {
            nearcost = fabs(cmd[0]) + fabs(cmd[1]);
            near[0] = cmd[0], near[1] = cmd[1];
        }
        if (!*exact || isnan(w[0]) || isnan(w[1]))
            continue;
        double cost = fabs(w[0]) + fabs(w[1]);
        if (cost < best - 1e-9) {
            best = cost;
            ab[0] = w[0], ab[1] = w[1];
            found = 1;
        }
    }
    return found;
}

/* "lo..hi", "continuous" or "missing", for messages. */
static const char *lim_text(const machfile_t *m, int k, char buf[48])
{
    const double *l = m->lim[MF_A + k];
    if (!m->has_axis[MF_A + k])
        snprintf(buf, 48, "missing");
    else if (l[0] <= -MF_CONTINUOUS && l[1] >= MF_CONTINUOUS)
        snprintf(buf, 48, "continuous");
    else
        snprintf(buf, 48, "%g..%g", l[0], l[1]);
    return buf;
}

int machfile_solve_index(const machfile_t *m, const double R[9], double ab[2], double *phi)
{
    /* The tool axis in the part frame is t = R^T e_z, the third row of R (machining-model.md);
     * the table must bring it onto +Z: Rt t = e_z (docs/posts.md "Kinematics"). */
    double t[3] = {R[6], R[7], R[8]}, near[2];
    int exact, rc = solve_dir(m, t, ab, near, &exact);
    if (rc < 0)
        return rc;
    const char *L = m->rot_letter;
    if (!rc) {
        ab[0] = near[0], ab[1] = near[1];
        int kc = m->order_ab ? 0 : 1;
        if (!exact)
            return cnc_error_set(CNC_EINVAL,
                                 "needs tool axis (%.3f, %.3f, %.3f), which %s cannot reach at "
                                 "any %c, %c angles (%c carries %c and turns about Z, so %c "
                                 "alone must tilt the part)",
                                 t[0], t[1], t[2], m->name, L[0], L[1], L[kc], L[1 - kc],
                                 L[1 - kc]);
        char l0[48], l1[48];
        return cnc_error_set(CNC_EINVAL, "needs %c=%.3f %c=%.3f, outside %s's limits (%c %s, %c %s)",
                             L[0], near[0], L[1], near[1], m->name, L[0], lim_text(m, 0, l0),
                             L[1], lim_text(m, 1, l1));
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

int machfile_reachable(const machfile_t *m, const double d[3], double ab[2])
{
    double n = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), t[3], near[2];
    ab[0] = ab[1] = 0;
    if (!(n > 0) || !isfinite(n))
        return 0;
    for (int i = 0; i < 3; i++)
        t[i] = d[i] / n;
    int exact, rc = solve_dir(m, t, ab, near, &exact);
    if (rc == 1)
        return 1;
    ab[0] = near[0], ab[1] = near[1];
    return 0;
}

int machfile_setup_for(const machfile_t *m, const double d[3])
{
    double ab[2], Rs[9], d2[3];
    if (machfile_reachable(m, d, ab))
        return 1;
    machfile_setup_rotation(m, 2, Rs);
    for (int i = 0; i < 3; i++)
        d2[i] = Rs[3 * i] * d[0] + Rs[3 * i + 1] * d[1] + Rs[3 * i + 2] * d[2];
    return machfile_reachable(m, d2, ab) ? 2 : 0;
}
