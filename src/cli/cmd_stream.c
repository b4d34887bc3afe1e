/* cmd_stream.c — `cncnet stream`: upload a program to a Modbus controller exactly once, start it,
 * follow it (stream.h, docs/modbus.md); or, with --stop / --clear / --status and no program,
 * bring a controller back and show its state without mbpoll and hand-counted sequence numbers.
 * Exit: 0 DONE (or uploaded without --follow; or the control command done), 1 ERROR or STOPPED
 * (or the controller's state refused the command), 2 bad input (also a program line the
 * controller refused), 3 unreachable or upload failed. */
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "modbus/regmap.h"
#include "modbus/stream.h"

#include <cjson/cJSON.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

void cli_stream_progress(void *ctx, const stream_progress_t *p)
{
    cli_stream_ctx_t *x = ctx;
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
           "       cncnet stream PROGRAM.nc --rtu DEVICE[,BAUD[,PARITY[,DATA[,STOP]]]] [...]\n"
           "       cncnet stream --host HOST --port PORT [--stop] [--clear] [--status [--json]]\n\n"
           "Uploads PROGRAM.nc to a cncnet Modbus controller (register map: docs/modbus.md) exactly\n"
           "once: numbered chunks with a CRC-16 each, retransmission with the same number after a\n"
           "timeout, bounded reconnects with backoff, resume from the controller's acknowledged\n"
           "chunk, and a CRC-32 of the whole program checked at COMMIT. Prints that CRC-32 (raw\n"
           "bytes, 8 lowercase hex digits).\n\n"
           "  --host HOST        controller address: 127.0.0.1, ::1 or a name (default %s);\n"
           "                     HOST:PORT and [V6]:PORT set the port too\n"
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
           "  --quiet            no progress output\n\n"
           "Without PROGRAM, to recover a controller (in this order when combined):\n"
           "  --stop             stop a running or paused program, or a parse or simulation\n"
           "                     in progress (state BUSY)\n"
           "  --clear            clear a fault (ERROR) or forget the loaded program, or abort an\n"
           "                     upload no client owns any more: the controller is IDLE after it\n"
           "  --status           print the controller's state, one 'name value' line per field\n"
           "  --json             with --status: one JSON object instead\n\n"
           "exit status: 0 DONE (or uploaded, without --follow; or --stop/--clear/--status done,\n"
           "also when there was nothing to stop or clear), 1 ended in ERROR or STOPPED (or the\n"
           "controller's state refused --clear: stop it first), 2 bad input (options, an empty\n"
           "program, a program line the controller refused: message PROGRAM:LINE: reason),\n"
           "3 controller unreachable or upload failed.\n",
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

static void print_status(const stream_status_t *s, int json)
{
    char crc[2][16];
    snprintf(crc[0], sizeof crc[0], "%08x", s->prog_crc);
    snprintf(crc[1], sizeof crc[1], "%08x", s->upload_crc);
    static const char *ax[] = {"x", "y", "z", "a", "b"};
    if (json) {
        cJSON *j = cJSON_CreateObject();
        cJSON_AddStringToObject(j, "state", regmap_state_name(s->state));
        cJSON_AddNumberToObject(j, "state_code", s->state);
        cJSON_AddNumberToObject(j, "error", s->error);
        cJSON_AddStringToObject(j, "error_name", regmap_error_name(s->error));
        cJSON_AddStringToObject(j, "error_text", s->text);
        cJSON_AddStringToObject(j, "job", regmap_job_name(s->job));
        cJSON_AddNumberToObject(j, "job_ms", s->job_ms);
        cJSON_AddNumberToObject(j, "line", s->cur_line);
        cJSON_AddNumberToObject(j, "total_lines", s->total_lines);
        for (int k = 0; k < 5; k++)
            cJSON_AddNumberToObject(j, ax[k], s->pos[k]);
        cJSON_AddNumberToObject(j, "bytes_rx", s->bytes_rx);
        cJSON_AddNumberToObject(j, "lines_rx", s->lines_rx);
        cJSON_AddNumberToObject(j, "upload_len", s->upload_len);
        cJSON_AddStringToObject(j, "upload_crc", crc[1]);
        cJSON_AddStringToObject(j, "prog_crc", crc[0]);
        cJSON_AddNumberToObject(j, "ack_seq", s->ack_seq);
        cJSON_AddNumberToObject(j, "buf_free", s->buf_free);
        cJSON_AddNumberToObject(j, "last_cmd_seq", s->last_cmd_seq);
        cJSON_AddNumberToObject(j, "last_cmd_res", s->last_cmd_res);
        cJSON_AddNumberToObject(j, "last_reject", s->last_reject);
        cJSON_AddNumberToObject(j, "rejects", s->rejects);
        cJSON_AddBoolToObject(j, "owned", s->owned != 0);
        cJSON_AddNumberToObject(j, "heartbeat", s->heartbeat);
        cJSON_AddNumberToObject(j, "speed", s->speed);
        char *t = cJSON_PrintUnformatted(j);
        if (t)
            printf("%s\n", t);
        free(t);
        cJSON_Delete(j);
        return;
    }
    printf("state %s\n", regmap_state_name(s->state));
    printf("error %d %s\n", s->error, regmap_error_name(s->error));
    if (s->text[0])
        printf("error_text %s\n", s->text);
    printf("job %s\njob_ms %d\n", regmap_job_name(s->job), s->job_ms);
    printf("line %u\ntotal_lines %u\n", s->cur_line, s->total_lines);
    for (int k = 0; k < 5; k++)
        printf("%s %.3f\n", ax[k], s->pos[k]);
    printf("bytes_rx %u\nlines_rx %u\nupload_len %u\nupload_crc %s\nprog_crc %s\n", s->bytes_rx,
           s->lines_rx, s->upload_len, crc[1], crc[0]);
    printf("ack_seq %u\nbuf_free %u\nlast_cmd_seq %u\nlast_cmd_res %u\nlast_reject %u\n", s->ack_seq,
           s->buf_free, s->last_cmd_seq, s->last_cmd_res, s->last_reject);
    printf("rejects %u\nowned %u\nheartbeat %u\nspeed %.2f\n", s->rejects, s->owned, s->heartbeat,
           s->speed);
}

/* --stop / --clear / --status, in that order. */
static int control(const stream_opts_t *o, int stop, int clear, int status, int json, int quiet)
{
    const char *C = "stream";
    int cmds[2] = {stop ? RM_C_STOP : 0, clear ? RM_C_CLEAR : 0};
    for (int i = 0; i < 2; i++) {
        if (!cmds[i])
            continue;
        int sent = 0;
        stream_status_t b, a;
        int rc = stream_control(o, cmds[i], &sent, &b, &a);
        if (rc < 0)
            return cli_fail(C, rc);
        if (rc > 0) {
            fprintf(stderr, "cncnet stream: %s\n", cnc_last_error());
            return 1;
        }
        if (quiet)
            continue;
        if (!sent)
            printf("nothing to %s: the controller is %s\n", i == 0 ? "stop" : "clear",
                   regmap_state_name(b.state));
        else if (i == 0)
            printf("stopped: %s -> %s at line %u\n", regmap_state_name(b.state),
                   regmap_state_name(a.state), a.cur_line);
        else
            printf("cleared: %s -> %s\n", regmap_state_name(b.state), regmap_state_name(a.state));
    }
    if (status) {
        stream_status_t s;
        int rc = stream_status(o, &s);
        if (rc < 0)
            return cli_fail(C, rc);
        print_status(&s, json);
    }
    return 0;
}

void cli_stream_begin(const char *path, uint32_t crc32, size_t n)
{
    printf("crc32 %08x  %zu bytes  %s\n", crc32, n, path);
    fflush(stdout); /* before the progress on stderr */
}

int cli_stream_finish(const stream_opts_t *o, const cli_stream_ctx_t *px, int rc,
                      const stream_result_t *r)
{
    const char *C = "stream";
    if (px->tty && !px->quiet)
        fprintf(stderr, "\n");
    if (r->chunks || r->upload_s > 0) {
        printf("uploaded in %.3f s: %ld chunks, %ld retransmits, %ld reconnects, %ld busy",
               r->upload_s, r->chunks, r->retransmits, r->reconnects, r->busy);
        if (r->resumed_at >= 0)
            printf(", resumed at byte %ld", r->resumed_at);
        printf("\n");
    }
    if (rc < 0)
        return cli_fail(C, rc);
    printf("state %s line %u", regmap_state_name(r->state), r->line);
    if (r->state == RM_S_ERROR)
        printf(" error %s", regmap_error_name(r->error));
    printf("\n");
    if (r->state == RM_S_ERROR || (o->follow && r->state == RM_S_STOPPED)) {
        fprintf(stderr, "cncnet stream: the program ended %s at line %u%s%s\n",
                regmap_state_name(r->state), r->line, r->text[0] ? ": " : "", r->text);
        return 1;
    }
    if (o->start && !r->started) { /* a STOP caught COMMIT's parse: nothing was started */
        fprintf(stderr, "cncnet stream: the controller is %s: the program was not started\n",
                regmap_state_name(r->state));
        return 1;
    }
    return 0;
}

int cmd_stream(int argc, char **argv)
{
    const char *C = "stream";
    stream_opts_t o;
    stream_opts_default(&o);
    cli_stream_ctx_t px = {.tty = isatty(2), .last_state = -1};
    const char *path = NULL;
    int stop = 0, clear = 0, status = 0, json = 0, port_given = 0;
    char host[1024]; /* a DNS name is at most 253 bytes */
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v;
        long n;
        if (cli_is_help(a))
            return usage_text();
#define VAL() do { if (!(v = cli_value(C, argc, argv, &i))) return 2; } while (0)
#define INT(lo, hi, dst) do { VAL(); if (cnc_parse_int(v, a, lo, hi, &n) < 0) return cli_fail(C, CNC_EINVAL); dst = (int)n; } while (0)
        if (!strcmp(a, "--host")) {
            VAL();
            /* HOST:PORT, [V6]:PORT (the address as `controller --listen` takes it) or a host */
            int pn;
            if (stream_parse_address(v, host, sizeof host, &pn) < 0)
                return cli_usage(C, "--host: %s", cnc_last_error());
            if (pn == 0)
                return cli_usage(C, "--host %s: port 0 cannot be connected to", v);
            o.host = host;
            if (pn > 0 && !port_given)
                o.port = pn;
        }
        else if (!strcmp(a, "--port")) { INT(1, 65535, o.port); port_given = 1; }
        else if (!strcmp(a, "--stop")) stop = 1;
        else if (!strcmp(a, "--clear")) clear = 1;
        else if (!strcmp(a, "--status")) status = 1;
        else if (!strcmp(a, "--json")) json = 1;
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
    int ctl = stop || clear || status;
    if (ctl && path)
        return cli_usage(C, "--stop, --clear and --status take no PROGRAM ('%s')", path);
    if (ctl && (o.start || o.follow))
        return cli_usage(C, "--start and --follow go with a PROGRAM, not --stop/--clear/--status");
    if (json && !status)
        return cli_usage(C, "--json goes with --status");
    if (!path && !ctl)
        return cli_usage(C, "no program given (or --stop, --clear, --status)");
    if (o.follow && !o.start)
        return cli_usage(C, "--follow needs --start");
    if (o.rtu) {
        regmap_serial_t sl;
        if (regmap_parse_serial(o.rtu, &sl) < 0)
            return cli_usage(C, "--rtu: %s", cnc_last_error());
        if (o.unit < 1 || o.unit > 247) /* 0 is a broadcast on a bus: never answered */
            return cli_usage(C, "--unit %d: an RTU unit id is 1..247", o.unit);
    }
    signal(SIGPIPE, SIG_IGN);
    if (ctl)
        return control(&o, stop, clear, status, json, px.quiet);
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
    cli_stream_begin(path, regmap_crc32(0, data, n), n);
    o.progress = cli_stream_progress;
    o.ctx = &px;
    o.name = path;
    stream_result_t r;
    rc = stream_program(&o, data, n, &r);
    free(data);
    return cli_stream_finish(&o, &px, rc, &r);
}
