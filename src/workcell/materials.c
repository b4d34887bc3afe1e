/* materials.c — cutting data from a material table (workcell.h "cutting data"): the table's
 * parser with line-numbered errors, and feeds and speeds from the chip load:
 *
 *   n = 1000 vc / (pi D)              spindle speed from the cutting speed (rev/min; vc m/min)
 *   f = fz x k_thin x z x n           feed (mm/min) from the chip load per tooth and the flutes
 *   k_thin = D / (2 sqrt(ae (D - ae))) for ae < D/2, else 1   radial chip thinning
 *
 * (Sandvik Coromant, "Milling formulas and definitions": n, vf = fz zc n, and the maximum chip
 * thickness hex = fz sin(kappa) sqrt(1 - (1 - 2 ae/Dc)^2), which is fz 2 sqrt(ae (Dc - ae)) / Dc
 * for a square shoulder; Machinery's Handbook, "Speeds and feeds": the same n and vf.) */
#include "workcell/workcell.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "util/cnc_text.h"

#include <ctype.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#define MAT_MAX_ROWS 256

/* What is physically possible: cutting speeds up to 2000 m/min (high-speed aluminium with
 * carbide reaches about 1500), chip loads up to 1 mm a tooth (large indexable cutters roughing),
 * depths of cut up to 4 diameters (a flute length), diameters up to 1000 mm. */
#define VC_MAX 2000.0
#define FZ_MAX 1.0
#define APD_MAX 4.0
#define D_MAX 1000.0

void materials_free(mat_table_t *mt)
{
    free(mt->row);
    mt->row = NULL;
    mt->n = 0;
}

static int fail(mat_table_t *mt, int rc)
{
    materials_free(mt);
    return rc;
}

int materials_parse(const char *text, const char *name, mat_table_t *mt)
{
    memset(mt, 0, sizeof *mt);
    snprintf(mt->path, sizeof mt->path, "%s", name);
    const char *pos = text;
    char line[1024];
    int ln = 0, d_line = 0;
    while (cnc_text_next_line(&pos, line, sizeof line)) {
        ln++;
        char *tok[64];
        const int nt = cnc_text_split(line, tok, 64);
        if (nt == 0)
            continue;
        if (!strcmp(tok[0], "diameters")) {
            if (d_line)
                return fail(mt, cnc_error_set(CNC_EFORMAT, "%s:%d: diameters already given on "
                                              "line %d", name, ln, d_line));
            if (nt < 2 || nt - 1 > MAT_MAX_D)
                return fail(mt, cnc_error_set(CNC_EFORMAT, "%s:%d: diameters: expected 1 to %d "
                                              "diameters in mm", name, ln, MAT_MAX_D));
            for (int k = 1; k < nt; k++) {
                double v;
                if (cnc_text_num(tok[k], &v) < 0 || !(v > 0 && v <= D_MAX) ||
                    (k > 1 && !(v > mt->d[k - 2])))
                    return fail(mt, cnc_error_set(CNC_EFORMAT,
                                                  "%s:%d: diameters: '%s' is not a diameter in "
                                                  "(0, %g] mm larger than the one before",
                                                  name, ln, tok[k], D_MAX));
                mt->d[k - 1] = v;
            }
            mt->n_d = nt - 1;
            d_line = ln;
            continue;
        }
        if (!d_line)
            return fail(mt, cnc_error_set(CNC_EFORMAT, "%s:%d: a 'diameters' line must come "
                                          "before the materials", name, ln));
        if (nt != 5 + mt->n_d)
            return fail(mt, cnc_error_set(CNC_EFORMAT,
                                          "%s:%d: expected %d fields (material tool kind vc ap/D "
                                          "and %d chip loads), found %d",
                                          name, ln, 5 + mt->n_d, mt->n_d, nt));
        mat_row_t r = {0};
        r.line = ln;
        if (strlen(tok[0]) >= MAT_NAME)
            return fail(mt, cnc_error_set(CNC_EFORMAT, "%s:%d: material name '%s' is longer "
                                          "than %d characters", name, ln, tok[0], MAT_NAME - 1));
        for (const char *c = tok[0]; *c; c++)
            if (!isalnum((unsigned char)*c) && *c != '-' && *c != '_')
                return fail(mt, cnc_error_set(CNC_EFORMAT, "%s:%d: material name '%s': letters, "
                                              "digits, '-' and '_' only", name, ln, tok[0]));
        snprintf(r.name, sizeof r.name, "%s", tok[0]);
        if (!strcasecmp(tok[1], "carbide"))
            r.tool_mat = TOOL_MAT_CARBIDE;
        else if (!strcasecmp(tok[1], "hss"))
            r.tool_mat = TOOL_MAT_HSS;
        else
            return fail(mt, cnc_error_set(CNC_EFORMAT, "%s:%d: tool material '%s' is not "
                                          "carbide or hss", name, ln, tok[1]));
        if (!strcmp(tok[2], "mill"))
            r.kind = TOOL_MILL;
        else if (!strcmp(tok[2], "drill"))
            r.kind = TOOL_DRILL;
        else
            return fail(mt, cnc_error_set(CNC_EFORMAT, "%s:%d: kind '%s' is not mill or drill",
                                          name, ln, tok[2]));
        if (cnc_text_num(tok[3], &r.vc) < 0 || !(r.vc > 0 && r.vc <= VC_MAX))
            return fail(mt, cnc_error_set(CNC_EFORMAT, "%s:%d: cutting speed '%s' is not m/min "
                                          "in (0, %g]", name, ln, tok[3], VC_MAX));
        if (cnc_text_num(tok[4], &r.ap_d) < 0 || !(r.ap_d > 0 && r.ap_d <= APD_MAX))
            return fail(mt, cnc_error_set(CNC_EFORMAT, "%s:%d: depth of cut per diameter '%s' is "
                                          "not in (0, %g]", name, ln, tok[4], APD_MAX));
        for (int k = 0; k < mt->n_d; k++)
            if (cnc_text_num(tok[5 + k], &r.fz[k]) < 0 || !(r.fz[k] > 0 && r.fz[k] <= FZ_MAX))
                return fail(mt, cnc_error_set(CNC_EFORMAT,
                                              "%s:%d: chip load '%s' at D%g is not mm per tooth "
                                              "in (0, %g]", name, ln, tok[5 + k], mt->d[k],
                                              FZ_MAX));
        for (int i = 0; i < mt->n; i++)
            if (!strcasecmp(mt->row[i].name, r.name) && mt->row[i].tool_mat == r.tool_mat &&
                mt->row[i].kind == r.kind)
                return fail(mt, cnc_error_set(CNC_EFORMAT, "%s:%d: %s %s %s already given on "
                                              "line %d", name, ln, r.name,
                                              tools_mat_name(r.tool_mat),
                                              tools_type_name(r.kind), mt->row[i].line));
        if (mt->n == MAT_MAX_ROWS)
            return fail(mt, cnc_error_set(CNC_EFORMAT, "%s:%d: more than %d rows", name, ln,
                                          MAT_MAX_ROWS));
        mat_row_t *nr = cnc_realloc(mt->row, (size_t)mt->n + 1, sizeof *nr);
        if (!nr)
            return fail(mt, CNC_ENOMEM);
        mt->row = nr;
        mt->row[mt->n++] = r;
    }
    if (mt->n == 0)
        return fail(mt, cnc_error_set(CNC_EFORMAT, "%s: no materials in the table", name));
    return 0;
}

int materials_read(const char *path, mat_table_t *mt)
{
    char *text = NULL;
    memset(mt, 0, sizeof *mt);
    CNC_TRY(cnc_text_read(path, &text));
    int rc = materials_parse(text, path, mt);
    free(text);
    return rc;
}

double materials_thinning(double ae)
{
    if (!(ae < 0.5))
        return 1;
    ae = fmax(ae, 0.01); /* below 1 % of D the formula runs away; the CLI asks for >= 5 % */
    return 1 / (2 * sqrt(ae * (1 - ae)));
}

/* The chip load at diameter D: linear between the table's diameters, the end values beyond. */
static double fz_at(const mat_table_t *mt, const mat_row_t *r, double D)
{
    if (D <= mt->d[0])
        return r->fz[0];
    for (int k = 1; k < mt->n_d; k++)
        if (D <= mt->d[k]) {
            const double u = (D - mt->d[k - 1]) / (mt->d[k] - mt->d[k - 1]);
            return r->fz[k - 1] + u * (r->fz[k] - r->fz[k - 1]);
        }
    return r->fz[mt->n_d - 1];
}

int materials_cut_data(const mat_table_t *mt, const char *material, const tool_t *t,
                       const machfile_t *m, double ae, cut_data_t *cd)
{
    memset(cd, 0, sizeof *cd);
    const mat_row_t *r = NULL;
    int known = 0;
    for (int i = 0; i < mt->n; i++)
        if (!strcasecmp(mt->row[i].name, material)) {
            known = 1;
            if (mt->row[i].tool_mat == t->tool_mat && mt->row[i].kind == t->type)
                r = &mt->row[i];
        }
    if (!r) {
        char names[512] = "";
        size_t k = 0;
        for (int i = 0; i < mt->n && k + 40 < sizeof names; i++) {
            int seen = 0;
            for (int j = 0; j < i; j++)
                seen |= !strcasecmp(mt->row[j].name, mt->row[i].name);
            if (!seen)
                k += (size_t)snprintf(names + k, sizeof names - k, "%s%s", k ? ", " : "",
                                      mt->row[i].name);
        }
        if (!known)
            return cnc_error_set(CNC_EINVAL, "material '%s' is not in %s (%s)", material,
                                 mt->path, names);
        return cnc_error_set(CNC_EINVAL, "%s has no cutting data for %s in %s %s (T%d, line "
                             "%d of its tool file; give it material=carbide|hss or feeds=fixed)",
                             mt->path, material, tools_mat_name(t->tool_mat),
                             tools_type_name(t->type), t->number, t->line);
    }
    if (!(ae >= 0.01 && ae <= 1))
        return cnc_error_set(CNC_EINVAL, "radial engagement %g is not a fraction of the "
                             "diameter in 0.01..1", ae);
    const double D = t->diameter;
    cd->vc = r->vc;
    cd->rpm = 1000 * r->vc / (M_PI * D);
    if (m && m->spindle_max_rpm > 0 && cd->rpm > m->spindle_max_rpm) {
        cd->rpm = m->spindle_max_rpm;
        cd->rpm_limited = 1;
    }
    cd->rpm = floor(cd->rpm); /* S is a whole number of rev/min, never above the limit */
    if (!(cd->rpm >= 1) || !isfinite(cd->rpm))
        return cnc_error_set(CNC_EINVAL, "T%d (D%g): cutting speed %g m/min gives %g rev/min: "
                             "no spindle speed", t->number, D, r->vc, cd->rpm);
    cd->fz = fz_at(mt, r, D);
    cd->thinning = t->type == TOOL_MILL ? materials_thinning(ae) : 1;
    cd->entry_feed = cd->fz * t->flutes * cd->rpm;
    cd->feed = cd->entry_feed * cd->thinning;
    if (t->type == TOOL_MILL) {
        /* an end mill's plunge is half its full-width feed (the centre cuts poorly) */
        cd->plunge = 0.5 * cd->entry_feed;
        cd->max_doc = fmin(t->max_doc, r->ap_d * D);
    } else {
        cd->plunge = cd->entry_feed; /* feed per revolution = fz x lips */
        cd->feed = cd->entry_feed;
        cd->max_doc = t->max_doc;
    }
    return 0;
}

int materials_apply(const mat_table_t *mt, const char *material, const machfile_t *m,
                    double ae, tool_lib_t *lib)
{
    for (int i = 0; i < lib->n; i++) {
        tool_t *t = &lib->t[i];
        if (t->fixed_feeds)
            continue;
        cut_data_t cd;
        CNC_TRY(materials_cut_data(mt, material, t, m, ae, &cd));
        t->rpm = cd.rpm;
        t->feed = cd.feed;
        t->entry_feed = cd.entry_feed;
        t->plunge = cd.plunge;
        t->max_doc = cd.max_doc;
    }
    return 0;
}
