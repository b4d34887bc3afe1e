/* plan.c — plan files (plan.h; schema in docs/plan-format.md), read and written with cJSON. */
#include "plan/plan.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "surface/surface.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PLAN_MAX_BYTES (512LL << 20) /* refuse plan files over 512 MiB instead of reading them */

static const double default_mill[] = {0.025, 0.05, 0.075, 0.1};
static const double default_drill[] = {0.01, 0.02, 0.03, 0.04};

void plan_default_tools(plan_t *p)
{
    p->n_mill_tools = 4;
    p->n_drill_tools = 4;
    memcpy(p->mill_radii, default_mill, sizeof default_mill);
    memcpy(p->drill_radii, default_drill, sizeof default_drill);
}

int plan_init_for_mesh(plan_t *p, const mesh_t *part, const char *source, double mm_per_unit,
                       double allowance_mm)
{
    memset(p, 0, sizeof *p);
    CNC_CHECK(isfinite(allowance_mm) && allowance_mm >= 0, CNC_EINVAL,
              "stock allowance %g mm must be >= 0", allowance_mm);
    CNC_TRY(norm_from_mesh(part, &p->norm));
    snprintf(p->source, sizeof p->source, "%s", source ? source : "");
    p->mm_per_unit = mm_per_unit > 0 ? mm_per_unit : 1;
    p->allowance_mm = allowance_mm;
    for (int a = 0; a < 3; a++)
        p->stock_half[a] = p->norm.half[a] + allowance_mm * p->norm.scale;
    plan_default_tools(p);
    return 0;
}

int plan_add_op(plan_t *p, machine_op_type_t type, double tx, double ty, double radius,
                double depth, const double *path, int n_path)
{
    CNC_CHECK(p->n_ops < PLAN_MAX_OPS, CNC_EINVAL, "too many operations (max %d)", PLAN_MAX_OPS);
    CNC_CHECK(n_path >= 1 && n_path <= PLAN_MAX_PATH, CNC_EINVAL,
              "operation %d: path has %d points (1..%d allowed)", p->n_ops, n_path, PLAN_MAX_PATH);
    machine_op_t *ops = cnc_realloc(p->ops, (size_t)p->n_ops + 1, sizeof *ops);
    if (!ops)
        return CNC_ENOMEM;
    p->ops = ops;
    machine_op_t *op = &ops[p->n_ops];
    memset(op, 0, sizeof *op);
    op->path = cnc_calloc((size_t)n_path * 2, sizeof *op->path);
    if (!op->path)
        return CNC_ENOMEM;
    memcpy(op->path, path, (size_t)n_path * 2 * sizeof *path);
    op->type = type;
    op->theta[0] = tx;
    op->theta[1] = ty;
    op->radius = radius;
    op->depth = depth;
    op->n_path = n_path;
    machine_op_update_rotation(op);
    p->n_ops++;
    return 0;
}

void plan_free(plan_t *p)
{
    if (!p)
        return;
    for (int i = 0; i < p->n_ops; i++)
        free(p->ops[i].path);
    free(p->ops);
    memset(p, 0, sizeof *p);
}

int plan_copy(const plan_t *src, plan_t *dst)
{
    *dst = *src;
    dst->ops = NULL;
    dst->n_ops = 0;
    if (src->n_ops == 0)
        return 0;
    dst->ops = cnc_calloc((size_t)src->n_ops, sizeof *dst->ops);
    if (!dst->ops)
        return CNC_ENOMEM;
    for (int i = 0; i < src->n_ops; i++) {
        dst->ops[i] = src->ops[i];
        dst->ops[i].path = cnc_calloc((size_t)(src->ops[i].n_path > 0 ? src->ops[i].n_path : 1),
                                      2 * sizeof(double));
        if (!dst->ops[i].path) {
            dst->n_ops = i;
            plan_free(dst);
            return CNC_ENOMEM;
        }
        memcpy(dst->ops[i].path, src->ops[i].path,
               (size_t)src->ops[i].n_path * 2 * sizeof(double));
        dst->n_ops = i + 1;
    }
    return 0;
}

void plan_take_ops(plan_t *dst, plan_t *src)
{
    for (int i = 0; i < dst->n_ops; i++)
        free(dst->ops[i].path);
    free(dst->ops);
    dst->ops = src->ops;
    dst->n_ops = src->n_ops;
    src->ops = NULL;
    src->n_ops = 0;
}

void plan_stock_size_mm(const plan_t *p, double size_mm[3])
{
    for (int a = 0; a < 3; a++)
        size_mm[a] = 2 * p->stock_half[a] / p->norm.scale;
}

/* ---- validation ------------------------------------------------------------------------------ */

static int radius_in_set(double r, const double *set, int n)
{
    for (int i = 0; i < n; i++)
        if (fabs(r - set[i]) <= 1e-6 * set[i])
            return 1;
    return 0;
}

static int validate_tools(const char *what, const double *r, int n, double reach, double scale)
{
    CNC_CHECK(n >= 1 && n <= PLAN_MAX_TOOLS, CNC_EFORMAT, "tools.%s: %d tools (1..%d allowed)",
              what, n, PLAN_MAX_TOOLS);
    for (int i = 0; i < n; i++) {
        CNC_CHECK(isfinite(r[i]) && r[i] > 0, CNC_EFORMAT, "tools.%s[%d]: radius %g must be > 0",
                  what, i, r[i]);
        CNC_CHECK(r[i] <= reach, CNC_EFORMAT,
                  "tools.%s[%d]: %g (%g mm) is larger than the stock's reach (%g, %g mm)", what, i,
                  r[i], r[i] / scale, reach, reach / scale);
    }
    return 0;
}

double plan_reach(const plan_t *p)
{
    double d2 = 0;
    for (int a = 0; a < 3; a++)
        d2 += 4 * p->stock_half[a] * p->stock_half[a];
    return PLAN_REACH_DIAGONALS * sqrt(d2);
}

/* The same physical bounds as plan_read (plan.h), on a plan in memory, so that plan_write never
 * writes a file that plan_read would refuse. Messages give normalised values and mm. */
int plan_validate(const plan_t *p)
{
    const double s = p->norm.scale;
    CNC_CHECK(isfinite(s) && s > 0, CNC_EFORMAT, "normalization.scale_per_mm must be > 0");
    CNC_CHECK(s >= PLAN_MIN_SCALE && s <= PLAN_MAX_SCALE, CNC_EFORMAT,
              "normalization.scale_per_mm: %g is outside [%g, %g] per mm", s, PLAN_MIN_SCALE,
              PLAN_MAX_SCALE);
    double dp2 = 0;
    for (int a = 0; a < 3; a++) {
        CNC_CHECK(isfinite(p->norm.center[a]) && fabs(p->norm.center[a]) <= PLAN_MAX_MM,
                  CNC_EFORMAT, "normalization.center_mm[%d]: %g mm is not finite or beyond ±%g mm",
                  a, p->norm.center[a], PLAN_MAX_MM);
        CNC_CHECK(isfinite(p->stock_half[a]) && p->stock_half[a] > 0 &&
                      2 * p->stock_half[a] / s <= PLAN_MAX_MM,
                  CNC_EFORMAT, "stock.size_mm[%d] must be > 0 and at most %g mm", a, PLAN_MAX_MM);
        CNC_CHECK(isfinite(p->norm.half[a]) && p->norm.half[a] > 0, CNC_EFORMAT,
                  "normalization.part_half_extents[%d] must be > 0", a);
        dp2 += 4 * p->norm.half[a] * p->norm.half[a];
    }
    CNC_CHECK(sqrt(dp2) >= PLAN_MIN_PART_DIAG && sqrt(dp2) <= PLAN_MAX_PART_DIAG, CNC_EFORMAT,
              "normalization.scale_per_mm: the part is %g normalised units across; it should be "
              "about 1 (scale_per_mm = 1 / the part's diagonal in mm)", sqrt(dp2));
    const double reach = plan_reach(p);
    CNC_TRY(validate_tools("milling_radii", p->mill_radii, p->n_mill_tools, reach, s));
    CNC_TRY(validate_tools("drilling_radii", p->drill_radii, p->n_drill_tools, reach, s));
    for (int i = 0; i < p->n_ops; i++) {
        const machine_op_t *op = &p->ops[i];
        CNC_CHECK(isfinite(op->theta[0]) && isfinite(op->theta[1]), CNC_EFORMAT,
                  "operations[%d].rotation: angle is not finite", i);
        CNC_CHECK(fabs(op->theta[0]) <= PLAN_MAX_ANGLE && fabs(op->theta[1]) <= PLAN_MAX_ANGLE,
                  CNC_EFORMAT, "operations[%d].rotation: |angle| must be <= %g rad", i,
                  PLAN_MAX_ANGLE);
        CNC_CHECK(isfinite(op->radius) && op->radius > 0, CNC_EFORMAT,
                  "operations[%d].radius: %g must be > 0", i, op->radius);
        CNC_CHECK(op->radius <= reach, CNC_EFORMAT,
                  "operations[%d].radius: %g (%g mm) is larger than the stock's reach (%g, %g mm)",
                  i, op->radius, op->radius / s, reach, reach / s);
        CNC_CHECK(isfinite(op->depth), CNC_EFORMAT, "operations[%d].depth is not finite", i);
        CNC_CHECK(fabs(op->depth) <= reach, CNC_EFORMAT,
                  "operations[%d].depth: %g (%g mm) is outside the stock's reach (±%g, ±%g mm)", i,
                  op->depth, op->depth / s, reach, reach / s);
        const double *set = op->type == MACHINE_OP_MILL ? p->mill_radii : p->drill_radii;
        int nset = op->type == MACHINE_OP_MILL ? p->n_mill_tools : p->n_drill_tools;
        CNC_CHECK(radius_in_set(op->radius, set, nset), CNC_EFORMAT,
                  "operations[%d].radius: %g is not in the plan's %s tool set", i, op->radius,
                  op->type == MACHINE_OP_MILL ? "milling" : "drilling");
        CNC_CHECK(op->tool >= 0 && op->tool <= PLAN_MAX_TOOL_NUMBER, CNC_EFORMAT,
                  "operations[%d].tool: %d is not a tool number (1..%d)", i, op->tool,
                  PLAN_MAX_TOOL_NUMBER);
        CNC_CHECK(op->type != MACHINE_OP_DRILL || op->n_path == 1, CNC_EFORMAT,
                  "operations[%d]: a drill has exactly one point", i);
        CNC_CHECK(op->n_path >= 1 && op->n_path <= PLAN_MAX_PATH && op->path, CNC_EFORMAT,
                  "operations[%d].path: must have 1..%d points, has %d", i, PLAN_MAX_PATH,
                  op->n_path);
        for (int k = 0; k < 2 * op->n_path; k++) {
            CNC_CHECK(isfinite(op->path[k]), CNC_EFORMAT,
                      "operations[%d].path[%d] is not finite", i, k / 2);
            CNC_CHECK(fabs(op->path[k]) <= reach, CNC_EFORMAT,
                      "operations[%d].path[%d]: %g (%g mm) is outside the stock's reach (±%g, "
                      "±%g mm)", i, k / 2, op->path[k], op->path[k] / s, reach, reach / s);
        }
    }
    return 0;
}

/* ---- writing --------------------------------------------------------------------------------- */

static cJSON *vec_json(const double *v, int n, double scale)
{
    cJSON *a = cJSON_CreateArray();
    for (int i = 0; i < n; i++)
        cJSON_AddItemToArray(a, cJSON_CreateNumber(v[i] * scale));
    return a;
}

static cJSON *path_json(const double *pts, int n, double scale)
{
    cJSON *a = cJSON_CreateArray();
    for (int i = 0; i < n; i++)
        cJSON_AddItemToArray(a, vec_json(pts + 2 * i, 2, scale));
    return a;
}

int plan_write(const char *path, const plan_t *p)
{
    CNC_TRY(plan_validate(p));
    const double mm = 1.0 / p->norm.scale; /* normalised → mm */
    double size_mm[3];
    plan_stock_size_mm(p, size_mm);
    cJSON *root = cJSON_CreateObject();
    cJSON_AddStringToObject(root, "format", PLAN_FORMAT);
    cJSON_AddNumberToObject(root, "version", PLAN_VERSION);
    cJSON *src = cJSON_AddObjectToObject(root, "source");
    cJSON_AddStringToObject(src, "path", p->source);
    cJSON_AddNumberToObject(src, "mm_per_unit", p->mm_per_unit);
    cJSON *nm = cJSON_AddObjectToObject(root, "normalization");
    cJSON_AddItemToObject(nm, "center_mm", vec_json(p->norm.center, 3, 1));
    cJSON_AddNumberToObject(nm, "scale_per_mm", p->norm.scale);
    cJSON_AddNumberToObject(nm, "diagonal_mm", mm);
    cJSON_AddItemToObject(nm, "part_half_extents", vec_json(p->norm.half, 3, 1));
    cJSON *st = cJSON_AddObjectToObject(root, "stock");
    cJSON_AddItemToObject(st, "size_mm", vec_json(size_mm, 3, 1));
    cJSON_AddNumberToObject(st, "allowance_mm", p->allowance_mm);
    cJSON_AddItemToObject(st, "half_extents", vec_json(p->stock_half, 3, 1));
    cJSON *tl = cJSON_AddObjectToObject(root, "tools");
    cJSON_AddItemToObject(tl, "milling_radii", vec_json(p->mill_radii, p->n_mill_tools, 1));
    cJSON_AddItemToObject(tl, "milling_radii_mm", vec_json(p->mill_radii, p->n_mill_tools, mm));
    cJSON_AddItemToObject(tl, "drilling_radii", vec_json(p->drill_radii, p->n_drill_tools, 1));
    cJSON_AddItemToObject(tl, "drilling_radii_mm", vec_json(p->drill_radii, p->n_drill_tools, mm));
    cJSON *ops = cJSON_AddArrayToObject(root, "operations");
    for (int i = 0; i < p->n_ops; i++) {
        const machine_op_t *op = &p->ops[i];
        cJSON *o = cJSON_CreateObject();
        cJSON_AddNumberToObject(o, "index", i);
        cJSON_AddStringToObject(o, "type", op->type == MACHINE_OP_MILL ? "mill" : "drill");
        cJSON *rot = cJSON_AddObjectToObject(o, "rotation");
        cJSON_AddNumberToObject(rot, "theta_x", op->theta[0]);
        cJSON_AddNumberToObject(rot, "theta_y", op->theta[1]);
        cJSON_AddNumberToObject(rot, "theta_x_deg", op->theta[0] * 180.0 / M_PI);
        cJSON_AddNumberToObject(rot, "theta_y_deg", op->theta[1] * 180.0 / M_PI);
        cJSON_AddItemToObject(rot, "matrix", vec_json(op->R, 9, 1));
        if (op->tool > 0) /* the library tool the planner chose (0: the post matches by radius) */
            cJSON_AddNumberToObject(o, "tool", op->tool);
        if (op->phase > 0) /* a stage after training (machine.h): the post keeps this order */
            cJSON_AddNumberToObject(o, "phase", op->phase);
        if (op->ae_max > 0) /* the radial engagement its planner proved (machine.h) */
            cJSON_AddNumberToObject(o, "ae_max", op->ae_max);
        cJSON_AddNumberToObject(o, "radius", op->radius);
        cJSON_AddNumberToObject(o, "radius_mm", op->radius * mm);
        cJSON_AddNumberToObject(o, "depth", op->depth);
        cJSON_AddNumberToObject(o, "depth_mm", op->depth * mm);
        if (op->type == MACHINE_OP_MILL) {
            cJSON_AddItemToObject(o, "path", path_json(op->path, op->n_path, 1));
            cJSON_AddItemToObject(o, "path_mm", path_json(op->path, op->n_path, mm));
        } else {
            cJSON_AddItemToObject(o, "point", vec_json(op->path, 2, 1));
            cJSON_AddItemToObject(o, "point_mm", vec_json(op->path, 2, mm));
        }
        cJSON_AddItemToArray(ops, o);
    }
    char *text = cJSON_Print(root);
    cJSON_Delete(root);
    if (!text)
        return cnc_error_set(CNC_ENOMEM, "%s: out of memory formatting the plan", path);
    cnc_afile_t f;
    int rc = cnc_afile_open(&f, path, "w");
    if (rc == 0) {
        fputs(text, f.fp);
        fputc('\n', f.fp);
        rc = cnc_afile_commit(&f);
    }
    free(text);
    return rc;
}

/* ---- reading ---------------------------------------------------------------------------------
 *
 * Every number is checked against what is physically possible, not only for being finite
 * (a path point at 1e10 mm used to crash the carver, a centre at 1e308 mm gave an STL
 * of infinite vertices, a scale of 1e-308 turned every mm value into 0). The bounds are in
 * plan.h and docs/plan-format.md ("Physical bounds"). Messages use %g, never 300-digit numbers,
 * and name the field as it appears in the file (path_mm[17], not an internal index). */

typedef struct {
    const char *file;
    double scale;   /* normalised per mm, once normalization is read */
    double reach;   /* PLAN_REACH_DIAGONALS stock diagonals, normalised, once the stock is read */
    double diag_mm; /* the stock's diagonal, mm: the absolute part of the match tolerance */
} rd_t;

static int rd_fail(const rd_t *r, const char *field, const char *what)
{
    return cnc_error_set(CNC_EFORMAT, "%s: %s: %s", r->file, field, what);
}

static int rd_failf(const rd_t *r, const char *field, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static int rd_failf(const rd_t *r, const char *field, const char *fmt, ...)
{
    char msg[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return rd_fail(r, field, msg);
}

static cJSON *rd_obj(const rd_t *r, cJSON *parent, const char *key, const char *field, int *rc)
{
    cJSON *o = cJSON_GetObjectItemCaseSensitive(parent, key);
    if (!cJSON_IsObject(o)) {
        *rc = rd_fail(r, field, o ? "must be an object" : "missing field");
        return NULL;
    }
    return o;
}

static int rd_num_item(const rd_t *r, const cJSON *it, const char *field, double *out)
{
    if (!it)
        return rd_fail(r, field, "missing field");
    if (!cJSON_IsNumber(it))
        return rd_fail(r, field, "must be a number");
    if (!isfinite(it->valuedouble))
        return rd_fail(r, field, "is not a finite number");
    *out = it->valuedouble;
    return 0;
}

static int rd_num(const rd_t *r, const cJSON *o, const char *key, const char *field, double *out)
{
    return rd_num_item(r, cJSON_GetObjectItemCaseSensitive(o, key), field, out);
}

/* A numeric array of exactly n (n > 0) or of 1..max (n == 0, count in *got). */
static int rd_vec(const rd_t *r, const cJSON *a, const char *field, int n, int max, double *out,
                  int *got)
{
    if (!a)
        return rd_fail(r, field, "missing field");
    if (!cJSON_IsArray(a))
        return rd_fail(r, field, "must be an array");
    int len = cJSON_GetArraySize(a);
    if (n > 0 && len != n)
        return rd_failf(r, field, "must have %d numbers, has %d", n, len);
    if (n == 0 && (len < 1 || len > max))
        return rd_failf(r, field, "must have 1..%d numbers, has %d", max, len);
    int i = 0;
    const cJSON *it;
    cJSON_ArrayForEach(it, a)
    {
        char f2[256];
        snprintf(f2, sizeof f2, "%s[%d]", field, i);
        CNC_TRY(rd_num_item(r, it, f2, &out[i]));
        i++;
    }
    if (got)
        *got = len;
    return 0;
}

/* What a length must satisfy (plan.h, "physical bounds"). */
typedef enum {
    LEN_COORD, /* a path or drill coordinate, or a depth: |v| <= the stock's reach */
    LEN_RADIUS /* a tool radius: 0 < v <= the stock's reach */
} len_kind_t;

/* Check one length as given in the file: `raw` in mm (is_mm) or normalised. The mm test is made
 * on the mm figure itself, so a huge value cannot overflow on the way to normalised units. */
static int check_len(const rd_t *r, const char *field, int is_mm, double raw, len_kind_t kind)
{
    double lim_mm = r->reach / r->scale;
    double v_mm = is_mm ? raw : raw / r->scale;
    if (kind == LEN_RADIUS && !(raw > 0))
        return is_mm ? rd_failf(r, field, "must be > 0 (is %g mm)", raw)
                     : rd_failf(r, field, "must be > 0 (is %g)", raw);
    if (kind == LEN_RADIUS && !(fabs(v_mm) <= lim_mm)) {
        if (is_mm)
            return rd_failf(r, field, "%g mm is larger than the stock's reach (%g mm)", raw, lim_mm);
        return rd_failf(r, field, "%g (%g mm) is larger than the stock's reach (%g, %g mm)", raw,
                        v_mm, r->reach, lim_mm);
    }
    if (kind == LEN_COORD && !(fabs(v_mm) <= lim_mm)) {
        if (is_mm)
            return rd_failf(r, field, "%g mm is outside the stock's reach (±%g mm)", raw, lim_mm);
        return rd_failf(r, field, "%g (%g mm) is outside the stock's reach (±%g, ±%g mm)", raw,
                        v_mm, r->reach, lim_mm);
    }
    return 0;
}

/* The mm twin of a normalised value must agree with it: both are written by plan_write, and a
 * mismatch means the file was edited in one place only. */
static int check_match(const rd_t *r, const char *field_mm, const char *field, double mm, double v)
{
    double want = v / r->scale;
    if (!(fabs(mm - want) <= 1e-6 * (fabs(want) + r->diag_mm)))
        return rd_failf(r, field_mm, "%g mm does not match %s (%g = %g mm at scale_per_mm %g)", mm,
                        field, v, want, r->scale);
    return 0;
}

/* A length given normalised (key), in mm (key_mm), or both (then they must match). The bounds
 * are checked on the mm figure first when there is one. */
static int rd_len(const rd_t *r, const cJSON *o, const char *key, const char *key_mm,
                  const char *field, len_kind_t kind, double *out)
{
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(o, key);
    const cJSON *m = cJSON_GetObjectItemCaseSensitive(o, key_mm);
    char fmm[256];
    snprintf(fmm, sizeof fmm, "%s_mm", field);
    double mm = 0, v = 0;
    if (m) {
        CNC_TRY(rd_num_item(r, m, fmm, &mm));
        CNC_TRY(check_len(r, fmm, 1, mm, kind));
    }
    if (it || !m) {
        CNC_TRY(rd_num_item(r, it, field, &v));
        CNC_TRY(check_len(r, field, 0, v, kind));
        if (m)
            CNC_TRY(check_match(r, fmm, field, mm, v));
    } else {
        v = mm * r->scale;
    }
    *out = v;
    return 0;
}

/* An array of lengths (a drill point, a tool set) in the same way: exactly n, or 1..max. */
static int rd_lens(const rd_t *r, const cJSON *o, const char *key, const char *key_mm,
                   const char *field, int n, int max, len_kind_t kind, double *out, int *got)
{
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(o, key);
    const cJSON *m = cJSON_GetObjectItemCaseSensitive(o, key_mm);
    char fmm[256], f2[300];
    snprintf(fmm, sizeof fmm, "%s_mm", field);
    double mm[PLAN_MAX_TOOLS];
    int cnt = 0, cnt_mm = 0;
    if (m) {
        CNC_TRY(rd_vec(r, m, fmm, n, max, mm, &cnt_mm));
        for (int i = 0; i < cnt_mm; i++) {
            snprintf(f2, sizeof f2, "%s[%d]", fmm, i);
            CNC_TRY(check_len(r, f2, 1, mm[i], kind));
        }
    }
    if (it || !m) {
        CNC_TRY(rd_vec(r, it, field, n, max, out, &cnt));
        for (int i = 0; i < cnt; i++) {
            snprintf(f2, sizeof f2, "%s[%d]", field, i);
            CNC_TRY(check_len(r, f2, 0, out[i], kind));
        }
        if (m && cnt_mm != cnt)
            return rd_failf(r, fmm, "has %d numbers but %s has %d", cnt_mm, field, cnt);
        for (int i = 0; m && i < cnt; i++) {
            char g2[300];
            snprintf(f2, sizeof f2, "%s[%d]", fmm, i);
            snprintf(g2, sizeof g2, "%s[%d]", field, i);
            CNC_TRY(check_match(r, f2, g2, mm[i], out[i]));
        }
    } else {
        cnt = cnt_mm;
        for (int i = 0; i < cnt; i++)
            out[i] = mm[i] * r->scale;
    }
    if (got)
        *got = cnt;
    return 0;
}

/* One array of [x, y] points as given (no conversion), each coordinate within reach. */
static int rd_points(const rd_t *r, const cJSON *a, const char *field, int is_mm, double **out,
                     int *n)
{
    if (!a)
        return rd_fail(r, field, "missing field");
    if (!cJSON_IsArray(a))
        return rd_fail(r, field, "must be an array of [x, y] points");
    int len = cJSON_GetArraySize(a);
    if (len < 1 || len > PLAN_MAX_PATH)
        return rd_failf(r, field, "must have 1..%d points, has %d", PLAN_MAX_PATH, len);
    double *pts = cnc_calloc((size_t)len * 2, sizeof *pts);
    if (!pts)
        return CNC_ENOMEM;
    int i = 0, rc = 0;
    const cJSON *it;
    cJSON_ArrayForEach(it, a)
    {
        char f2[256];
        snprintf(f2, sizeof f2, "%s[%d]", field, i);
        rc = rd_vec(r, it, f2, 2, 2, pts + 2 * i, NULL);
        for (int k = 0; rc == 0 && k < 2; k++)
            rc = check_len(r, f2, is_mm, pts[2 * i + k], LEN_COORD);
        if (rc < 0) {
            free(pts);
            return rc;
        }
        i++;
    }
    *out = pts;
    *n = len;
    return 0;
}

/* A mill's path: `path` (normalised), `path_mm`, or both (same length, matching points). */
static int rd_path(const rd_t *r, const cJSON *o, const char *f, double **out, int *n)
{
    const cJSON *pa = cJSON_GetObjectItemCaseSensitive(o, "path");
    const cJSON *pm = cJSON_GetObjectItemCaseSensitive(o, "path_mm");
    char g[160], gm[160];
    snprintf(g, sizeof g, "%s.path", f);
    snprintf(gm, sizeof gm, "%s.path_mm", f);
    double *mm = NULL, *pts = NULL;
    int nm = 0, np = 0;
    if (pm)
        CNC_TRY(rd_points(r, pm, gm, 1, &mm, &nm));
    if (!pa && pm) { /* mm only: convert */
        for (int k = 0; k < 2 * nm; k++)
            mm[k] *= r->scale;
        *out = mm;
        *n = nm;
        return 0;
    }
    int rc = rd_points(r, pa, g, 0, &pts, &np);
    if (rc == 0 && pm && nm != np)
        rc = rd_failf(r, gm, "has %d points but path has %d", nm, np);
    for (int i = 0; rc == 0 && pm && i < np; i++)
        for (int k = 0; rc == 0 && k < 2; k++) {
            char f1[200], f2[200];
            snprintf(f1, sizeof f1, "%s[%d]", gm, i);
            snprintf(f2, sizeof f2, "path[%d]", i);
            rc = check_match(r, f1, f2, mm[2 * i + k], pts[2 * i + k]);
        }
    free(mm);
    if (rc < 0) {
        free(pts);
        return rc;
    }
    *out = pts;
    *n = np;
    return 0;
}

/* A rotation angle: finite, within ±PLAN_MAX_ANGLE, and equal to its _deg twin if present. */
static int rd_angle(const rd_t *r, const cJSON *rot, const char *key, const char *f, double *out)
{
    char g[200], kd[32];
    snprintf(g, sizeof g, "%s.rotation.%s", f, key);
    CNC_TRY(rd_num(r, rot, key, g, out));
    if (!(fabs(*out) <= PLAN_MAX_ANGLE))
        return rd_failf(r, g, "%g rad is more than two turns (|angle| <= %g rad; degrees given "
                              "as radians?)", *out, PLAN_MAX_ANGLE);
    snprintf(kd, sizeof kd, "%s_deg", key);
    const cJSON *d = cJSON_GetObjectItemCaseSensitive(rot, kd);
    if (d) {
        double deg;
        snprintf(g, sizeof g, "%s.rotation.%s", f, kd);
        CNC_TRY(rd_num_item(r, d, g, &deg));
        double want = *out * 180.0 / M_PI;
        if (!(fabs(deg - want) <= 1e-6 * (1 + fabs(want))))
            return rd_failf(r, g, "%g does not match %s (%g rad = %g degrees)", deg, key, *out, want);
    }
    return 0;
}

static int rd_op(const rd_t *r, const cJSON *o, int i, plan_t *p)
{
    char f[96], g[160];
    snprintf(f, sizeof f, "operations[%d]", i);
    if (!cJSON_IsObject(o))
        return rd_fail(r, f, "must be an object");
    const cJSON *ty = cJSON_GetObjectItemCaseSensitive(o, "type");
    snprintf(g, sizeof g, "%s.type", f);
    if (!ty)
        return rd_fail(r, g, "missing field");
    machine_op_type_t type;
    if (cJSON_IsString(ty) && strcmp(ty->valuestring, "mill") == 0)
        type = MACHINE_OP_MILL;
    else if (cJSON_IsString(ty) && strcmp(ty->valuestring, "drill") == 0)
        type = MACHINE_OP_DRILL;
    else
        return rd_fail(r, g, "must be \"mill\" or \"drill\"");
    int rc = 0;
    snprintf(g, sizeof g, "%s.rotation", f);
    cJSON *rot = rd_obj(r, (cJSON *)o, "rotation", g, &rc);
    if (!rot)
        return rc;
    double th[2], rad, dep;
    CNC_TRY(rd_angle(r, rot, "theta_x", f, &th[0]));
    CNC_TRY(rd_angle(r, rot, "theta_y", f, &th[1]));
    snprintf(g, sizeof g, "%s.radius", f);
    CNC_TRY(rd_len(r, o, "radius", "radius_mm", g, LEN_RADIUS, &rad));
    snprintf(g, sizeof g, "%s.depth", f);
    CNC_TRY(rd_len(r, o, "depth", "depth_mm", g, LEN_COORD, &dep));
    double *pts = NULL, pt[2];
    int n = 0;
    if (type == MACHINE_OP_MILL) {
        CNC_TRY(rd_path(r, o, f, &pts, &n));
    } else {
        snprintf(g, sizeof g, "%s.point", f);
        CNC_TRY(rd_lens(r, o, "point", "point_mm", g, 2, 2, LEN_COORD, pt, NULL));
    }
    rc = plan_add_op(p, type, th[0], th[1], rad, dep, pts ? pts : pt, pts ? n : 1);
    free(pts);
    CNC_TRY(rc);
    /* optional: the library tool number (tools.h) the operation was planned for */
    const cJSON *tn = cJSON_GetObjectItemCaseSensitive(o, "tool");
    if (tn) {
        double v;
        snprintf(g, sizeof g, "%s.tool", f);
        CNC_TRY(rd_num_item(r, tn, g, &v));
        if (!(v == floor(v)) || v < 1 || v > PLAN_MAX_TOOL_NUMBER)
            return rd_failf(r, g, "%g is not a tool number (a whole number 1..%d, the library's "
                                  "T number)", v, PLAN_MAX_TOOL_NUMBER);
        p->ops[p->n_ops - 1].tool = (int)v;
    }
    /* optional: the planning phase (machine.h, MACHINE_PHASE_*; absent: 0) */
    const cJSON *ph = cJSON_GetObjectItemCaseSensitive(o, "phase");
    if (ph) {
        double v;
        snprintf(g, sizeof g, "%s.phase", f);
        CNC_TRY(rd_num_item(r, ph, g, &v));
        if (!(v == floor(v)) || v < 0 || v > MACHINE_PHASE_MAX)
            return rd_failf(r, g, "%g is not a phase (0 main, 1 holes, 2 finishing)", v);
        p->ops[p->n_ops - 1].phase = (int)v;
    }
    /* optional: the radial engagement proved (normalised, as radius): at most the diameter */
    const cJSON *ae = cJSON_GetObjectItemCaseSensitive(o, "ae_max");
    if (ae) {
        double v;
        snprintf(g, sizeof g, "%s.ae_max", f);
        CNC_TRY(rd_num_item(r, ae, g, &v));
        const double r_op = p->ops[p->n_ops - 1].radius;
        if (!(v > 0 && v <= 2 * r_op * (1 + 1e-9)))
            return rd_failf(r, g, "%g is not a radial engagement of this tool (0 < ae_max <= "
                                  "its diameter %g)", v, 2 * r_op);
        p->ops[p->n_ops - 1].ae_max = v;
    }
    /* a stored matrix must agree with the angles: it is derived data, and a mismatch means the
     * file was edited inconsistently */
    const cJSON *mat = cJSON_GetObjectItemCaseSensitive(rot, "matrix");
    if (mat) {
        double R[9];
        snprintf(g, sizeof g, "%s.rotation.matrix", f);
        CNC_TRY(rd_vec(r, mat, g, 9, 9, R, NULL));
        for (int k = 0; k < 9; k++)
            if (fabs(R[k] - p->ops[p->n_ops - 1].R[k]) > 1e-6)
                return rd_fail(r, g, "does not match theta_x/theta_y (R = Ry(theta_y)·Rx(theta_x))");
    }
    return 0;
}

/* normalization and stock: the frame every other number is checked in. */
static int rd_frame(rd_t *r, cJSON *root, plan_t *p)
{
    int rc = 0;
    cJSON *nm = rd_obj(r, root, "normalization", "normalization", &rc);
    if (!nm)
        return rc;
    CNC_TRY(rd_vec(r, cJSON_GetObjectItemCaseSensitive(nm, "center_mm"), "normalization.center_mm",
                   3, 3, p->norm.center, NULL));
    for (int a = 0; a < 3; a++)
        if (!(fabs(p->norm.center[a]) <= PLAN_MAX_MM)) {
            char f[64];
            snprintf(f, sizeof f, "normalization.center_mm[%d]", a);
            return rd_failf(r, f, "%g mm is beyond ±%g mm (no machine is that large)",
                            p->norm.center[a], PLAN_MAX_MM);
        }
    CNC_TRY(rd_num(r, nm, "scale_per_mm", "normalization.scale_per_mm", &p->norm.scale));
    if (p->norm.scale <= 0)
        return rd_fail(r, "normalization.scale_per_mm", "must be > 0");
    if (!(p->norm.scale >= PLAN_MIN_SCALE && p->norm.scale <= PLAN_MAX_SCALE))
        return rd_failf(r, "normalization.scale_per_mm",
                        "%g is outside [%g, %g] per mm (a part diagonal of %g mm to %g mm)",
                        p->norm.scale, PLAN_MIN_SCALE, PLAN_MAX_SCALE, 1 / PLAN_MAX_SCALE,
                        1 / PLAN_MIN_SCALE);
    r->scale = p->norm.scale;
    const cJSON *dg = cJSON_GetObjectItemCaseSensitive(nm, "diagonal_mm");
    if (dg) { /* derived: 1 / scale_per_mm */
        double d;
        CNC_TRY(rd_num_item(r, dg, "normalization.diagonal_mm", &d));
        if (!(fabs(d * p->norm.scale - 1) <= 1e-6))
            return rd_failf(r, "normalization.diagonal_mm",
                            "%g mm does not match scale_per_mm (1 / %g = %g mm)", d, p->norm.scale,
                            1 / p->norm.scale);
    }

    cJSON *st = rd_obj(r, root, "stock", "stock", &rc);
    if (!st)
        return rc;
    double size[3];
    CNC_TRY(rd_vec(r, cJSON_GetObjectItemCaseSensitive(st, "size_mm"), "stock.size_mm", 3, 3, size,
                   NULL));
    for (int a = 0; a < 3; a++) {
        if (size[a] <= 0)
            return rd_fail(r, "stock.size_mm", "sizes must be > 0");
        if (!(size[a] <= PLAN_MAX_MM)) {
            char f[64];
            snprintf(f, sizeof f, "stock.size_mm[%d]", a);
            return rd_failf(r, f, "%g mm is larger than %g mm (no machine is that large)", size[a],
                            PLAN_MAX_MM);
        }
    }
    p->allowance_mm = 0;
    if (cJSON_GetObjectItemCaseSensitive(st, "allowance_mm"))
        CNC_TRY(rd_num(r, st, "allowance_mm", "stock.allowance_mm", &p->allowance_mm));
    if (p->allowance_mm < 0)
        return rd_fail(r, "stock.allowance_mm", "must be >= 0");
    double d2 = 0, dp2 = 0;
    for (int a = 0; a < 3; a++) {
        p->stock_half[a] = 0.5 * size[a] * p->norm.scale;
        p->norm.half[a] = p->stock_half[a] - p->allowance_mm * p->norm.scale;
        if (p->norm.half[a] <= 0)
            return rd_fail(r, "stock.allowance_mm", "is larger than half the stock");
        d2 += 4 * p->stock_half[a] * p->stock_half[a];
        dp2 += 4 * p->norm.half[a] * p->norm.half[a];
    }
    /* scale_per_mm is 1 / the part's diagonal: the part (stock less allowance) must be about one
     * normalised unit across, or every normalised figure in the file means something else */
    double dpart = sqrt(dp2);
    if (!(dpart >= PLAN_MIN_PART_DIAG && dpart <= PLAN_MAX_PART_DIAG))
        return rd_failf(r, "normalization.scale_per_mm",
                        "%g per mm makes the part %g normalised units across; it should be about 1 "
                        "(scale_per_mm = 1 / the part's diagonal in mm, here about %g)",
                        p->norm.scale, dpart, p->norm.scale / dpart);
    r->diag_mm = sqrt(d2) / p->norm.scale;
    r->reach = PLAN_REACH_DIAGONALS * sqrt(d2);

    /* the derived half-extents, if written, must agree with size_mm, allowance and scale */
    const struct {
        cJSON *obj;
        const char *key, *field;
        const double *want;
    } derived[2] = {{nm, "part_half_extents", "normalization.part_half_extents", p->norm.half},
                    {st, "half_extents", "stock.half_extents", p->stock_half}};
    for (int k = 0; k < 2; k++) {
        const cJSON *h = cJSON_GetObjectItemCaseSensitive(derived[k].obj, derived[k].key);
        if (!h)
            continue;
        double v[3];
        CNC_TRY(rd_vec(r, h, derived[k].field, 3, 3, v, NULL));
        for (int a = 0; a < 3; a++)
            if (!(fabs(v[a] - derived[k].want[a]) <= 1e-6 * (fabs(derived[k].want[a]) + sqrt(d2)))) {
                char f[96];
                snprintf(f, sizeof f, "%s[%d]", derived[k].field, a);
                return rd_failf(r, f, "%g does not match stock.size_mm, allowance_mm and "
                                      "scale_per_mm (%g)", v[a], derived[k].want[a]);
            }
    }
    return 0;
}

int plan_read(const char *path, plan_t *p)
{
    memset(p, 0, sizeof *p);
    char *text = NULL;
    size_t len = 0;
    CNC_TRY(cnc_file_read(path, PLAN_MAX_BYTES, &text, &len));
    if (len == 0) {
        free(text);
        return cnc_error_set(CNC_EFORMAT, "%s: empty file", path);
    }
    cJSON *root = cJSON_ParseWithLength(text, len);
    if (!root) {
        const char *e = cJSON_GetErrorPtr();
        int line = 1;
        for (const char *c = text; e && c < e && c < text + len; c++)
            line += *c == '\n';
        free(text);
        return cnc_error_set(CNC_EFORMAT, "%s:%d: not valid JSON", path, line);
    }
    free(text);
    rd_t r = {path, 1, 0, 0};
    int rc = 0;
    double v;
    const cJSON *fmt = cJSON_GetObjectItemCaseSensitive(root, "format");
    if (!cJSON_IsObject(root))
        rc = rd_fail(&r, "(top level)", "must be an object");
    else if (!cJSON_IsString(fmt) || strcmp(fmt->valuestring, PLAN_FORMAT) != 0)
        rc = rd_fail(&r, "format", "missing or not \"" PLAN_FORMAT "\" (not a cncnet plan)");
    else if ((rc = rd_num(&r, root, "version", "version", &v)) < 0)
        ;
    else if (v != PLAN_VERSION)
        rc = rd_failf(&r, "version", "unknown version %g (this cncnet reads version %d)", v,
                      PLAN_VERSION);
    if (rc == 0)
        rc = rd_frame(&r, root, p);
    cJSON *tl = NULL, *src = NULL;
    if (rc == 0)
        tl = rd_obj(&r, root, "tools", "tools", &rc);
    if (rc == 0)
        rc = rd_lens(&r, tl, "milling_radii", "milling_radii_mm", "tools.milling_radii", 0,
                     PLAN_MAX_TOOLS, LEN_RADIUS, p->mill_radii, &p->n_mill_tools);
    if (rc == 0)
        rc = rd_lens(&r, tl, "drilling_radii", "drilling_radii_mm", "tools.drilling_radii", 0,
                     PLAN_MAX_TOOLS, LEN_RADIUS, p->drill_radii, &p->n_drill_tools);
    p->mm_per_unit = 1;
    src = cJSON_GetObjectItemCaseSensitive(root, "source");
    if (rc == 0 && cJSON_IsObject(src)) {
        const cJSON *sp = cJSON_GetObjectItemCaseSensitive(src, "path");
        if (cJSON_IsString(sp))
            snprintf(p->source, sizeof p->source, "%s", sp->valuestring);
        if (cJSON_GetObjectItemCaseSensitive(src, "mm_per_unit"))
            rc = rd_num(&r, src, "mm_per_unit", "source.mm_per_unit", &p->mm_per_unit);
        if (rc == 0 && p->mm_per_unit <= 0)
            rc = rd_fail(&r, "source.mm_per_unit", "must be > 0");
        if (rc == 0 && !(p->mm_per_unit >= 1e-6 && p->mm_per_unit <= 1e6))
            rc = rd_failf(&r, "source.mm_per_unit", "%g is outside [1e-06, 1e+06] (1 mm, 10 cm, "
                                                    "1000 m, 25.4 in)", p->mm_per_unit);
    }
    const cJSON *ops = rc == 0 ? cJSON_GetObjectItemCaseSensitive(root, "operations") : NULL;
    if (rc == 0 && !cJSON_IsArray(ops))
        rc = rd_fail(&r, "operations", ops ? "must be an array" : "missing field");
    if (rc == 0 && cJSON_GetArraySize(ops) > PLAN_MAX_OPS)
        rc = rd_fail(&r, "operations", "too many operations");
    int i = 0;
    const cJSON *o;
    if (rc == 0)
        cJSON_ArrayForEach(o, ops)
        {
            if ((rc = rd_op(&r, o, i++, p)) < 0)
                break;
        }
    cJSON_Delete(root);
    if (rc == 0) {
        rc = plan_validate(p);
        if (rc < 0) {
            char msg[1024];
            snprintf(msg, sizeof msg, "%s", cnc_last_error());
            cnc_error_set(rc, "%s: %s", path, msg);
        }
    }
    if (rc < 0)
        plan_free(p);
    return rc;
}

/* ---- carving --------------------------------------------------------------------------------- */

int plan_occupancy(const plan_t *p, const grid_t *g, uint8_t *inside)
{
    size_t n = grid_count(g);
    float *field = cnc_calloc(n, sizeof *field);
    if (!field)
        return CNC_ENOMEM;
    /* the sign survives any clamping band, so the thinnest band is the fastest exact answer */
    int rc = machine_carve_grid(p->stock_half, p->ops, p->n_ops, g, 1e-7, field);
    for (size_t i = 0; rc == 0 && i < n; i++)
        inside[i] = field[i] < 0;
    free(field);
    return rc;
}

int plan_carve_mesh(const plan_t *p, int res, mesh_t *out)
{
    CNC_CHECK(res >= 8 && res <= VOXEL_MAX_N - 8, CNC_EINVAL, "resolution %d is out of range [8, %d]",
              res, VOXEL_MAX_N - 8);
    double hmax = fmax(p->stock_half[0], fmax(p->stock_half[1], p->stock_half[2]));
    double h = 2 * hmax / res; /* isotropic lattice step */
    int n[3];
    double lo[3], hi[3];
    for (int a = 0; a < 3; a++) {
        n[a] = (int)ceil(2 * p->stock_half[a] / h) + 4; /* two cells of air on every side */
        lo[a] = -0.5 * n[a] * h;
        hi[a] = 0.5 * n[a] * h;
    }
    grid_t g;
    CNC_TRY(grid_init(&g, lo, hi, n));
    float *field = cnc_calloc(grid_count(&g), sizeof *field);
    if (!field)
        return CNC_ENOMEM;
    /* The band must hold every node next to a zero crossing: the field is 1-Lipschitz (stock and
     * depth terms) or 2d-Lipschitz with d ~ r < 1 (lateral term), and the longest tetrahedron edge
     * is sqrt(3) h, so 4 h is safe. */
    int rc = machine_carve_grid(p->stock_half, p->ops, p->n_ops, &g, 4 * h, field);
    if (rc == 0) {
        double origin[3] = {lo[0] + 0.5 * h, lo[1] + 0.5 * h, lo[2] + 0.5 * h};
        double step[3] = {h, h, h};
        rc = surface_extract(field, n, origin, step, 0.0f, out);
    }
    free(field);
    if (rc == 0)
        norm_mesh_to_mm(&p->norm, out);
    return rc;
}
