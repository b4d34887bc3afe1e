/* regmap.h — cncnet's Modbus register map for program upload and controller status, shared by the
 * controller (server, controller.h) and the streaming client (stream.h). docs/modbus.md is the
 * user-facing description of every address; this header is its single source of truth in code.
 *
 * Why a register map of our own: there is no Modbus standard for moving an NC program
 * (docs/modbus.md "The register map"). File-record FCs 0x14/0x15 and vendor FCs cannot pass
 * through libmodbus 3.1.6's modbus_receive, so everything is holding registers over FC 03/04/06/16
 * (and 23), which mbpoll, pymodbus and mb2hal all speak.
 *
 * Conventions: 0-based PDU addresses; 32-bit values are two registers, high word first (ABCD);
 * program text is packed two bytes per register, high byte first; positions are int32 µm (X Y Z)
 * and millidegrees (A B), never floats (libmodbus 3.1.6's float helpers do not round-trip).
 */
#ifndef REGMAP_H
#define REGMAP_H

#include <stddef.h>
#include <stdint.h>

/* ---- identity and limits: block INFO, addresses 0..15, read-only ------------------------ */
#define RM_INFO_ADDR 0
#define RM_INFO_N 16
#define RM_MAGIC 0           /* 0x474D, "GM" */
#define RM_PROTO_VER 1       /* 1 */
#define RM_MAX_CHUNK 2       /* payload bytes per chunk: 232 */
#define RM_BUF_CAP 3         /* u32: receive buffer capacity, bytes */
#define RM_MAX_PROG 5        /* u32: largest program, bytes */
#define RM_CAPS 7            /* capability bits RM_CAP_* */
#define RM_MAX_LINE 8        /* longest program line, bytes (without the LF) */
#define RM_UNIT_ID 9         /* the unit id this controller answers (besides 0 and 255) */
#define RM_JOB_LIMIT 10      /* u32: wall-clock limit of COMMIT's parse / START's simulation, ms */
#define RM_MAX_MOVES 12      /* u32: most motion-list entries a program may expand to */

#define RM_MAGIC_VALUE 0x474D
#define RM_PROTO_VERSION 1
#define RM_CAP_FC23 0x0001   /* FC 23 (write chunk + read status in one round trip) served */
#define RM_CAP_RESUME 0x0002 /* an interrupted upload can be resumed (UPLOAD_LEN/CRC, ACK_SEQ) */
#define RM_CAP_PAUSE 0x0004  /* PAUSE/RESUME */
#define RM_CAP_SIM 0x0008    /* programs run through the dry-run simulator (sim.h) */
#define RM_CAP_JOB 0x0010    /* COMMIT's parse and START's simulation run in the background
                                (STATE BUSY, JOB); ERR_TEXT is served */

/* ---- commands: block CMD, addresses 16..31, read/write --------------------------------- */
#define RM_CMD_ADDR 16
#define RM_CMD_N 16
#define RM_CMD 16            /* command code RM_C_* */
#define RM_CMD_SEQ 17        /* command sequence number, 1..65535 (0 is never "new") */
#define RM_CMD_ARG0 18       /* u32, BEGIN: program length in bytes */
#define RM_CMD_ARG1 20       /* u32, BEGIN: CRC-32 of the program */
#define RM_CMD_MAXQ 6        /* an FC16 to CMD writes 2..6 registers starting at 16 */

enum {
    RM_C_NONE = 0,
    RM_C_BEGIN = 1,        /* ARG0 length, ARG1 CRC-32: start (or restart) an upload */
    RM_C_COMMIT = 2,       /* all bytes received and CRC-32 equal: RECEIVING -> LOADED */
    RM_C_ABORT = 3,        /* drop the upload: RECEIVING -> IDLE */
    RM_C_START = 4,        /* LOADED/DONE/STOPPED -> RUNNING (from line 1) */
    RM_C_PAUSE = 5,        /* RUNNING -> PAUSED */
    RM_C_RESUME = 6,       /* PAUSED -> RUNNING */
    RM_C_STOP = 7,         /* RUNNING/PAUSED/BUSY -> STOPPED (BUSY: the job's result is void) */
    RM_C_CLEAR = 8,        /* ERROR/LOADED/DONE/STOPPED -> IDLE: the fault and the program go */
    RM_C_MAX = 8,
};

/* ---- one chunk: block CHUNK, addresses 100..219, write-only ----------------------------- */
#define RM_CHUNK_ADDR 100
#define RM_CHUNK_N 120       /* 4 header registers + 116 payload registers */
#define RM_CHUNK_SEQ 100     /* 1..65535, then wraps to 1; must be ACK_SEQ+1 (or ACK_SEQ: re-ack) */
#define RM_CHUNK_LEN 101     /* payload bytes, 1..232 */
#define RM_CHUNK_CRC 102     /* CRC-16/MODBUS over SEQ, LEN, FLAGS (big-endian) and the payload */
#define RM_CHUNK_FLAGS 103   /* bit0: last chunk (must then end exactly at UPLOAD_LEN) */
#define RM_CHUNK_DATA 104
#define RM_CHUNK_BYTES 232   /* 116 registers: 4 + 116 = 120 <= 123 (FC16 limit) */
#define RM_FLAG_LAST 0x0001

/* ---- status: block STATUS, addresses 300..337, read-only (mirrored to input regs 0..37) -- */
#define RM_ST_ADDR 300
#define RM_ST_N 38
#define RM_STATE 300         /* RM_S_* */
#define RM_ERROR 301         /* why the controller is in ERROR (RM_E_*) */
#define RM_LAST_CMD_SEQ 302  /* CMD_SEQ of the last executed command */
#define RM_LAST_CMD_RES 303  /* its result, RM_E_* (0 ok) */
#define RM_ACK_SEQ 304       /* last accepted CHUNK_SEQ (0: none since BEGIN) */
#define RM_LAST_REJECT 305   /* reason (RM_E_*) for the last rejected write; diagnostic only */
#define RM_BYTES_RX 306      /* u32: program bytes accepted since BEGIN */
#define RM_BUF_FREE 308      /* u32: free bytes in the receive buffer */
#define RM_LINES_RX 310      /* u32: complete lines received */
#define RM_CUR_LINE 312      /* u32: line being executed (1-based; 0 none) */
#define RM_TOTAL_LINES 314   /* u32: lines of the loaded program */
#define RM_POS 316           /* 5 x int32: X Y Z µm, A B millidegrees */
#define RM_HEARTBEAT 326     /* +1 every status tick (a watchdog for clients) */
#define RM_PROG_CRC 327      /* u32: CRC-32 of the bytes accepted so far */
#define RM_UPLOAD_LEN 329    /* u32: length announced by BEGIN */
#define RM_UPLOAD_CRC 331    /* u32: CRC-32 announced by BEGIN */
#define RM_REJECTS 333       /* count of rejected writes (wraps) */
#define RM_OWNED 334         /* 1 while a connection owns the upload */
#define RM_SPEED 335         /* run speed factor x100 (100 = real time) */
#define RM_JOB 336           /* RM_J_*: the background job running now (also a voided one) */
#define RM_JOB_MS 337        /* how long it has run, ms (saturates at 65535) */

/* ---- the text of ERROR: block ERR_TEXT, addresses 340..403, read-only (FC03) ------------ */
#define RM_TXT_ADDR 340
#define RM_TXT_N 64          /* 128 bytes, two per register, high byte first, NUL-padded: why
                                STATE is ERROR, e.g. "program:3: repeated X word" */

enum {
    RM_J_NONE = 0,
    RM_J_PARSE = 1,      /* COMMIT's parse */
    RM_J_SIMULATE = 2,   /* START's simulation (after a parse, when there is none yet) */
};

enum {
    RM_S_IDLE = 0,
    RM_S_RECEIVING = 1,
    RM_S_LOADED = 2,
    RM_S_RUNNING = 3,
    RM_S_PAUSED = 4,
    RM_S_DONE = 5,
    RM_S_ERROR = 6,
    RM_S_STOPPED = 7,
    RM_S_BUSY = 8,       /* COMMIT or START accepted, its job (JOB) runs: LOADED/RUNNING/ERROR next */
};

/* Error codes: ERROR (machine error), LAST_CMD_RES and LAST_REJECT share one table. */
enum {
    RM_E_NONE = 0,
    RM_E_SEQ = 1,        /* chunk sequence number is not ACK_SEQ+1 (nor ACK_SEQ) */
    RM_E_CRC = 2,        /* chunk CRC-16 wrong */
    RM_E_LEN = 3,        /* chunk length 0, > 232, > registers written, or past UPLOAD_LEN */
    RM_E_FULL = 4,       /* receive buffer full (exception 06: retry later) */
    RM_E_PROG_CRC = 5,   /* COMMIT: CRC-32 of the received bytes differs from BEGIN's */
    RM_E_STATE = 6,      /* command or chunk not allowed in this state */
    RM_E_LINE = 7,       /* a line is longer than MAX_LINE */
    RM_E_BYTE = 8,       /* a control byte: below 0x20 but TAB, CR and LF, or DEL (bytes from
                            0x80 up pass: UTF-8 comments and a BOM are the parser's to judge) */
    RM_E_CMD = 9,        /* unknown command code or bad argument */
    RM_E_OWNER = 10,     /* another connection owns the upload (exception 06) */
    RM_E_SIZE = 11,      /* BEGIN length 0 or above MAX_PROG */
    RM_E_SHORT = 12,     /* COMMIT before all announced bytes arrived */
    RM_E_RUN = 13,       /* the simulator could not run the program (resources, options) */
    RM_E_ADDR = 14,      /* write to a read-only or unmapped address (exception 02) */
    RM_E_FLAGS = 15,     /* undefined FLAGS bits */
    /* STATE = ERROR with CUR_LINE = the line: COMMIT's parse, then the simulator's findings */
    RM_E_PARSE = 16,     /* COMMIT: the program does not parse (gcode.h) */
    RM_E_CRASH = 17,     /* rapid move through material (sim "rapid-in-material") */
    RM_E_LIMIT = 18,     /* travel or rotary limit, or a missing axis (sim "limit") */
    RM_E_TOOL = 19,      /* a T number not in the tool table (sim "tool-missing") */
    RM_E_RETRACT = 20,   /* index or tool change below the clearance (sim "no-retract") */
    RM_E_SPINDLE = 21,   /* cutting with the spindle off, set-up with it on ("spindle-off",
                            "setup-spindle") */
    RM_E_FEED = 22,      /* feed move with F0 or no F (sim "zero-feed") */
    RM_E_NO_END = 23,    /* no M2, M30 or closing % (sim "no-end"; at the end of the run) */
    RM_E_FINDING = 24,   /* any other error-level finding of the simulator */
    RM_E_JOB = 25,       /* a parse or simulation is still running (exception 06: retry) */
    RM_E_BOUND = 26,     /* COMMIT's parse or START's simulation ran past JOB_LIMIT, or the
                            program expands to more than MAX_MOVES moves (STATE = ERROR) */
    RM_E_MAX = 26,
};

/* Modbus exception codes used by the controller (Modbus Application Protocol v1.1b §7). */
#define RM_X_FUNCTION 1  /* function code not served */
#define RM_X_ADDRESS 2   /* address range outside one block, or not writable */
#define RM_X_VALUE 3     /* quantity, byte count or content rejected (see LAST_REJECT) */
#define RM_X_BUSY 6      /* buffer full or upload owned elsewhere: retry later */

/* ---- helpers ----------------------------------------------------------------------------- */
/* CRC-32/IEEE (zlib's crc32: reflected poly 0xEDB88320, init and xorout 0xFFFFFFFF). Pass the
 * previous value (0 to start) to continue over several buffers. "123456789" -> 0xCBF43926. */
uint32_t regmap_crc32(uint32_t crc, const void *data, size_t n);
/* CRC-16/MODBUS (init 0xFFFF, reflected poly 0xA001). "123456789" -> 0x4B37. Continues from crc. */
uint16_t regmap_crc16(uint16_t crc, const void *data, size_t n);
/* The chunk CRC: CRC-16/MODBUS over seq, len, flags (big-endian) then `len` payload bytes. */
uint16_t regmap_chunk_crc(uint16_t seq, uint16_t len, uint16_t flags, const uint8_t *data);

/* u32 <-> two registers, high word first. */
static inline void regmap_put_u32(uint16_t *r, uint32_t v)
{
    r[0] = (uint16_t)(v >> 16);
    r[1] = (uint16_t)(v & 0xFFFF);
}
static inline uint32_t regmap_get_u32(const uint16_t *r)
{
    return ((uint32_t)r[0] << 16) | r[1];
}

/* The sequence number after s: 1..65535 then 1 again (0 means "none"). */
static inline uint16_t regmap_seq_next(uint16_t s)
{
    return (uint16_t)(s == 0xFFFF ? 1 : s + 1);
}

/* Encode one chunk into regs[0..*nregs) (to be written by FC16 at RM_CHUNK_ADDR). n must be
 * 1..RM_CHUNK_BYTES. An odd n pads the low byte of the last register with 0. Returns the
 * register count 4 + ceil(n/2), or CNC_EINVAL. */
int regmap_chunk_encode(uint16_t seq, const uint8_t *data, size_t n, int last, uint16_t *regs);

/* A serial line for Modbus RTU: "DEVICE[,BAUD[,PARITY[,DATA[,STOP]]]]", e.g.
 * "/dev/ttyUSB0,19200,E,8,1". Defaults are the Modbus-over-serial standard's: 19200 baud, even
 * parity, 8 data bits, 1 stop bit (docs/modbus.md "Modbus RTU"). */
typedef struct {
    char device[256];
    int baud;             /* 1200..4000000 */
    char parity;          /* 'N', 'E' or 'O' */
    int data_bits;        /* 5..8 */
    int stop_bits;        /* 1 or 2 */
} regmap_serial_t;

/* Parse spec into *out. CNC_EINVAL with a message naming the bad field. */
int regmap_parse_serial(const char *spec, regmap_serial_t *out);

/* "HOST:PORT", "[V6]:PORT" or "V6:PORT" (the last colon separates the port) -> host[0..n) and
 * *port (0..65535). One parser for `controller --listen`, `stream --host` and `plan --stream`.
 * CNC_EINVAL with a message naming s otherwise. */
int modbus_parse_hostport(const char *s, char *host, size_t n, int *port);

/* Names for messages ("RECEIVING", "bad chunk CRC-16"); never NULL. */
const char *regmap_state_name(int state);
const char *regmap_error_name(int code);
const char *regmap_command_name(int cmd);
const char *regmap_job_name(int job);  /* "none", "parsing", "simulating" */

#endif
