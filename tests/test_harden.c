/* test_harden.c — hardening: every bad number ends in one clear line or a correct
 * result, never a crash, an endless run or an unbounded allocation.
 *  - known bad inputs, each with its expected message: a path point at 1e10 mm, a centre at
 *    1e308 mm, a scale of 1e-308, a drill radius of 1e6 mm, mm and normalised values that
 *    disagree, degrees in a radian field (plan_read, docs/plan-format.md "Physical bounds");
 *  - the carver itself on out-of-range operations that bypass plan_read, as the trainer's raw
 *    network outputs do (machine.c clamps before every int conversion);
 *  - the mesh writer refuses empty meshes and non-finite vertices; mesh_check_solid and
 *    mesh_units_hint;
 *  - a deterministic fuzz over plan JSON numbers: each numeric field of three plan files in turn
 *    replaced by huge, tiny, zero, negative and non-finite spellings (and seeded random values);
 *    plan_read either refuses it with one short line naming the file, or the plan carves (at a
 *    small resolution) into a finite mesh inside its stock.
 * Run it once under ASan/UBSan as well: `make B=build-h-asan OPT=-O1 SAN=...`. */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "machine/machine.h"
#include "mesh/mesh.h"
#include "plan/plan.h"
#include "testlib.h"

#include <ctype.h>
#include <omp.h>
#include <float.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static char tmpdir[256];

static void tmp_path(char *out, size_t n, const char *name)
{
    snprintf(out, n, "%s/%s", tmpdir, name);
}

static int write_text(const char *path, const char *text, size_t len)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        return -1;
    size_t w = fwrite(text, 1, len, f);
    return fclose(f) == 0 && w == len ? 0 : -1;
}

static char *read_text(const char *path, size_t *len)
{
    char *t = NULL;
    if (cnc_file_read(path, 1 << 24, &t, len) < 0)
        return NULL;
    return t;
}

/* An error message as a user needs it: one line, naming the file, short, %g numbers only. */
static int message_ok(const char *msg, const char *file)
{
    if (!strstr(msg, file) || strchr(msg, '\n') || strlen(msg) > 400)
        return 0;
    int run = 0;
    for (const char *c = msg; *c; c++) {
        run = isdigit((unsigned char)*c) ? run + 1 : 0;
        if (run > 24)
            return 0; /* a 300-digit %f number */
    }
    return 1;
}

/* The mesh of a carved plan: every vertex finite, and inside the stock (mm) padded by a few
 * lattice cells. */
static int mesh_in_stock(const plan_t *p, const mesh_t *m, int res, char *why, size_t n)
{
    double size[3], hmax = 0;
    plan_stock_size_mm(p, size);
    for (int a = 0; a < 3; a++)
        hmax = fmax(hmax, size[a]);
    double pad = 4 * hmax / res;
    for (int i = 0; i < m->nv; i++)
        for (int a = 0; a < 3; a++) {
            double x = m->v[3 * i + a];
            if (!isfinite(x) || fabs(x - p->norm.center[a]) > 0.5 * size[a] + pad) {
                snprintf(why, n, "vertex %d axis %d: %g, stock centre %g size %g", i, a, x,
                         p->norm.center[a], size[a]);
                return 0;
            }
        }
    return 1;
}

/* ---- known bad inputs ------------------------------------------------------------------------- */

static const char *good_plan =
    "{\"format\": \"cncnet-plan\", \"version\": 1,\n"
    " \"source\": {\"path\": \"hand-written\", \"mm_per_unit\": 1},\n"
    " \"normalization\": {\"center_mm\": [%s, -5, 20], \"scale_per_mm\": %s},\n"
    " \"stock\": {\"size_mm\": [60, 40, 20], \"allowance_mm\": 0},\n"
    " \"tools\": {\"milling_radii\": [0.025, 0.05], \"drilling_radii_mm\": [%s]},\n"
    " \"operations\": [\n"
    "  {\"type\": \"mill\", \"rotation\": {\"theta_x\": %s, \"theta_y\": 0},\n"
    "   \"radius\": 0.05, \"radius_mm\": %s, \"depth\": 0.05,\n"
    "   \"path\": [[-0.2, 0], [0.2, 0.05]], \"path_mm\": [[-20, 0], [%s, 5]]},\n"
    "  {\"type\": \"drill\", \"rotation\": {\"theta_x\": 0, \"theta_y\": 0},\n"
    "   \"radius_mm\": %s, \"depth_mm\": 10, \"point_mm\": [0, 0]}]}\n";

typedef struct {
    const char *center, *scale, *drill_set, *theta, *radius_mm, *path_x_mm, *drill_r;
} plan_vals_t;

static const plan_vals_t base_vals = {"10", "0.01", "2", "0", "5", "20", "2"};

static int read_variant(const plan_vals_t *v, plan_t *p, char *path, size_t n)
{
    char text[4096];
    snprintf(text, sizeof text, good_plan, v->center, v->scale, v->drill_set, v->theta,
             v->radius_mm, v->path_x_mm, v->drill_r);
    tmp_path(path, n, "case.plan.json");
    write_text(path, text, strlen(text));
    return plan_read(path, p);
}

static void expect_refused(const plan_vals_t *v, const char *what, const char *frag)
{
    plan_t p;
    char path[512];
    int rc = read_variant(v, &p, path, sizeof path);
    CHECK(rc == CNC_EFORMAT, "%s: plan_read gave %d, expected CNC_EFORMAT (%s)", what, rc,
          cnc_last_error());
    if (rc == 0) {
        plan_free(&p);
        return;
    }
    CHECK(strstr(cnc_last_error(), frag) != NULL, "%s: message '%s' lacks '%s'", what,
          cnc_last_error(), frag);
    CHECK(message_ok(cnc_last_error(), path), "%s: message not one short line: %s", what,
          cnc_last_error());
}

static void test_cases(void)
{
    plan_t p;
    char path[512];
    plan_vals_t v = base_vals;
    CHECK(read_variant(&v, &p, path, sizeof path) == 0, "base plan: %s", cnc_last_error());
    mesh_t m = {0};
    CHECK(plan_carve_mesh(&p, 32, &m) == 0 && m.nt > 0, "base plan carves: %s", cnc_last_error());
    char why[256] = "";
    CHECK(mesh_in_stock(&p, &m, 32, why, sizeof why), "base plan mesh: %s", why);
    mesh_free(&m);
    plan_free(&p);

    /* the stock is 60 x 40 x 20 mm (diagonal 74.83 mm): its reach is 4 diagonals, ±299.333 mm */
    v = base_vals, v.path_x_mm = "1e10";
    expect_refused(&v, "path_mm 1e10",
                   "operations[0].path_mm[1]: 1e+10 mm is outside the stock's reach (±299.333 mm)");
    v = base_vals, v.center = "1e308";
    expect_refused(&v, "center 1e308", "normalization.center_mm[0]: 1e+308 mm is beyond ±1e+06 mm");
    v = base_vals, v.scale = "1e-308";
    expect_refused(&v, "scale 1e-308", "normalization.scale_per_mm: 1e-308 is outside");
    v = base_vals, v.scale = "1"; /* the part would be 75 units across: not 1 / its diagonal */
    expect_refused(&v, "scale 0.1", "should be about 1");
    v = base_vals, v.drill_set = "1e6";
    expect_refused(&v, "drill set 1e6",
                   "tools.drilling_radii_mm[0]: 1e+06 mm is larger than the stock's reach");
    v = base_vals, v.drill_r = "1e6";
    expect_refused(&v, "drill radius 1e6",
                   "operations[1].radius_mm: 1e+06 mm is larger than the stock's reach");
    v = base_vals, v.radius_mm = "6"; /* radius 0.05 at 0.01/mm is 5 mm */
    expect_refused(&v, "radius_mm mismatch", "operations[0].radius_mm: 6 mm does not match");
    v = base_vals, v.path_x_mm = "21";
    expect_refused(&v, "path_mm mismatch", "operations[0].path_mm[1]: 21 mm does not match path[1]");
    v = base_vals, v.theta = "90";
    expect_refused(&v, "degrees as radians", "operations[0].rotation.theta_x: 90 rad is more than");
    v = base_vals, v.radius_mm = "-5";
    expect_refused(&v, "negative radius_mm", "operations[0].radius_mm: must be > 0");
    v = base_vals, v.center = "1e999";
    expect_refused(&v, "center 1e999", "normalization.center_mm[0]: is not a finite number");
    v = base_vals, v.scale = "\"nan\"";
    expect_refused(&v, "scale \"nan\"", "normalization.scale_per_mm: must be a number");
}

/* ---- the carver on operations that never went through plan_read ------------------------------ */

static void test_carver_robust(void)
{
    plan_t p;
    memset(&p, 0, sizeof p);
    p.norm.scale = 0.01;
    double size[3] = {60, 40, 20};
    for (int a = 0; a < 3; a++)
        p.stock_half[a] = p.norm.half[a] = 0.5 * size[a] * p.norm.scale;
    plan_default_tools(&p);
    /* a crash once: one path point far outside (1e8 normalised = 1e10 mm) */
    double far1[2] = {1e8, 0}, far2[4] = {-0.2, 0, 1e300, -1e300}, pt[2] = {0, 0};
    double nanp[4] = {NAN, 0, 0.1, 0}, big[2] = {1e17, 1e17};
    plan_add_op(&p, MACHINE_OP_MILL, 0, 0, 0.05, 0.05, far1, 1);
    plan_add_op(&p, MACHINE_OP_MILL, 0.3, 0.2, 0.05, 0.05, far2, 2);
    plan_add_op(&p, MACHINE_OP_MILL, 0, 0, 0.05, 0.05, nanp, 2);
    plan_add_op(&p, MACHINE_OP_MILL, 0, 0, 0.05, 0.05, big, 1);
    /* r² overflows: all above the tip goes (a mill: a drill that wide has a point reaching
     * 6e199 below, machine.h MACHINE_DRILL_TIP_RATIO, and would take the whole stock) */
    plan_add_op(&p, MACHINE_OP_MILL, 0, 0, 1e200, -0.05, pt, 1);
    plan_add_op(&p, MACHINE_OP_DRILL, 1e300, NAN, 0.02, 0.0, pt, 1);
    plan_add_op(&p, MACHINE_OP_DRILL, 0, 0, INFINITY, -1e300, pt, 1);
    plan_add_op(&p, MACHINE_OP_DRILL, 0, 0, -0.05, 1e-308, pt, 1);
    const int res = 16;
    mesh_t m = {0};
    int rc = plan_carve_mesh(&p, res, &m);
    CHECK(rc == 0, "carving out-of-range operations: %s", cnc_last_error());
    char why[256] = "";
    CHECK(mesh_in_stock(&p, &m, res, why, sizeof why), "carved mesh: %s", why);
    /* the 1e200 mill removes everything above its tip at -0.05 (-5 mm; machine z = part z) */
    double lo[3], hi[3];
    mesh_bbox(&m, lo, hi);
    CHECK(m.nt > 0 && fabs(hi[2] - -5) < 1, "huge tool: top at %g mm, expected -5", hi[2]);
    mesh_free(&m);

    /* the banded index directly, as the trainer's differentiable carving uses it */
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 11);
    const double specials[] = {0, -0.0, 1e-308, -1e-308, 1e300, -1e300, 1e10, -1e10, INFINITY,
                               -INFINITY, NAN, 0.05, -0.3, 2};
    const int ns = (int)(sizeof specials / sizeof specials[0]);
    grid_t g;
    double glo[3] = {-0.35, -0.25, -0.15}, ghi[3] = {0.35, 0.25, 0.15};
    int gn[3] = {12, 10, 8};
    grid_init(&g, glo, ghi, gn);
    float *field = cnc_calloc(grid_count(&g), sizeof *field);
    int bad = 0;
    for (int trial = 0; trial < 400 && field; trial++) {
        machine_op_t op;
        memset(&op, 0, sizeof op);
        double path[8];
        op.type = trial % 3 ? MACHINE_OP_MILL : MACHINE_OP_DRILL;
        op.n_path = op.type == MACHINE_OP_DRILL ? 1 : 1 + cnc_rng_int(&rng, 0, 3);
        op.path = path;
        double *slots[4] = {&op.radius, &op.depth, &op.theta[0], &op.theta[1]};
        for (int k = 0; k < 4; k++)
            *slots[k] = cnc_rng_uniform(&rng) < 0.5 ? specials[cnc_rng_int(&rng, 0, ns - 1)]
                                                    : cnc_rng_range(&rng, -0.3, 0.3);
        for (int k = 0; k < 2 * op.n_path; k++)
            path[k] = cnc_rng_uniform(&rng) < 0.4 ? specials[cnc_rng_int(&rng, 0, ns - 1)]
                                                  : cnc_rng_range(&rng, -0.5, 0.5);
        machine_op_update_rotation(&op);
        double half[3] = {0.3, 0.2, 0.1}, tau = trial % 2 ? 0.05 : 1e-7;
        if (machine_carve_grid(half, &op, 1, &g, tau, field) != 0) {
            bad++;
            continue;
        }
        for (size_t i = 0; i < grid_count(&g); i++)
            if (!(field[i] >= -tau - 1e-6 && field[i] <= tau + 1e-6)) {
                bad++;
                break;
            }
        machine_reach_t *rx = machine_reach_new(&op, tau);
        if (!rx) {
            bad++;
            continue;
        }
        double blo[3], bhi[3], pnt[3] = {0.01, -0.02, 0.03}, o;
        machine_reach_bounds(&op, rx, glo, ghi, blo, bhi);
        machine_hit_t h;
        if (machine_op_eval_band(&op, rx, pnt, &o, &h) && !(o < tau))
            bad++; /* "O < tau" is the contract of a 1 */
        machine_reach_free(rx);
    }
    CHECK(bad == 0, "%d random out-of-range operations misbehaved", bad);
    free(field);
    plan_free(&p);
}

/* ---- mesh writer, solidity, units hint ------------------------------------------------------- */

static void make_cube(mesh_t *m)
{
    static const double v[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                   {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
    static const int t[12][3] = {{0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7}, {0, 1, 5}, {0, 5, 4},
                                 {1, 2, 6}, {1, 6, 5}, {2, 3, 7}, {2, 7, 6}, {3, 0, 4}, {3, 4, 7}};
    mesh_alloc(m, 8, 12);
    memcpy(m->v, v, sizeof v);
    memcpy(m->t, t, sizeof t);
}

static void test_mesh_checks(void)
{
    char p[512];
    tmp_path(p, sizeof p, "out.stl");
    mesh_t m = {0};
    CHECK(mesh_write(p, &m, 0) == CNC_EINVAL, "empty mesh written");
    CHECK(strstr(cnc_last_error(), "refusing to write") && strstr(cnc_last_error(), "has no triangles"),
          "empty mesh message: %s", cnc_last_error());
    CHECK(access(p, F_OK) != 0, "empty mesh left a file");
    make_cube(&m);
    m.v[3 * 6 + 1] = INFINITY;
    CHECK(mesh_write(p, &m, 0) == CNC_EINVAL, "infinite vertex written");
    CHECK(strstr(cnc_last_error(), "vertex 6 is not finite"), "inf message: %s", cnc_last_error());
    m.v[3 * 6 + 1] = 1e308; /* finite, but infinite once in the file's 32-bit floats */
    tmp_path(p, sizeof p, "out.obj");
    CHECK(mesh_write(p, &m, 0) == CNC_EINVAL, "1e308 vertex written");
    CHECK(strstr(cnc_last_error(), "vertex 6 is not finite") && message_ok(cnc_last_error(), p),
          "1e308 message: %s", cnc_last_error());
    CHECK(access(p, F_OK) != 0, "refused mesh left a file");
    m.v[3 * 6 + 1] = 1;
    CHECK(mesh_write(p, &m, 0) == 0, "cube: %s", cnc_last_error());

    char why[256];
    CHECK(mesh_check_solid(&m, why, sizeof why) == 1, "cube is solid: %s", why);
    m.nt = 11; /* one face off: three boundary edges */
    CHECK(mesh_check_solid(&m, why, sizeof why) == 0, "open cube is solid");
    CHECK(strstr(why, "not closed (3 boundary edges"), "open cube: %s", why);
    CHECK(mesh_check_solid(&m, NULL, 0) == 0, "why may be NULL");
    mesh_free(&m);
    CHECK(mesh_check_solid(&m, why, sizeof why) == 0 && strstr(why, "no triangles"), "empty: %s",
          why);

    const double tiny[3] = {0.1, 0.05, 0.02}, fine[3] = {100, 50, 20}, huge[3] = {5000, 10, 10},
                 edge[3] = {2, 1, 1}, cmish[3] = {1.5, 1, 1}, dust[3] = {1e-4, 1e-4, 1e-4};
    const char *h = mesh_units_hint(tiny);
    CHECK(h && strstr(h, "the part is 0.1 mm across: did you mean --units m or --units in?"),
          "0.1 mm: %s", h ? h : "(none)");
    CHECK(mesh_units_hint(fine) == NULL, "100 mm needs no hint");
    CHECK(mesh_units_hint(edge) == NULL, "2 mm needs no hint");
    h = mesh_units_hint(huge);
    CHECK(h && strstr(h, "5e+03 mm across"), "5000 mm: %s", h ? h : "(none)");
    h = mesh_units_hint(cmish);
    CHECK(h && strstr(h, "--units cm"), "1.5 mm: %s", h ? h : "(none)");
    h = mesh_units_hint(dust);
    CHECK(h && strstr(h, "are the file's units right"), "1e-4 mm: %s", h ? h : "(none)");
}

/* ---- fuzz over the numbers of plan files ------------------------------------------------------ */

typedef struct {
    size_t at, len;
} span_t;

/* The numeric tokens of a JSON text (outside strings). */
static int find_numbers(const char *t, size_t n, span_t *out, int max)
{
    int k = 0, in_str = 0;
    for (size_t i = 0; i < n && k < max; i++) {
        char c = t[i];
        if (in_str) {
            if (c == '\\')
                i++;
            else if (c == '"')
                in_str = 0;
            continue;
        }
        if (c == '"') {
            in_str = 1;
        } else if (c == '-' || isdigit((unsigned char)c)) {
            size_t j = i;
            while (j < n && strchr("0123456789+-.eE", t[j]))
                j++;
            out[k].at = i;
            out[k].len = j - i;
            k++;
            i = j - 1;
        }
    }
    return k;
}

static int fuzz_one(const char *text, size_t n, span_t s, const char *rep, const char *path,
                    int *n_ok, int *n_refused)
{
    size_t rl = strlen(rep);
    char *v = malloc(n - s.len + rl + 1);
    if (!v)
        return 0;
    memcpy(v, text, s.at);
    memcpy(v + s.at, rep, rl);
    memcpy(v + s.at + rl, text + s.at + s.len, n - s.at - s.len);
    size_t vn = n - s.len + rl;
    v[vn] = 0;
    write_text(path, v, vn);
    free(v);
    plan_t p;
    int rc = plan_read(path, &p), good = 1;
    if (rc < 0) {
        (*n_refused)++;
        if (rc != CNC_EFORMAT || !message_ok(cnc_last_error(), path)) {
            printf("  bad refusal (%d) for '%s' at offset %zu: %s\n", rc, rep, s.at, cnc_last_error());
            good = 0;
        }
        return good;
    }
    (*n_ok)++;
    mesh_t m = {0};
    const int res = 12;
    rc = plan_carve_mesh(&p, res, &m);
    char why[256] = "";
    if (rc < 0) {
        printf("  '%s' at offset %zu: read but did not carve: %s\n", rep, s.at, cnc_last_error());
        good = 0;
    } else if (!mesh_in_stock(&p, &m, res, why, sizeof why)) {
        printf("  '%s' at offset %zu: %s\n", rep, s.at, why);
        good = 0;
    }
    mesh_free(&m);
    plan_free(&p);
    return good;
}

static void test_fuzz(void)
{
    /* a plan as plan_write writes it (every derived field present: matrix, degrees, mm twins,
     * diagonal, half-extents), and the hand-written fixtures */
    char written[512];
    tmp_path(written, sizeof written, "written.plan.json");
    plan_t w;
    if (plan_read("tests/data/plans/good.json", &w) == 0) {
        CHECK(plan_write(written, &w) == 0, "write: %s", cnc_last_error());
        plan_free(&w);
    }
    const char *files[] = {written, "samples/demo-plate.plan.json", "tests/data/plans/good.json",
                           "tests/data/post/asym.json"};
    static const char *reps[] = {"1e300", "-1e300", "1e-308", "-1e-308", "0", "-0", "-1", "-7.5",
                                 "1e10", "-1e10", "1e999", "-1e999", "\"nan\"", "\"inf\"", "nan",
                                 "inf", "1e", "--1", "2", "0.5", "null", "[]", "{}", "true"};
    const int nrep = (int)(sizeof reps / sizeof reps[0]);
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 20241111);
    char path[512];
    tmp_path(path, sizeof path, "fuzz.plan.json");
    double t0 = cnc_now();
    clock_t c0 = clock();
    int n_ok = 0, n_refused = 0, n_bad = 0;
    for (size_t f = 0; f < sizeof files / sizeof files[0]; f++) {
        size_t n = 0;
        char *text = read_text(files[f], &n);
        CHECK(text != NULL, "cannot read %s", files[f]);
        if (!text)
            continue;
        static span_t spans[4096];
        int ns = find_numbers(text, n, spans, 4096);
        CHECK(ns > 20, "%s: only %d numbers found", files[f], ns);
        for (int i = 0; i < ns; i++) {
            for (int r = 0; r < nrep; r++)
                n_bad += !fuzz_one(text, n, spans[i], reps[r], path, &n_ok, &n_refused);
            /* seeded random values: any magnitude, and the original scaled a little */
            char rnd[64];
            double orig = strtod(text + spans[i].at, NULL);
            for (int k = 0; k < 3; k++) {
                double e = cnc_rng_range(&rng, -320, 320);
                snprintf(rnd, sizeof rnd, "%.17g",
                         (cnc_rng_uniform(&rng) < 0.5 ? -1 : 1) * pow(10, e));
                n_bad += !fuzz_one(text, n, spans[i], rnd, path, &n_ok, &n_refused);
                snprintf(rnd, sizeof rnd, "%.17g", orig * cnc_rng_range(&rng, -3.0, 3.0));
                n_bad += !fuzz_one(text, n, spans[i], rnd, path, &n_ok, &n_refused);
            }
        }
        free(text);
    }
    double secs = cnc_now() - t0, cpu = (double)(clock() - c0) / CLOCKS_PER_SEC;
    printf("fuzz: %d variants read and carved, %d refused, %d misbehaved, %.1f s (%.1f s CPU)\n",
           n_ok, n_refused, n_bad, secs, cpu);
    CHECK(n_bad == 0, "%d fuzz variants misbehaved", n_bad);
    CHECK(n_ok > 100 && n_refused > 1000, "fuzz coverage: %d carved, %d refused", n_ok, n_refused);
    /* CPU time, not wall time: the machine may be shared (about 1 s alone) */
    CHECK(cpu < 20, "fuzz took %.1f s of CPU", cpu);
}

int main(void)
{
    /* thousands of tiny carvings: one thread each, so that a loaded machine's thread start-up
     * and spinning do not dominate (the sizes here are far below any parallel gain) */
    omp_set_num_threads(1);
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cncnet-harden-XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    test_cases();
    test_carver_robust();
    test_mesh_checks();
    test_fuzz();
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
    if (system(cmd) != 0)
        printf("could not remove %s\n", tmpdir);
    return test_report("test_harden");
}
