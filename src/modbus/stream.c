/* stream.c — the streaming client (stream.h): upload with sequence numbers, backpressure,
 * retransmission, bounded reconnects and resume; START; follow. docs/modbus.md "Upload". */
#include "modbus/stream.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "modbus/regmap.h"

#include <errno.h>
#include <modbus/modbus.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

void stream_opts_default(stream_opts_t *o)
{
    memset(o, 0, sizeof *o);
    o->host = "127.0.0.1";
    o->port = 1502;
    o->unit = 1;
    o->timeout_ms = 1000;
    o->retries = 8;
    o->backoff_ms = 50;
    o->backoff_max_ms = 2000;
    o->busy_max_ms = 30000;
    o->poll_ms = 100;
}

static void sleep_ms(double ms)
{
    if (ms <= 0)
        return;
    struct timespec ts = {(time_t)(ms / 1000), (long)((ms - 1000.0 * (time_t)(ms / 1000)) * 1e6)};
    while (nanosleep(&ts, &ts) < 0 && errno == EINTR) {
    }
}

typedef struct {
    const stream_opts_t *o;
    stream_result_t *r;
    modbus_t *mb;
    int fails;        /* consecutive failed attempts */
    int chunk;        /* payload bytes per chunk (the controller's MAX_CHUNK, <= 232) */
    char last[160];   /* the last transport error, for the final message */
    char where[300];  /* "127.0.0.1 port 1502" or "serial line /dev/ttyUSB0", for messages */
    int job_limit_ms; /* the controller's JOB_LIMIT (0: unknown) */
    int max_line;     /* its MAX_LINE */
    int st_n;         /* status registers it serves: RM_ST_N, 36 before JOB (RM_CAP_JOB) */
} cl_t;

static void cl_disconnect(cl_t *c)
{
    if (c->mb) {
        modbus_close(c->mb);
        modbus_free(c->mb);
        c->mb = NULL;
    }
}

/* Connect, or fail after o->retries attempts with doubling delays (never libmodbus's
 * MODBUS_ERROR_RECOVERY_LINK, which reconnects forever inside a send). */
static int cl_connect(cl_t *c)
{
    const stream_opts_t *o = c->o;
    char port[16];
    snprintf(port, sizeof port, "%d", o->port);
    regmap_serial_t sl;
    if (o->rtu)
        CNC_TRY(regmap_parse_serial(o->rtu, &sl));
    while (!c->mb) {
        if (c->fails > o->retries)
            return cnc_error_set(CNC_EIO, "cannot reach %s after %d attempts: %s", c->where,
                                 c->fails, c->last);
        if (c->fails > 1) { /* the first reconnect is immediate: a cut link is routine */
            double d = o->backoff_ms;
            for (int i = 2; i < c->fails && d < o->backoff_max_ms; i++)
                d *= 2;
            sleep_ms(d < o->backoff_max_ms ? d : o->backoff_max_ms);
        }
        modbus_t *mb = o->rtu ? modbus_new_rtu(sl.device, sl.baud, sl.parity, sl.data_bits,
                                               sl.stop_bits)
                              : modbus_new_tcp_pi(o->host, port);
        if (!mb && o->rtu)
            return cnc_error_set(CNC_EINVAL, "serial line '%s': %s", o->rtu, modbus_strerror(errno));
        if (!mb)
            return cnc_error_set(CNC_EINVAL, "bad host '%s' or port %d", o->host, o->port);
        modbus_set_slave(mb, o->unit);
        modbus_set_error_recovery(mb, MODBUS_ERROR_RECOVERY_NONE);
        uint32_t s = (uint32_t)(o->timeout_ms / 1000), us = (uint32_t)(o->timeout_ms % 1000) * 1000;
        modbus_set_response_timeout(mb, s, us);
        modbus_set_byte_timeout(mb, s, us);
        if (modbus_connect(mb) < 0) {
            snprintf(c->last, sizeof c->last, "connect: %s", modbus_strerror(errno));
            modbus_free(mb);
            c->fails++;
            continue;
        }
        c->mb = mb;
        if (c->r->chunks || c->r->state >= 0)
            c->r->reconnects++;
    }
    return 0;
}

static int is_exception(int e)
{
    return e >= EMBXILFUN && e <= EMBXGTAR;
}

/* One request with retransmission: after a timeout or a bad reply the same request is sent
 * again (first on the same connection after a flush, then on a fresh one). Returns 0, a Modbus
 * exception code (> 0), or a negative error once the retries are used up. op: 0 read holding,
 * 1 write multiple, 2 write one register (regs[0]). */
static int cl_call(cl_t *c, int op, int addr, int n, uint16_t *regs)
{
    int same = 0;
    for (;;) {
        CNC_TRY(cl_connect(c));
        if (c->o->rtu && same)
            modbus_flush(c->mb); /* no transaction id on RTU: no stale reply may stay queued */
        int rc = op == 0   ? modbus_read_registers(c->mb, addr, n, regs)
                 : op == 1 ? modbus_write_registers(c->mb, addr, n, regs)
                           : modbus_write_register(c->mb, addr, regs[0]);
        if (rc == n) {
            c->fails = 0;
            return 0;
        }
        int e = errno;
        if (is_exception(e)) {
            c->fails = 0;
            return e - MODBUS_ENOBASE;
        }
        snprintf(c->last, sizeof c->last, "%s", modbus_strerror(e));
        c->fails++;
        c->r->retransmits++;
        if (c->fails > c->o->retries)
            return cnc_error_set(CNC_EIO, "no answer from %s after %d attempts: %s", c->where,
                                 c->fails, c->last);
        if (e == ETIMEDOUT && !same) {
            /* a late reply may still come: drop what has arrived, retransmit on this link; a
             * reply to the first copy then fails libmodbus's TID check instead of being taken */
            modbus_flush(c->mb);
            same = 1;
        } else {
            cl_disconnect(c);
            same = 0;
        }
    }
}

static int cl_status(cl_t *c, uint16_t st[RM_ST_N])
{
    memset(st, 0, RM_ST_N * sizeof *st);
    int x = cl_call(c, 0, RM_ST_ADDR, c->st_n, st);
    if (x > 0)
        return cnc_error_set(CNC_EIO, "%s: status read refused (exception %d): not a "
                             "cncnet controller?", c->where, x);
    if (x < 0)
        return x;
    c->r->state = st[RM_STATE - RM_ST_ADDR];
    c->r->error = st[RM_ERROR - RM_ST_ADDR];
    c->r->line = regmap_get_u32(&st[RM_CUR_LINE - RM_ST_ADDR]);
    return 0;
}

#define ST(a) st[(a)-RM_ST_ADDR]

/* The text of ERROR (block ERR_TEXT), "" from a controller that does not serve it. */
static void cl_error_text(cl_t *c, char *out)
{
    uint16_t t[RM_TXT_N];
    out[0] = 0;
    if (cl_call(c, 0, RM_TXT_ADDR, RM_TXT_N, t) != 0)
        return;
    for (int i = 0; i < RM_TXT_N; i++) {
        out[2 * i] = (char)(t[i] >> 8);
        out[2 * i + 1] = (char)(t[i] & 0xFF);
    }
    out[2 * RM_TXT_N] = 0;
}

/* COMMIT and START return at once and the controller is BUSY while it parses or simulates: poll
 * until it is not, for at most its JOB_LIMIT and a margin (past the limit it leaves BUSY for
 * ERROR by itself), or --busy-max with a controller that does not say. */
static int cl_wait_job(cl_t *c, uint16_t st[RM_ST_N])
{
    double t0 = cnc_now();
    double most = c->job_limit_ms > 0 ? c->job_limit_ms + 5000.0 : c->o->busy_max_ms;
    CNC_TRY(cl_status(c, st));
    while (ST(RM_STATE) == RM_S_BUSY) {
        CNC_CHECK((cnc_now() - t0) * 1000 < most, CNC_EIO, "%s is still BUSY (%s) after %.0f ms",
                  c->where, regmap_job_name(ST(RM_JOB)), most);
        sleep_ms(c->o->poll_ms < 20 ? c->o->poll_ms : 20);
        CNC_TRY(cl_status(c, st));
    }
    return 0;
}

/* The first byte of data[0..end) that breaks the controller's content rules (why: RM_E_BYTE, a
 * control byte; RM_E_LINE, a line over max_line), as an offset and a 1-based line, so that the
 * message names the line rather than a chunk. -1 when our copy of the rules finds nothing. */
static long bad_spot(const uint8_t *d, size_t end, int why, int max_line, uint32_t *line)
{
    uint32_t ln = 1;
    int ll = 0;
    for (size_t i = 0; i < end; i++) {
        uint8_t b = d[i];
        int ctl = (b < 0x20 && b != '\t' && b != '\n' && b != '\r') || b == 0x7F;
        if (why == RM_E_BYTE && ctl) {
            *line = ln;
            return (long)i;
        }
        if (b == '\n') {
            ln++;
            ll = 0;
        } else if (b != '\r' && ++ll > max_line && why == RM_E_LINE) {
            *line = ln;
            return (long)i;
        }
    }
    return -1;
}

/* Send command cmd with a fresh CMD_SEQ; retransmissions (inside cl_call) reuse the seq, so a
 * command whose reply was lost is acknowledged, not run twice. Busy answers are retried.
 * Returns 0, an exception (> 0, with *why = LAST_REJECT) or a negative error. */
static int cl_command(cl_t *c, int cmd, uint32_t a0, uint32_t a1, int *why)
{
    uint16_t st[RM_ST_N];
    CNC_TRY(cl_status(c, st));
    uint16_t seq = regmap_seq_next(ST(RM_LAST_CMD_SEQ));
    double t0 = cnc_now();
    for (;;) {
        uint16_t v[RM_CMD_MAXQ] = {(uint16_t)cmd, seq};
        regmap_put_u32(&v[2], a0);
        regmap_put_u32(&v[4], a1);
        int x = cl_call(c, 1, RM_CMD, RM_CMD_MAXQ, v);
        if (x <= 0)
            return x;
        if (x == MODBUS_EXCEPTION_SLAVE_OR_SERVER_BUSY &&
            (cnc_now() - t0) * 1000 < c->o->busy_max_ms) {
            c->r->busy++;
            sleep_ms(10);
            continue;
        }
        CNC_TRY(cl_status(c, st));
        *why = ST(RM_LAST_REJECT);
        return x;
    }
}

static void progress(cl_t *c, int phase, uint32_t sent, uint32_t total, const uint16_t *st)
{
    if (!c->o->progress)
        return;
    stream_progress_t p = {.phase = phase, .sent = sent, .total = total};
    if (st) {
        p.line = regmap_get_u32(&ST(RM_CUR_LINE));
        p.lines = regmap_get_u32(&ST(RM_TOTAL_LINES));
        p.state = ST(RM_STATE);
        for (int k = 0; k < 5; k++)
            p.pos[k] = (int32_t)regmap_get_u32(&ST(RM_POS + 2 * k)) / 1000.0;
    } else {
        p.state = RM_S_RECEIVING;
    }
    c->o->progress(c->o->ctx, &p);
}

/* The upload proper. Returns 0 when the controller holds the program (LOADED, CRC-32 equal). */
static int upload(cl_t *c, const uint8_t *data, uint32_t n, uint32_t crc)
{
    uint16_t st[RM_ST_N], info[RM_INFO_N];
    int x = cl_call(c, 0, RM_INFO_ADDR, RM_INFO_N, info);
    CNC_TRY(x < 0 ? x : 0);
    CNC_CHECK(x == 0 && info[RM_MAGIC] == RM_MAGIC_VALUE, CNC_EIO,
              "%s is not a cncnet controller (no \"GM\" at register 0)", c->where);
    CNC_CHECK(info[RM_PROTO_VER] == RM_PROTO_VERSION, CNC_EIO,
              "controller speaks map version %u, we speak %d", info[RM_PROTO_VER], RM_PROTO_VERSION);
    c->chunk = info[RM_MAX_CHUNK] >= 1 && info[RM_MAX_CHUNK] <= RM_CHUNK_BYTES
                   ? info[RM_MAX_CHUNK] : RM_CHUNK_BYTES;
    c->max_line = info[RM_MAX_LINE] ? info[RM_MAX_LINE] : 256;
    c->job_limit_ms = (info[RM_CAPS] & RM_CAP_JOB) ? (int)regmap_get_u32(&info[RM_JOB_LIMIT]) : 0;
    c->st_n = (info[RM_CAPS] & RM_CAP_JOB) ? RM_ST_N : 36;
    CNC_CHECK(n <= regmap_get_u32(&info[RM_MAX_PROG]), CNC_EINVAL,
              "program of %u bytes exceeds the controller's limit of %u bytes", n,
              regmap_get_u32(&info[RM_MAX_PROG]));
    double t0 = cnc_now();
    for (int resync = 0;; resync++) {
        CNC_CHECK(resync <= 2 * c->o->retries + 4, CNC_EIO,
                  "upload failed: the controller kept losing the upload (%d restarts)", resync);
        CNC_TRY(cl_wait_job(c, st)); /* a COMMIT whose reply was lost may still be parsing */
        int s = ST(RM_STATE), why = 0;
        int mine = regmap_get_u32(&ST(RM_UPLOAD_LEN)) == n && regmap_get_u32(&ST(RM_UPLOAD_CRC)) == crc;
        uint32_t off;
        uint16_t seq;
        if (s == RM_S_LOADED && mine && regmap_get_u32(&ST(RM_PROG_CRC)) == crc &&
            regmap_get_u32(&ST(RM_BYTES_RX)) == n) {
            c->r->upload_s = cnc_now() - t0; /* COMMIT went through; its reply was lost */
            return 0;
        }
        if (s == RM_S_RECEIVING && mine) {
            off = regmap_get_u32(&ST(RM_BYTES_RX));
            seq = ST(RM_ACK_SEQ);
            if (resync == 0 || c->r->resumed_at < 0)
                c->r->resumed_at = off;
            CNC_CHECK(off <= n, CNC_EIO, "controller claims %u bytes of a %u-byte upload", off, n);
        } else {
            if (s == RM_S_RUNNING || s == RM_S_PAUSED)
                return cnc_error_set(CNC_EIO, "controller is %s a program: stop it first",
                                     s == RM_S_RUNNING ? "running" : "paused in");
            if (s == RM_S_ERROR)
                return cnc_error_set(CNC_EIO, "controller is in ERROR (%s): clear it first",
                                     regmap_error_name(ST(RM_ERROR)));
            x = cl_command(c, RM_C_BEGIN, n, crc, &why);
            CNC_TRY(x < 0 ? x : 0);
            if (x == RM_X_VALUE && why == RM_E_STATE)
                continue; /* the state changed under us: look again */
            CNC_CHECK(x == 0, CNC_EIO, "upload failed: controller refused BEGIN (exception %d: %s)",
                      x, regmap_error_name(why));
            off = 0;
            seq = 0;
        }
        int lost = 0;
        double busy_t0 = -1;
        while (off < n && !lost) {
            uint32_t len = n - off < (uint32_t)c->chunk ? n - off : (uint32_t)c->chunk;
            uint16_t regs[RM_CHUNK_N], s2 = regmap_seq_next(seq);
            int nr = regmap_chunk_encode(s2, data + off, len, off + len == n, regs);
            CNC_TRY(nr);
            x = cl_call(c, 1, RM_CHUNK_ADDR, nr, regs);
            CNC_TRY(x < 0 ? x : 0);
            if (x == 0) {
                off += len;
                seq = s2;
                c->r->chunks++;
                busy_t0 = -1;
                progress(c, 0, off, n, NULL);
            } else if (x == MODBUS_EXCEPTION_SLAVE_OR_SERVER_BUSY) {
                /* backpressure: the buffer is full (or a dying connection still owns the upload) */
                if (busy_t0 < 0)
                    busy_t0 = cnc_now();
                CNC_CHECK((cnc_now() - busy_t0) * 1000 < c->o->busy_max_ms, CNC_EIO,
                          "upload failed: controller busy for over %d ms at byte %u",
                          c->o->busy_max_ms, off);
                c->r->busy++;
                sleep_ms(2);
            } else {
                CNC_TRY(cl_status(c, st));
                why = ST(RM_LAST_REJECT);
                uint32_t line = 0;
                long at = x == RM_X_VALUE && (why == RM_E_BYTE || why == RM_E_LINE)
                              ? bad_spot(data, off + len, why, c->max_line, &line) : -1;
                if (x == RM_X_VALUE && (why == RM_E_SEQ || why == RM_E_STATE)) {
                    lost = 1; /* out of step (restart, another client): read the state again */
                    c->r->resyncs++;
                } else if (at >= 0 && why == RM_E_BYTE) {
                    return cnc_error_set(CNC_EFORMAT, "%s:%u: byte 0x%02x at offset %ld: the "
                                         "controller refused it (error %d: %s)", c->o->name, line,
                                         data[at], at, why, regmap_error_name(why));
                } else if (at >= 0) {
                    return cnc_error_set(CNC_EFORMAT, "%s:%u: line longer than %d bytes: the "
                                         "controller refused it (error %d: %s)", c->o->name, line,
                                         c->max_line, why, regmap_error_name(why));
                } else {
                    return cnc_error_set(CNC_EIO, "upload failed: controller rejected the chunk at "
                                         "byte %u (exception %d: %s)", off, x, regmap_error_name(why));
                }
            }
        }
        if (lost)
            continue;
        x = cl_command(c, RM_C_COMMIT, 0, 0, &why);
        CNC_TRY(x < 0 ? x : 0);
        if (x == 0) {
            int rc = cl_wait_job(c, st); /* the parse: LOADED, or ERROR at its line */
            c->r->upload_s = cnc_now() - t0; /* BEGIN to a parsed program, as before BUSY */
            return rc;
        }
        if (x == RM_X_VALUE && (why == RM_E_STATE || why == RM_E_SHORT)) {
            c->r->resyncs++;
            continue;
        }
        return cnc_error_set(CNC_EIO, "upload failed: controller refused COMMIT (exception %d: %s)",
                             x, regmap_error_name(why));
    }
}

/* The message for a program COMMIT's parse refused: "NAME:LINE: reason", with the reason the
 * controller's parser gave (its "program:N: " prefix dropped: the line is ours to name). */
static int parse_refusal(const cl_t *c, uint32_t line, const char *text)
{
    const char *t = text;
    if (!strncmp(t, "program:", 8)) {
        const char *q = t + 8;
        while (*q >= '0' && *q <= '9')
            q++;
        if (q > t + 8 && q[0] == ':' && q[1] == ' ')
            t = q + 2;
    }
    return cnc_error_set(CNC_EFORMAT, "%s:%u: %s (the controller refused the program at COMMIT: "
                         "error %d, %s)", c->o->name, line, t[0] ? t : "does not parse",
                         RM_E_PARSE, regmap_error_name(RM_E_PARSE));
}

static void cl_init(cl_t *c, const stream_opts_t *o, stream_result_t *r)
{
    memset(c, 0, sizeof *c);
    c->o = o;
    c->r = r;
    c->st_n = 36; /* until INFO says the controller serves JOB (a map-1 controller before it) */
    if (o->rtu)
        snprintf(c->where, sizeof c->where, "serial line %s", o->rtu);
    else
        snprintf(c->where, sizeof c->where, "%s port %d", o->host, o->port);
}

int stream_program(const stream_opts_t *o, const uint8_t *data, size_t n, stream_result_t *r)
{
    memset(r, 0, sizeof *r);
    r->state = -1;
    r->resumed_at = -1;
    CNC_CHECK(n > 0, CNC_EINVAL, "empty program");
    CNC_CHECK(n <= 0xFFFFFFFFu, CNC_EINVAL, "program of %zu bytes is too large", n);
    CNC_CHECK(o->timeout_ms >= 1 && o->retries >= 0 && o->poll_ms >= 1, CNC_EINVAL,
              "bad timeout/retry settings");
    r->crc32 = regmap_crc32(0, data, n);
    stream_opts_t oo = *o;
    if (!oo.name)
        oo.name = "program";
    cl_t c;
    cl_init(&c, &oo, r);
    uint16_t st[RM_ST_N];
    int why = 0;
    int rc = upload(&c, data, (uint32_t)n, r->crc32);
    if (rc == 0)
        rc = cl_status(&c, st);
    /* a program the controller could not parse is in ERROR right after COMMIT: no START; one a
     * STOP caught in its parse is STOPPED: not ours to start */
    if (rc == 0 && ST(RM_STATE) == RM_S_ERROR) {
        cl_error_text(&c, r->text);
        if (ST(RM_ERROR) == RM_E_PARSE)
            rc = parse_refusal(&c, regmap_get_u32(&ST(RM_CUR_LINE)), r->text);
    } else if (rc == 0 && o->start && ST(RM_STATE) != RM_S_STOPPED) {
        int x = cl_command(&c, RM_C_START, 0, 0, &why);
        if (x < 0)
            rc = x;
        else if (x > 0)
            rc = cnc_error_set(CNC_EIO, "controller refused START (exception %d: %s)", x,
                               regmap_error_name(why));
        r->started = x == 0;
        if (rc == 0)
            rc = cl_wait_job(&c, st); /* the simulation, unless the program has one already */
    }
    while (rc == 0 && o->start && o->follow && r->started) {
        progress(&c, 1, (uint32_t)n, (uint32_t)n, st);
        int s = ST(RM_STATE);
        if (s == RM_S_DONE || s == RM_S_ERROR || s == RM_S_STOPPED || s == RM_S_IDLE)
            break;
        sleep_ms(o->poll_ms);
        rc = cl_status(&c, st);
    }
    if (rc == 0 && ST(RM_STATE) == RM_S_ERROR && !r->text[0])
        cl_error_text(&c, r->text);
    cl_disconnect(&c);
    return rc;
}

static void decode_status(const uint16_t *st, stream_status_t *s)
{
    memset(s, 0, sizeof *s);
    s->state = ST(RM_STATE);
    s->error = ST(RM_ERROR);
    s->last_cmd_seq = ST(RM_LAST_CMD_SEQ);
    s->last_cmd_res = ST(RM_LAST_CMD_RES);
    s->ack_seq = ST(RM_ACK_SEQ);
    s->last_reject = ST(RM_LAST_REJECT);
    s->bytes_rx = regmap_get_u32(&ST(RM_BYTES_RX));
    s->buf_free = regmap_get_u32(&ST(RM_BUF_FREE));
    s->lines_rx = regmap_get_u32(&ST(RM_LINES_RX));
    s->cur_line = regmap_get_u32(&ST(RM_CUR_LINE));
    s->total_lines = regmap_get_u32(&ST(RM_TOTAL_LINES));
    for (int k = 0; k < 5; k++)
        s->pos[k] = (int32_t)regmap_get_u32(&ST(RM_POS + 2 * k)) / 1000.0;
    s->heartbeat = ST(RM_HEARTBEAT);
    s->prog_crc = regmap_get_u32(&ST(RM_PROG_CRC));
    s->upload_len = regmap_get_u32(&ST(RM_UPLOAD_LEN));
    s->upload_crc = regmap_get_u32(&ST(RM_UPLOAD_CRC));
    s->rejects = ST(RM_REJECTS);
    s->owned = ST(RM_OWNED);
    s->speed = ST(RM_SPEED) / 100.0;
    s->job = ST(RM_JOB);
    s->job_ms = ST(RM_JOB_MS);
}

/* Connect, check that it is a cncnet controller, read the status and the text of ERROR. */
static int cl_probe(cl_t *c, uint16_t st[RM_ST_N], stream_status_t *out)
{
    uint16_t info[RM_INFO_N];
    int x = cl_call(c, 0, RM_INFO_ADDR, RM_INFO_N, info);
    CNC_TRY(x < 0 ? x : 0);
    CNC_CHECK(x == 0 && info[RM_MAGIC] == RM_MAGIC_VALUE, CNC_EIO,
              "%s is not a cncnet controller (no \"GM\" at register 0)", c->where);
    c->st_n = (info[RM_CAPS] & RM_CAP_JOB) ? RM_ST_N : 36;
    CNC_TRY(cl_status(c, st));
    if (out) {
        decode_status(st, out);
        if (out->state == RM_S_ERROR && (info[RM_CAPS] & RM_CAP_JOB))
            cl_error_text(c, out->text);
    }
    return 0;
}

int stream_status(const stream_opts_t *o, stream_status_t *out)
{
    stream_result_t r;
    memset(&r, 0, sizeof r);
    cl_t c;
    cl_init(&c, o, &r);
    uint16_t st[RM_ST_N];
    int rc = cl_probe(&c, st, out);
    cl_disconnect(&c);
    return rc;
}

int stream_control(const stream_opts_t *o, int cmd, int *sent, stream_status_t *before,
                   stream_status_t *after)
{
    CNC_CHECK(cmd == RM_C_STOP || cmd == RM_C_CLEAR, CNC_EINVAL, "command %d: only STOP or CLEAR",
              cmd);
    stream_result_t r;
    memset(&r, 0, sizeof r);
    cl_t c;
    cl_init(&c, o, &r);
    uint16_t st[RM_ST_N];
    stream_status_t b, a;
    memset(&b, 0, sizeof b);
    memset(&a, 0, sizeof a);
    *sent = 0;
    int rc = cl_probe(&c, st, &b), s = b.state, x = 0, why = 0;
    if (rc < 0)
        goto out;
    if (cmd == RM_C_STOP) {
        if (s == RM_S_RUNNING || s == RM_S_PAUSED || s == RM_S_BUSY) {
            /* FC06 STOP: repeating it is harmless, so it needs no CMD_SEQ; after a lost reply the
             * copy is refused as "not allowed" (already STOPPED), which the status tells apart */
            uint16_t v = RM_C_STOP;
            x = cl_call(&c, 2, RM_CMD, 1, &v);
            *sent = 1;
        }
    } else if (s == RM_S_ERROR || s == RM_S_LOADED || s == RM_S_DONE || s == RM_S_STOPPED) {
        x = cl_command(&c, RM_C_CLEAR, 0, 0, &why);
        *sent = 1;
    } else if (s == RM_S_RECEIVING) {
        if (b.owned) {
            cnc_error_set(CNC_EINVAL, "%s is RECEIVING an upload that a connection still owns: "
                          "stop that client first", c.where);
            rc = 1;
            goto out;
        }
        x = cl_command(&c, RM_C_ABORT, 0, 0, &why);
        *sent = 1;
    } else if (s != RM_S_IDLE) {
        cnc_error_set(CNC_EINVAL, "%s is %s%s: --stop first", c.where, regmap_state_name(s),
                      s == RM_S_BUSY ? (b.job == RM_J_PARSE ? " (parsing)" : " (simulating)") : "");
        rc = 1;
        goto out;
    }
    if (x < 0) {
        rc = x;
        goto out;
    }
    rc = cl_probe(&c, st, &a);
    if (rc < 0)
        goto out;
    int ok = cmd == RM_C_STOP ? a.state != RM_S_RUNNING && a.state != RM_S_PAUSED &&
                                    a.state != RM_S_BUSY
                              : a.state == RM_S_IDLE;
    if (x > 0 && !ok) {
        cnc_error_set(CNC_EINVAL, "%s refused %s (exception %d: %s); it is %s", c.where,
                      regmap_command_name(cmd), x, regmap_error_name(a.last_reject),
                      regmap_state_name(a.state));
        rc = 1;
    }
    if (after)
        *after = a;
out:
    if (before)
        *before = b;
    cl_disconnect(&c);
    return rc;
}
#undef ST

int stream_parse_address(const char *s, char *host, size_t n, int *port)
{
    const char *c1 = strchr(s, ':');
    if (s[0] == '[' || (c1 && !strchr(c1 + 1, ':')))
        return modbus_parse_hostport(s, host, n, port);
    CNC_CHECK(strlen(s) < n, CNC_EINVAL, "address '%s': host too long", s);
    memcpy(host, s, strlen(s) + 1);
    *port = -1;
    return 0;
}
