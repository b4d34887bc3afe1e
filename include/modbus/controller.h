/* controller.h — `cncnet controller`: a small CNC controller behind a Modbus TCP server
 * (libmodbus), serving the register map of regmap.h / docs/modbus.md.
 *
 * One poll() loop: the listener, up to max_conn client connections and the machine's status tick.
 * The slow part of COMMIT and START (the G-code parse, the simulation) runs in one worker thread
 * at a time, so the loop keeps answering while it runs: STATE is BUSY and JOB says which job;
 * STOP voids it (neither the parser nor the simulator can be interrupted, so the worker finishes
 * in the background and its result is thrown away), and so does the wall-clock limit
 * job_limit_ms. Everything else (the map, the state, the callbacks) stays on the loop's thread. Frames are read and framed by us (MBAP checks: protocol id 0, length 2..254, unit
 * id) before libmodbus builds the reply, because libmodbus 3.1.6 ignores the MBAP length and the
 * protocol id and flushes pipelined requests after an unknown function code
 * (docs/modbus.md "Server hardening"). Every write is validated in full before anything
 * changes; a rejected write changes no state (only the diagnostic LAST_REJECT/REJECTS registers).
 *
 * The loop is exposed step by step (controller_poll) so tests can drive it from one thread over
 * socketpairs (controller_adopt) without ports or timing races.
 */
#ifndef CONTROLLER_H
#define CONTROLLER_H

#include <signal.h>
#include <stddef.h>
#include <stdint.h>
#include "modbus/regmap.h"
#include "sim/sim.h"

typedef struct controller controller_t;

typedef struct {
    const char *listen;       /* "127.0.0.1:1502", "[::1]:1502", "::1:1502"; port 0 = any free
                                 port (see controller_port); NULL: no listener */
    int unit_id;              /* answered unit id (0 and 255 are always answered): 1 */
    int max_conn;             /* connections served at once: 8. A new one beyond the cap takes
                                 the place of the connection silent longest (not one in the
                                 middle of a frame; the upload's owner last), so idle clients
                                 cannot lock out a STOP */
    int frame_timeout_ms;     /* a frame must be complete this long after its first byte: 500 */
    int idle_timeout_ms;      /* a connection silent this long is closed: 60000 */
    uint32_t buf_cap;         /* receive buffer (the chunk FIFO) in bytes: 8192 */
    double drain_rate;        /* bytes/s the controller takes out of the buffer; 0 = at once */
    uint32_t max_prog;        /* largest program in bytes: 4 MiB */
    int max_line;             /* longest line in bytes (without LF): 256 */
    double speed;             /* run speed factor: 1 = real time at the programmed feeds */
    double rapid_mm_min;      /* unused (the simulator's machine file gives the rapid rates) */
    double rotary_deg_min;    /* unused */
    /* How programs run: COMMIT parses the program (gcode_parse with sim_gcode_opts), START runs
     * it through sim_run and replays the simulator's timeline at `speed` (both in the worker). NULL: sim_opts_default
     * with no stock — a 1 µm cube at the work zero, so nothing to crash into but the limits,
     * feeds, tools, retracts and the end are checked (docs/modbus.md "How programs run").
     * Copied at controller_open; the tool table it points to must outlive the controller. */
    const sim_opts_t *sim;
    int tick_ms;              /* status tick (HEARTBEAT, run progress): 20 */
    /* Bounds on the background job. job_limit_ms: wall-clock limit of COMMIT's parse and of
     * START's simulation; past it STATE = ERROR (RM_E_BOUND) and the job is void: 30000 (0: none).
     * max_moves: a program that expands to more moves is refused in ERROR (RM_E_BOUND) before it
     * is simulated: 2000000. */
    int job_limit_ms;
    long max_moves;
    /* Called after every change of STATE (from -> to), e.g. RECEIVING -> LOADED at COMMIT,
     * LOADED -> RUNNING at START; the program is then readable with controller_program. */
    void (*on_state)(void *ctx, controller_t *c, int from, int to);
    void *ctx;
    /* Modbus RTU on a serial line as well as (or instead of) TCP: "DEVICE[,BAUD[,PARITY[,DATA[,
     * STOP]]]]" (regmap_parse_serial). libmodbus frames it and checks its CRC (modbus_receive);
     * the requests go through the same checks and register map as TCP frames. One client: RTU
     * is a bus with one master. Answers unit_id; unit 0 is a broadcast (executed, no reply). */
    const char *rtu;
} controller_opts_t;

typedef struct {
    long long accepted, refused, closed_eof, closed_bad, closed_timeout, frames, rejects, ignored;
    long long evicted; /* idle connections closed to make room for a new one (max_conn) */
} controller_stats_t;

void controller_opts_default(controller_opts_t *o);
/* Listen (when o->listen is set) and set up the machine. */
int controller_open(const controller_opts_t *o, controller_t **out);
/* The port actually bound (useful with port 0), 0 without a listener. */
int controller_port(const controller_t *c);
/* Serve an already connected stream socket (tests: one end of a socketpair). The controller
 * owns fd from now on. At the connection cap the connection silent longest is closed to make
 * room; CNC_EINVAL (fd closed) only when every one is in the middle of a frame. */
int controller_adopt(controller_t *c, int fd);
/* One loop iteration: wait up to timeout_ms for sockets, serve every complete frame, enforce
 * deadlines, collect a finished job, run the status tick. Returns 0, or a negative code on a
 * fatal listener error. */
int controller_poll(controller_t *c, int timeout_ms);
/* controller_poll until *stop becomes non-zero (set it from a signal handler). */
int controller_run(controller_t *c, volatile sig_atomic_t *stop);
/* A copy of the status block (registers RM_ST_ADDR .. RM_ST_ADDR+RM_ST_N-1). */
void controller_status(const controller_t *c, uint16_t out[RM_ST_N]);
/* The program accepted so far (after COMMIT: the loaded program), n bytes. */
const uint8_t *controller_program(const controller_t *c, size_t *n);
/* The run-time error message when STATE is ERROR with RM_E_RUN ("" otherwise). */
const char *controller_error_text(const controller_t *c);
/* Open connections now. */
int controller_connections(const controller_t *c);
void controller_stats(const controller_t *c, controller_stats_t *s);
/* A short description of how programs run ("the dry-run simulator"). */
const char *controller_runner_name(void);
/* Close everything. A job still running is waited for (it uses the tool table of opts.sim). */
void controller_close(controller_t *c);

#endif
