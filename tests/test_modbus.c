/* test_modbus.c — the register map and the controller's frame handling, driven in one thread
 * over socketpairs (controller_adopt + controller_poll): CRCs against published check values,
 * the upload rules (sequence, duplicate, gap, wrap, CRC, length, COMMIT), commands by state,
 * "no state change on a rejected write", the bad-input list of modbus-notes §4 (each case with
 * its expected answer), the timing model in closed form, the background job (a status read and
 * a STOP answered within 100 ms while a long program is parsed; its bounds), the connection cap
 * (a new client replaces the idle one), and a bounded random-frame fuzz loop. */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "modbus/controller.h"
#include "modbus/modbus_internal.h"
#include "modbus/regmap.h"
#include "modbus/stream.h"
#include "sim/sim.h"
#include "testlib.h"

#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

static controller_t *C;
static uint16_t g_tid = 1;

static int client(void)
{
    int sv[2];
    if (socketpair(AF_UNIX, SOCK_STREAM, 0, sv) < 0)
        return -1;
    fcntl(sv[1], F_SETFL, fcntl(sv[1], F_GETFL) | O_NONBLOCK);
    if (controller_adopt(C, sv[0]) < 0) {
        close(sv[1]);
        return -1;
    }
    return sv[1];
}

/* Send req (may be empty), then poll the controller until one whole reply arrived, the peer
 * closed (-1) or wait_ms passed (0). */
static int xfer_wait(int fd, const uint8_t *req, size_t n, uint8_t *rsp, int wait_ms)
{
    size_t off = 0;
    while (off < n) {
        ssize_t w = send(fd, req + off, n - off, 0);
        if (w > 0)
            off += (size_t)w;
        else
            controller_poll(C, 1);
    }
    size_t have = 0;
    double t0 = cnc_now();
    while ((cnc_now() - t0) * 1000 < wait_ms) {
        controller_poll(C, 1);
        ssize_t r = recv(fd, rsp + have, 300 - have, 0);
        if (r == 0)
            return -1;
        if (r > 0)
            have += (size_t)r;
        if (have >= 7 && have >= 6 + (size_t)(rsp[4] << 8 | rsp[5]))
            return (int)have;
    }
    return 0;
}
static int xfer(int fd, const uint8_t *req, size_t n, uint8_t *rsp)
{
    return xfer_wait(fd, req, n, rsp, 300);
}

static size_t mbap(uint8_t *b, uint16_t tid, uint16_t len, int unit)
{
    b[0] = (uint8_t)(tid >> 8), b[1] = (uint8_t)tid, b[2] = 0, b[3] = 0;
    b[4] = (uint8_t)(len >> 8), b[5] = (uint8_t)len, b[6] = (uint8_t)unit;
    return 7;
}
static size_t f_read(uint8_t *b, int fc, int addr, int q)
{
    mbap(b, g_tid++, 6, 1);
    uint8_t p[] = {(uint8_t)fc, (uint8_t)(addr >> 8), (uint8_t)addr, (uint8_t)(q >> 8), (uint8_t)q};
    memcpy(b + 7, p, 5);
    return 12;
}
static size_t f_write(uint8_t *b, int addr, int q, const uint16_t *v)
{
    mbap(b, g_tid++, (uint16_t)(7 + 2 * q), 1);
    b[7] = 0x10, b[8] = (uint8_t)(addr >> 8), b[9] = (uint8_t)addr, b[10] = (uint8_t)(q >> 8);
    b[11] = (uint8_t)q, b[12] = (uint8_t)(2 * q);
    for (int i = 0; i < q; i++)
        b[13 + 2 * i] = (uint8_t)(v[i] >> 8), b[14 + 2 * i] = (uint8_t)v[i];
    return 13 + 2 * (size_t)q;
}
static size_t f_write1(uint8_t *b, int addr, int v)
{
    mbap(b, g_tid++, 6, 1);
    uint8_t p[] = {6, (uint8_t)(addr >> 8), (uint8_t)addr, (uint8_t)(v >> 8), (uint8_t)v};
    memcpy(b + 7, p, 5);
    return 12;
}

/* The exception code of a reply (0 for a normal reply, -1 closed, -2 no reply). */
static int exc_of(int got, const uint8_t *rsp)
{
    if (got < 0)
        return -1;
    if (got == 0)
        return -2;
    return (rsp[7] & 0x80) ? rsp[8] : 0;
}

static int rd(int fd, int fc, int addr, int q, uint16_t *out)
{
    uint8_t req[12], rsp[300];
    f_read(req, fc, addr, q);
    int got = xfer(fd, req, 12, rsp), x = exc_of(got, rsp);
    if (x == 0 && out)
        for (int i = 0; i < q; i++)
            out[i] = (uint16_t)(rsp[9 + 2 * i] << 8 | rsp[10 + 2 * i]);
    return x;
}
static int wr(int fd, int addr, int q, const uint16_t *v)
{
    uint8_t req[300], rsp[300];
    size_t n = f_write(req, addr, q, v);
    return exc_of(xfer(fd, req, n, rsp), rsp);
}
static int cmd(int fd, int c, uint16_t seq, uint32_t a0, uint32_t a1)
{
    uint16_t v[6] = {(uint16_t)c, seq};
    regmap_put_u32(&v[2], a0);
    regmap_put_u32(&v[4], a1);
    return wr(fd, RM_CMD, 6, v);
}
static int chunk(int fd, uint16_t seq, const char *data, size_t n, int last)
{
    uint16_t regs[RM_CHUNK_N];
    int nr = regmap_chunk_encode(seq, (const uint8_t *)data, n, last, regs);
    return wr(fd, RM_CHUNK_ADDR, nr, regs);
}
static uint16_t stv(int a)
{
    uint16_t st[RM_ST_N];
    controller_status(C, st);
    return st[a - RM_ST_ADDR];
}
static uint32_t stv32(int a)
{
    uint16_t st[RM_ST_N];
    controller_status(C, st);
    return regmap_get_u32(&st[a - RM_ST_ADDR]);
}

/* COMMIT and START hand their parse / simulation to the worker (STATE BUSY): serve until it
 * is over; the state then. */
static int settle(void)
{
    double t0 = cnc_now();
    while (stv(RM_STATE) == RM_S_BUSY && cnc_now() - t0 < 60)
        controller_poll(C, 1);
    return stv(RM_STATE);
}

/* The text of ERROR through the map (block ERR_TEXT, FC03). */
static int err_text(int fd, char *out)
{
    uint16_t t[RM_TXT_N];
    int x = rd(fd, 3, RM_TXT_ADDR, RM_TXT_N, t);
    for (int i = 0; i < RM_TXT_N; i++)
        out[2 * i] = (char)(t[i] >> 8), out[2 * i + 1] = (char)t[i];
    out[2 * RM_TXT_N] = 0;
    return x;
}

/* Status minus the registers a rejection may touch (diagnostics) and the clock. */
static void snap(uint16_t *s)
{
    controller_status(C, s);
    s[RM_LAST_REJECT - RM_ST_ADDR] = s[RM_REJECTS - RM_ST_ADDR] = 0;
    s[RM_HEARTBEAT - RM_ST_ADDR] = s[RM_LAST_CMD_RES - RM_ST_ADDR] = 0;
    s[RM_JOB_MS - RM_ST_ADDR] = 0;
}
#define UNCHANGED(what)                                                                          \
    do {                                                                                         \
        uint16_t s1_[RM_ST_N];                                                                   \
        snap(s1_);                                                                               \
        CHECK(memcmp(s0, s1_, sizeof s1_) == 0, "%s changed the status", what);                  \
    } while (0)

static controller_t *open_ctl(int frame_ms, int idle_ms, uint32_t buf, double drain, int maxc)
{
    controller_opts_t o;
    controller_opts_default(&o);
    o.frame_timeout_ms = frame_ms;
    o.idle_timeout_ms = idle_ms;
    o.buf_cap = buf;
    o.drain_rate = drain;
    o.max_conn = maxc;
    o.speed = 1000;
    controller_t *c = NULL;
    controller_open(&o, &c);
    return c;
}

static void test_crc(void)
{
    /* published check values of the CRC catalogue (reveng): CRC-32/ISO-HDLC and CRC-16/MODBUS */
    CHECK(regmap_crc32(0, "123456789", 9) == 0xCBF43926u, "crc32 %08x", regmap_crc32(0, "123456789", 9));
    CHECK(regmap_crc32(regmap_crc32(0, "1234", 4), "56789", 5) == 0xCBF43926u, "crc32 continued");
    CHECK(regmap_crc16(0xFFFF, "123456789", 9) == 0x4B37, "crc16 %04x", regmap_crc16(0xFFFF, "123456789", 9));
    CHECK(regmap_crc32(0, "", 0) == 0, "crc32 of nothing");
    uint16_t r[8];
    CHECK(regmap_chunk_encode(7, (const uint8_t *)"abc", 3, 1, r) == 6, "4 + ceil(3/2) registers");
    CHECK(r[0] == 7 && r[1] == 3 && r[3] == 1 && r[4] == 0x6162 && r[5] == 0x6300, "packing hi-lo");
    uint8_t h[9] = {0, 7, 0, 3, 0, 1, 'a', 'b', 'c'};
    CHECK(r[2] == regmap_crc16(0xFFFF, h, 9), "chunk crc over seq,len,flags,payload");
    CHECK(regmap_chunk_encode(1, (const uint8_t *)"x", 0, 0, r) < 0, "0-byte chunk refused");
    CHECK(regmap_seq_next(65535) == 1 && regmap_seq_next(0) == 1 && regmap_seq_next(41) == 42, "seq wrap");
    uint16_t w[2];
    regmap_put_u32(w, 0x12345678u);
    CHECK(w[0] == 0x1234 && w[1] == 0x5678 && regmap_get_u32(w) == 0x12345678u, "high word first");
}

/* The no-stock simulator options the controller uses by default (controller.h). */
static void point_stock(sim_opts_t *so)
{
    sim_opts_default(so);
    so->stock_mm[0] = so->stock_mm[1] = so->stock_mm[2] = 1e-3;
    so->res = 8;
}

/* The run replays the simulator's timeline: closed-form times on the built-in machine (rapid
 * 10000 mm/min; it starts homed at Z 500, the top of its Z travel). */
static void test_runner(void)
{
    const char *p = "G21 G90\nG0 Z0\nG1 X30 F600\nG0 X0\nG20\nG1 Y1 F10\nG4 P2\nM0\n"
                    "G21 G91 G1 Z-2 F60\nM2\n";
    sim_opts_t so;
    point_stock(&so);
    gcode_opts_t go;
    sim_gcode_opts(&so, &go);
    gc_prog_t gp;
    sim_result_t sr;
    memset(&sr, 0, sizeof sr);
    CHECK(gcode_parse(p, strlen(p), "t.nc", &go, &gp) == 0, "parse: %s", cnc_last_error());
    CHECK(sim_run(&gp, &so, &sr) == 0 && sr.n_errors == 0, "simulate: %d errors", sr.n_errors);
    /* G0 Z0: 500 mm at 10000 mm/min = 3 s; G1 X30 F600: 3 s; G0 X0: 0.18 s; G20 G1 Y1 F10:
     * 25.4 mm at 254 mm/min = 6 s; G4 P2; G91 Z-2 at 60 mm/min: 2 s */
    CHECK_NEAR(sr.cycle_s, 16.18, 1e-9, "cycle time");
    CHECK(sr.n_timeline == gp.n && sr.move_end_s[gp.n - 1] == sr.cycle_s, "timeline ends at cycle_s");
    runner_t r;
    double home[5] = {0, 0, 500, 0, 0};
    runner_init(&r, &gp, sr.move_end_s, home);
    CHECK(runner_advance(&r, 1.5) == RUN_ACTIVE && r.line == 2, "line %u", r.line);
    CHECK_NEAR(r.pos[2], 250, 1e-9, "half way down the G0");
    CHECK(runner_advance(&r, 3.0) == RUN_ACTIVE && r.line == 3, "line %u", r.line);
    CHECK_NEAR(r.pos[0], 15, 1e-9, "G1 X30 half way after 1.5 s");
    CHECK(runner_advance(&r, 1.59) == RUN_ACTIVE && r.line == 4, "G0 X0: line %u", r.line);
    CHECK_NEAR(r.pos[0], 15, 1e-9, "G0 X0 half way after 0.09 s");
    CHECK(runner_advance(&r, 3.09) == RUN_ACTIVE && r.line == 6, "inch move: line %u", r.line);
    CHECK_NEAR(r.pos[1], 12.7, 1e-9, "half an inch");
    CHECK(runner_advance(&r, 4.0) == RUN_ACTIVE && r.line == 7, "in the dwell: line %u", r.line);
    CHECK(runner_advance(&r, 1.1) == RUN_PAUSED && r.line == 8, "M0 pauses at line 8 (%u)", r.line);
    r.status = RUN_ACTIVE; /* RESUME */
    CHECK(runner_advance(&r, 1.0) == RUN_ACTIVE && r.line == 9, "incremental move: line %u", r.line);
    CHECK_NEAR(r.pos[2], -1, 1e-9, "G91 Z-2 half way");
    CHECK(runner_advance(&r, 5) == RUN_DONE && r.line == 10, "M2 ends at line 10 (%u)", r.line);
    CHECK_NEAR(r.pos[1], 25.4, 1e-9, "final Y");
    CHECK_NEAR(r.pos[2], -2, 1e-9, "final Z");
    /* a finding at line 6 stops the run there */
    runner_init(&r, &gp, sr.move_end_s, home);
    r.stop_line = 6;
    r.stop_err = RM_E_LIMIT;
    CHECK(runner_advance(&r, 100) == RUN_ERROR && r.line == 6, "stopped at line %u", r.line);
    CHECK_NEAR(r.pos[0], 0, 1e-9, "at the end of line 4");
    sim_free(&sr);
    gcode_free(&gp);
    /* arcs are followed along the arc: G3 half circle of radius 10 at F600 takes 10π/600 min */
    p = "G0 Z0\nG1 X10 F600\nG3 X-10 Y0 I-10 J0\nM2\n";
    CHECK(gcode_parse(p, strlen(p), "arc.nc", &go, &gp) == 0, "parse arc: %s", cnc_last_error());
    CHECK(sim_run(&gp, &so, &sr) == 0, "simulate the arc");
    CHECK_NEAR(sr.cycle_s, 3 + 1 + M_PI, 1e-9, "arc cycle time");
    runner_init(&r, &gp, sr.move_end_s, home);
    runner_advance(&r, 4 + M_PI / 2);
    CHECK(r.line == 3, "on the arc");
    CHECK_NEAR(r.pos[0], 0, 1e-9, "arc X at a quarter turn");
    CHECK_NEAR(r.pos[1], 10, 1e-9, "arc Y at a quarter turn");
    sim_free(&sr);
    gcode_free(&gp);
}

/* Upload a whole program on fd with CMD_SEQ from *seq (BEGIN, chunks, COMMIT); 0 when all went
 * through. */
static int upload_all(int fd, uint16_t *seq, const char *p)
{
    size_t n = strlen(p);
    int bad = cmd(fd, RM_C_BEGIN, ++*seq, (uint32_t)n, regmap_crc32(0, p, n));
    uint16_t s = 0;
    for (size_t off = 0; off < n && !bad; off += RM_CHUNK_BYTES) {
        size_t k = n - off < RM_CHUNK_BYTES ? n - off : RM_CHUNK_BYTES;
        bad = chunk(fd, ++s, p + off, k, off + k == n);
    }
    return bad ? bad : cmd(fd, RM_C_COMMIT, ++*seq, 0, 0);
}

/* Programs run through the simulator: a parse error at COMMIT and a crash finding
 * end in ERROR at their lines; a good program reaches DONE at the simulator's cycle time. */
static void test_sim_runs(void)
{
    sim_opts_t so;
    sim_opts_default(&so);
    so.stock_mm[0] = 60, so.stock_mm[1] = 40, so.stock_mm[2] = 20;
    so.res = 64;
    controller_opts_t o;
    controller_opts_default(&o);
    o.speed = 100; /* 0.12 s per run: fast, yet 10 ms resolve 1 s of machine time */
    o.sim = &so;
    CHECK(controller_open(&o, &C) == 0, "open: %s", cnc_last_error());
    int a = client();
    uint16_t seq = 0, caps[RM_INFO_N];
    CHECK(rd(a, 3, 0, RM_INFO_N, caps) == 0 && (caps[RM_CAPS] & RM_CAP_SIM), "CAPS: simulator");
    /* line 3 has a G0 and a G1 (one modal group): refused at COMMIT, line 3 */
    CHECK(upload_all(a, &seq, "G21 G90\nG0 Z5\nG0 G1 X1\nM2\n") == 0, "upload (parse error)");
    settle();
    CHECK(stv(RM_STATE) == RM_S_ERROR && stv(RM_ERROR) == RM_E_PARSE && stv32(RM_CUR_LINE) == 3,
          "parse error: state %d error %d line %u", stv(RM_STATE), stv(RM_ERROR), stv32(RM_CUR_LINE));
    CHECK(strstr(controller_error_text(C), "program:3:") != NULL, "message: %s", controller_error_text(C));
    char txt[2 * RM_TXT_N + 1];
    CHECK(err_text(a, txt) == 0 && !strncmp(txt, controller_error_text(C), 2 * RM_TXT_N - 1),
          "ERR_TEXT over the map: '%s'", txt);
    CHECK(cmd(a, RM_C_START, ++seq, 0, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_STATE, "no START in ERROR");
    CHECK(cmd(a, RM_C_CLEAR, seq, 0, 0) == 0 && stv(RM_STATE) == RM_S_IDLE, "CLEAR");
    /* a rapid plunge into the stock at line 11 (the same program as tests/cli/modbus.sh) */
    const char *crash = "(T1 mill D6.000 L50.000)\nG21 G90\nG53 G0 Z0\nT1 M6\nM3 S10000\n"
                        "G0 X0 Y0 Z5\nG1 Z-2 F300\nG1 X10 F600\nG0 Z5\nG0 X-20\nG0 Z-3\nG0 Z5\nM30\n";
    CHECK(upload_all(a, &seq, crash) == 0 && settle() == RM_S_LOADED, "upload (crash)");
    CHECK(cmd(a, RM_C_START, ++seq, 0, 0) == 0 && settle() == RM_S_RUNNING, "START (crash)");
    for (int i = 0; i < 500 && stv(RM_STATE) == RM_S_RUNNING; i++)
        controller_poll(C, 2);
    CHECK(stv(RM_STATE) == RM_S_ERROR && stv(RM_ERROR) == RM_E_CRASH && stv32(RM_CUR_LINE) == 11,
          "crash: state %d error %d line %u", stv(RM_STATE), stv(RM_ERROR), stv32(RM_CUR_LINE));
    CHECK(strstr(controller_error_text(C), "rapid-in-material") != NULL, "crash text: %s",
          controller_error_text(C));
    /* stopped before line 11: at the end of line 10, X-20 Y0 Z5 */
    CHECK((int32_t)stv32(RM_POS) == -20000 && (int32_t)stv32(RM_POS + 4) == 5000, "crash position");
    CHECK(cmd(a, RM_C_CLEAR, ++seq, 0, 0) == 0, "CLEAR after the crash");
    /* the same program lifted at line 11 is good: DONE at M30 (line 13) after its cycle time,
     * 500 mm + 495 mm rapids at 10000 mm/min ... computed in closed form below */
    const char *good = "(T1 mill D6.000 L50.000)\nG21 G90\nG53 G0 Z0\nT1 M6\nM3 S10000\n"
                       "G0 X0 Y0 Z5\nG1 Z-2 F300\nG1 X10 F600\nG0 Z5\nG0 X-20\nG0 Z3\nG0 Z5\nM30\n";
    /* rapids: Z500 -> 0 (G53 Z0 is the top: 0 mm), to (0,0,5) from (0,0,500): 495 mm, Z-2 -> 5:
     * 7, X10 -> -20: 30, Z5 -> 3 -> 5: 4; 536 mm at 10000 mm/min = 3.216 s. Feeds: 7 mm at 300
     * = 1.4 s, 10 mm at 600 = 1 s. Tool change 6 s. */
    const double cycle = 536.0 / 10000 * 60 + 1.4 + 1.0 + 6.0;
    CHECK(upload_all(a, &seq, good) == 0 && settle() == RM_S_LOADED, "upload (good)");
    double t0 = cnc_now();
    CHECK(cmd(a, RM_C_START, ++seq, 0, 0) == 0 && settle() == RM_S_RUNNING, "START (good)");
    double t_sim = cnc_now() - t0; /* START simulates the program, then the clock starts */
    for (int i = 0; i < 5000 && stv(RM_STATE) == RM_S_RUNNING; i++)
        controller_poll(C, 1);
    double took = cnc_now() - t0;
    CHECK(stv(RM_STATE) == RM_S_DONE && stv32(RM_CUR_LINE) == 13, "DONE: state %d line %u",
          stv(RM_STATE), stv32(RM_CUR_LINE));
    /* 116 ms at 100x: never faster; at most the START round trip (with the simulation) plus
     * a few 1 ms polls later */
    CHECK(took >= cycle / 100 - 1e-3 && took < cycle / 100 + t_sim + 0.02,
          "ran %.4f s for %.4f s (START took %.4f s)", took, cycle / 100, t_sim);
    CHECK((int32_t)stv32(RM_POS) == -20000 && (int32_t)stv32(RM_POS + 4) == 5000, "final position");
    close(a);
    controller_close(C);
    C = NULL;
}

/* A long but legal program: n drilling cycles of 110 pecks each (334 moves a line), so the
 * parse takes a while (about 0.45 s per million moves at -O2) without a big upload. */
static char *long_program(int n, size_t *len)
{
    size_t cap = (size_t)n * 48 + 64, m = 0;
    char *t = malloc(cap);
    if (!t)
        return NULL;
    m += (size_t)snprintf(t + m, cap - m, "G21 G90 G0 Z5\n");
    for (int i = 0; i < n; i++)
        m += (size_t)snprintf(t + m, cap - m, "G83 X%d Y%d Z-10 R1 Q0.1 F100\n", i % 50, i % 37);
    m += (size_t)snprintf(t + m, cap - m, "G80\nM2\n");
    *len = m;
    return t;
}

/* Send the m bytes of req, k write-multiple frames, in one go (pipelined), polling the
 * controller while its k 12-byte replies come into rsp (cap bytes), for at most timeout seconds.
 * Returns how many of the k frames were not acknowledged (function 0x10 in their reply). */
static size_t pipeline(int fd, const uint8_t *req, size_t m, size_t k, uint8_t *rsp, size_t cap,
                       double timeout)
{
    size_t sent = 0, have = 0, bad = 0;
    double t0 = cnc_now();
    while ((sent < m || have < 12 * k) && cnc_now() - t0 < timeout) {
        ssize_t w = sent < m ? send(fd, req + sent, m - sent, 0) : 0;
        if (w > 0)
            sent += (size_t)w;
        controller_poll(C, 0);
        ssize_t r = recv(fd, rsp + have, cap - have, 0);
        if (r > 0)
            have += (size_t)r;
    }
    for (size_t i = 0; i < k; i++)
        bad += have < 12 * k || rsp[12 * i + 7] != 0x10;
    return bad;
}

/* Upload text on fd (BEGIN and all chunks, pipelined 32 at a time), without COMMIT. */
static int upload_text(int fd, uint16_t *seq, const char *t, size_t n)
{
    if (cmd(fd, RM_C_BEGIN, ++*seq, (uint32_t)n, regmap_crc32(0, t, n)))
        return -1;
    uint16_t s = 0;
    for (size_t off = 0; off < n;) {
        uint8_t req[32 * 260], rsp[32 * 12 + 300];
        size_t m = 0, k = 0, end = off;
        for (; k < 32 && end < n; k++) {
            uint16_t r[RM_CHUNK_N];
            size_t len = n - end < RM_CHUNK_BYTES ? n - end : RM_CHUNK_BYTES;
            int nr = regmap_chunk_encode(++s, (const uint8_t *)t + end, len, end + len == n, r);
            m += f_write(req + m, RM_CHUNK_ADDR, nr, r);
            end += len;
        }
        if (pipeline(fd, req, m, k, rsp, sizeof rsp, 5))
            return -1;
        off = end;
    }
    return 0;
}

/* One request, timed: the exception (0: a normal reply) and *ms from send to reply. */
static int timed(int fd, const uint8_t *req, size_t n, uint8_t *rsp, double *ms)
{
    double t0 = cnc_now();
    int x = exc_of(xfer_wait(fd, req, n, rsp, 1000), rsp);
    *ms = (cnc_now() - t0) * 1000;
    return x;
}

/* COMMIT's parse and START's simulation run in the worker. While a long program is
 * parsed the loop answers status reads and a STOP within 100 ms; COMMIT, BEGIN and START are
 * busy (06, LAST_REJECT 25) while a job runs, also a voided one; STOP voids it; the wall-clock
 * limit and the move cap end in ERROR 26; a parse error names its line in ERR_TEXT. */
static void test_job(void)
{
    controller_opts_t o;
    controller_opts_default(&o);
    o.speed = 1000;
    CHECK(controller_open(&o, &C) == 0, "open: %s", cnc_last_error());
    int a = client(), b = client();
    uint16_t seq = 0, info[RM_INFO_N];
    CHECK(rd(a, 3, 0, RM_INFO_N, info) == 0 && (info[RM_CAPS] & RM_CAP_JOB) &&
              regmap_get_u32(&info[RM_JOB_LIMIT]) == 30000 &&
              regmap_get_u32(&info[RM_MAX_MOVES]) == 2000000, "INFO: JOB cap, limits");
    size_t n;
    char *prog = long_program(3000, &n); /* ~1 M moves, 90 kB */
    CHECK(prog && upload_text(a, &seq, prog, n) == 0, "upload %zu bytes", n);
    uint8_t req[300], rsp[300];
    double ms, worst_read = 0;
    size_t m = f_write(req, RM_CMD, 2, (uint16_t[]){RM_C_COMMIT, ++seq});
    double t_commit = cnc_now();
    CHECK(timed(a, req, m, rsp, &ms) == 0 && ms < 100, "COMMIT answered in %.1f ms", ms);
    CHECK(stv(RM_STATE) == RM_S_BUSY && stv(RM_JOB) == RM_J_PARSE, "BUSY parsing (state %d)",
          stv(RM_STATE));
    /* status reads, 10 ms apart, from another connection, while the parse runs */
    int busy_reads = 0;
    for (int i = 0; i < 10; i++) {
        double t0 = cnc_now();
        while (cnc_now() - t0 < 0.01)
            controller_poll(C, 1);
        f_read(req, 3, RM_ST_ADDR, RM_ST_N);
        int x = timed(b, req, 12, rsp, &ms);
        CHECK(x == 0, "status read %d: exception %d", i, x);
        worst_read = ms > worst_read ? ms : worst_read;
        int st = rsp[9] << 8 | rsp[10], job = rsp[9 + 2 * (RM_JOB - RM_ST_ADDR)] << 8 |
                                                   rsp[10 + 2 * (RM_JOB - RM_ST_ADDR)];
        busy_reads += st == RM_S_BUSY && job == RM_J_PARSE;
    }
    CHECK(worst_read < 100, "status reads during the parse: worst %.1f ms", worst_read);
    CHECK(busy_reads == 10, "the parse was running for every read (%d of 10): make the program "
          "longer for this machine", busy_reads);
    CHECK(cmd(b, RM_C_COMMIT, ++seq, 0, 0) == 6 && stv(RM_LAST_REJECT) == RM_E_JOB, "COMMIT while BUSY: 06");
    CHECK(cmd(b, RM_C_BEGIN, seq, 10, 0) == 6 && stv(RM_LAST_REJECT) == RM_E_JOB, "BEGIN while BUSY: 06");
    CHECK(cmd(b, RM_C_CLEAR, seq, 0, 0) == 6, "CLEAR while BUSY: 06");
    CHECK(cmd(b, RM_C_PAUSE, seq, 0, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_STATE, "PAUSE while BUSY: 03");
    m = f_write1(req, RM_CMD, RM_C_STOP);
    int x = timed(b, req, m, rsp, &ms);
    double stop_ms = ms;
    CHECK(x == 0 && ms < 100 && stv(RM_STATE) == RM_S_STOPPED, "FC06 STOP answered in %.1f ms, "
          "state %d", ms, stv(RM_STATE));
    CHECK(stv(RM_JOB) == RM_J_PARSE, "the voided parse is still finishing in the background");
    CHECK(cmd(b, RM_C_START, ++seq, 0, 0) == 6 && stv(RM_LAST_REJECT) == RM_E_JOB, "START while it does: 06");
    printf("job: COMMIT of %zu bytes; status reads during the parse: worst %.3f ms; STOP %.3f ms\n",
           n, worst_read, stop_ms);
    while (stv(RM_JOB) != RM_J_NONE && cnc_now() - t_commit < 60)
        controller_poll(C, 5);
    printf("job: the parse took %.2f s\n", cnc_now() - t_commit);
    CHECK(stv(RM_STATE) == RM_S_STOPPED, "the void result changed nothing (state %d)", stv(RM_STATE));
    /* STOPPED with no parse: START parses and simulates, then runs */
    CHECK(cmd(b, RM_C_START, ++seq, 0, 0) == 0 && stv(RM_STATE) == RM_S_BUSY &&
              stv(RM_JOB) == RM_J_SIMULATE, "START: BUSY simulating");
    f_read(req, 4, 0, RM_ST_N);
    CHECK(timed(a, req, 12, rsp, &ms) == 0 && ms < 100, "FC04 read while simulating: %.1f ms", ms);
    CHECK(settle() == RM_S_RUNNING, "RUNNING after the simulation (state %d)", stv(RM_STATE));
    CHECK(cmd(b, RM_C_STOP, ++seq, 0, 0) == 0 && stv(RM_STATE) == RM_S_STOPPED, "STOP the run");
    CHECK(cmd(b, RM_C_CLEAR, ++seq, 0, 0) == 0 && stv(RM_STATE) == RM_S_IDLE && stv32(RM_BYTES_RX) == 0,
          "CLEAR from STOPPED forgets the program");
    /* a syntax error on line 3: ERROR 16 at line 3, the parser's reason in ERR_TEXT */
    CHECK(upload_all(a, &seq, "G21 G90\nG0 Z5\nG1 X1 X2 F100\nM2\n") == 0 && settle() == RM_S_ERROR &&
              stv(RM_ERROR) == RM_E_PARSE && stv32(RM_CUR_LINE) == 3, "line 3 (state %d error %d line %u)",
          stv(RM_STATE), stv(RM_ERROR), stv32(RM_CUR_LINE));
    char txt[2 * RM_TXT_N + 1];
    CHECK(err_text(b, txt) == 0 && !strncmp(txt, "program:3: ", 11), "ERR_TEXT '%s'", txt);
    CHECK(cmd(a, RM_C_CLEAR, ++seq, 0, 0) == 0, "CLEAR");
    close(a);
    close(b);
    controller_close(C);

    /* the wall-clock limit: ERROR 26 at 50 ms; the job goes on, COMMIT is busy until it ends */
    o.job_limit_ms = 50;
    CHECK(controller_open(&o, &C) == 0, "open: %s", cnc_last_error());
    a = client();
    seq = 0;
    CHECK(upload_text(a, &seq, prog, n) == 0, "upload");
    double t0 = cnc_now(); /* the job's clock starts inside the COMMIT */
    CHECK(cmd(a, RM_C_COMMIT, ++seq, 0, 0) == 0, "COMMIT");
    int s = settle();
    double took = cnc_now() - t0;
    CHECK(s == RM_S_ERROR && stv(RM_ERROR) == RM_E_BOUND && took >= 0.045 && took < 0.2,
          "ERROR 26 after %.3f s (state %d error %d)", took, s, stv(RM_ERROR));
    CHECK(strstr(controller_error_text(C), "--job-limit") != NULL, "text: %s", controller_error_text(C));
    CHECK(stv(RM_JOB) == RM_J_PARSE, "the parse is still running");
    CHECK(cmd(a, RM_C_CLEAR, ++seq, 0, 0) == 0 && stv(RM_STATE) == RM_S_IDLE, "CLEAR");
    CHECK(upload_all(a, &seq, "G0 X1\nM2\n") == 6 && stv(RM_LAST_REJECT) == RM_E_JOB,
          "a new upload: COMMIT busy while the old parse finishes");
    while (stv(RM_JOB) != RM_J_NONE && cnc_now() - t0 < 60)
        controller_poll(C, 5);
    CHECK(cmd(a, RM_C_COMMIT, seq, 0, 0) == 0 && settle() == RM_S_LOADED, "then COMMIT goes through");
    /* close with a job running: controller_close waits for it */
    CHECK(upload_text(a, &seq, prog, n) == 0 && cmd(a, RM_C_COMMIT, ++seq, 0, 0) == 0 &&
              stv(RM_STATE) == RM_S_BUSY, "COMMIT again");
    close(a);
    controller_close(C);

    /* the move cap: 4 cycles of 334 moves are over 1000, refused before any simulation */
    o.job_limit_ms = 30000;
    o.max_moves = 1000;
    CHECK(controller_open(&o, &C) == 0, "open: %s", cnc_last_error());
    a = client();
    seq = 0;
    char *small = long_program(2, &n);
    CHECK(upload_text(a, &seq, small, n) == 0 && cmd(a, RM_C_COMMIT, ++seq, 0, 0) == 0 &&
              settle() == RM_S_LOADED, "669 moves: LOADED (state %d)", stv(RM_STATE));
    free(small);
    small = long_program(4, &n);
    CHECK(upload_text(a, &seq, small, n) == 0 && cmd(a, RM_C_COMMIT, ++seq, 0, 0) == 0 &&
              settle() == RM_S_ERROR && stv(RM_ERROR) == RM_E_BOUND, "1337 moves: ERROR 26 (state %d)",
          stv(RM_STATE));
    CHECK(strstr(controller_error_text(C), "--max-moves") != NULL, "text: %s", controller_error_text(C));
    free(small);
    free(prog);
    close(a);
    controller_close(C);
    C = NULL;
}

static void test_upload_rules(void)
{
    C = open_ctl(200, 60000, 8192, 0, 8);
    int a = client(), b = client();
    uint16_t v[RM_INFO_N], s0[RM_ST_N];
    CHECK(rd(a, 3, 0, RM_INFO_N, v) == 0 && v[RM_MAGIC] == 0x474D && v[RM_PROTO_VER] == 1 &&
              v[RM_MAX_CHUNK] == 232 && regmap_get_u32(&v[RM_BUF_CAP]) == 8192, "info block");
    CHECK(rd(a, 4, 0, RM_ST_N, NULL) == 0 && rd(a, 3, RM_ST_ADDR, RM_ST_N, NULL) == 0, "status via 03 and 04");
    /* G1 Z-1 at F1 takes 60 s: 60 ms at 1000x, so PAUSE and STOP find it running */
    const char *prog = "G21 G90\nG0 X1 Y2\nG1 Z-1 F1\nM2\n";
    size_t n = strlen(prog);
    uint32_t crc = regmap_crc32(0, prog, n);
    /* chunks and COMMIT before BEGIN */
    snap(s0);
    CHECK(chunk(a, 1, prog, 8, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_STATE, "chunk in IDLE");
    CHECK(cmd(a, RM_C_COMMIT, 1, 0, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_STATE, "COMMIT in IDLE");
    CHECK(cmd(a, RM_C_START, 1, 0, 0) == 3, "START in IDLE");
    CHECK(cmd(a, 99, 1, 0, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_CMD, "undefined CMD");
    CHECK(cmd(a, RM_C_BEGIN, 1, 0, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_SIZE, "BEGIN length 0");
    CHECK(cmd(a, RM_C_BEGIN, 1, 5u << 20, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_SIZE, "BEGIN above max");
    CHECK(cmd(a, RM_C_BEGIN, 0, 10, 0) == 3, "CMD_SEQ 0");
    UNCHANGED("rejected commands in IDLE");
    CHECK(cmd(a, RM_C_BEGIN, 1, (uint32_t)n, crc) == 0 && stv(RM_STATE) == RM_S_RECEIVING, "BEGIN");
    CHECK(stv32(RM_UPLOAD_LEN) == n && stv32(RM_UPLOAD_CRC) == crc && stv(RM_OWNED) == 1, "announced");
    CHECK(cmd(a, RM_C_BEGIN, 1, (uint32_t)n, crc) == 0 && stv(RM_LAST_CMD_SEQ) == 1, "repeated CMD_SEQ acked");
    CHECK(cmd(a, RM_C_START, 2, 0, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_STATE, "START while RECEIVING");
    CHECK(chunk(a, 1, prog, 8, 0) == 0 && stv32(RM_BYTES_RX) == 8 && stv(RM_ACK_SEQ) == 1, "chunk 1");
    snap(s0);
    CHECK(chunk(a, 1, prog, 8, 0) == 0, "duplicate chunk 1 acknowledged");
    UNCHANGED("a duplicate chunk");
    CHECK(chunk(a, 1, prog + 1, 8, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_SEQ, "seq 1 again, other bytes");
    CHECK(chunk(a, 3, prog + 8, 8, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_SEQ, "sequence gap");
    uint16_t r[RM_CHUNK_N];
    int nr = regmap_chunk_encode(2, (const uint8_t *)prog + 8, 8, 0, r);
    r[2] ^= 1;
    CHECK(wr(a, RM_CHUNK_ADDR, nr, r) == 3 && stv(RM_LAST_REJECT) == RM_E_CRC, "bad chunk CRC");
    r[2] ^= 1;
    r[1] = 0;
    CHECK(wr(a, RM_CHUNK_ADDR, nr, r) == 3 && stv(RM_LAST_REJECT) == RM_E_LEN, "LEN 0");
    r[1] = 233;
    CHECK(wr(a, RM_CHUNK_ADDR, nr, r) == 3 && stv(RM_LAST_REJECT) == RM_E_LEN, "LEN 233");
    r[1] = 12;
    CHECK(wr(a, RM_CHUNK_ADDR, nr, r) == 3 && stv(RM_LAST_REJECT) == RM_E_LEN, "LEN > registers");
    r[1] = 8;
    r[3] = 4;
    CHECK(wr(a, RM_CHUNK_ADDR, nr, r) == 3 && stv(RM_LAST_REJECT) == RM_E_FLAGS, "undefined flag");
    r[3] = 0;
    CHECK(wr(a, RM_CHUNK_ADDR + 1, nr - 1, r + 1) == 2, "chunk not starting at 100");
    CHECK(wr(a, 210, 20, r) == 2, "FC16 straddling 219/220");
    CHECK(wr(a, 290, 20, r) == 2, "FC16 straddling 299/300");
    CHECK(wr(a, RM_ST_ADDR, 2, r) == 2, "FC16 to status");
    CHECK(wr(a, 0, 2, r) == 2, "FC16 to the info block");
    CHECK(chunk(b, 2, prog + 8, 8, 0) == 6 && stv(RM_LAST_REJECT) == RM_E_OWNER, "another connection: busy");
    CHECK(stv(RM_REJECTS) >= 10, "rejects counted");
    UNCHANGED("rejected chunks");
    CHECK(chunk(a, 2, prog + 8, n - 8, 0) == 0, "chunk 2 (the rest)");
    CHECK(chunk(a, 3, "x", 1, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_LEN, "beyond UPLOAD_LEN");
    /* the owner leaves: b adopts the upload (resume after a client restart) */
    close(a);
    for (int i = 0; i < 5; i++)
        controller_poll(C, 1);
    CHECK(stv(RM_OWNED) == 0 && stv(RM_STATE) == RM_S_RECEIVING, "upload survives its owner");
    CHECK(chunk(b, 2, prog + 8, n - 8, 0) == 0 && stv(RM_OWNED) == 1, "duplicate adopts the upload");
    CHECK(cmd(b, RM_C_COMMIT, 2, 0, 0) == 0 && settle() == RM_S_LOADED, "COMMIT");
    CHECK(stv32(RM_PROG_CRC) == crc && stv32(RM_TOTAL_LINES) == 4, "program CRC and lines");
    size_t pn;
    const uint8_t *pp = controller_program(C, &pn);
    CHECK(pn == n && memcmp(pp, prog, n) == 0, "the stored program is the text");
    /* commands by state */
    CHECK(cmd(b, RM_C_RESUME, 3, 0, 0) == 3, "RESUME while LOADED");
    CHECK(cmd(b, RM_C_START, 3, 0, 0) == 0 && settle() == RM_S_RUNNING, "START");
    CHECK(cmd(b, RM_C_BEGIN, 4, 10, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_STATE, "BEGIN while RUNNING");
    CHECK(cmd(b, RM_C_STOP, 3, 0, 0) == 3, "another command reusing CMD_SEQ 3");
    uint8_t req[16], rsp[300];
    CHECK(exc_of(xfer(b, req, f_write1(req, RM_CMD, RM_C_PAUSE), rsp), rsp) == 0 &&
              stv(RM_STATE) == RM_S_PAUSED, "FC06 PAUSE");
    CHECK(exc_of(xfer(b, req, f_write1(req, RM_CMD, RM_C_START), rsp), rsp) == 3, "FC06 START refused");
    CHECK(exc_of(xfer(b, req, f_write1(req, RM_CMD, RM_C_STOP), rsp), rsp) == 0 &&
              stv(RM_STATE) == RM_S_STOPPED, "FC06 STOP");
    CHECK(exc_of(xfer(b, req, f_write1(req, RM_ST_ADDR, 1), rsp), rsp) == 2, "FC06 to status");
    CHECK(exc_of(xfer(b, req, f_write1(req, 0, 1), rsp), rsp) == 2, "FC06 to MAGIC");
    CHECK(cmd(b, RM_C_START, 4, 0, 0) == 0, "START again after STOP");
    for (int i = 0; i < 200 && stv(RM_STATE) == RM_S_RUNNING; i++)
        controller_poll(C, 2);
    CHECK(stv(RM_STATE) == RM_S_DONE && stv32(RM_CUR_LINE) == 4, "DONE at line 4 (state %d)", stv(RM_STATE));
    CHECK((int32_t)stv32(RM_POS) == 1000 && (int32_t)stv32(RM_POS + 2) == 2000 &&
              (int32_t)stv32(RM_POS + 4) == -1000, "position in um");
    CHECK(cmd(b, RM_C_START, 4, 0, 0) == 0 && stv(RM_STATE) == RM_S_DONE, "repeated START seq: no re-run");
    /* COMMIT with a wrong CRC-32, COMMIT early, then ABORT */
    CHECK(cmd(b, RM_C_BEGIN, 5, (uint32_t)n, crc ^ 1) == 0, "BEGIN with a wrong CRC");
    CHECK(chunk(b, 1, prog, 10, 0) == 0, "a first chunk");
    CHECK(cmd(b, RM_C_COMMIT, 6, 0, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_SHORT, "COMMIT early");
    CHECK(chunk(b, 2, prog + 10, n - 10, 1) == 0, "last chunk");
    snap(s0);
    CHECK(cmd(b, RM_C_COMMIT, 6, 0, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_PROG_CRC, "CRC-32 mismatch");
    UNCHANGED("a refused COMMIT");
    CHECK(cmd(b, RM_C_ABORT, 7, 0, 0) == 0 && stv(RM_STATE) == RM_S_IDLE, "ABORT");
    /* bytes and lines a controller refuses */
    CHECK(cmd(b, RM_C_BEGIN, 8, 400, 0) == 0, "BEGIN");
    CHECK(chunk(b, 1, "G0\0X1\n", 6, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_BYTE, "NUL byte");
    CHECK(chunk(b, 1, "G0 X\x7f\n", 6, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_BYTE, "DEL");
    CHECK(chunk(b, 1, "G0 X1\r\n", 7, 0) == 0, "CR LF accepted");
    /* UTF-8 (a BOM, a comment) is the parser's to judge at COMMIT, where it can name the line */
    const char *utf8 = "\xef\xbb\xbf(\xc3\x98" "6 Fr\xc3\xa4ser)\n";
    CHECK(chunk(b, 2, utf8, strlen(utf8), 0) == 0, "UTF-8 bytes accepted");
    char big[232];
    memset(big, 'X', sizeof big);
    CHECK(chunk(b, 3, big, 232, 0) == 0 && chunk(b, 4, big, 30, 0) == 3 && stv(RM_LAST_REJECT) == RM_E_LINE,
          "line over 256 bytes across chunks");
    close(b);
    controller_close(C);
}

static void test_wrap_and_pipeline(void)
{
    /* 65536 one-byte chunks: the sequence number passes 65535 -> 1. Frames go 64 at a time in one
     * send (pipelined: the controller must answer all of them in order). */
    C = open_ctl(500, 60000, 1 << 20, 0, 8);
    int a = client();
    const size_t n = 65537;
    char *text = malloc(n);
    for (size_t i = 0; i < n; i++)
        text[i] = i % 8 == 7 ? '\n' : "G0 X1 Y"[i % 8];
    CHECK(cmd(a, RM_C_BEGIN, 1, (uint32_t)n, regmap_crc32(0, text, n)) == 0, "BEGIN");
    uint16_t seq = 0;
    size_t off = 0, bad = 0;
    uint8_t req[64 * 23], rsp[64 * 12 + 300];
    while (off < n) {
        size_t m = 0, k = 0;
        for (; k < 64 && off + k < n; k++) {
            uint16_t r[5];
            seq = regmap_seq_next(seq);
            regmap_chunk_encode(seq, (const uint8_t *)text + off + k, 1, off + k + 1 == n, r);
            m += f_write(req + m, RM_CHUNK_ADDR, 5, r);
        }
        bad += pipeline(a, req, m, k, rsp, sizeof rsp, 2);
        off += k;
        if (seq == 65535)
            CHECK(stv(RM_ACK_SEQ) == 65535, "at 65535");
    }
    CHECK(bad == 0, "%zu chunks not acknowledged", bad);
    CHECK(stv(RM_ACK_SEQ) == 2, "wrapped: 65537 chunks end at seq 2 (%u)", stv(RM_ACK_SEQ));
    CHECK(cmd(a, RM_C_COMMIT, 2, 0, 0) == 0 && stv32(RM_PROG_CRC) == regmap_crc32(0, text, n), "COMMIT");
    free(text);
    close(a);
    controller_close(C);
}

static void test_backpressure(void)
{
    C = open_ctl(500, 60000, 300, 1.0, 8); /* 300-byte buffer drained at 1 byte/s: stays full */
    int a = client();
    char t[464];
    memset(t, 'G', sizeof t);
    t[231] = t[463] = '\n';
    CHECK(cmd(a, RM_C_BEGIN, 1, 464, regmap_crc32(0, t, 464)) == 0, "BEGIN");
    CHECK(chunk(a, 1, t, 232, 0) == 0 && stv32(RM_BUF_FREE) <= 68, "first chunk fills the buffer");
    uint16_t s0[RM_ST_N];
    snap(s0);
    CHECK(chunk(a, 2, t + 232, 232, 1) == 6 && stv(RM_LAST_REJECT) == RM_E_FULL, "busy when full");
    snap(s0); /* BUF_FREE drifts with the drain; compare right after */
    close(a);
    controller_close(C);
}

static void test_bad_input(void)
{
    C = open_ctl(100, 60000, 8192, 0, 4);
    uint8_t req[70000], rsp[300];
    int a = client();
    /* 1: MBAP length 0, 1, 0xFF, 0xFFFF on an FC03 -> close; 8 (2 bytes too many) -> 03 */
    uint16_t lens[] = {0, 1, 0xFF, 0xFFFF};
    for (int i = 0; i < 4; i++) {
        f_read(req, 3, 0, 1);
        req[4] = (uint8_t)(lens[i] >> 8), req[5] = (uint8_t)lens[i];
        CHECK(xfer(a, req, 12, rsp) == -1, "MBAP length %u: closed", lens[i]);
        close(a), a = client();
    }
    f_read(req, 3, 0, 1);
    req[5] = 8;
    CHECK(exc_of(xfer(a, req, 14, rsp), rsp) == 3, "MBAP length 8 on a 6-byte FC03: 03");
    /* 2: protocol id 0x1234 -> close */
    f_read(req, 3, 0, 1);
    req[2] = 0x12, req[3] = 0x34;
    CHECK(xfer(a, req, 12, rsp) == -1, "protocol id 0x1234: closed");
    close(a), a = client();
    /* 3: unit 0 and 255 answered, 42 ignored (no reply, connection kept) */
    int units[] = {0, 255, 42};
    for (int i = 0; i < 3; i++) {
        f_read(req, 3, 0, 1);
        req[6] = (uint8_t)units[i];
        int got = xfer_wait(a, req, 12, rsp, 60);
        CHECK(units[i] == 42 ? got == 0 : exc_of(got, rsp) == 0 && rsp[6] == units[i], "unit %d", units[i]);
    }
    CHECK(rd(a, 3, 0, 1, NULL) == 0, "served after the ignored unit");
    /* 7: FC03 qty 0 / 126 / 0xFFFF -> 03; 8: addr in a gap, wrap, straddle, chunk block -> 02 */
    CHECK(rd(a, 3, 0, 0, NULL) == 3 && rd(a, 3, 0, 126, NULL) == 3 && rd(a, 3, 0, 0xFFFF, NULL) == 3, "qty");
    CHECK(rd(a, 3, 50, 1, NULL) == 2 && rd(a, 3, 0xFFFF, 2, NULL) == 2 && rd(a, 3, 10, 10, NULL) == 2 &&
              rd(a, 3, RM_CHUNK_ADDR, 4, NULL) == 2 && rd(a, 3, 330, 10, NULL) == 2 &&
              rd(a, 4, 30, 10, NULL) == 2, "addresses");
    /* 10: FC16 qty 0, byte count != 2 qty -> 03 */
    uint16_t v[130] = {0};
    size_t m = f_write(req, RM_CMD, 2, v);
    req[12] = 5;
    CHECK(exc_of(xfer(a, req, m, rsp), rsp) == 3, "byte count 5 for 2 registers");
    m = f_write(req, RM_CMD, 0, v);
    CHECK(exc_of(xfer(a, req, m, rsp), rsp) == 3, "FC16 qty 0");
    /* 11: FC16 qty 124 (ADU 261): the MBAP length 255 is over 254 -> close */
    m = f_write(req, RM_CHUNK_ADDR, 124, v);
    CHECK(xfer(a, req, m, rsp) == -1, "FC16 qty 124: closed");
    close(a), a = client();
    /* 12: byte count larger than the bytes sent, then silence -> closed by the frame deadline */
    m = f_write(req, RM_CMD, 6, v);
    CHECK(xfer_wait(a, req, m - 4, rsp, 400) == -1, "truncated FC16: closed");
    close(a), a = client();
    /* 4: 7-byte header then silence; 3 bytes then silence -> closed */
    f_read(req, 3, 0, 1);
    CHECK(xfer_wait(a, req, 7, rsp, 400) == -1, "header only: closed");
    close(a), a = client();
    CHECK(xfer_wait(a, req, 3, rsp, 400) == -1, "3 bytes: closed");
    close(a), a = client();
    /* 5: split at every byte, 4 ms apart (48 ms < 100 ms) -> answered */
    f_read(req, 3, 0, 2);
    for (int i = 0; i < 11; i++) {
        CHECK(send(a, req + i, 1, 0) == 1, "send");
        double t0 = cnc_now();
        while (cnc_now() - t0 < 0.004)
            controller_poll(C, 1);
    }
    CHECK(exc_of(xfer(a, req + 11, 1, rsp), rsp) == 0, "frame split at every byte");
    /* 19: slowloris, one byte per 30 ms: the frame cannot finish within 100 ms -> closed */
    int slow = client(), gotc = 0;
    f_read(req, 3, 0, 2);
    for (int i = 0; i < 12 && !gotc; i++) {
        if (send(slow, req + i, 1, MSG_NOSIGNAL) != 1)
            gotc = 1;
        double t0 = cnc_now();
        while (cnc_now() - t0 < 0.03)
            controller_poll(C, 1);
        gotc |= recv(slow, rsp, sizeof rsp, 0) == 0;
    }
    CHECK(gotc, "slowloris closed by the frame deadline");
    close(slow);
    CHECK(rd(a, 3, 0, 1, NULL) == 0, "others served meanwhile");
    /* 6: three pipelined requests in one segment -> three replies in order */
    m = 0;
    uint16_t t1 = g_tid;
    for (int i = 0; i < 3; i++)
        m += f_read(req + m, 3, 0, 1 + i);
    {
        size_t off = 0, have = 0;
        while (off < m)
            off += (size_t)send(a, req + off, m - off, 0);
        double t0 = cnc_now();
        while (have < 11 + 13 + 15 && cnc_now() - t0 < 0.3) {
            controller_poll(C, 1);
            ssize_t r = recv(a, rsp + have, sizeof rsp - have, 0);
            if (r > 0)
                have += (size_t)r;
        }
        CHECK(have == 39 && (rsp[0] << 8 | rsp[1]) == t1 && (rsp[11] << 8 | rsp[12]) == t1 + 1 &&
                  (rsp[24] << 8 | rsp[25]) == t1 + 2, "pipelined: %zu bytes", have);
    }
    /* 13: FC23 write address in a gap (the CVE-2022-0367 shape), read qty 126, write qty 122 */
    uint8_t f23[] = {0, 9, 0, 0, 0, 15, 1, 0x17, 1, 0x2C, 0, 2, 0, 50, 0, 2, 4, 0, 1, 0, 2};
    CHECK(exc_of(xfer(a, f23, sizeof f23, rsp), rsp) == 2, "FC23 write below/between blocks");
    f23[10] = 0, f23[11] = 126, f23[12] = 0, f23[13] = 16;
    CHECK(exc_of(xfer(a, f23, sizeof f23, rsp), rsp) == 3, "FC23 read qty 126");
    f23[11] = 2, f23[15] = 122;
    CHECK(exc_of(xfer(a, f23, sizeof f23, rsp), rsp) == 3, "FC23 write qty 122");
    f23[15] = 2, f23[11] = 36, f23[9] = 0x2C; /* write CMD (NONE, seq 2)... read status */
    f23[17] = 0, f23[18] = 9; /* CMD = 9: undefined -> 03, no write */
    CHECK(exc_of(xfer(a, f23, sizeof f23, rsp), rsp) == 3, "FC23 with an undefined command");
    /* 14: unknown FCs with payload, then a valid FC03 in the same segment: 01, then answered */
    int fcs[] = {0x14, 0x15, 0x2B, 0x41, 0x7A, 0x07, 0x11, 0x01, 0x05};
    for (int i = 0; i < 9; i++) {
        mbap(req, 77, 6, 1);
        req[7] = (uint8_t)fcs[i], req[8] = 6, req[9] = 0, req[10] = 1, req[11] = 0, req[12] = 0;
        req[5] = 6;
        m = 12 + f_read(req + 12, 3, 0, 1);
        size_t off = 0, have = 0;
        while (off < m)
            off += (size_t)send(a, req + off, m - off, 0);
        double t0 = cnc_now();
        while (have < 9 + 11 && cnc_now() - t0 < 0.3) {
            controller_poll(C, 1);
            ssize_t r = recv(a, rsp + have, sizeof rsp - have, 0);
            if (r > 0)
                have += (size_t)r;
        }
        CHECK(have == 20 && rsp[7] == (0x80 | fcs[i]) && rsp[8] == 1 && rsp[9 + 7] == 3,
              "FC 0x%02X: exception 01 and the next frame answered (%zu bytes)", fcs[i], have);
    }
    /* 15: FC 0x00, 0x80, 0x83 -> close */
    int hi[] = {0x00, 0x80, 0x83};
    for (int i = 0; i < 3; i++) {
        f_read(req, hi[i], 0, 1);
        CHECK(xfer(a, req, 12, rsp) == -1, "FC 0x%02X closed", hi[i]);
        close(a), a = client();
    }
    /* 16: 64 KiB of random bytes -> closed; no crash */
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 16);
    for (size_t i = 0; i < 65536; i++)
        req[i] = (uint8_t)cnc_rng_u64(&rng);
    req[2] = 1; /* a nonzero protocol id: the first header already fails */
    {
        int g = client(), closed = 0;
        size_t off = 0;
        double t0 = cnc_now();
        while (!closed && cnc_now() - t0 < 1) {
            ssize_t w = off < 65536 ? send(g, req + off, 65536 - off, MSG_NOSIGNAL) : 0;
            if (w > 0)
                off += (size_t)w;
            else if (w < 0 && errno == EPIPE)
                closed = 1;
            controller_poll(C, 1);
            closed |= recv(g, rsp, sizeof rsp, 0) == 0;
        }
        CHECK(closed, "garbage: closed");
        close(g);
    }
    /* 17: the connection cap (4): a, then 3 more. A 5th takes the place of the one silent longest
     * (k[0]: the others have just been served), so idle clients cannot lock out a STOP */
    int k[5];
    for (int i = 0; i < 3; i++)
        k[i] = client();
    CHECK(controller_connections(C) == 4, "4 open (%d)", controller_connections(C));
    CHECK(rd(a, 3, 0, 1, NULL) == 0 && rd(k[1], 3, 0, 1, NULL) == 0 && rd(k[2], 3, 0, 1, NULL) == 0,
          "served at the cap");
    k[3] = client();
    CHECK(k[3] >= 0 && controller_connections(C) == 4, "a 5th at the cap is taken (%d open)",
          controller_connections(C));
    CHECK(rd(k[3], 3, RM_ST_ADDR, RM_ST_N, NULL) == 0, "and served");
    CHECK(recv(k[0], rsp, 1, 0) == 0, "the connection silent longest was closed for it");
    CHECK(rd(a, 3, 0, 1, NULL) == 0 && rd(k[1], 3, 0, 1, NULL) == 0, "the others are kept");
    /* a connection in the middle of a frame is never the one to go: all four inside one, a new
     * client is refused (and the four fall to the frame deadline) */
    f_read(req, 3, 0, 1);
    int mid[4] = {a, k[1], k[2], k[3]};
    for (int i = 0; i < 4; i++)
        CHECK(send(mid[i], req, 3, 0) == 3, "a frame's first bytes");
    controller_poll(C, 1);
    CHECK(client() == -1, "refused when every connection is inside a frame");
    for (int i = 0; i < 4; i++)
        close(mid[i]);
    close(k[0]);
    controller_poll(C, 1);
    a = client();
    /* connect/close storm */
    for (int i = 0; i < 200; i++) {
        int s = client();
        if (s >= 0)
            close(s);
        controller_poll(C, 0);
    }
    CHECK(rd(a, 3, 0, 1, NULL) == 0, "served after a storm of 200 connections");
    controller_stats_t st;
    controller_stats(C, &st);
    CHECK(st.closed_bad >= 10 && st.closed_timeout >= 4 && st.evicted >= 1 && st.refused >= 1,
          "closures counted: bad %lld, timeout %lld, evicted %lld, refused %lld", st.closed_bad,
          st.closed_timeout, st.evicted, st.refused);
    close(a);
    controller_close(C);
    /* 17b: idle connections are closed after the idle timeout */
    C = open_ctl(100, 80, 8192, 0, 4);
    int idle = client();
    CHECK(xfer_wait(idle, req, 0, rsp, 300) == -1, "idle connection closed");
    controller_close(C);
}

/* A bounded random-frame loop: mutated valid frames, random headers and garbage over 4
 * connections. The controller must survive (ASan in make asan), keep serving a fresh client,
 * and keep its invariant: PROG_CRC is the CRC-32 of the bytes it holds. */
static void test_fuzz(void)
{
    C = open_ctl(30, 60000, 4096, 0, 6);
    cnc_rng_t r;
    cnc_rng_seed(&r, 2024);
    int fd[4];
    for (int i = 0; i < 4; i++)
        fd[i] = client();
    uint8_t f[300], rsp[600];
    for (int it = 0; it < 4000; it++) {
        int i = cnc_rng_int(&r, 0, 3), kind = cnc_rng_int(&r, 0, 5);
        size_t n;
        uint16_t v[123];
        for (int j = 0; j < 123; j++)
            v[j] = (uint16_t)cnc_rng_u64(&r);
        int q = cnc_rng_int(&r, 0, 125);
        if (kind == 0) {
            n = f_read(f, cnc_rng_int(&r, 0, 1) ? 3 : 4, cnc_rng_int(&r, 0, 400), q);
        } else if (kind == 1) {
            v[0] = (uint16_t)cnc_rng_int(&r, 0, 9);
            v[1] = (uint16_t)cnc_rng_int(&r, 0, 4);
            v[2] = 0, v[3] = (uint16_t)cnc_rng_int(&r, 1, 2000);
            n = f_write(f, RM_CMD, cnc_rng_int(&r, 1, 8), v);
        } else if (kind == 2) {
            char txt[232];
            for (int j = 0; j < 232; j++)
                txt[j] = (char)cnc_rng_int(&r, 9, 127);
            int len = cnc_rng_int(&r, 1, 232);
            uint16_t regs[RM_CHUNK_N];
            int nr = regmap_chunk_encode((uint16_t)cnc_rng_int(&r, 1, 6), (uint8_t *)txt, (size_t)len, 0, regs);
            n = f_write(f, RM_CHUNK_ADDR, nr, regs);
        } else if (kind == 3) {
            n = f_write(f, cnc_rng_int(&r, 0, 400), q < 123 ? q : 123, v);
        } else {
            n = (size_t)cnc_rng_int(&r, 1, 260);
            for (size_t j = 0; j < n; j++)
                f[j] = (uint8_t)cnc_rng_u64(&r);
            if (kind == 4) /* a plausible header with random content */
                mbap(f, 1, (uint16_t)(n > 6 ? n - 6 : 2), 1), f[2] = f[3] = 0;
        }
        if (cnc_rng_int(&r, 0, 9) == 0) /* flip a byte */
            f[cnc_rng_int(&r, 0, (int)n - 1)] ^= (uint8_t)(1 << cnc_rng_int(&r, 0, 7));
        if (cnc_rng_int(&r, 0, 19) == 0) /* truncate */
            n = (size_t)cnc_rng_int(&r, 1, (int)n);
        if (send(fd[i], f, n, MSG_NOSIGNAL) < 0 || recv(fd[i], rsp, sizeof rsp, 0) == 0) {
            close(fd[i]);
            fd[i] = client();
        }
        controller_poll(C, 0);
        while (recv(fd[i], rsp, sizeof rsp, 0) > 0) {
        }
        if (fd[i] < 0)
            fd[i] = client();
    }
    for (int i = 0; i < 4; i++)
        if (fd[i] >= 0)
            close(fd[i]);
    controller_poll(C, 1);
    int z = client();
    uint16_t m1;
    CHECK(rd(z, 3, RM_MAGIC, 1, &m1) == 0 && m1 == RM_MAGIC_VALUE, "served after the fuzz");
    size_t pn;
    const uint8_t *pp = controller_program(C, &pn);
    CHECK(stv32(RM_PROG_CRC) == regmap_crc32(0, pp, pn), "PROG_CRC matches the held bytes");
    controller_stats_t st;
    controller_stats(C, &st);
    printf("fuzz: %lld frames, %lld rejected, %lld closed bad, %lld timeouts, state %s\n", st.frames,
           st.rejects, st.closed_bad, st.closed_timeout, regmap_state_name(stv(RM_STATE)));
    close(z);
    controller_close(C);
}

/* The --rtu line spec: defaults are the serial-line standard's 19200 8E1; fields in order. */
static void test_serial_spec(void)
{
    regmap_serial_t sl;
#define OK(spec) CHECK(regmap_parse_serial(spec, &sl) == 0, "%s: %s", spec, cnc_last_error())
#define BAD(spec) CHECK(regmap_parse_serial(spec, &sl) == CNC_EINVAL, "%s accepted", spec)
    OK("/dev/ttyUSB0");
    CHECK(!strcmp(sl.device, "/dev/ttyUSB0") && sl.baud == 19200 && sl.parity == 'E' &&
              sl.data_bits == 8 && sl.stop_bits == 1, "defaults");
    OK("/dev/ttyS1,115200,n,7,2");
    CHECK(!strcmp(sl.device, "/dev/ttyS1") && sl.baud == 115200 && sl.parity == 'N' &&
              sl.data_bits == 7 && sl.stop_bits == 2, "all fields");
    OK("/dev/x,,O");
    CHECK(sl.baud == 19200 && sl.parity == 'O', "an empty field keeps its default");
    BAD("");
    BAD(",9600");               /* no device */
    BAD("/dev/x,300");          /* below 1200 baud */
    BAD("/dev/x,96k");
    BAD("/dev/x,9600,X");       /* parity */
    BAD("/dev/x,9600,E,9");     /* data bits */
    BAD("/dev/x,9600,E,8,3");   /* stop bits */
    BAD("/dev/x,9600,E,8,1,1"); /* a sixth field */
#undef OK
#undef BAD
}

/* host:port, the one parser (controller --listen, stream --host, plan --stream). */
static void test_hostport(void)
{
    char h[64];
    int p;
    CHECK(modbus_parse_hostport("127.0.0.1:1502", h, sizeof h, &p) == 0 && !strcmp(h, "127.0.0.1") &&
              p == 1502, "v4");
    CHECK(modbus_parse_hostport("[::1]:0", h, sizeof h, &p) == 0 && !strcmp(h, "::1") && p == 0, "[v6]");
    CHECK(modbus_parse_hostport("::1:1502", h, sizeof h, &p) == 0 && !strcmp(h, "::1") && p == 1502,
          "v6, the last colon");
    CHECK(modbus_parse_hostport("cnc.local:502", h, sizeof h, &p) == 0 && !strcmp(h, "cnc.local"), "name");
    const char *bad[] = {"", "1502", ":1502", "h:", "h:x", "h:65536", "h:-1", "[::1]1502", "[]:1",
                         "[::1:1502"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++)
        CHECK(modbus_parse_hostport(bad[i], h, sizeof h, &p) == CNC_EINVAL, "'%s' accepted", bad[i]);
    CHECK(modbus_parse_hostport("abcdefgh:1", h, 8, &p) == CNC_EINVAL, "host too long for the buffer");
    /* stream --host: the same form, or a host alone (a bare IPv6 address has no port) */
    CHECK(stream_parse_address("cnc.local", h, sizeof h, &p) == 0 && !strcmp(h, "cnc.local") &&
              p == -1, "host alone");
    CHECK(stream_parse_address("::1", h, sizeof h, &p) == 0 && !strcmp(h, "::1") && p == -1,
          "bare v6");
    CHECK(stream_parse_address("[::1]:1502", h, sizeof h, &p) == 0 && !strcmp(h, "::1") &&
              p == 1502, "[v6]:port");
    CHECK(stream_parse_address("h:x", h, sizeof h, &p) == CNC_EINVAL, "bad port accepted");
    CHECK(stream_parse_address("abcdefgh", h, 8, &p) == CNC_EINVAL, "host too long for the buffer");
}

int main(void)
{
    signal(SIGPIPE, SIG_IGN); /* a send to a connection the controller closed fails, no signal */
    test_hostport();
    test_serial_spec();
    test_crc();
    test_runner();
    test_sim_runs();
    test_upload_rules();
    test_backpressure();
    test_job();
    test_bad_input();
    test_wrap_and_pipeline();
    test_fuzz();
    return test_report("test_modbus");
}
