/* regmap.c — CRCs, chunk encoding and names for the register map (regmap.h, docs/modbus.md). */
#include "modbus/regmap.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <string.h>

/* CRC-32/IEEE, reflected (the zlib/PNG/Ethernet CRC), so any peer can check it with zlib.crc32
 * or `crc32` from the shell: the project's one implementation (cnc_util.h). */
uint32_t regmap_crc32(uint32_t crc, const void *data, size_t n)
{
    return cnc_crc32(crc, data, n);
}

/* Bitwise CRC-16/MODBUS: chunks are at most 238 bytes, so a table buys nothing measurable. */
uint16_t regmap_crc16(uint16_t crc, const void *data, size_t n)
{
    const uint8_t *p = data;
    for (size_t i = 0; i < n; i++) {
        crc ^= p[i];
        for (int k = 0; k < 8; k++)
            crc = (crc & 1) ? (uint16_t)((crc >> 1) ^ 0xA001) : (uint16_t)(crc >> 1);
    }
    return crc;
}

uint16_t regmap_chunk_crc(uint16_t seq, uint16_t len, uint16_t flags, const uint8_t *data)
{
    uint8_t h[6] = {(uint8_t)(seq >> 8), (uint8_t)seq, (uint8_t)(len >> 8), (uint8_t)len,
                    (uint8_t)(flags >> 8), (uint8_t)flags};
    uint16_t c = regmap_crc16(0xFFFF, h, sizeof h);
    return regmap_crc16(c, data, len);
}

int regmap_chunk_encode(uint16_t seq, const uint8_t *data, size_t n, int last, uint16_t *regs)
{
    CNC_CHECK(n >= 1 && n <= RM_CHUNK_BYTES, CNC_EINVAL, "chunk of %zu bytes (allowed 1..%d)", n,
              RM_CHUNK_BYTES);
    CNC_CHECK(seq != 0, CNC_EINVAL, "chunk sequence number 0 is reserved");
    uint16_t flags = last ? RM_FLAG_LAST : 0;
    regs[0] = seq;
    regs[1] = (uint16_t)n;
    regs[2] = regmap_chunk_crc(seq, (uint16_t)n, flags, data);
    regs[3] = flags;
    size_t nr = (n + 1) / 2;
    for (size_t i = 0; i < nr; i++) {
        uint16_t hi = data[2 * i];
        uint16_t lo = 2 * i + 1 < n ? data[2 * i + 1] : 0;
        regs[4 + i] = (uint16_t)(hi << 8 | lo);
    }
    return (int)(4 + nr);
}

const char *regmap_state_name(int s)
{
    static const char *n[] = {"IDLE", "RECEIVING", "LOADED", "RUNNING", "PAUSED",
                              "DONE", "ERROR", "STOPPED", "BUSY"};
    return s >= 0 && s < (int)(sizeof n / sizeof n[0]) ? n[s] : "UNKNOWN";
}

const char *regmap_error_name(int e)
{
    static const char *n[] = {
        "none", "chunk sequence gap", "bad chunk CRC-16", "bad chunk length",
        "receive buffer full", "program CRC-32 mismatch", "not allowed in this state",
        "line too long", "byte not allowed in a program", "unknown command or bad argument",
        "upload owned by another connection", "program too large or empty",
        "program incomplete at COMMIT", "simulator failed", "address not writable",
        "undefined chunk flags", "G-code error", "crash (rapid through material)",
        "travel limit", "tool not in the tool table", "no retract before index or tool change",
        "spindle off while cutting", "feed move without feed", "program has no end",
        "simulator error finding", "parse or simulation still running",
        "job limit (time or moves) exceeded"};
    return e >= 0 && e < (int)(sizeof n / sizeof n[0]) ? n[e] : "unknown error";
}

const char *regmap_command_name(int c)
{
    static const char *n[] = {"NONE", "BEGIN", "COMMIT", "ABORT", "START",
                              "PAUSE", "RESUME", "STOP", "CLEAR"};
    return c >= 0 && c < (int)(sizeof n / sizeof n[0]) ? n[c] : "UNKNOWN";
}

const char *regmap_job_name(int j)
{
    static const char *n[] = {"none", "parsing", "simulating"};
    return j >= 0 && j < (int)(sizeof n / sizeof n[0]) ? n[j] : "unknown";
}

int modbus_parse_hostport(const char *s, char *host, size_t n, int *port)
{
    const char *colon;
    size_t hl;
    CNC_CHECK(s && s[0], CNC_EINVAL, "address '': expected HOST:PORT");
    if (s[0] == '[') {
        /* [V6]:PORT: the brackets keep the address's own colons apart from the port's */
        const char *rb = strchr(s, ']');
        CNC_CHECK(rb && rb[1] == ':' && rb > s + 1, CNC_EINVAL,
                  "address '%s': expected [ADDRESS]:PORT", s);
        hl = (size_t)(rb - s - 1);
        CNC_CHECK(hl < n, CNC_EINVAL, "address '%s': host too long", s);
        memcpy(host, s + 1, hl);
        colon = rb + 1;
    } else {
        colon = strrchr(s, ':');
        CNC_CHECK(colon && colon != s, CNC_EINVAL, "address '%s': expected HOST:PORT", s);
        hl = (size_t)(colon - s);
        CNC_CHECK(hl < n, CNC_EINVAL, "address '%s': host too long", s);
        memcpy(host, s, hl);
    }
    host[hl] = 0;
    long p;
    if (cnc_parse_int(colon + 1, "port", 0, 65535, &p) < 0)
        return cnc_error_set(CNC_EINVAL, "address '%s': port '%s' is not 0..65535", s, colon + 1);
    *port = (int)p;
    return 0;
}

int regmap_parse_serial(const char *spec, regmap_serial_t *out)
{
    memset(out, 0, sizeof *out);
    out->baud = 19200; /* Modbus over serial line, §2.5.1: 19200 baud, even parity, 8E1 */
    out->parity = 'E';
    out->data_bits = 8;
    out->stop_bits = 1;
    CNC_CHECK(spec && spec[0] && spec[0] != ',', CNC_EINVAL,
              "serial line '%s': expected DEVICE[,BAUD[,PARITY[,DATA[,STOP]]]]", spec ? spec : "");
    const char *comma = strchr(spec, ',');
    size_t dl = comma ? (size_t)(comma - spec) : strlen(spec);
    CNC_CHECK(dl < sizeof out->device, CNC_EINVAL, "serial line '%s': device name too long", spec);
    memcpy(out->device, spec, dl);
    out->device[dl] = 0;
    /* the fields after the device, in order; an empty field keeps its default */
    char rest[64];
    CNC_CHECK(!comma || strlen(comma + 1) < sizeof rest, CNC_EINVAL,
              "serial line '%s': too many characters after the device", spec);
    snprintf(rest, sizeof rest, "%s", comma ? comma + 1 : "");
    char *f = comma ? rest : NULL;
    for (int k = 0; f; k++) {
        char *next = strchr(f, ',');
        if (next)
            *next++ = 0;
        CNC_CHECK(k < 4, CNC_EINVAL, "serial line '%s': more than DEVICE,BAUD,PARITY,DATA,STOP",
                  spec);
        long v;
        if (!*f) {
            /* keep the default */
        } else if (k == 1) {
            char pc = (char)(f[0] >= 'a' ? f[0] - 32 : f[0]);
            CNC_CHECK(!f[1] && (pc == 'N' || pc == 'E' || pc == 'O'), CNC_EINVAL,
                      "serial line '%s': parity '%s' is not N, E or O", spec, f);
            out->parity = pc;
        } else {
            static const char *what[] = {"baud rate", "", "data bits", "stop bits"};
            static const long lo[] = {1200, 0, 5, 1}, hi[] = {4000000, 0, 8, 2};
            CNC_TRY(cnc_parse_int(f, what[k], lo[k], hi[k], &v));
            if (k == 0)
                out->baud = (int)v;
            else if (k == 2)
                out->data_bits = (int)v;
            else
                out->stop_bits = (int)v;
        }
        f = next;
    }
    return 0;
}
