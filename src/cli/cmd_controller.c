/* cmd_controller.c — `cncnet controller`: a Modbus TCP controller simulator (controller.h,
 * docs/modbus.md). Runs until SIGINT/SIGTERM; prints one line per state change. */
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "modbus/controller.h"
#include "workcell/workcell.h"
#include "sim/sim.h"

#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static volatile sig_atomic_t g_stop;

static void on_signal(int sig)
{
    (void)sig;
    g_stop = 1;
}

typedef struct {
    const char *dump; /* write each committed program here */
    int quiet;
    long commits, starts;
} ctl_ctx_t;

static void on_state(void *ctx, controller_t *c, int from, int to)
{
    ctl_ctx_t *x = ctx;
    uint16_t st[RM_ST_N];
    controller_status(c, st);
    uint32_t crc = regmap_get_u32(&st[RM_PROG_CRC - RM_ST_ADDR]);
    uint32_t line = regmap_get_u32(&st[RM_CUR_LINE - RM_ST_ADDR]);
    /* COMMIT: BUSY while the program is parsed (ERROR if no parse could be started); the bytes
     * are the controller's from here on, whether they parse or not */
    if (from == RM_S_RECEIVING && (to == RM_S_BUSY || to == RM_S_LOADED || to == RM_S_ERROR)) {
        size_t n;
        const uint8_t *p = controller_program(c, &n);
        x->commits++;
        printf("loaded %zu bytes, %u lines, crc32 %08x\n", n,
               regmap_get_u32(&st[RM_TOTAL_LINES - RM_ST_ADDR]), crc);
        if (x->dump) {
            cnc_afile_t f;
            if (cnc_afile_open(&f, x->dump, "wb") < 0 || fwrite(p, 1, n, f.fp) != n ||
                cnc_afile_commit(&f) < 0) {
                cnc_afile_abort(&f);
                fprintf(stderr, "cncnet controller: cannot write %s: %s\n", x->dump, cnc_last_error());
            }
        }
    }
    if (to == RM_S_RUNNING && from != RM_S_PAUSED)
        x->starts++;
    if (!x->quiet) {
        printf("state %s -> %s", regmap_state_name(from), regmap_state_name(to));
        if (to == RM_S_RUNNING && from != RM_S_PAUSED)
            printf(" (run %ld, crc32 %08x)", x->starts, crc);
        else if (to == RM_S_BUSY)
            printf(" (%s)", regmap_job_name(st[RM_JOB - RM_ST_ADDR]));
        else if (to >= RM_S_PAUSED)
            printf(" at line %u", line);
        if (to == RM_S_ERROR)
            printf(": %s", controller_error_text(c));
        printf("\n");
    }
    fflush(stdout);
}

static int usage_text(void)
{
    controller_opts_t d;
    controller_opts_default(&d);
    printf("usage: cncnet controller --listen HOST:PORT | --rtu DEVICE[,BAUD,...] [options]\n\n"
           "A small CNC controller behind a Modbus TCP server (register map: docs/modbus.md).\n"
           "It receives a program in chunks (BEGIN / chunks / COMMIT), verifies it (CRC-16 per\n"
           "chunk, CRC-32 of the whole), runs it on START and publishes its state, line and\n"
           "position. Runs until SIGINT or SIGTERM.\n\n"
           "Programs run through %s: COMMIT parses the program (a G-code\n"
           "error: ERROR at its line), START simulates it as 'cncnet sim' does and replays the\n"
           "simulated motion (the simulator's cycle time, --speed times faster); an error-level\n"
           "finding (crash, limit, missing tool, ...) stops the run in ERROR at its line.\n\n"
           "  --listen HOST:PORT    address to serve: 127.0.0.1:1502, [::1]:1502; port 0 = any free\n"
           "                        port (see --port-file)\n"
           "  --port-file FILE      write the bound port number to FILE once listening\n"
           "  --rtu DEVICE[,BAUD[,PARITY[,DATA[,STOP]]]]\n"
           "                        also (or only) serve Modbus RTU on a serial line, one master;\n"
           "                        defaults 19200,E,8,1; PARITY N, E or O (docs/modbus.md)\n"
           "  --unit N              unit id answered besides 0 and 255 (default %d)\n"
           "  --max-conn N          connections served at once (default %d); a new one beyond\n"
           "                        it replaces the connection silent longest\n"
           "  --frame-timeout MS    a frame must be complete MS after its first byte (default %d)\n"
           "  --idle-timeout MS     close a connection silent for MS (default %d)\n"
           "  --buffer BYTES        receive buffer; a chunk that does not fit is answered BUSY\n"
           "                        (exception 06) (default %u)\n"
           "  --drain-rate B/S      bytes per second the controller takes from the buffer\n"
           "                        (default 0 = at once)\n"
           "  --max-program BYTES   largest program (default %u)\n"
           "  --max-line N          longest line in bytes (default %d)\n"
           "  --speed F             run F times faster than real time (default 1)\n"
           "  --machine FILE        machine file: limits, rapid rates, tool-change and index times\n"
           "                        (default: the built-in A/C trunnion, as for 'cncnet sim')\n"
           "  --tools FILE          tool library (default: the program's own tool list)\n"
           "  --stock X,Y,Z         stock box in mm, top centre at the work zero, for the material\n"
           "                        checks (crash) and the vise; default: none (a 1 um cube: no\n"
           "                        material, no fixture)\n"
           "  --res N               simulator cells along the stock's longest side (default 256)\n"
           "  --rapid MM/MIN        override the machine file's linear rapid rate\n"
           "  --tick MS             status tick: HEARTBEAT and run progress (default %d)\n"
           "  --job-limit MS        wall-clock limit of COMMIT's parse and of START's simulation,\n"
           "                        which run in the background (STATE BUSY); past it: ERROR 26\n"
           "                        (default %d; 0 = none)\n"
           "  --max-moves N         refuse (ERROR 26) a program that expands to more moves,\n"
           "                        before it is simulated (default %ld)\n"
           "  --dump FILE           write every committed program to FILE (atomically)\n"

           "  --quiet               print only 'listening' and 'loaded' lines\n"
           "exit status: 0 after a signal, 2 bad options, 3 cannot listen or open the serial line.\n",
           controller_runner_name(), d.unit_id, d.max_conn, d.frame_timeout_ms, d.idle_timeout_ms,
           d.buf_cap, d.max_prog, d.max_line, d.tick_ms, d.job_limit_ms, d.max_moves);
    return 0;
}

int cmd_controller(int argc, char **argv)
{
    const char *C = "controller";
    controller_opts_t o;
    controller_opts_default(&o);
    ctl_ctx_t x = {0};
    const char *port_file = NULL, *machine_path = NULL, *tools_path = NULL, *stock_s = NULL;
    double rapid = 0;
    long res = 256;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v;
        long n;
        double d;
        if (cli_is_help(a))
            return usage_text();
#define VAL() do { if (!(v = cli_value(C, argc, argv, &i))) return 2; } while (0)
#define INT(lo, hi, dst) do { VAL(); if (cnc_parse_int(v, a, lo, hi, &n) < 0) return cli_fail(C, CNC_EINVAL); dst = n; } while (0)
#define DBL(lo, dst) do { VAL(); if (cnc_parse_double(v, a, &d) < 0) return cli_fail(C, CNC_EINVAL); if (!(d >= lo)) return cli_usage(C, "%s %s: must be at least %g", a, v, (double)lo); dst = d; } while (0)
        if (!strcmp(a, "--listen")) { VAL(); o.listen = v; }
        else if (!strcmp(a, "--port-file")) { VAL(); port_file = v; }
        else if (!strcmp(a, "--rtu")) { VAL(); o.rtu = v; }
        else if (!strcmp(a, "--unit")) INT(1, 247, o.unit_id);
        else if (!strcmp(a, "--max-conn")) INT(1, 1024, o.max_conn);
        else if (!strcmp(a, "--frame-timeout")) INT(1, 3600000, o.frame_timeout_ms);
        else if (!strcmp(a, "--idle-timeout")) INT(1, 86400000, o.idle_timeout_ms);
        else if (!strcmp(a, "--buffer")) INT(RM_CHUNK_BYTES, 1L << 30, o.buf_cap);
        else if (!strcmp(a, "--drain-rate")) DBL(0, o.drain_rate);
        else if (!strcmp(a, "--max-program")) INT(1, 1L << 30, o.max_prog);
        else if (!strcmp(a, "--max-line")) INT(1, 65535, o.max_line);
        else if (!strcmp(a, "--speed")) DBL(1e-3, o.speed);
        else if (!strcmp(a, "--rapid")) DBL(1e-3, rapid);
        else if (!strcmp(a, "--res")) INT(CNC_RES_MIN, CNC_RES_MAX, res);
        else if (!strcmp(a, "--tick")) INT(1, 60000, o.tick_ms);
        else if (!strcmp(a, "--job-limit")) INT(0, 86400000, o.job_limit_ms);
        else if (!strcmp(a, "--max-moves")) INT(1, 1000000000, o.max_moves);
        else if (!strcmp(a, "--dump")) { VAL(); x.dump = v; }
        else if (!strcmp(a, "--machine")) { VAL(); machine_path = v; }
        else if (!strcmp(a, "--tools")) { VAL(); tools_path = v; }
        else if (!strcmp(a, "--stock")) { VAL(); stock_s = v; }
        else if (!strcmp(a, "--quiet")) x.quiet = 1;
        else return cli_usage(C, "unknown option '%s'", a);
#undef VAL
#undef INT
#undef DBL
    }
    if (!o.listen && !o.rtu)
        return cli_usage(C, "--listen HOST:PORT or --rtu DEVICE is required");
    if (o.listen) { /* a bad address is a usage error (2), not a failure to listen (3) */
        char host[256];
        int pn;
        if (modbus_parse_hostport(o.listen, host, sizeof host, &pn) < 0)
            return cli_usage(C, "--listen: %s", cnc_last_error());
    }
    if (o.rtu) {
        regmap_serial_t sl;
        if (regmap_parse_serial(o.rtu, &sl) < 0)
            return cli_usage(C, "--rtu: %s", cnc_last_error());
    }
    /* the simulator's options, as `cncnet sim` builds them */
    sim_opts_t so;
    sim_opts_default(&so);
    tool_lib_t lib;
    memset(&lib, 0, sizeof lib);
    int rc;
    if (stock_s) {
        char extra;
        double *v3 = so.stock_mm;
        if (sscanf(stock_s, "%lf,%lf,%lf%c", &v3[0], &v3[1], &v3[2], &extra) != 3 ||
            !(v3[0] > 0 && v3[1] > 0 && v3[2] > 0) || !isfinite(v3[0] + v3[1] + v3[2]))
            return cli_usage(C, "--stock must be X,Y,Z positive sizes in mm, got '%s'", stock_s);
        so.res = (int)res;
    }
    if (machine_path && (rc = machfile_read(machine_path, &so.mach)) < 0)
        return cli_fail(C, rc);
    if (rapid > 0) {
        so.mach.rapid_xyz = rapid;
        /* a link feed is never above the rapid rate (machine files, "link_feed") */
        if (so.mach.link_feed > rapid)
            so.mach.link_feed = rapid;
    }
    if (tools_path) {
        if ((rc = tools_read(tools_path, &lib)) < 0)
            return cli_fail(C, rc);
        so.tools = lib.t;
        so.n_tools = lib.n;
        so.tools_name = tools_path;
    }
    if (!stock_s) {
        /* no stock: no material to check against (controller.h); tiny grid, and no vise
         * either: with no stock there is nothing it could hold, nor a place to put it */
        so.stock_mm[0] = so.stock_mm[1] = so.stock_mm[2] = 1e-3;
        so.res = 8;
        so.mach.fix.kind = MF_FIX_NONE;
    }
    o.sim = &so;
    o.on_state = on_state;
    o.ctx = &x;
    controller_t *c;
    rc = controller_open(&o, &c);
    if (rc < 0) {
        tools_free(&lib);
        return cli_fail(C, rc);
    }
    if (port_file) {
        cnc_afile_t f;
        if (cnc_afile_open(&f, port_file, "w") < 0 || fprintf(f.fp, "%d\n", controller_port(c)) < 0 ||
            cnc_afile_commit(&f) < 0) {
            cnc_afile_abort(&f);
            controller_close(c);
            tools_free(&lib);
            return cli_fail(C, CNC_EIO);
        }
    }
    if (o.listen)
        printf("listening on %s (port %d, unit %d)\n", o.listen, controller_port(c), o.unit_id);
    if (o.rtu)
        printf("serving RTU on %s (unit %d)\n", o.rtu, o.unit_id);
    fflush(stdout);
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    rc = controller_run(c, &g_stop);
    controller_stats_t s;
    controller_stats(c, &s);
    if (!x.quiet)
        printf("stopped: %lld connections (%lld refused, %lld idle ones replaced, %lld timed out, "
               "%lld closed for bad frames), %lld frames, %lld rejected, %ld programs loaded, "
               "%ld runs\n",
               s.accepted, s.refused, s.evicted, s.closed_timeout, s.closed_bad, s.frames, s.rejects,
               x.commits, x.starts);
    controller_close(c);
    tools_free(&lib);
    return rc < 0 ? cli_fail(C, rc) : 0;
}
