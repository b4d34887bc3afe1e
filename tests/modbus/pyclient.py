#!/usr/bin/python3
"""An independent client (pymodbus) for `cncnet controller`: uploads and starts PROGRAM through
the documented map and prints "DONE crc32 XXXXXXXX" with the CRC-32 the controller computed.
Usage: pyclient.py PORT PROGRAM"""
import sys, time
from pymodbus.client import ModbusTcpClient
import mbmap as M

port, path = int(sys.argv[1]), sys.argv[2]
prog = open(path, "rb").read()
c = ModbusTcpClient("127.0.0.1", port=port, timeout=2)
assert c.connect(), "cannot connect"


def rd(addr, n):
    r = c.read_holding_registers(addr, n, slave=1)
    assert not r.isError(), "read %d: %s" % (addr, r)
    return r.registers


def wr(addr, regs):
    r = c.write_registers(addr, regs, slave=1)
    assert not r.isError(), "write %d: %s (LAST_REJECT %d)" % (addr, r, rd(M.LAST_REJECT, 1)[0])


info = rd(0, 10)
assert info[M.MAGIC] == 0x474D and info[M.PROTO_VER] == 1, "not a cncnet controller: %s" % info
chunk = info[M.MAX_CHUNK]
seq = rd(M.LAST_CMD_SEQ, 1)[0]


def command(code, a0=0, a1=0):
    global seq
    seq = 1 if seq == 0xFFFF else seq + 1
    wr(M.CMD, [code, seq] + M.u32(a0) + M.u32(a1))


command(M.C_BEGIN, len(prog), M.crc32(prog))
s = 0
for off in range(0, len(prog), chunk):
    part = prog[off:off + chunk]
    s = 1 if s == 0xFFFF else s + 1
    wr(M.CHUNK, M.chunk_regs(s, part, off + chunk >= len(prog)))
def settle():
    """COMMIT and START run their parse / simulation in the background: STATE BUSY until then."""
    t0 = time.time()
    while True:
        st = rd(M.ST, 38)
        if st[0] != M.S_BUSY or time.time() - t0 > 10:
            return st
        time.sleep(0.01)


command(M.C_COMMIT)
st = settle()
assert st[0] == M.S_LOADED, "after COMMIT: %s" % M.NAMES[st[0]]
command(M.C_START)
settle()
t0 = time.time()
while time.time() - t0 < 10:
    st = rd(M.ST, 36)
    if st[0] in (M.S_DONE, M.S_ERROR, M.S_STOPPED):
        break
    time.sleep(0.02)
print("%s crc32 %08x" % (M.NAMES[st[0]], M.get_u32(st, M.PROG_CRC - M.ST)))
c.close()
