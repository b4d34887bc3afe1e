/* plan.c — plan files (plan.h; schema in docs/plan-format.md), read and written with cJSON. */
#include "plan.h"
#include "cnc_error.h"
#include "cnc_util.h"
#include "surface.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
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

static int validate_tools(const char *what, const double *r, int n)
{
    CNC_CHECK(n >= 1 && n <= PLAN_MAX_TOOLS, CNC_EFORMAT, "tools.%s: %d tools (1..%d allowed)",
              what, n, PLAN_MAX_TOOLS);
    for (int i = 0; i < n; i++)
        CNC_CHECK(isfinite(r[i]) && r[i] > 0, CNC_EFORMAT, "tools.%s[%d]: radius %g must be > 0",
                  what, i, r[i]);
    return 0;
}

int plan_validate(const plan_t *p)
{
    CNC_CHECK(isfinite(p->norm.scale) && p->norm.scale > 0, CNC_EFORMAT,
              "normalization.scale_per_mm must be > 0");
    for (int a = 0; a < 3; a++) {
        CNC_CHECK(isfinite(p->norm.center[a]), CNC_EFORMAT, "normalization.center_mm[%d] is not finite", a);
        CNC_CHECK(isfinite(p->stock_half[a]) && p->stock_half[a] > 0, CNC_EFORMAT,
                  "stock.size_mm[%d] must be > 0", a);
    }
    CNC_TRY(validate_tools("milling_radii", p->mill_radii, p->n_mill_tools));
    CNC_TRY(validate_tools("drilling_radii", p->drill_radii, p->n_drill_tools));
    for (int i = 0; i < p->n_ops; i++) {
        const machine_op_t *op = &p->ops[i];
        CNC_CHECK(isfinite(op->theta[0]) && isfinite(op->theta[1]), CNC_EFORMAT,
                  "operations[%d].rotation: angle is not finite", i);
        CNC_CHECK(isfinite(op->radius) && op->radius > 0, CNC_EFORMAT,
                  "operations[%d].radius: %g must be > 0", i, op->radius);
        CNC_CHECK(isfinite(op->depth), CNC_EFORMAT, "operations[%d].depth is not finite", i);
        const double *set = op->type == MACHINE_OP_MILL ? p->mill_radii : p->drill_radii;
        int nset = op->type == MACHINE_OP_MILL ? p->n_mill_tools : p->n_drill_tools;
        CNC_CHECK(radius_in_set(op->radius, set, nset), CNC_EFORMAT,
                  "operations[%d].radius: %g is not in the plan's %s tool set", i, op->radius,
                  op->type == MACHINE_OP_MILL ? "milling" : "drilling");
        CNC_CHECK(op->type != MACHINE_OP_DRILL || op->n_path == 1, CNC_EFORMAT,
                  "operations[%d]: a drill has exactly one point", i);
        for (int k = 0; k < 2 * op->n_path; k++)
            CNC_CHECK(isfinite(op->path[k]), CNC_EFORMAT,
                      "operations[%d].path[%d] is not finite", i, k / 2);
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

/* ---- reading --------------------------------------------------------------------------------- */

typedef struct {
    const char *file;
} rd_t;

static int rd_fail(const rd_t *r, const char *field, const char *what)
{
    return cnc_error_set(CNC_EFORMAT, "%s: %s: %s", r->file, field, what);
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

/* A number given either normalised (key) or in mm (key_mm, converted with scale). */
static int rd_num2(const rd_t *r, const cJSON *o, const char *key, const char *key_mm, double scale,
                   const char *field, double *out)
{
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(o, key);
    if (!it && key_mm) {
        const cJSON *m = cJSON_GetObjectItemCaseSensitive(o, key_mm);
        if (m) {
            char f2[256];
            snprintf(f2, sizeof f2, "%s_mm", field);
            CNC_TRY(rd_num_item(r, m, f2, out));
            *out *= scale;
            return 0;
        }
    }
    return rd_num_item(r, it, field, out);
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
    char msg[128];
    if (n > 0 && len != n) {
        snprintf(msg, sizeof msg, "must have %d numbers, has %d", n, len);
        return rd_fail(r, field, msg);
    }
    if (n == 0 && (len < 1 || len > max)) {
        snprintf(msg, sizeof msg, "must have 1..%d numbers, has %d", max, len);
        return rd_fail(r, field, msg);
    }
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

static int rd_vec2(const rd_t *r, const cJSON *o, const char *key, const char *key_mm, double scale,
                   const char *field, int n, int max, double *out, int *got)
{
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(o, key);
    if (!it && key_mm && cJSON_GetObjectItemCaseSensitive(o, key_mm)) {
        char f2[256];
        snprintf(f2, sizeof f2, "%s_mm", field);
        int cnt = n;
        CNC_TRY(rd_vec(r, cJSON_GetObjectItemCaseSensitive(o, key_mm), f2, n, max, out, &cnt));
        for (int i = 0; i < cnt; i++)
            out[i] *= scale;
        if (got)
            *got = cnt;
        return 0;
    }
    return rd_vec(r, it, field, n, max, out, got);
}

static int rd_path(const rd_t *r, const cJSON *a, const char *field, double scale, double **out,
                   int *n)
{
    if (!a)
        return rd_fail(r, field, "missing field");
    if (!cJSON_IsArray(a))
        return rd_fail(r, field, "must be an array of [x, y] points");
    int len = cJSON_GetArraySize(a);
    if (len < 1 || len > PLAN_MAX_PATH) {
        char msg[96];
        snprintf(msg, sizeof msg, "must have 1..%d points, has %d", PLAN_MAX_PATH, len);
        return rd_fail(r, field, msg);
    }
    double *pts = cnc_calloc((size_t)len * 2, sizeof *pts);
    if (!pts)
        return CNC_ENOMEM;
    int i = 0;
    const cJSON *it;
    cJSON_ArrayForEach(it, a)
    {
        char f2[256];
        snprintf(f2, sizeof f2, "%s[%d]", field, i);
        int rc = rd_vec(r, it, f2, 2, 2, pts + 2 * i, NULL);
        if (rc < 0) {
            free(pts);
            return rc;
        }
        pts[2 * i] *= scale;
        pts[2 * i + 1] *= scale;
        i++;
    }
    *out = pts;
    *n = len;
    return 0;
}

static int rd_op(const rd_t *r, const cJSON *o, int i, plan_t *p)
{
    char f[96], g[160];
    const double s = p->norm.scale; /* mm → normalised */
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
    snprintf(g, sizeof g, "%s.rotation.theta_x", f);
    CNC_TRY(rd_num2(r, rot, "theta_x", NULL, 1, g, &th[0]));
    snprintf(g, sizeof g, "%s.rotation.theta_y", f);
    CNC_TRY(rd_num2(r, rot, "theta_y", NULL, 1, g, &th[1]));
    snprintf(g, sizeof g, "%s.radius", f);
    CNC_TRY(rd_num2(r, o, "radius", "radius_mm", s, g, &rad));
    if (rad <= 0)
        return rd_fail(r, g, "must be > 0");
    snprintf(g, sizeof g, "%s.depth", f);
    CNC_TRY(rd_num2(r, o, "depth", "depth_mm", s, g, &dep));
    double *pts = NULL, pt[2];
    int n = 0;
    if (type == MACHINE_OP_MILL) {
        const cJSON *pa = cJSON_GetObjectItemCaseSensitive(o, "path");
        double sc = 1;
        snprintf(g, sizeof g, "%s.path", f);
        if (!pa && cJSON_GetObjectItemCaseSensitive(o, "path_mm")) {
            pa = cJSON_GetObjectItemCaseSensitive(o, "path_mm");
            sc = s;
            snprintf(g, sizeof g, "%s.path_mm", f);
        }
        CNC_TRY(rd_path(r, pa, g, sc, &pts, &n));
    } else {
        snprintf(g, sizeof g, "%s.point", f);
        CNC_TRY(rd_vec2(r, o, "point", "point_mm", s, g, 2, 2, pt, NULL));
    }
    rc = plan_add_op(p, type, th[0], th[1], rad, dep, pts ? pts : pt, pts ? n : 1);
    free(pts);
    CNC_TRY(rc);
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
    rd_t r = {path};
    int rc = 0;
    double v;
    const cJSON *fmt = cJSON_GetObjectItemCaseSensitive(root, "format");
    if (!cJSON_IsObject(root))
        rc = rd_fail(&r, "(top level)", "must be an object");
    else if (!cJSON_IsString(fmt) || strcmp(fmt->valuestring, PLAN_FORMAT) != 0)
        rc = rd_fail(&r, "format", "missing or not \"" PLAN_FORMAT "\" (not a cncnet plan)");
    else if ((rc = rd_num2(&r, root, "version", NULL, 1, "version", &v)) < 0)
        ;
    else if (v != PLAN_VERSION) {
        char msg[96];
        snprintf(msg, sizeof msg, "unknown version %g (this cncnet reads version %d)", v, PLAN_VERSION);
        rc = rd_fail(&r, "version", msg);
    }
    cJSON *nm = NULL, *st = NULL, *tl = NULL, *src = NULL;
    if (rc == 0)
        nm = rd_obj(&r, root, "normalization", "normalization", &rc);
    if (rc == 0)
        rc = rd_vec(&r, cJSON_GetObjectItemCaseSensitive(nm, "center_mm"), "normalization.center_mm",
                    3, 3, p->norm.center, NULL);
    if (rc == 0)
        rc = rd_num2(&r, nm, "scale_per_mm", NULL, 1, "normalization.scale_per_mm", &p->norm.scale);
    if (rc == 0 && p->norm.scale <= 0)
        rc = rd_fail(&r, "normalization.scale_per_mm", "must be > 0");
    if (rc == 0)
        st = rd_obj(&r, root, "stock", "stock", &rc);
    double size[3];
    if (rc == 0)
        rc = rd_vec(&r, cJSON_GetObjectItemCaseSensitive(st, "size_mm"), "stock.size_mm", 3, 3, size, NULL);
    for (int a = 0; rc == 0 && a < 3; a++)
        if (size[a] <= 0)
            rc = rd_fail(&r, "stock.size_mm", "sizes must be > 0");
    p->allowance_mm = 0;
    if (rc == 0 && cJSON_GetObjectItemCaseSensitive(st, "allowance_mm"))
        rc = rd_num2(&r, st, "allowance_mm", NULL, 1, "stock.allowance_mm", &p->allowance_mm);
    if (rc == 0 && p->allowance_mm < 0)
        rc = rd_fail(&r, "stock.allowance_mm", "must be >= 0");
    for (int a = 0; rc == 0 && a < 3; a++) {
        p->stock_half[a] = 0.5 * size[a] * p->norm.scale;
        p->norm.half[a] = p->stock_half[a] - p->allowance_mm * p->norm.scale;
        if (p->norm.half[a] <= 0)
            rc = rd_fail(&r, "stock.allowance_mm", "is larger than half the stock");
    }
    if (rc == 0)
        tl = rd_obj(&r, root, "tools", "tools", &rc);
    if (rc == 0)
        rc = rd_vec2(&r, tl, "milling_radii", "milling_radii_mm", p->norm.scale, "tools.milling_radii",
                     0, PLAN_MAX_TOOLS, p->mill_radii, &p->n_mill_tools);
    if (rc == 0)
        rc = rd_vec2(&r, tl, "drilling_radii", "drilling_radii_mm", p->norm.scale,
                     "tools.drilling_radii", 0, PLAN_MAX_TOOLS, p->drill_radii, &p->n_drill_tools);
    p->mm_per_unit = 1;
    src = cJSON_GetObjectItemCaseSensitive(root, "source");
    if (rc == 0 && cJSON_IsObject(src)) {
        const cJSON *sp = cJSON_GetObjectItemCaseSensitive(src, "path");
        if (cJSON_IsString(sp))
            snprintf(p->source, sizeof p->source, "%s", sp->valuestring);
        if (cJSON_GetObjectItemCaseSensitive(src, "mm_per_unit"))
            rc = rd_num2(&r, src, "mm_per_unit", NULL, 1, "source.mm_per_unit", &p->mm_per_unit);
        if (rc == 0 && p->mm_per_unit <= 0)
            rc = rd_fail(&r, "source.mm_per_unit", "must be > 0");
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
