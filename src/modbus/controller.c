/* controller.c — the Modbus TCP controller (controller.h): poll loop, our own framing and MBAP
 * checks, the register map's upload and command rules (docs/modbus.md), and the run tick.
 *
 * Division of labour with libmodbus 3.1.6: it listens (modbus_tcp_pi_listen, IPv4 and IPv6) and
 * builds every reply (modbus_reply / modbus_reply_exception on a frame we have already checked);
 * we read the bytes, because its modbus_receive trusts the function code over the MBAP length,
 * ignores the protocol id, blocks on one socket and flushes pipelined frames after an unknown FC
 * (docs/modbus.md "Server hardening"). Function codes other than 03/04/06/16/23 never
 * reach modbus_reply, which also keeps us clear of its FC 07/11 over-read (libmodbus #837).
 *
 * The parse (COMMIT) and the simulation (START) take time proportional to the program, and a
 * poll loop that waits for them answers nobody, not even a STOP. They run in a worker thread
 * (job_t): it owns a copy of everything it reads and writes nothing the loop reads but its own
 * job_t, which the loop takes over once `done` is set; a self-pipe wakes the loop at that moment.
 */
/* setpriority (XSI) for the worker's nice value */
#define _XOPEN_SOURCE 700
#include "modbus/controller.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "modbus_internal.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <modbus/modbus.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#define ADU_MAX 260     /* MODBUS_TCP_MAX_ADU_LENGTH: 7-byte MBAP + 253-byte PDU */
#define MAP_HOLDING (RM_TXT_ADDR + RM_TXT_N) /* holding registers 0..403 (blocks checked by us) */

/* One background job: COMMIT's parse (RM_J_PARSE) or START's simulation (RM_J_SIMULATE, which
 * parses first when the program has no parse yet, after a STOP during COMMIT's). The worker
 * reads only what is in here and writes only here; `done` hands the whole struct back. */
typedef struct {
    pthread_t th;
    atomic_int done;   /* the worker has finished: the fields below are the loop's again */
    atomic_int cancel; /* the result is void: skip what has not begun (the parse and the
                          simulation themselves cannot be interrupted) */
    int kind;          /* RM_J_* */
    int do_parse, do_sim;
    int voided;        /* loop only: STOP or the time limit threw the result away */
    double t0;
    char *text;        /* the job's own copy of the program: a BEGIN may realloc c->prog */
    size_t n;
    sim_opts_t so;
    long max_moves;
    gc_prog_t gp;
    sim_result_t sr;
    int have_gp, have_sr;
    int fail;          /* 0, or RM_E_PARSE, RM_E_RUN, RM_E_BOUND */
    uint32_t line;     /* with RM_E_PARSE: the line that does not parse */
    char err[512];
    int wake;          /* write end of the controller's self-pipe */
} job_t;

typedef struct {
    int fd, id;
    uint8_t buf[2 * ADU_MAX]; /* room for one whole frame plus the start of the next */
    size_t have;
    double t_frame;  /* when the first byte of the frame now in buf arrived */
    double t_active; /* last byte received */
} conn_t;

struct controller {
    controller_opts_t o;
    modbus_t *mb;
    modbus_t *rtu;   /* the serial line (o.rtu), NULL without one */
    int rfd;         /* its file descriptor */
    modbus_mapping_t *map;
    int lfd, port;
    conn_t *conns;
    int nconn, next_id;
    controller_stats_t st;
    /* the machine */
    int state, error, owner;
    uint16_t last_cmd_seq, last_cmd_res, ack_seq, last_reject, rejects, heartbeat;
    uint16_t last_chunk_len, last_chunk_crc;
    uint32_t bytes_rx, lines_rx, upload_len, upload_crc, prog_crc, total_lines, cur_line;
    int line_len; /* bytes of the line being received (for MAX_LINE) */
    double fifo_used;
    uint8_t *prog;
    uint16_t cmd_shadow[RM_CMD_N];
    double t_last, t_tick;
    runner_t run;
    /* the run: the parsed program (COMMIT) and its simulation (the first START) */
    sim_opts_t so;
    gc_prog_t gp;
    sim_result_t sr;
    int have_gp, have_sr;
    char err[512]; /* why STATE is ERROR (parse error or finding), for controller_error_text */
    job_t *job;    /* the job running (or finishing after it was voided), NULL when none */
    int wake[2];   /* self-pipe: the worker writes a byte when it is done */
};

void controller_opts_default(controller_opts_t *o)
{
    memset(o, 0, sizeof *o);
    o->unit_id = 1;
    o->max_conn = 8;
    o->frame_timeout_ms = 500;
    o->idle_timeout_ms = 60000;
    o->buf_cap = 8192;
    o->max_prog = 4u << 20;
    o->max_line = 256;
    o->speed = 1.0;
    o->rapid_mm_min = 5000;
    o->rotary_deg_min = 3600;
    o->tick_ms = 20;
    o->job_limit_ms = 30000;
    o->max_moves = 2000000;
}

const char *controller_runner_name(void)
{
    return "the dry-run simulator";
}

static int set_nonblock(int fd)
{
    int fl = fcntl(fd, F_GETFL);
    return fl < 0 ? -1 : fcntl(fd, F_SETFL, fl | O_NONBLOCK);
}

/* Open the serial line for Modbus RTU. libmodbus does the framing (3.5-character silence is
 * approximated by its byte timeout) and the CRC-16; it also drops frames for other units, so
 * only frames for us (or broadcasts) come back from modbus_receive. */
static int rtu_open(controller_t *c, const char *spec)
{
    regmap_serial_t sl;
    CNC_TRY(regmap_parse_serial(spec, &sl));
    c->rtu = modbus_new_rtu(sl.device, sl.baud, sl.parity, sl.data_bits, sl.stop_bits);
    CNC_CHECK(c->rtu, CNC_EINVAL, "serial line '%s': %s", spec, modbus_strerror(errno));
    modbus_set_slave(c->rtu, c->o.unit_id);
    modbus_set_error_recovery(c->rtu, MODBUS_ERROR_RECOVERY_NONE);
    /* a frame must be complete frame_timeout_ms after its first byte (as on TCP); libmodbus
     * measures it between bytes, which bounds a stalled frame all the same */
    int ft = c->o.frame_timeout_ms;
    modbus_set_byte_timeout(c->rtu, (uint32_t)(ft / 1000), (uint32_t)(ft % 1000) * 1000);
    if (modbus_connect(c->rtu) < 0) {
        int e = errno;
        return cnc_error_set(CNC_EIO, "cannot open serial line %s: %s", sl.device,
                             modbus_strerror(e));
    }
    c->rfd = modbus_get_socket(c->rtu);
    return 0;
}

int controller_open(const controller_opts_t *o, controller_t **out)
{
    *out = NULL;
    CNC_CHECK(o->max_conn >= 1 && o->max_conn <= 1024, CNC_EINVAL, "connection cap %d (1..1024)",
              o->max_conn);
    CNC_CHECK(o->buf_cap >= RM_CHUNK_BYTES, CNC_EINVAL,
              "receive buffer %u bytes is smaller than one chunk (%d)", o->buf_cap, RM_CHUNK_BYTES);
    CNC_CHECK(o->max_prog >= 1 && o->max_line >= 1 && o->max_line <= 65535, CNC_EINVAL,
              "bad program limits");
    CNC_CHECK(o->frame_timeout_ms > 0 && o->idle_timeout_ms > 0 && o->tick_ms > 0, CNC_EINVAL,
              "timeouts must be positive");
    CNC_CHECK(o->speed > 0 && isfinite(o->speed), CNC_EINVAL, "speed factor %g", o->speed);
    CNC_CHECK(o->unit_id >= 1 && o->unit_id <= 247, CNC_EINVAL, "unit id %d (1..247)", o->unit_id);
    CNC_CHECK(o->job_limit_ms >= 0 && o->max_moves >= 1, CNC_EINVAL, "bad job limits");
    controller_t *c = cnc_calloc(1, sizeof *c);
    if (!c)
        return CNC_ENOMEM;
    c->o = *o;
    if (o->sim) {
        c->so = *o->sim;
    } else {
        /* no stock: a 1 µm cube at the work zero (nothing to crash into); 8 cells suffice */
        sim_opts_default(&c->so);
        c->so.stock_mm[0] = c->so.stock_mm[1] = c->so.stock_mm[2] = 1e-3;
        c->so.res = 8;
        c->so.mach.fix.kind = MF_FIX_NONE; /* nothing held: no vise to crash into */
    }
    c->o.sim = NULL; /* copied */
    c->lfd = -1;
    c->rfd = -1;
    c->wake[0] = c->wake[1] = -1;
    c->owner = -1;
    c->next_id = 1;
    c->conns = cnc_calloc((size_t)o->max_conn, sizeof *c->conns);
    c->map = modbus_mapping_new_start_address(0, 0, 0, 0, 0, MAP_HOLDING, 0, RM_ST_N);
    if (!c->conns || !c->map) {
        controller_close(c);
        return cnc_error_set(CNC_ENOMEM, "out of memory for the register map");
    }
    if (pipe(c->wake) < 0) {
        int e = errno;
        c->wake[0] = c->wake[1] = -1;
        controller_close(c);
        return cnc_error_set(CNC_EIO, "pipe: %s", strerror(e));
    }
    for (int k = 0; k < 2; k++) {
        set_nonblock(c->wake[k]); /* the worker never blocks on a full pipe: one byte is enough */
        fcntl(c->wake[k], F_SETFD, FD_CLOEXEC);
    }
    if (o->listen) {
        char host[256], port[16];
        int pn;
        int rc = modbus_parse_hostport(o->listen, host, sizeof host, &pn);
        if (rc < 0) {
            controller_close(c);
            return rc;
        }
        snprintf(port, sizeof port, "%d", pn);
        c->mb = modbus_new_tcp_pi(host, port);
        if (c->mb)
            c->lfd = modbus_tcp_pi_listen(c->mb, 16);
        if (!c->mb || c->lfd < 0) {
            int e = errno;
            controller_close(c);
            return cnc_error_set(CNC_EIO, "cannot listen on %s: %s", o->listen, modbus_strerror(e));
        }
        set_nonblock(c->lfd);
        struct sockaddr_storage ss;
        socklen_t sl = sizeof ss;
        if (getsockname(c->lfd, (struct sockaddr *)&ss, &sl) == 0)
            c->port = ss.ss_family == AF_INET6 ? ntohs(((struct sockaddr_in6 *)&ss)->sin6_port)
                                               : ntohs(((struct sockaddr_in *)&ss)->sin_port);
    } else {
        c->mb = modbus_new_tcp("127.0.0.1", 1502); /* only builds replies; never connects */
        if (!c->mb) {
            controller_close(c);
            return cnc_error_set(CNC_ENOMEM, "cannot create a libmodbus context");
        }
    }
    if (o->rtu) {
        int rc = rtu_open(c, o->rtu);
        if (rc < 0) {
            controller_close(c);
            return rc;
        }
    }
    c->t_last = c->t_tick = cnc_now();
    *out = c;
    return 0;
}

int controller_port(const controller_t *c)
{
    return c->port;
}

const char *controller_error_text(const controller_t *c)
{
    return c->state == RM_S_ERROR ? c->err : "";
}

/* Forget the parsed program and its simulation (a new upload, CLEAR, close). */
static void drop_run(controller_t *c)
{
    if (c->have_gp)
        gcode_free(&c->gp);
    if (c->have_sr)
        sim_free(&c->sr);
    c->have_gp = c->have_sr = 0;
}

/* The controller's error code for a simulator finding kind (docs/modbus.md). */
static int finding_code(const char *kind)
{
    static const struct { const char *k; int e; } t[] = {
        {"rapid-in-material", RM_E_CRASH}, {"limit", RM_E_LIMIT}, {"tool-missing", RM_E_TOOL},
        {"no-retract", RM_E_RETRACT},      {"spindle-off", RM_E_SPINDLE},
        {"setup-spindle", RM_E_SPINDLE},   {"zero-feed", RM_E_FEED}, {"no-end", RM_E_NO_END}};
    for (size_t i = 0; i < sizeof t / sizeof t[0]; i++)
        if (!strcmp(kind, t[i].k))
            return t[i].e;
    return RM_E_FINDING;
}

/* START with a simulation at hand: set the runner up. The first error-level finding in program
 * order decides where the run will stop in ERROR; one about the whole program (line 0, e.g. no
 * M2) stops it at the end. */
static void start_run(controller_t *c)
{
    double home[5] = {0, 0, c->so.mach.lim[MF_Z][1], 0, 0}; /* sim.h: the machine starts homed */
    runner_init(&c->run, &c->gp, c->sr.move_end_s, home);
    const gc_note_t *first = NULL;
    for (int i = 0; i < c->sr.n_notes; i++) {
        const gc_note_t *n = &c->sr.notes[i];
        if (n->level != GC_NOTE_ERROR)
            continue;
        if (!first || (n->line > 0 && (first->line == 0 || n->line < first->line)))
            first = n;
    }
    c->err[0] = 0;
    if (first) {
        c->run.stop_err = finding_code(first->kind);
        c->run.stop_line = first->line;
        if (first->line > 0)
            snprintf(c->err, sizeof c->err, "line %d: %s [%s]", first->line, first->text, first->kind);
        else
            snprintf(c->err, sizeof c->err, "%s [%s]", first->text, first->kind);
    }
}

/* ---- the background job ------------------------------------------------------------------ */
static void notify(controller_t *c, int state0)
{
    if (c->state != state0 && c->o.on_state)
        c->o.on_state(c->o.ctx, c, state0, c->state);
}

static void job_free(job_t *j)
{
    if (j->have_gp)
        gcode_free(&j->gp);
    if (j->have_sr)
        sim_free(&j->sr);
    free(j->text);
    free(j);
}

static void *job_main(void *arg)
{
    job_t *j = arg;
    /* On Linux the nice value is a thread's (and the OpenMP team the simulator starts from this
     * thread inherits it): the loop, which only ever waits, then wins the CPU at once when a
     * request arrives, even with every core busy simulating. Failure is harmless. */
    (void)setpriority(PRIO_PROCESS, 0, 10);
    if (j->do_parse) {
        gcode_opts_t go;
        sim_gcode_opts(&j->so, &go);
        int rc = gcode_parse(j->text, j->n, "program", &go, &j->gp);
        j->have_gp = 1;
        if (rc < 0) {
            j->fail = rc == CNC_EFORMAT ? RM_E_PARSE : RM_E_RUN;
            j->line = (uint32_t)j->gp.n_lines;
            snprintf(j->err, sizeof j->err, "%s", cnc_last_error());
        } else if (j->gp.n > j->max_moves) {
            /* checked before the simulation, whose time and memory grow with the moves */
            j->fail = RM_E_BOUND;
            snprintf(j->err, sizeof j->err, "the program expands to %d moves, more than the "
                     "controller's limit of %ld (--max-moves)", j->gp.n, j->max_moves);
        }
    }
    if (!j->fail && j->do_sim && !atomic_load(&j->cancel)) {
        memset(&j->sr, 0, sizeof j->sr);
        int rc = sim_run(&j->gp, &j->so, &j->sr);
        j->have_sr = 1;
        if (rc < 0) {
            j->fail = RM_E_RUN;
            snprintf(j->err, sizeof j->err, "simulator: %s", cnc_last_error());
        }
    }
    int wake = j->wake;
    atomic_store(&j->done, 1); /* from here on j is the loop's: touch nothing of it */
    ssize_t w = write(wake, "j", 1); /* a full pipe already holds a wake-up */
    (void)w;
    return NULL;
}

/* Start a job of this kind on the program held. Returns 0, or -1 (with c->err) when it cannot
 * (memory, threads). */
static int job_start(controller_t *c, int kind)
{
    job_t *j = cnc_calloc(1, sizeof *j);
    if (!j) {
        snprintf(c->err, sizeof c->err, "out of memory for the %s", regmap_job_name(kind));
        return -1;
    }
    atomic_init(&j->done, 0);
    atomic_init(&j->cancel, 0);
    j->kind = kind;
    j->do_parse = kind == RM_J_PARSE || !c->have_gp;
    j->do_sim = kind == RM_J_SIMULATE;
    j->so = c->so;
    j->max_moves = c->o.max_moves;
    j->wake = c->wake[1];
    j->t0 = cnc_now();
    if (j->do_parse) {
        j->text = malloc(c->bytes_rx ? c->bytes_rx : 1);
        if (!j->text) {
            free(j);
            snprintf(c->err, sizeof c->err, "out of memory for the parse");
            return -1;
        }
        memcpy(j->text, c->prog, c->bytes_rx);
        j->n = c->bytes_rx;
    } else {
        j->gp = c->gp; /* the parse moves into the job and comes back with the simulation */
        j->have_gp = 1;
        c->have_gp = 0;
    }
    int e = pthread_create(&j->th, NULL, job_main, j);
    if (e != 0) {
        if (!j->do_parse) {
            c->gp = j->gp;
            c->have_gp = 1;
            j->have_gp = 0;
        }
        job_free(j);
        snprintf(c->err, sizeof c->err, "cannot start a thread: %s", strerror(e));
        return -1;
    }
    if (j->do_parse)
        drop_run(c);
    c->job = j;
    return 0;
}

/* STOP or the time limit: the state moves on without the job; its result will be dropped. */
static void job_void(controller_t *c)
{
    c->job->voided = 1;
    atomic_store(&c->job->cancel, 1);
}

/* Take over a finished job: a void one is freed; otherwise the machine leaves BUSY (a job that is
 * not void exists only in BUSY) for LOADED, RUNNING or ERROR. */
static void job_collect(controller_t *c, double now)
{
    job_t *j = c->job;
    if (!j || !atomic_load(&j->done))
        return;
    pthread_join(j->th, NULL);
    c->job = NULL;
    if (j->voided) {
        job_free(j);
        return;
    }
    int state0 = c->state;
    drop_run(c);
    c->gp = j->gp, c->have_gp = j->have_gp, j->have_gp = 0;
    c->sr = j->sr, c->have_sr = j->have_sr, j->have_sr = 0;
    if (j->fail) {
        c->state = RM_S_ERROR;
        c->error = j->fail;
        c->cur_line = j->line;
        snprintf(c->err, sizeof c->err, "%s", j->err);
        drop_run(c);
    } else if (j->kind == RM_J_PARSE) {
        c->state = RM_S_LOADED;
    } else {
        start_run(c);
        c->state = RM_S_RUNNING;
        c->t_last = now; /* the run's clock starts now, not at START */
    }
    job_free(j);
    notify(c, state0);
}

/* The wall-clock bound on a job (docs/modbus.md "Bounds"). */
static void job_check(controller_t *c, double now)
{
    job_collect(c, now);
    job_t *j = c->job;
    if (!j || j->voided || c->o.job_limit_ms <= 0 || (now - j->t0) * 1000 < c->o.job_limit_ms)
        return;
    int state0 = c->state;
    job_void(c);
    c->state = RM_S_ERROR;
    c->error = RM_E_BOUND;
    c->cur_line = 0;
    snprintf(c->err, sizeof c->err, "%s did not finish within %d ms (--job-limit); until it "
             "ends in the background, COMMIT and START answer busy",
             j->kind == RM_J_PARSE ? "COMMIT's parse" : "START's simulation", c->o.job_limit_ms);
    notify(c, state0);
}

int controller_connections(const controller_t *c)
{
    return c->nconn;
}

void controller_stats(const controller_t *c, controller_stats_t *s)
{
    *s = c->st;
}

const uint8_t *controller_program(const controller_t *c, size_t *n)
{
    *n = c->bytes_rx;
    return c->prog;
}

void controller_close(controller_t *c)
{
    if (!c)
        return;
    if (c->job) {
        /* it reads the tool table the caller owns, so it must end before we return */
        job_void(c);
        pthread_join(c->job->th, NULL);
        job_free(c->job);
        c->job = NULL;
    }
    for (int k = 0; k < 2; k++)
        if (c->wake[k] >= 0)
            close(c->wake[k]);
    for (int i = 0; i < c->nconn; i++)
        if (c->conns[i].fd >= 0)
            close(c->conns[i].fd);
    if (c->lfd >= 0)
        close(c->lfd);
    if (c->mb) {
        modbus_set_socket(c->mb, -1); /* the sockets are ours: modbus_free must not close one */
        modbus_free(c->mb);
    }
    if (c->rtu) {
        modbus_close(c->rtu);
        modbus_free(c->rtu);
    }
    if (c->map)
        modbus_mapping_free(c->map);
    free(c->conns);
    free(c->prog);
    drop_run(c);
    free(c);
}

static void conn_drop(controller_t *c, int i);

/* At the cap: the connection to close for a new one, -1 when none may go. Idle clients (an HMI
 * that connected and went quiet, mbpoll left open) must not lock out the one that comes to send
 * STOP, so the connection silent longest goes; never one in the middle of a frame, and the
 * upload's owner only when nothing else can (its upload stays resumable). */
static int evict_victim(const controller_t *c)
{
    int best = -1;
    for (int pass = 0; pass < 2 && best < 0; pass++)
        for (int i = 0; i < c->nconn; i++) {
            const conn_t *k = &c->conns[i];
            if (k->have || (pass == 0 && k->id == c->owner))
                continue;
            if (best < 0 || k->t_active < c->conns[best].t_active)
                best = i;
        }
    return best;
}

int controller_adopt(controller_t *c, int fd)
{
    if (c->nconn >= c->o.max_conn) {
        int v = evict_victim(c);
        if (v < 0) {
            close(fd);
            c->st.refused++;
            return cnc_error_set(CNC_EINVAL, "connection cap %d reached", c->o.max_conn);
        }
        conn_drop(c, v);
        c->st.evicted++;
    }
    set_nonblock(fd);
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one); /* fails harmlessly on AF_UNIX */
    conn_t *k = &c->conns[c->nconn++];
    memset(k, 0, sizeof *k);
    k->fd = fd;
    k->id = c->next_id++;
    k->t_active = cnc_now();
    c->st.accepted++;
    return 0;
}

/* ---- status ------------------------------------------------------------------------------ */
static void fill_status(const controller_t *c, uint16_t *s)
{
    memset(s, 0, RM_ST_N * sizeof *s);
#define S(a) s[(a)-RM_ST_ADDR]
    S(RM_STATE) = (uint16_t)c->state;
    S(RM_ERROR) = (uint16_t)c->error;
    S(RM_LAST_CMD_SEQ) = c->last_cmd_seq;
    S(RM_LAST_CMD_RES) = c->last_cmd_res;
    S(RM_ACK_SEQ) = c->ack_seq;
    S(RM_LAST_REJECT) = c->last_reject;
    regmap_put_u32(&S(RM_BYTES_RX), c->bytes_rx);
    double fr = (double)c->o.buf_cap - ceil(c->fifo_used);
    regmap_put_u32(&S(RM_BUF_FREE), fr > 0 ? (uint32_t)fr : 0);
    regmap_put_u32(&S(RM_LINES_RX), c->lines_rx);
    regmap_put_u32(&S(RM_CUR_LINE), c->cur_line);
    regmap_put_u32(&S(RM_TOTAL_LINES), c->total_lines);
    for (int k = 0; k < 5; k++) {
        /* X Y Z in µm, A B in millidegrees: the same scale of 1000 per program unit */
        double v = round(c->run.pos[k] * 1000.0);
        v = v > 2147483647.0 ? 2147483647.0 : v < -2147483648.0 ? -2147483648.0 : v;
        regmap_put_u32(&S(RM_POS + 2 * k), (uint32_t)(int32_t)v);
    }
    S(RM_HEARTBEAT) = c->heartbeat;
    regmap_put_u32(&S(RM_PROG_CRC), c->prog_crc);
    regmap_put_u32(&S(RM_UPLOAD_LEN), c->upload_len);
    regmap_put_u32(&S(RM_UPLOAD_CRC), c->upload_crc);
    S(RM_REJECTS) = c->rejects;
    S(RM_OWNED) = c->owner >= 0;
    double sp = round(c->o.speed * 100);
    S(RM_SPEED) = (uint16_t)(sp > 65535 ? 65535 : sp);
    if (c->job) {
        double ms = (cnc_now() - c->job->t0) * 1000;
        S(RM_JOB) = (uint16_t)c->job->kind;
        S(RM_JOB_MS) = (uint16_t)(ms > 65535 ? 65535 : ms);
    }
#undef S
}

void controller_status(const controller_t *c, uint16_t out[RM_ST_N])
{
    fill_status(c, out);
}

/* Copy the machine into libmodbus's mapping just before it builds a reply. */
static void refresh_map(controller_t *c)
{
    uint16_t *h = c->map->tab_registers;
    memset(h, 0, MAP_HOLDING * sizeof *h);
    h[RM_MAGIC] = RM_MAGIC_VALUE;
    h[RM_PROTO_VER] = RM_PROTO_VERSION;
    h[RM_MAX_CHUNK] = RM_CHUNK_BYTES;
    regmap_put_u32(&h[RM_BUF_CAP], c->o.buf_cap);
    regmap_put_u32(&h[RM_MAX_PROG], c->o.max_prog);
    h[RM_CAPS] = RM_CAP_FC23 | RM_CAP_RESUME | RM_CAP_PAUSE | RM_CAP_SIM | RM_CAP_JOB;
    h[RM_MAX_LINE] = (uint16_t)c->o.max_line;
    h[RM_UNIT_ID] = (uint16_t)c->o.unit_id;
    regmap_put_u32(&h[RM_JOB_LIMIT], (uint32_t)c->o.job_limit_ms);
    regmap_put_u32(&h[RM_MAX_MOVES], (uint32_t)(c->o.max_moves > 0xFFFFFFFFL ? 0xFFFFFFFFL : c->o.max_moves));
    memcpy(&h[RM_CMD_ADDR], c->cmd_shadow, sizeof c->cmd_shadow);
    fill_status(c, &h[RM_ST_ADDR]);
    /* the reason for ERROR as text, so a client can say what the parser said without the log */
    const char *t = controller_error_text(c);
    size_t tl = strlen(t);
    for (size_t i = 0; i < 2 * RM_TXT_N - 1 && i < tl; i++) /* one NUL at least */
        h[RM_TXT_ADDR + i / 2] |= (uint16_t)((uint8_t)t[i] << (i % 2 ? 0 : 8));
    memcpy(c->map->tab_input_registers, &h[RM_ST_ADDR], RM_ST_N * sizeof *h);
}

/* ---- commands ----------------------------------------------------------------------------- */
/* A rejection: the reason goes to the diagnostic registers; nothing else changes. */
static int reject(controller_t *c, int reason, int exc)
{
    c->last_reject = (uint16_t)reason;
    c->rejects++;
    c->st.rejects++;
    return exc;
}

static int may_own(const controller_t *c, int conn)
{
    return c->owner < 0 || c->owner == conn;
}

/* Execute command cmd for connection conn. Returns 0 or a Modbus exception (nothing changed). */
static int run_command(controller_t *c, int conn, int cmd, uint32_t a0, uint32_t a1)
{
    int s = c->state;
    /* BUSY: the job decides what comes next; only STOP may overrule it. Busy (06), not
     * "not allowed" (03): the same command goes through once the job has ended. */
    if (s == RM_S_BUSY && (cmd == RM_C_BEGIN || cmd == RM_C_COMMIT || cmd == RM_C_START ||
                           cmd == RM_C_CLEAR))
        return reject(c, RM_E_JOB, RM_X_BUSY);
    switch (cmd) {
    case RM_C_BEGIN: {
        if (s == RM_S_RUNNING || s == RM_S_PAUSED || s == RM_S_ERROR)
            return reject(c, RM_E_STATE, RM_X_VALUE);
        if (s == RM_S_RECEIVING && !may_own(c, conn))
            return reject(c, RM_E_OWNER, RM_X_BUSY);
        if (a0 == 0 || a0 > c->o.max_prog)
            return reject(c, RM_E_SIZE, RM_X_VALUE);
        uint8_t *p = realloc(c->prog, a0);
        if (!p)
            return reject(c, RM_E_SIZE, RM_X_VALUE);
        c->prog = p;
        drop_run(c);
        c->state = RM_S_RECEIVING;
        c->error = 0;
        c->upload_len = a0;
        c->upload_crc = a1;
        c->bytes_rx = c->lines_rx = c->prog_crc = c->total_lines = c->cur_line = 0;
        c->ack_seq = c->last_chunk_len = c->last_chunk_crc = 0;
        c->line_len = 0;
        c->fifo_used = 0;
        c->owner = conn;
        memset(c->run.pos, 0, sizeof c->run.pos);
        return 0;
    }
    case RM_C_COMMIT:
        if (s != RM_S_RECEIVING)
            return reject(c, RM_E_STATE, RM_X_VALUE);
        if (!may_own(c, conn))
            return reject(c, RM_E_OWNER, RM_X_BUSY);
        if (c->bytes_rx != c->upload_len)
            return reject(c, RM_E_SHORT, RM_X_VALUE);
        if (c->prog_crc != c->upload_crc)
            return reject(c, RM_E_PROG_CRC, RM_X_VALUE);
        if (c->job)
            return reject(c, RM_E_JOB, RM_X_BUSY); /* a voided job is still finishing */
        c->total_lines = c->lines_rx + (c->line_len > 0);
        c->owner = -1;
        c->fifo_used = 0; /* the controller has the whole program: the buffer is free again */
        /* the parse runs in the worker: BUSY, then LOADED, or ERROR at the line that does not
         * parse */
        if (job_start(c, RM_J_PARSE) < 0) {
            c->state = RM_S_ERROR;
            c->error = RM_E_RUN;
            return 0;
        }
        c->state = RM_S_BUSY;
        return 0;
    case RM_C_ABORT:
        if (s != RM_S_RECEIVING)
            return reject(c, RM_E_STATE, RM_X_VALUE);
        if (!may_own(c, conn))
            return reject(c, RM_E_OWNER, RM_X_BUSY);
        c->state = RM_S_IDLE;
        c->owner = -1;
        c->fifo_used = 0;
        return 0;
    case RM_C_START:
        if (s != RM_S_LOADED && s != RM_S_DONE && s != RM_S_STOPPED)
            return reject(c, RM_E_STATE, RM_X_VALUE);
        if (c->job)
            return reject(c, RM_E_JOB, RM_X_BUSY);
        c->cur_line = 0;
        if (c->have_sr) { /* simulated already (it is deterministic): run at once */
            start_run(c);
            c->state = RM_S_RUNNING;
            c->t_last = cnc_now();
            return 0;
        }
        if (job_start(c, RM_J_SIMULATE) < 0) { /* executed: the machine is in ERROR */
            c->state = RM_S_ERROR;
            c->error = RM_E_RUN;
            return 0;
        }
        c->state = RM_S_BUSY;
        return 0;
    case RM_C_PAUSE:
        if (s != RM_S_RUNNING)
            return reject(c, RM_E_STATE, RM_X_VALUE);
        c->state = RM_S_PAUSED;
        return 0;
    case RM_C_RESUME:
        if (s != RM_S_PAUSED)
            return reject(c, RM_E_STATE, RM_X_VALUE);
        c->state = RM_S_RUNNING;
        c->run.status = RUN_ACTIVE;
        c->t_last = cnc_now();
        return 0;
    case RM_C_STOP:
        if (s != RM_S_RUNNING && s != RM_S_PAUSED && s != RM_S_BUSY)
            return reject(c, RM_E_STATE, RM_X_VALUE);
        if (s == RM_S_BUSY)
            job_void(c); /* STOPPED with no parse: a later START parses again */
        c->state = RM_S_STOPPED;
        return 0;
    case RM_C_CLEAR:
        /* a fault, or the program itself: a controller can be brought back to IDLE from any
         * state without a run (RECEIVING has ABORT) */
        if (s != RM_S_ERROR && s != RM_S_LOADED && s != RM_S_DONE && s != RM_S_STOPPED)
            return reject(c, RM_E_STATE, RM_X_VALUE);
        c->state = RM_S_IDLE;
        c->error = 0;
        drop_run(c);
        c->bytes_rx = c->upload_len = c->upload_crc = c->prog_crc = 0;
        c->cur_line = c->total_lines = c->lines_rx = 0;
        return 0;
    default:
        return reject(c, RM_E_CMD, RM_X_VALUE);
    }
}

/* FC16 at RM_CMD: CMD, CMD_SEQ[, ARG0 (2), ARG1 (2)]. A CMD_SEQ equal to LAST_CMD_SEQ is the
 * retransmission of an executed command: acknowledged, not executed again. */
static int write_command(controller_t *c, int conn, const uint16_t *v, int q)
{
    uint16_t a[RM_CMD_MAXQ] = {0};
    memcpy(a, v, (size_t)q * sizeof *v);
    if (a[1] == 0)
        return reject(c, RM_E_CMD, RM_X_VALUE);
    if (a[1] == c->last_cmd_seq && c->last_cmd_seq != 0) {
        if (a[0] != c->cmd_shadow[0])
            return reject(c, RM_E_CMD, RM_X_VALUE); /* a different command reusing the seq */
        return 0;
    }
    int x = run_command(c, conn, a[0], regmap_get_u32(&a[2]), regmap_get_u32(&a[4]));
    c->last_cmd_res = x ? c->last_reject : 0;
    if (x)
        return x;
    c->last_cmd_seq = a[1];
    memset(c->cmd_shadow, 0, sizeof c->cmd_shadow);
    memcpy(c->cmd_shadow, a, sizeof a);
    return 0;
}

/* FC06 at RM_CMD: only PAUSE, RESUME and STOP, which are harmless to repeat, so that mbpoll and
 * mb2hal (fnct_06, one pin) can stop a machine without a sequence number. */
static int write_command_single(controller_t *c, int conn, uint16_t v)
{
    if (v != RM_C_PAUSE && v != RM_C_RESUME && v != RM_C_STOP)
        return reject(c, RM_E_CMD, RM_X_VALUE);
    int x = run_command(c, conn, v, 0, 0);
    if (!x)
        c->cmd_shadow[0] = v;
    return x;
}

/* Control bytes never belong in a program; anything from 0x80 up may be UTF-8 (a BOM, a comment
 * "(Ø6 Fräser)"), which is the G-code reader's to accept or refuse at COMMIT, with a line. */
static int byte_ok(uint8_t b)
{
    return b == '\t' || b == '\n' || b == '\r' || (b >= 0x20 && b != 0x7F);
}

/* FC16 at RM_CHUNK_SEQ with q registers. Everything is checked before anything is stored. */
static int write_chunk(controller_t *c, int conn, const uint16_t *v, int q)
{
    if (c->state != RM_S_RECEIVING)
        return reject(c, RM_E_STATE, RM_X_VALUE);
    if (!may_own(c, conn))
        return reject(c, RM_E_OWNER, RM_X_BUSY);
    uint16_t seq = v[0], len = v[1], crc = v[2], flags = v[3];
    if (len < 1 || len > RM_CHUNK_BYTES || q != 4 + (len + 1) / 2)
        return reject(c, RM_E_LEN, RM_X_VALUE);
    if (flags & ~RM_FLAG_LAST)
        return reject(c, RM_E_FLAGS, RM_X_VALUE);
    uint8_t data[RM_CHUNK_BYTES + 1];
    for (int i = 0; i < len; i++)
        data[i] = (uint8_t)(i % 2 == 0 ? v[4 + i / 2] >> 8 : v[4 + i / 2] & 0xFF);
    if (regmap_chunk_crc(seq, len, flags, data) != crc)
        return reject(c, RM_E_CRC, RM_X_VALUE);
    if (seq != 0 && seq == c->ack_seq) {
        /* a retransmission after a lost reply: acknowledge, do not append (idempotent) */
        if (len != c->last_chunk_len || crc != c->last_chunk_crc)
            return reject(c, RM_E_SEQ, RM_X_VALUE);
        c->owner = conn;
        return 0;
    }
    if (seq != regmap_seq_next(c->ack_seq))
        return reject(c, RM_E_SEQ, RM_X_VALUE);
    if ((uint64_t)c->bytes_rx + len > c->upload_len ||
        ((flags & RM_FLAG_LAST) && c->bytes_rx + len != c->upload_len))
        return reject(c, RM_E_LEN, RM_X_VALUE);
    int ll = c->line_len;
    uint32_t lines = 0;
    for (int i = 0; i < len; i++) {
        if (!byte_ok(data[i]))
            return reject(c, RM_E_BYTE, RM_X_VALUE);
        if (data[i] == '\n') {
            ll = 0;
            lines++;
        } else if (data[i] != '\r' && ++ll > c->o.max_line) {
            return reject(c, RM_E_LINE, RM_X_VALUE);
        }
    }
    if ((double)len > (double)c->o.buf_cap - c->fifo_used)
        return reject(c, RM_E_FULL, RM_X_BUSY); /* backpressure: the client retries */
    memcpy(c->prog + c->bytes_rx, data, len);
    c->bytes_rx += len;
    c->prog_crc = regmap_crc32(c->prog_crc, data, len);
    c->lines_rx += lines;
    c->line_len = ll;
    c->ack_seq = seq;
    c->last_chunk_len = len;
    c->last_chunk_crc = crc;
    c->fifo_used += len;
    c->owner = conn;
    return 0;
}

/* ---- frames ------------------------------------------------------------------------------- */
static int in_block(int addr, int q, int start, int n)
{
    return addr >= start && addr + q <= start + n;
}

/* A read of q registers at addr must lie inside one block. Returns 0 or an exception. */
static int check_read(controller_t *c, int fc, int addr, int q)
{
    if (q < 1 || q > MODBUS_MAX_READ_REGISTERS)
        return reject(c, RM_E_LEN, RM_X_VALUE);
    int ok = fc == 4 ? in_block(addr, q, 0, RM_ST_N)
                     : in_block(addr, q, RM_INFO_ADDR, RM_INFO_N) ||
                           in_block(addr, q, RM_CMD_ADDR, RM_CMD_N) ||
                           in_block(addr, q, RM_ST_ADDR, RM_ST_N) ||
                           in_block(addr, q, RM_TXT_ADDR, RM_TXT_N);
    return ok ? 0 : reject(c, RM_E_ADDR, RM_X_ADDRESS);
}

/* A multi-register write: the command registers or one chunk. */
static int do_write(controller_t *c, int conn, int addr, int q, const uint8_t *bytes)
{
    uint16_t v[MODBUS_MAX_WRITE_REGISTERS];
    for (int i = 0; i < q; i++)
        v[i] = (uint16_t)(bytes[2 * i] << 8 | bytes[2 * i + 1]);
    if (addr == RM_CMD && q >= 2 && q <= RM_CMD_MAXQ)
        return write_command(c, conn, v, q);
    if (addr == RM_CHUNK_SEQ && q <= RM_CHUNK_N)
        return write_chunk(c, conn, v, q);
    return reject(c, RM_E_ADDR, RM_X_ADDRESS);
}

/* The request proper, the same for TCP and RTU: function code fc, then m bytes p (the PDU
 * after its function code, without MBAP header or RTU CRC), from connection conn. Validates it
 * in full and executes a write. Returns 0 (then the reply is libmodbus's modbus_reply from the
 * refreshed map) or a Modbus exception code (nothing changed but the diagnostics). */
static int serve_pdu(controller_t *c, int conn, int fc, const uint8_t *p, size_t m)
{
    int x = 0;
#define U16(o) ((int)(p[o] << 8 | p[(o) + 1]))
    switch (fc) {
    case 0x03:
    case 0x04:
        x = m != 4 ? reject(c, RM_E_LEN, RM_X_VALUE) : check_read(c, fc, U16(0), U16(2));
        break;
    case 0x06:
        if (m != 4)
            x = reject(c, RM_E_LEN, RM_X_VALUE);
        else if (U16(0) != RM_CMD)
            x = reject(c, RM_E_ADDR, RM_X_ADDRESS);
        else
            x = write_command_single(c, conn, (uint16_t)U16(2));
        break;
    case 0x10: {
        int q = m >= 5 ? U16(2) : 0;
        if (m < 5 || q < 1 || q > MODBUS_MAX_WRITE_REGISTERS || p[4] != 2 * q || m != 5 + (size_t)p[4])
            x = reject(c, RM_E_LEN, RM_X_VALUE);
        else
            x = do_write(c, conn, U16(0), q, p + 5);
        break;
    }
    case 0x17: {
        int rq = m >= 9 ? U16(2) : 0, wq = m >= 9 ? U16(6) : 0;
        if (m < 9 || wq < 1 || wq > MODBUS_MAX_WR_WRITE_REGISTERS || rq < 1 ||
            rq > MODBUS_MAX_WR_READ_REGISTERS || p[8] != 2 * wq || m != 9 + (size_t)p[8])
            x = reject(c, RM_E_LEN, RM_X_VALUE);
        else if ((x = check_read(c, 3, U16(0), rq)) == 0)
            x = do_write(c, conn, U16(4), wq, p + 9); /* the read sees the state after it */
        break;
    }
    default:
        x = reject(c, RM_E_ADDR, RM_X_FUNCTION);
        break;
    }
#undef U16
    c->st.frames++;
    return x;
}

/* Serve one complete frame (MBAP already checked). Returns 0, or -1 to close the connection. */
static int handle_frame(controller_t *c, conn_t *k, const uint8_t *adu, size_t n)
{
    int unit = adu[6], fc = adu[7];
    if (unit != c->o.unit_id && unit != 0 && unit != 0xFF) {
        c->st.ignored++; /* for another unit behind a gateway: silence, as on a shared RTU bus */
        return 0;
    }
    if (fc == 0 || fc >= 0x80) {
        /* an exception reply would need FC|0x80, which does not exist: libmodbus 3.1.6 sends a
         * malformed "01 03 01" for 0x83. Such a peer is not speaking Modbus: close. */
        c->st.closed_bad++;
        return -1;
    }
    int state0 = c->state;
    int x = serve_pdu(c, k->id, fc, adu + 8, n - 8);
    modbus_set_socket(c->mb, k->fd);
    int rc;
    if (x) {
        rc = modbus_reply_exception(c->mb, adu, (unsigned)x);
    } else {
        refresh_map(c);
        rc = modbus_reply(c->mb, adu, (int)n, c->map);
    }
    modbus_set_socket(c->mb, -1);
    if (c->state != state0 && c->o.on_state)
        c->o.on_state(c->o.ctx, c, state0, c->state);
    if (rc < 0) { /* the peer does not take replies (send buffer full, reset): drop it */
        c->st.closed_bad++;
        return -1;
    }
    return 0;
}

/* The serial line's one master has this connection id (TCP ids count up from 1). */
#define RTU_CONN 0

/* Read one RTU frame (libmodbus: framing, CRC-16, unit filter) and serve it like a TCP frame.
 * A frame with a bad CRC or a truncated one is dropped silently, as the standard asks of a
 * slave (the master times out and retransmits); a bus cannot be "closed". */
static void rtu_input(controller_t *c)
{
    uint8_t req[MODBUS_RTU_MAX_ADU_LENGTH];
    int n = modbus_receive(c->rtu, req);
    if (n <= 0) { /* 0: for another unit; -1: bad CRC, timeout inside the frame, ... */
        if (n < 0)
            c->st.closed_bad++;
        else
            c->st.ignored++;
        if (n < 0)
            modbus_flush(c->rtu); /* resynchronise on the next silence */
        return;
    }
    int unit = req[0], fc = req[1];
    if (n < 4 || fc == 0 || fc >= 0x80) {
        c->st.closed_bad++;
        return;
    }
    int state0 = c->state;
    int x = serve_pdu(c, RTU_CONN, fc, req + 2, (size_t)n - 4); /* less address, FC, CRC */
    if (unit != 0) { /* a broadcast (unit 0) is executed but never answered */
        if (x) {
            modbus_reply_exception(c->rtu, req, (unsigned)x);
        } else {
            refresh_map(c);
            modbus_reply(c->rtu, req, n, c->map);
        }
    }
    if (c->state != state0 && c->o.on_state)
        c->o.on_state(c->o.ctx, c, state0, c->state);
}

/* Read what the socket has and serve every complete frame. -1: close the connection. */
static int conn_input(controller_t *c, conn_t *k, double now)
{
    for (int round = 0; round < 4; round++) { /* bounded, so one busy peer cannot starve others */
        ssize_t r = recv(k->fd, k->buf + k->have, sizeof k->buf - k->have, 0);
        if (r == 0) {
            c->st.closed_eof++;
            return -1;
        }
        if (r < 0) {
            if (errno == EINTR)
                continue;
            if (errno == EAGAIN || errno == EWOULDBLOCK)
                return 0;
            c->st.closed_eof++;
            return -1;
        }
        if (k->have == 0)
            k->t_frame = now;
        k->have += (size_t)r;
        k->t_active = now;
        while (k->have >= 7) {
            unsigned proto = (unsigned)(k->buf[2] << 8 | k->buf[3]);
            unsigned len = (unsigned)(k->buf[4] << 8 | k->buf[5]);
            if (proto != 0 || len < 2 || len > ADU_MAX - 6) {
                /* a lying header cannot be re-synchronised on a byte stream: close */
                c->st.closed_bad++;
                return -1;
            }
            size_t need = 6 + len;
            if (k->have < need)
                break;
            if (handle_frame(c, k, k->buf, need) < 0)
                return -1;
            memmove(k->buf, k->buf + need, k->have - need);
            k->have -= need;
            k->t_frame = now; /* the next frame, if any, started in this segment */
        }
    }
    return 0;
}

static void conn_drop(controller_t *c, int i)
{
    conn_t *k = &c->conns[i];
    if (c->owner == k->id)
        c->owner = -1; /* the upload stays RECEIVING: another connection may resume it */
    close(k->fd);
    c->conns[i] = c->conns[--c->nconn];
}

/* ---- the machine tick --------------------------------------------------------------------- */
static void machine_tick(controller_t *c, double now)
{
    double dt = now - c->t_last;
    c->t_last = now;
    if (dt < 0)
        dt = 0;
    c->fifo_used = c->o.drain_rate > 0 ? fmax(0, c->fifo_used - c->o.drain_rate * dt) : 0;
    double tick = c->o.tick_ms / 1000.0;
    if (now >= c->t_tick) {
        c->heartbeat++;
        c->t_tick = fmax(c->t_tick + tick, now);
    }
    int state0 = c->state;
    if (c->state == RM_S_RUNNING) {
        int rs = runner_advance(&c->run, dt * c->o.speed);
        c->cur_line = c->run.line;
        if (rs == RUN_DONE) {
            c->state = RM_S_DONE;
        } else if (rs == RUN_PAUSED) {
            c->state = RM_S_PAUSED; /* M0/M1: RESUME continues after the line */
        } else if (rs == RUN_ERROR) {
            c->state = RM_S_ERROR;
            c->error = c->run.stop_err ? c->run.stop_err : RM_E_RUN;
        }
    }
    if (c->state != state0 && c->o.on_state)
        c->o.on_state(c->o.ctx, c, state0, c->state);
}

int controller_poll(controller_t *c, int timeout_ms)
{
    struct pollfd pf[1027]; /* 1024 connections, the listener, the serial line, the wake pipe */
    int np = 0;
    double now = cnc_now();
    double wait = timeout_ms / 1000.0;
    wait = fmin(wait, fmax(0, c->t_tick - now));
    if (c->job && !c->job->voided && c->o.job_limit_ms > 0)
        wait = fmin(wait, fmax(0, c->job->t0 + c->o.job_limit_ms / 1000.0 - now));
    for (int i = 0; i < c->nconn; i++) {
        conn_t *k = &c->conns[i];
        double dl = k->have ? k->t_frame + c->o.frame_timeout_ms / 1000.0
                            : k->t_active + c->o.idle_timeout_ms / 1000.0;
        wait = fmin(wait, fmax(0, dl - now));
        pf[np++] = (struct pollfd){.fd = k->fd, .events = POLLIN};
    }
    int li = -1, ri = -1;
    if (c->lfd >= 0) {
        li = np;
        pf[np++] = (struct pollfd){.fd = c->lfd, .events = POLLIN};
    }
    if (c->rfd >= 0) {
        ri = np;
        pf[np++] = (struct pollfd){.fd = c->rfd, .events = POLLIN};
    }
    int wi = np;
    pf[np++] = (struct pollfd){.fd = c->wake[0], .events = POLLIN};
    int rc = poll(pf, (nfds_t)np, (int)ceil(wait * 1000));
    if (rc < 0 && errno != EINTR)
        return cnc_error_set(CNC_EIO, "poll: %s", strerror(errno));
    now = cnc_now();
    if (rc > 0 && (pf[wi].revents & POLLIN)) {
        char b[64];
        while (read(c->wake[0], b, sizeof b) > 0) {
        }
    }
    /* a finished job first: a request in this round then sees its outcome */
    job_check(c, now);
    int n0 = c->nconn;
    /* serve existing connections first (pf[i] matches conns[i] for i < n0) */
    int *dead = cnc_calloc((size_t)(n0 ? n0 : 1), sizeof *dead);
    if (!dead)
        return CNC_ENOMEM;
    for (int i = 0; i < n0 && rc > 0; i++) {
        conn_t *k = &c->conns[i];
        if (pf[i].revents & (POLLIN | POLLHUP | POLLERR))
            dead[i] = conn_input(c, k, now) < 0;
    }
    for (int i = 0; i < n0; i++) {
        conn_t *k = &c->conns[i];
        if (dead[i])
            continue;
        if (k->have && now - k->t_frame > c->o.frame_timeout_ms / 1000.0) {
            dead[i] = 1; /* slowloris or a truncated frame: the per-frame deadline */
            c->st.closed_timeout++;
        } else if (!k->have && now - k->t_active > c->o.idle_timeout_ms / 1000.0) {
            dead[i] = 1;
            c->st.closed_timeout++;
        }
    }
    for (int i = n0 - 1; i >= 0; i--) /* from the end: conn_drop moves the last one into i */
        if (dead[i])
            conn_drop(c, i);
    free(dead);
    if (li >= 0 && rc > 0 && (pf[li].revents & POLLIN)) {
        for (int a = 0; a < 64; a++) {
            int fd = accept(c->lfd, NULL, NULL);
            if (fd < 0)
                break;
            fcntl(fd, F_SETFD, FD_CLOEXEC);
            controller_adopt(c, fd); /* beyond the cap: accepted and closed at once */
        }
    }
    if (ri >= 0 && rc > 0 && (pf[ri].revents & POLLIN))
        rtu_input(c);
    else if (ri >= 0 && rc > 0 && (pf[ri].revents & (POLLHUP | POLLERR)))
        poll(NULL, 0, c->o.tick_ms); /* a pty whose peer is gone reports POLLHUP at once: do
                                        not spin; the line may come back (socat restarted) */
    machine_tick(c, now);
    return 0;
}

int controller_run(controller_t *c, volatile sig_atomic_t *stop)
{
    while (!*stop)
        CNC_TRY(controller_poll(c, c->o.tick_ms));
    return 0;
}
