/* bench.c — `make bench`: the ground floor's speed figures, measured in one run.
 *   voxelisation of a ~50k-triangle part at 64³ and 256³;
 *   carving a 20-operation plan at 256³ (banded) against the naive exact evaluator (ratio);
 *   surface extraction at 256 cells; metrics_eval (IoU/F1 at 256³ + CD/NC on 8192 points).
 * Times are wall-clock seconds with the machine's OpenMP threads (OMP_NUM_THREADS). */
#include "util/cnc_util.h"
#include "modbus/controller.h"
#include "sim/sim.h"
#include "modbus/stream.h"
#include "machine/machine.h"
#include "mesh/mesh.h"
#include "metrics/metrics.h"
#include "train/model.h"
#include "nn/nn.h"
#include "voxel/norm.h"
#include "gen/gen.h"
#include "plan/plan.h"
#include "plan/rough.h"
#include "voxel/voxel.h"

#include <math.h>
#include <modbus/modbus.h>
#include <pthread.h>
#include <signal.h>
#include <omp.h>
#include <sys/resource.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* A closed UV "sphere" squashed into a plate-like ellipsoid with about 2·nu·(nv−1) triangles. */
static void ellipsoid(mesh_t *m, int nu, int nv, const double ax[3])
{
    mesh_alloc(m, nu * (nv - 1) + 2, 2 * nu * (nv - 1));
    m->v[2] = ax[2];
    m->v[3 * (m->nv - 1) + 2] = -ax[2];
    for (int j = 1; j < nv; j++)
        for (int i = 0; i < nu; i++) {
            double th = M_PI * j / nv, ph = 2 * M_PI * i / nu;
            double *v = m->v + 3 * (1 + (j - 1) * nu + i);
            v[0] = ax[0] * sin(th) * cos(ph);
            v[1] = ax[1] * sin(th) * sin(ph);
            v[2] = ax[2] * cos(th);
        }
    int t = 0;
#define V(j, i) (1 + ((j) - 1) * nu + ((i) % nu))
#define TRI(a, b, c) (m->t[3 * t] = (a), m->t[3 * t + 1] = (b), m->t[3 * t + 2] = (c), t++)
    for (int i = 0; i < nu; i++) {
        TRI(0, V(1, i), V(1, i + 1));
        TRI(m->nv - 1, V(nv - 1, i + 1), V(nv - 1, i));
    }
    for (int j = 1; j < nv - 1; j++)
        for (int i = 0; i < nu; i++) {
            TRI(V(j, i), V(j + 1, i), V(j + 1, i + 1));
            TRI(V(j, i), V(j + 1, i + 1), V(j, i + 1));
        }
#undef TRI
#undef V
}

static double time_voxel(const mesh_t *m, int n)
{
    double lo[3], hi[3];
    mesh_bbox(m, lo, hi);
    grid_t g;
    grid_init_cube(&g, lo, hi, n);
    uint8_t *in = malloc(grid_count(&g));
    double t0 = cnc_now();
    voxel_inside(m, &g, in);
    double t = cnc_now() - t0;
    free(in);
    return t;
}

/* The dry-run simulator on a generated 100,000-line 3D raster (400 rows x 250 points, Z varying
 * at every point) at 256 cells: reading plus simulating, seconds (docs/sim.md "Figures"). */
static double bench_sim_100k(int *lines, double *cycle)
{
    size_t cap = 4u << 20, n = 0;
    char *p = malloc(cap);
    if (!p)
        return -1;
    n += (size_t)snprintf(p + n, cap - n, "(T1 mill D6.000 L50.000)\nG21 G90\nG53 G0 Z0\nT1 M6\n"
                                          "M3 S10000\nG0 X-48 Y-28 Z5\nG1 Z-1 F600\n");
    for (int r = 0; r < 400; r++)
        for (int k = 0; k < 250; k++) {
            double x = -48 + 96.0 * (r % 2 ? 249 - k : k) / 249, y = -28 + 56.0 * r / 399;
            double z = -1 - 4 * (0.5 + 0.5 * sin(x / 9) * cos(y / 7));
            n += (size_t)snprintf(p + n, cap - n, "G1 X%.3f Y%.3f Z%.3f F1500\n", x, y, z);
        }
    n += (size_t)snprintf(p + n, cap - n, "G0 Z5\nM30\n");
    sim_opts_t so;
    sim_opts_default(&so);
    so.stock_mm[0] = 100, so.stock_mm[1] = 60, so.stock_mm[2] = 20;
    gcode_opts_t go;
    sim_gcode_opts(&so, &go);
    gc_prog_t gp;
    sim_result_t r;
    memset(&r, 0, sizeof r);
    double t0 = cnc_now();
    int rc = gcode_parse(p, n, "raster.nc", &go, &gp);
    if (rc == 0)
        rc = sim_run(&gp, &so, &r);
    double t = cnc_now() - t0;
    *lines = gp.n_lines;
    *cycle = r.cycle_s;
    sim_free(&r);
    gcode_free(&gp);
    free(p);
    return rc < 0 ? -1 : t;
}

static volatile sig_atomic_t g_ctl_stop;

static void *ctl_thread(void *c)
{
    controller_run(c, &g_ctl_stop);
    return NULL;
}

/* `cncnet stream` to an in-process controller on 127.0.0.1 (a thread): a ~1 MB program, BEGIN
 * to COMMIT (which includes the controller's parse of the program). MB/s and lines/s. */
static double bench_upload_1mb(double *lines_s, size_t *bytes, double *chunks_s)
{
    const int nl = 30000;
    size_t cap = (size_t)nl * 48 + 64, n = 0;
    char *p = malloc(cap);
    if (!p)
        return -1;
    n += (size_t)snprintf(p + n, cap - n, "G21 G90\nG0 Z5\n");
    for (int i = 0; i < nl; i++)
        n += (size_t)snprintf(p + n, cap - n, "G1 X%.3f Y%.3f Z-1.000 F1200\n", (i % 997) * 0.1,
                              (i % 613) * 0.1);
    n += (size_t)snprintf(p + n, cap - n, "M2\n");
    controller_opts_t co;
    controller_opts_default(&co);
    co.listen = "127.0.0.1:0";
    controller_t *c;
    if (controller_open(&co, &c) < 0) {
        free(p);
        return -1;
    }
    g_ctl_stop = 0;
    pthread_t th;
    if (pthread_create(&th, NULL, ctl_thread, c) != 0) {
        controller_close(c);
        free(p);
        return -1;
    }
    stream_opts_t so;
    stream_opts_default(&so);
    so.host = "127.0.0.1";
    so.port = controller_port(c);
    stream_result_t r;
    int rc = stream_program(&so, (const uint8_t *)p, n, &r);
    g_ctl_stop = 1;
    pthread_join(th, NULL);
    uint16_t st[RM_ST_N];
    controller_status(c, st);
    int loaded = st[RM_STATE - RM_ST_ADDR] == RM_S_LOADED;
    controller_close(c);
    free(p);
    *bytes = n;
    *lines_s = (nl + 3) / r.upload_s;
    *chunks_s = r.chunks / r.upload_s;
    return rc < 0 || !loaded ? -1 : n / r.upload_s / 1e6;
}

/* The ceiling for the upload: raw FC16 round trips of 120 registers (one full chunk frame) to
 * an in-process controller on 127.0.0.1, one at a time, as the stream client sends them. After
 * BEGIN and chunk 1, the same chunk 1 is written again and again: the controller decodes and
 * checks it (CRC-16, sequence) and acknowledges it as a retransmission without appending
 * (docs/modbus.md "Upload"), so every round trip is a full-size, successful FC16 with the
 * normal 12-byte reply, and nothing but the transport and the frame checks is timed.
 * Returns round trips per second, -1 on failure. */
static double bench_fc16_raw(int n_trips)
{
    controller_opts_t co;
    controller_opts_default(&co);
    co.listen = "127.0.0.1:0";
    controller_t *c;
    if (controller_open(&co, &c) < 0)
        return -1;
    g_ctl_stop = 0;
    pthread_t th;
    if (pthread_create(&th, NULL, ctl_thread, c) != 0) {
        controller_close(c);
        return -1;
    }
    int ok = 0;
    double t = 0;
    char port[16];
    snprintf(port, sizeof port, "%d", controller_port(c));
    modbus_t *mb = modbus_new_tcp_pi("127.0.0.1", port);
    if (mb && modbus_connect(mb) == 0) {
        modbus_set_slave(mb, 1);
        uint8_t data[2 * RM_CHUNK_BYTES];
        for (int i = 0; i < 2 * RM_CHUNK_BYTES; i++)
            data[i] = (uint8_t)('A' + i % 26);
        uint16_t cmd[6] = {RM_C_BEGIN, 1}, regs[RM_CHUNK_N];
        regmap_put_u32(&cmd[2], 2 * RM_CHUNK_BYTES);
        regmap_put_u32(&cmd[4], regmap_crc32(0, data, sizeof data));
        int q = regmap_chunk_encode(1, data, RM_CHUNK_BYTES, 0, regs);
        ok = q == RM_CHUNK_N && modbus_write_registers(mb, RM_CMD, 6, cmd) == 6 &&
                 modbus_write_registers(mb, RM_CHUNK_ADDR, q, regs) == q;
        double t0 = cnc_now();
        for (int i = 0; ok && i < n_trips; i++)
            ok = modbus_write_registers(mb, RM_CHUNK_ADDR, q, regs) == q;
        t = cnc_now() - t0;
        modbus_close(mb);
    }
    if (mb)
        modbus_free(mb);
    g_ctl_stop = 1;
    pthread_join(th, NULL);
    uint16_t st[RM_ST_N];
    controller_status(c, st);
    controller_close(c);
    /* exactly one chunk appended: every repeat was a re-acknowledgement, none an error */
    int one = regmap_get_u32(&st[RM_BYTES_RX - RM_ST_ADDR]) == RM_CHUNK_BYTES;
    return ok && one && t > 0 ? n_trips / t : -1;
}

/* ---- the linear layer: OpenBLAS (2 and 1 threads) against its naive twin ---- */
static nn_real *bvec(int n) { return calloc((size_t)n, sizeof(nn_real)); }
static void bfill(nn_real *x, int n, double lo, double hi)
{
    static cnc_rng_t r;
    static int seeded;
    if (!seeded)
        cnc_rng_seed(&r, 42), seeded = 1;
    for (int i = 0; i < n; i++)
        x[i] = (nn_real)cnc_rng_range(&r, lo, hi);
}

static void bench_linear(void)
{
    enum { B = 100, C = 256, OC = 256 };
    nn_real *inp = bvec(B * C), *w = bvec(OC * C), *b = bvec(OC), *out = bvec(B * OC);
    nn_real *dout = bvec(B * OC), *di = bvec(B * C), *dw = bvec(OC * C), *db = bvec(OC);
    bfill(inp, B * C, -1, 1), bfill(w, OC * C, -1, 1), bfill(dout, B * OC, -1, 1);
    /* passes: OpenBLAS on 2 threads, on 1 thread, then the naive loops */
    for (int pass = 0; pass < 3; pass++) {
        int reps = pass == 2 ? 5 : 200;
        nn_blas_set_threads(pass == 0 ? 2 : 1);
        double t0 = cnc_now();
        for (int k = 0; k < reps; k++) {
            if (pass == 2) nn_linear_forward_naive(out, inp, w, b, B, C, OC);
            else nn_linear_forward(out, inp, w, b, B, C, OC);
        }
        double t1 = cnc_now();
        for (int k = 0; k < reps; k++) {
            if (pass == 2) nn_linear_backward_naive(di, dw, db, dout, inp, w, B, C, OC);
            else nn_linear_backward(di, dw, db, dout, inp, w, B, C, OC);
        }
        double t2 = cnc_now(), f = (t1 - t0) / reps, bw = (t2 - t1) / reps;
        printf("  linear 256->256 B=100 %-10s: forward %.1f us (%.1f GFLOP/s), backward %.1f us "
               "(%.1f GFLOP/s)\n",
               pass == 2 ? "naive" : pass ? "OpenBLAS 1" : "OpenBLAS 2", f * 1e6, 2.0 * B * C * OC / f * 1e-9, bw * 1e6,
               4.0 * B * C * OC / bw * 1e-9);
    }
    free(inp), free(w), free(b), free(out), free(dout), free(di), free(dw), free(db);
}

int main(void)
{
    printf("cncnet bench (%d OpenMP threads)\n", omp_get_max_threads());
    bench_linear();
    mesh_t part = {0};
    double ax[3] = {60, 40, 12};
    ellipsoid(&part, 250, 101, ax);
    printf("part: ellipsoid 120 x 80 x 24 mm, %d triangles\n", part.nt);
    printf("%-44s %8.3f s\n", "voxelise 64^3", time_voxel(&part, 64));
    printf("%-44s %8.3f s\n", "voxelise 256^3", time_voxel(&part, 256));

    /* a 20-operation plan: 18 milling passes of 100 points, 2 drills, assorted rotations */
    plan_t p;
    plan_init_for_mesh(&p, &part, "bench", 1, 0);
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 42);
    for (int o = 0; o < 20; o++) {
        double path[200];
        int drill = o >= 18, n = drill ? 1 : 100;
        double x0 = cnc_rng_range(&rng, -0.3, 0.3), y0 = cnc_rng_range(&rng, -0.2, 0.2);
        for (int k = 0; k < n; k++) {
            double t = (double)k / 100;
            path[2 * k] = x0 + 0.2 * cos(6.28 * t + o);
            path[2 * k + 1] = y0 + 0.15 * sin(6.28 * t * 2 + o);
        }
        double th = o % 3 ? 0 : cnc_rng_range(&rng, -1.5, 1.5);
        plan_add_op(&p, drill ? MACHINE_OP_DRILL : MACHINE_OP_MILL, th, o % 4 ? 0 : th / 2,
                    drill ? p.drill_radii[o % 4] : p.mill_radii[o % 4],
                    cnc_rng_range(&rng, 0, 0.1), path, n);
    }
    double lo[3], hi[3];
    for (int a = 0; a < 3; a++) {
        lo[a] = -p.stock_half[a];
        hi[a] = p.stock_half[a];
    }
    grid_t g64, g256;
    grid_init_cube(&g64, lo, hi, 64);
    grid_init_cube(&g256, lo, hi, 256);
    float *f = malloc(grid_count(&g256) * sizeof *f);
    double t0 = cnc_now();
    machine_carve_grid(p.stock_half, p.ops, p.n_ops, &g64, INFINITY, f);
    double t_naive64 = cnc_now() - t0;
    t0 = cnc_now();
    machine_carve_grid(p.stock_half, p.ops, p.n_ops, &g64, 4.0 / 64, f);
    double t_band64 = cnc_now() - t0;
    t0 = cnc_now();
    machine_carve_grid(p.stock_half, p.ops, p.n_ops, &g256, 4.0 / 256, f);
    double t_band256 = cnc_now() - t0;
    /* the per-cell twin of the column carver: the same ops 1e-9 rad off their axes */
    double th0[64];
    for (int o = 0; o < p.n_ops && o < 64; o++) {
        th0[o] = p.ops[o].theta[0];
        p.ops[o].theta[0] += 1e-9;
        machine_op_update_rotation(&p.ops[o]);
    }
    t0 = cnc_now();
    machine_carve_grid(p.stock_half, p.ops, p.n_ops, &g256, 4.0 / 256, f);
    double t_cell256 = cnc_now() - t0;
    for (int o = 0; o < p.n_ops && o < 64; o++) {
        p.ops[o].theta[0] = th0[o];
        machine_op_update_rotation(&p.ops[o]);
    }
    printf("%-44s %8.3f s\n", "carve 20 ops 64^3, naive exact", t_naive64);
    printf("%-44s %8.3f s  (%.1fx faster)\n", "carve 20 ops 64^3, banded", t_band64, t_naive64 / t_band64);
    printf("%-44s %8.3f s\n", "carve 20 ops 256^3, banded, per cell", t_cell256);
    printf("%-44s %8.3f s  (%.1fx faster)\n", "carve 20 ops 256^3, banded (columns on axis)",
           t_band256, t_cell256 / t_band256);
    free(f);
    mesh_t res = {0};
    t0 = cnc_now();
    plan_carve_mesh(&p, 256, &res);
    printf("%-44s %8.3f s  (%d triangles)\n", "carve + surface at 256 cells", cnc_now() - t0, res.nt);
    metrics_opts_t mo;
    metrics_opts_default(&mo);
    metrics_t mt;
    t0 = cnc_now();
    metrics_eval(&part, &res, &mo, &mt);
    printf("%-44s %8.3f s  (iou %.3f cd %.3f)\n", "eval: IoU/F1 256^3 + CD/NC 8192 pts", cnc_now() - t0,
           mt.iou, mt.cd);
    mesh_free(&res);
    plan_free(&p);
    mesh_free(&part);

    /* training: the paper's configuration (64³, 100 path points, 20 + 20 step caps) */
    mesh_t br = {0};
    gen_part("bracket", 3, &br);
    norm_t nm;
    norm_from_mesh(&br, &nm);
    norm_mesh_to_unit(&nm, &br);
    model_config_t mc;
    model_config_default(&mc);
    model_t *m = model_new(&mc, 1);
    model_target_t *t = model_target_new(m, &br, nm.half);
    cnc_rng_t r2;
    cnc_rng_seed(&r2, 1);
    double tot[7] = {0};
    int steps = 0, iters = 3;
    t0 = cnc_now();
    for (int it = 0; it < iters; it++) {
        model_stats_t st;
        model_forward_backward(m, t, &r2, 0, &st);
        model_update(m);
        double parts[7] = {st.t_encoder, st.t_lstm, st.t_heads, st.t_csg, st.t_backward_encoder,
                           st.t_backward_rest, 0};
        for (int k = 0; k < 6; k++)
            tot[k] += parts[k];
        steps += st.n_mill + st.n_drill;
    }
    double ti = (cnc_now() - t0) / iters;
    printf("%-44s %8.3f s  (%.1f steps/iter, %.3f s/step)\n", "training iteration, paper config", ti,
           (double)steps / iters, ti * iters / (steps ? steps : 1));
    static const char *names[6] = {"encoder fwd", "lstm fwd", "heads fwd", "csg + losses fwd",
                                   "encoder bwd", "heads + lstm bwd"};
    for (int k = 0; k < 6; k++)
        printf("    %-40s %8.3f s/step\n", names[k], tot[k] / (steps ? steps : 1));
    model_target_free(t);
    model_free(m);
    /* the default configuration: the roughing plan, then iterations with its passes as the
     * milling steps (the paper's tool set here) */
    {
        rough_opts_t ro;
        rough_opts_default(&ro);
        machine_op_t *rops = NULL;
        int *slots = NULL, nr = 0;
        t0 = cnc_now();
        rough_plan(&br, nm.half, mc.mill_radii, mc.n_mill_tools, &ro, mc.n_path, &rops, &slots, &nr);
        double tr = cnc_now() - t0;
        m = model_new(&mc, 1);
        t = model_target_new(m, &br, nm.half);
        model_target_set_prior(t, m, rops, slots, nr);
        model_zero_mill_outputs(m);
        plan_t wp;
        memset(&wp, 0, sizeof wp);
        memcpy(wp.stock_half, nm.half, sizeof wp.stock_half);
        model_stats_t st;
        t0 = cnc_now();
        model_infer(m, t, &wp, &st);
        double t_inf0 = cnc_now() - t0;
        char lbl[64];
        snprintf(lbl, sizeof lbl, "warm start: roughing plan (%d cells)", ro.cells);
        printf("%-44s %8.3f s  (%d passes, training-grid IoU %.3f)\n", lbl, tr, nr, st.iou);
        plan_free(&wp);
        steps = 0;
        t0 = cnc_now();
        for (int it = 0; it < iters; it++) {
            model_forward_backward(m, t, &r2, 0, &st);
            model_update(m);
            steps += st.n_mill + st.n_drill;
        }
        ti = (cnc_now() - t0) / iters;
        printf("%-44s %8.3f s  (%.1f steps/iter, %.3f s/step)\n", "training iteration, warm start", ti,
               (double)steps / iters, ti * iters / (steps ? steps : 1));
        /* after training the corrections are not zero: each warm-start step is carved twice,
         * corrected and as it was (model.c judge_prior) */
        memset(&wp, 0, sizeof wp);
        memcpy(wp.stock_half, nm.half, sizeof wp.stock_half);
        t0 = cnc_now();
        model_infer(m, t, &wp, &st);
        printf("%-44s %8.3f s  (first: %.3f s; %d operations kept)\n",
               "inference, warm start, after training", cnc_now() - t0, t_inf0, wp.n_ops);
        plan_free(&wp);
        rough_ops_free(rops, nr);
        free(slots);
        model_target_free(t);
        model_free(m);
    }
    mesh_free(&br);
    int sl = 0;
    double cyc = 0, ts = bench_sim_100k(&sl, &cyc);
    printf("%-44s %8.3f s  (%d lines, cycle %.0f s)\n", "sim: 100k-line raster at 256 cells", ts, sl, cyc);
    size_t ub = 0;
    double uls = 0, ucs = 0, umb = bench_upload_1mb(&uls, &ub, &ucs);
    printf("%-44s %8.3f MB/s  (%zu bytes, %.0f lines/s, %.0f chunks/s)\n",
           "stream: upload ~1 MB to a loopback controller", umb, ub, uls, ucs);
    double fc16 = bench_fc16_raw(20000);
    printf("%-44s %8.0f /s    (120 registers each; %.3f MB/s of chunk payload)\n",
           "modbus: raw FC16 round trips, loopback", fc16, fc16 * RM_CHUNK_BYTES / 1e6);
    printf("%-44s %8.3f       (upload chunks/s / raw FC16/s)\n", "stream: share of the FC16 ceiling",
           fc16 > 0 && umb > 0 ? ucs / fc16 : -1.0);
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    printf("%-44s %8.0f MiB\n", "peak resident memory (whole bench)", ru.ru_maxrss / 1024.0);
    return 0;
}
