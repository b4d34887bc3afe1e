/* cmd_stream.c — `cncnet stream`: upload a program to a Modbus controller exactly once, start it,
 * follow it (stream.h, docs/modbus.md). Exit: 0 DONE (or uploaded without --follow), 1 ERROR or
 * STOPPED, 2 bad input, 3 unreachable or upload failed. */
#include "cli.h"
#include "cnc_error.h"
#include "cnc_util.h"
#include "regmap.h"
#include "stream.h"

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

typedef struct {
    int tty, quiet, last_state;
    uint32_t last_line;
    double t_last;
} prog_ctx_t;

static void on_progress(void *ctx, const stream_progress_t *p)
{
    prog_ctx_t *x = ctx;
    if (x->quiet)
        return;
    double now = cnc_now();
    int changed = p->state != x->last_state;
    if (x->tty) {
        if (!changed && now - x->t_last < 0.1 && p->sent != p->total)
            return;
        if (p->phase == 0)
            fprintf(stderr, "\rupload %3.0f%%  %u/%u bytes   ", 100.0 * p->sent / p->total, p->sent,
                    p->total);
        else
            fprintf(stderr, "\r%-9s line %u/%u  X%.3f Y%.3f Z%.3f A%.3f B%.3f   ",
                    regmap_state_name(p->state), p->line, p->lines, p->pos[0], p->pos[1], p->pos[2],
                    p->pos[3], p->pos[4]);
    } else if (p->phase == 1 && changed) {
        /* not a terminal: one line per state change, so logs stay short */
        fprintf(stderr, "%s line %u/%u X%.3f Y%.3f Z%.3f A%.3f B%.3f\n", regmap_state_name(p->state),
                p->line, p->lines, p->pos[0], p->pos[1], p->pos[2], p->pos[3], p->pos[4]);
    }
    x->last_state = p->state;
    x->last_line = p->line;
    x->t_last = now;
}

static int usage_text(void)
{
    stream_opts_t d;
    stream_opts_default(&d);
    printf("usage: cncnet stream PROGRAM.nc --host HOST --port PORT [--start] [--follow] [options]\n"
           "       cncnet stream PROGRAM.nc --rtu DEVICE[,BAUD[,PARITY[,DATA[,STOP]]]] [...]\n\n"
           "Uploads PROGRAM.nc to a cncnet Modbus controller (register map: docs/modbus.md) exactly\n"
           "once: numbered chunks with a CRC-16 each, retransmission with the same number after a\n"
           "timeout, bounded reconnects with backoff, resume from the controller's acknowledged\n"
           "chunk, and a CRC-32 of the whole program checked at COMMIT. Prints that CRC-32 (raw\n"
           "bytes, 8 lowercase hex digits).\n\n"
           "  --host HOST        controller address: 127.0.0.1, ::1 or a name (default %s)\n"
           "  --port PORT        TCP port (default %d)\n"
           "  --rtu DEVICE[,BAUD[,PARITY[,DATA[,STOP]]]]\n"
           "                     Modbus RTU on a serial line instead of TCP (--host/--port are\n"
           "                     then unused); defaults 19200,E,8,1; PARITY N, E or O\n"
           "  --unit N           Modbus unit id (default %d)\n"
           "  --start            start the program after the upload\n"
           "  --follow           with --start: poll until DONE, ERROR or STOPPED, showing line,\n"
           "                     position and state\n"
           "  --timeout MS       response timeout per request (default %d)\n"
           "  --retries N        consecutive failed attempts before giving up (default %d)\n"
           "  --backoff MS       first reconnect delay, doubled per attempt (default %d)\n"
           "  --backoff-max MS   cap on the reconnect delay (default %d)\n"
           "  --busy-max MS      give up when the controller stays busy this long (default %d)\n"
           "  --poll MS          status poll interval while following (default %d)\n"
           "  --quiet            no progress output\n"
           "exit status: 0 DONE (or uploaded, without --follow), 1 ended in ERROR or STOPPED,\n"
           "2 bad input, 3 controller unreachable or upload failed.\n",
           d.host, d.port, d.unit, d.timeout_ms, d.retries, d.backoff_ms, d.backoff_max_ms,
           d.busy_max_ms, d.poll_ms);
    return 0;
}

static int read_all(const char *path, uint8_t **out, size_t *n)
{
    long long size;
    CNC_TRY(cnc_file_check(path, &size));
    FILE *f = fopen(path, "rb");
    CNC_CHECK(f, CNC_ENOENT, "%s: cannot open", path);
    uint8_t *b = cnc_calloc((size_t)size + 1, 1);
    if (!b) {
        fclose(f);
        return CNC_ENOMEM;
    }
    size_t got = fread(b, 1, (size_t)size, f);
    fclose(f);
    if (got != (size_t)size) {
        free(b);
        return cnc_error_set(CNC_EIO, "%s: read %zu of %lld bytes", path, got, size);
    }
    *out = b;
    *n = got;
    return 0;
}

int cmd_stream(int argc, char **argv)
{
    const char *C = "stream";
    stream_opts_t o;
    stream_opts_default(&o);
    prog_ctx_t px = {.tty = isatty(2), .last_state = -1};
    const char *path = NULL;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v;
        long n;
        if (cli_is_help(a))
            return usage_text();
#define VAL() do { if (!(v = cli_value(C, argc, argv, &i))) return 2; } while (0)
#define INT(lo, hi, dst) do { VAL(); if (cnc_parse_int(v, a, lo, hi, &n) < 0) return cli_fail(C, CNC_EINVAL); dst = (int)n; } while (0)
        if (!strcmp(a, "--host")) { VAL(); o.host = v; }
        else if (!strcmp(a, "--port")) INT(1, 65535, o.port);
        else if (!strcmp(a, "--rtu")) { VAL(); o.rtu = v; }
        else if (!strcmp(a, "--unit")) INT(0, 255, o.unit);
        else if (!strcmp(a, "--start")) o.start = 1;
        else if (!strcmp(a, "--follow")) o.follow = 1;
        else if (!strcmp(a, "--timeout")) INT(1, 600000, o.timeout_ms);
        else if (!strcmp(a, "--retries")) INT(0, 1000, o.retries);
        else if (!strcmp(a, "--backoff")) INT(0, 600000, o.backoff_ms);
        else if (!strcmp(a, "--backoff-max")) INT(0, 600000, o.backoff_max_ms);
        else if (!strcmp(a, "--busy-max")) INT(0, 86400000, o.busy_max_ms);
        else if (!strcmp(a, "--poll")) INT(1, 600000, o.poll_ms);
        else if (!strcmp(a, "--quiet")) px.quiet = 1;
        else if (a[0] == '-' && a[1]) return cli_usage(C, "unknown option '%s'", a);
        else if (!path) path = a;
        else return cli_usage(C, "more than one program given ('%s')", a);
#undef VAL
#undef INT
    }
    if (!path)
        return cli_usage(C, "no program given");
    if (o.follow && !o.start)
        return cli_usage(C, "--follow needs --start");
    if (o.rtu) {
        regmap_serial_t sl;
        if (regmap_parse_serial(o.rtu, &sl) < 0)
            return cli_usage(C, "--rtu: %s", cnc_last_error());
        if (o.unit < 1 || o.unit > 247) /* 0 is a broadcast on a bus: never answered */
            return cli_usage(C, "--unit %d: an RTU unit id is 1..247", o.unit);
    }
    uint8_t *data = NULL;
    size_t n = 0;
    int rc = read_all(path, &data, &n);
    if (rc < 0)
        return cli_fail(C, rc);
    if (n == 0) {
        free(data);
        cnc_error_set(CNC_EINVAL, "%s: empty program", path);
        return cli_fail(C, CNC_EINVAL);
    }
    signal(SIGPIPE, SIG_IGN);
    printf("crc32 %08x  %zu bytes  %s\n", regmap_crc32(0, data, n), n, path);
    fflush(stdout);
    o.progress = on_progress;
    o.ctx = &px;
    stream_result_t r;
    rc = stream_program(&o, data, n, &r);
    free(data);
    if (px.tty && !px.quiet)
        fprintf(stderr, "\n");
    if (r.chunks || r.upload_s > 0) {
        printf("uploaded in %.3f s: %ld chunks, %ld retransmits, %ld reconnects, %ld busy", r.upload_s,
               r.chunks, r.retransmits, r.reconnects, r.busy);
        if (r.resumed_at >= 0)
            printf(", resumed at byte %ld", r.resumed_at);
        printf("\n");
    }
    if (rc < 0)
        return cli_fail(C, rc);
    printf("state %s line %u", regmap_state_name(r.state), r.line);
    if (r.state == RM_S_ERROR)
        printf(" error %s", regmap_error_name(r.error));
    printf("\n");
    if (r.state == RM_S_ERROR || (o.follow && r.state == RM_S_STOPPED)) {
        fprintf(stderr, "cncnet stream: the program ended %s at line %u\n", regmap_state_name(r.state),
                r.line);
        return 1;
    }
    return 0;
}
