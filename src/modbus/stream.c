/* stream.c — the streaming client (stream.h): upload with sequence numbers, backpressure,
 * retransmission, bounded reconnects and resume; START; follow. docs/modbus.md "Upload". */
#include "stream.h"
#include "cnc_error.h"
#include "cnc_util.h"
#include "regmap.h"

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
 * 1 write multiple. */
static int cl_call(cl_t *c, int op, int addr, int n, uint16_t *regs)
{
    int same = 0;
    for (;;) {
        CNC_TRY(cl_connect(c));
        if (c->o->rtu && same)
            modbus_flush(c->mb); /* no transaction id on RTU: no stale reply may stay queued */
        int rc = op == 0 ? modbus_read_registers(c->mb, addr, n, regs)
                         : modbus_write_registers(c->mb, addr, n, regs);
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
    int x = cl_call(c, 0, RM_ST_ADDR, RM_ST_N, st);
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
    CNC_CHECK(n <= regmap_get_u32(&info[RM_MAX_PROG]), CNC_EINVAL,
              "program of %u bytes exceeds the controller's limit of %u bytes", n,
              regmap_get_u32(&info[RM_MAX_PROG]));
    double t0 = cnc_now();
    for (int resync = 0;; resync++) {
        CNC_CHECK(resync <= 2 * c->o->retries + 4, CNC_EIO,
                  "upload failed: the controller kept losing the upload (%d restarts)", resync);
        CNC_TRY(cl_status(c, st));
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
                if (x == RM_X_VALUE && (why == RM_E_SEQ || why == RM_E_STATE)) {
                    lost = 1; /* out of step (restart, another client): read the state again */
                    c->r->resyncs++;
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
            c->r->upload_s = cnc_now() - t0;
            return 0;
        }
        if (x == RM_X_VALUE && (why == RM_E_STATE || why == RM_E_SHORT)) {
            c->r->resyncs++;
            continue;
        }
        return cnc_error_set(CNC_EIO, "upload failed: controller refused COMMIT (exception %d: %s)",
                             x, regmap_error_name(why));
    }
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
    cl_t c = {.o = o, .r = r};
    if (o->rtu)
        snprintf(c.where, sizeof c.where, "serial line %s", o->rtu);
    else
        snprintf(c.where, sizeof c.where, "%s port %d", o->host, o->port);
    int rc = upload(&c, data, (uint32_t)n, r->crc32);
    uint16_t st[RM_ST_N];
    int why = 0;
    /* a program the controller could not parse is in ERROR right after COMMIT: no START */
    if (rc == 0 && o->start && (rc = cl_status(&c, st)) == 0 && ST(RM_STATE) != RM_S_ERROR) {
        int x = cl_command(&c, RM_C_START, 0, 0, &why);
        if (x < 0)
            rc = x;
        else if (x > 0)
            rc = cnc_error_set(CNC_EIO, "controller refused START (exception %d: %s)", x,
                               regmap_error_name(why));
    }
    if (rc == 0)
        rc = cl_status(&c, st);
    while (rc == 0 && o->start && o->follow) {
        progress(&c, 1, (uint32_t)n, (uint32_t)n, st);
        int s = ST(RM_STATE);
        if (s == RM_S_DONE || s == RM_S_ERROR || s == RM_S_STOPPED || s == RM_S_IDLE)
            break;
        sleep_ms(o->poll_ms);
        rc = cl_status(&c, st);
    }
    cl_disconnect(&c);
    return rc;
}
#undef ST
