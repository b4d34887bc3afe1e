/* stream.h — `cncnet stream`: upload a program to a controller over Modbus TCP (libmodbus
 * client) with the register map of regmap.h / docs/modbus.md, exactly once, then start it and
 * follow it.
 *
 * Exactly once, in short: every chunk has a sequence number, the controller appends SEQ =
 * ACK_SEQ+1 and re-acknowledges SEQ = ACK_SEQ without appending; after any lost or late reply the
 * client retransmits the same chunk (same SEQ) and, after a reconnect, reads ACK_SEQ/BYTES_RX and
 * the announced length/CRC-32 to resume exactly where the controller is; COMMIT compares the
 * CRC-32 of everything received with the one BEGIN announced. libmodbus's own link recovery is
 * never enabled (it loops forever; modbus-notes §1): reconnects are ours, bounded, with backoff.
 *
 * COMMIT and START are answered at once and run their parse / simulation in the background
 * (STATE BUSY); the client polls until BUSY ends, bounded by the controller's JOB_LIMIT.
 */
#ifndef STREAM_H
#define STREAM_H

#include <stddef.h>
#include <stdint.h>
#include "modbus/regmap.h"

typedef struct {
    int phase;            /* 0 uploading, 1 running */
    uint32_t sent, total; /* program bytes acknowledged / program size */
    uint32_t line, lines; /* CUR_LINE / TOTAL_LINES */
    int state;            /* RM_S_* */
    double pos[5];        /* X Y Z mm, A B degrees */
} stream_progress_t;

typedef struct {
    const char *host;     /* "127.0.0.1", "::1", a name */
    int port;             /* 1502 */
    int unit;             /* unit id: 1 */
    int timeout_ms;       /* response timeout per request: 1000 */
    int retries;          /* consecutive failed attempts before giving up: 8 */
    int backoff_ms;       /* first reconnect delay, doubled each time: 50 */
    int backoff_max_ms;   /* cap on the delay: 2000 */
    int busy_max_ms;      /* how long "busy" (exception 06) may last before giving up: 30000 */
    int poll_ms;          /* status polling while following: 100 */
    int start, follow;    /* START after COMMIT; poll until DONE/ERROR/STOPPED */
    void (*progress)(void *ctx, const stream_progress_t *p);
    void *ctx;
    /* Modbus RTU on a serial line instead of TCP (host/port unused): "DEVICE[,BAUD[,PARITY[,
     * DATA[,STOP]]]]" (regmap_parse_serial). Same map and exactly-once rules; RTU has no
     * transaction id, so a retransmission is always preceded by a flush of the line. */
    const char *rtu;
    const char *name;     /* the program's name in messages ("part.nc:3: ..."): "program" */
} stream_opts_t;

typedef struct {
    uint32_t crc32;       /* CRC-32 of the program's raw bytes */
    int state;            /* the controller's last state (RM_S_*), -1 if never read */
    int error;            /* its ERROR register then */
    uint32_t line;        /* CUR_LINE then */
    long chunks, retransmits, reconnects, busy, resyncs;
    long resumed_at;      /* byte offset an interrupted upload was resumed from, -1 if none */
    double upload_s;      /* BEGIN to COMMIT, seconds */
    int started;          /* START was sent and executed */
    char text[2 * RM_TXT_N + 1]; /* with state ERROR: the controller's reason (ERR_TEXT) */
} stream_result_t;

/* The controller's status block and the text of ERROR, decoded (docs/modbus.md "Status"). */
typedef struct {
    int state, error, job, job_ms;
    unsigned last_cmd_seq, last_cmd_res, ack_seq, last_reject, rejects, heartbeat, owned;
    uint32_t bytes_rx, buf_free, lines_rx, cur_line, total_lines, prog_crc, upload_len, upload_crc;
    double pos[5];        /* X Y Z mm, A B degrees */
    double speed;         /* run speed factor */
    char text[2 * RM_TXT_N + 1]; /* why STATE is ERROR ("" otherwise) */
} stream_status_t;

void stream_opts_default(stream_opts_t *o);
/* Upload data[0..n) and, as o asks, start and follow it. Returns 0 when the upload (and START)
 * succeeded: r->state then tells how the run ended. CNC_EIO when the controller cannot be
 * reached or the upload fails (message names the cause), CNC_EINVAL for an empty or too large
 * program. r is filled in either case. */
int stream_program(const stream_opts_t *o, const uint8_t *data, size_t n, stream_result_t *r);
/* A program line the controller refused (a control byte, a line over MAX_LINE, a line COMMIT's
 * parse refused) is CNC_EFORMAT, with a message "NAME:LINE: reason": bad input, not a failure of
 * the link. */

/* Read the status of the controller at o (host/port or rtu, unit, timeouts). 0, or CNC_EIO when
 * it cannot be reached or is not a cncnet controller. */
int stream_status(const stream_opts_t *o, stream_status_t *st);

/* Bring a controller back without knowing its sequence numbers. cmd RM_C_STOP: stop a running
 * or paused program, or a parse / simulation in BUSY (FC06, needs no CMD_SEQ). cmd RM_C_CLEAR:
 * clear a fault or forget the loaded program (CLEAR with LAST_CMD_SEQ+1), or abort an upload no
 * connection owns (ABORT): the controller is IDLE after it. *sent = 0 when there was nothing to
 * do. before/after (may be NULL) get the status around it. Returns 0; 1 when the state does not
 * allow it (message: e.g. "RUNNING: --stop first"); CNC_EIO unreachable. */
int stream_control(const stream_opts_t *o, int cmd, int *sent, stream_status_t *before,
                   stream_status_t *after);

/* A controller's address as `stream --host` takes it: "HOST:PORT" or "[V6]:PORT" (parsed by
 * modbus_parse_hostport, the one parser of that form, which `controller --listen` and
 * `plan --stream` use directly), or a host alone: "127.0.0.1", a name, or a bare IPv6 address
 * ("::1": more than one colon and no brackets), which sets *port = -1. host gets at most n bytes.
 * CNC_EINVAL with a message naming s otherwise. */
int stream_parse_address(const char *s, char *host, size_t n, int *port);

#endif
