"""The cncnet register map (docs/modbus.md), written again from the document for the pymodbus
peers: nothing here is shared with the C code, so these peers check the document, not our code."""
import zlib

MAGIC, PROTO_VER, MAX_CHUNK, BUF_CAP, MAX_PROG = 0, 1, 2, 3, 5
CMD = 16                      # CMD, CMD_SEQ, ARG0 (u32), ARG1 (u32)
CHUNK = 100                   # SEQ, LEN, CRC16, FLAGS, 116 payload registers
ST = 300                      # status block, 38 registers (36 before JOB, JOB_MS)
STATE, ERROR, LAST_CMD_SEQ, LAST_CMD_RES, ACK_SEQ, LAST_REJECT = range(300, 306)
BYTES_RX, BUF_FREE, LINES_RX, CUR_LINE, TOTAL_LINES, POS = 306, 308, 310, 312, 314, 316
HEARTBEAT, PROG_CRC, UPLOAD_LEN, UPLOAD_CRC = 326, 327, 329, 331
JOB, JOB_MS = 336, 337        # the background job (J_*) and how long it has run
ERR_TEXT, ERR_TEXT_N = 340, 64  # why STATE is ERROR: 128 bytes, high byte first, NUL-padded
J_NONE, J_PARSE, J_SIMULATE = range(3)
C_BEGIN, C_COMMIT, C_ABORT, C_START, C_PAUSE, C_RESUME, C_STOP, C_CLEAR = range(1, 9)
S_IDLE, S_RECEIVING, S_LOADED, S_RUNNING, S_PAUSED, S_DONE, S_ERROR, S_STOPPED, S_BUSY = range(9)
NAMES = ["IDLE", "RECEIVING", "LOADED", "RUNNING", "PAUSED", "DONE", "ERROR", "STOPPED", "BUSY"]


def crc16(data, crc=0xFFFF):
    """CRC-16/MODBUS: init 0xFFFF, reflected polynomial 0xA001."""
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def crc32(data):
    return zlib.crc32(data) & 0xFFFFFFFF


def u32(v):
    return [(v >> 16) & 0xFFFF, v & 0xFFFF]


def get_u32(regs, i):
    return (regs[i] << 16) | regs[i + 1]


def chunk_regs(seq, payload, last):
    flags = 1 if last else 0
    hdr = bytes([seq >> 8, seq & 255, len(payload) >> 8, len(payload) & 255, 0, flags])
    regs = [seq, len(payload), crc16(payload, crc16(hdr)), flags]
    p = payload + (b"\0" if len(payload) % 2 else b"")
    regs += [(p[i] << 8) | p[i + 1] for i in range(0, len(p), 2)]
    return regs


def chunk_decode(regs):
    """(seq, payload, flags) of a chunk write, or raise ValueError when it breaks the rules."""
    seq, n, crc, flags = regs[:4]
    if not 1 <= n <= 232 or len(regs) != 4 + (n + 1) // 2:
        raise ValueError("bad chunk length")
    data = b"".join(bytes([r >> 8, r & 255]) for r in regs[4:])[:n]
    hdr = bytes([seq >> 8, seq & 255, n >> 8, n & 255, flags >> 8, flags & 255])
    if crc16(data, crc16(hdr)) != crc:
        raise ValueError("bad chunk CRC-16")
    return seq, data, flags
