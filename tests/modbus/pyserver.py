#!/usr/bin/python3
"""An independent server (pymodbus) that implements the map's upload rules (docs/modbus.md):
BEGIN announces length and CRC-32, chunks must carry SEQ = ACK_SEQ+1 (SEQ = ACK_SEQ is
re-acknowledged without appending), a valid CRC-16 and stay within the length; COMMIT checks the
CRC-32; START "runs" at once (DONE). Every committed program is written to OUT. Rule violations
raise, which pymodbus answers with exception 04. Usage: pyserver.py PORTFILE OUT"""
import asyncio, os, sys
from pymodbus.datastore import ModbusSequentialDataBlock, ModbusSlaveContext, ModbusServerContext
from pymodbus.server.async_io import ModbusTcpServer
import mbmap as M

port_file, out = sys.argv[1], sys.argv[2]


class Upload(ModbusSequentialDataBlock):
    def __init__(self):
        super().__init__(0, [0] * 400)
        self.buf, self.ack, self.cmdseq = b"", 0, 0
        self.length = self.crc = 0
        self.state(M.S_IDLE)
        info = [0x474D, 1, 232] + M.u32(1 << 20) + M.u32(1 << 22)
        super().setValues(0, info)

    def state(self, s, line=0):
        self.st = s
        regs = [s, 0, self.cmdseq, 0, self.ack, 0] + M.u32(len(self.buf)) + M.u32(1 << 20)
        regs += M.u32(self.buf.count(b"\n")) + M.u32(line) + M.u32(self.buf.count(b"\n"))
        regs += [0] * 10 + [0] + M.u32(M.crc32(self.buf)) + M.u32(self.length) + M.u32(self.crc)
        super().setValues(M.ST, regs)

    def setValues(self, address, values):
        if address == M.CMD and len(values) >= 2:
            v = list(values) + [0] * (6 - len(values))
            code, seq = v[0], v[1]
            if seq == self.cmdseq:
                return                                  # a retransmission: already done
            if code == M.C_BEGIN:
                self.length, self.crc = M.get_u32(v, 2), M.get_u32(v, 4)
                self.buf, self.ack = b"", 0
                self.cmdseq = seq
                self.state(M.S_RECEIVING)
            elif code == M.C_COMMIT:
                if self.st != M.S_RECEIVING or len(self.buf) != self.length or M.crc32(self.buf) != self.crc:
                    raise ValueError("COMMIT refused")
                with open(out + ".tmp", "wb") as f:
                    f.write(self.buf)
                os.rename(out + ".tmp", out)
                self.cmdseq = seq
                self.state(M.S_LOADED)
            elif code == M.C_START and self.st in (M.S_LOADED, M.S_DONE):
                self.cmdseq = seq
                self.state(M.S_DONE, self.buf.count(b"\n"))
            else:
                raise ValueError("command %d refused in state %d" % (code, self.st))
        elif address == M.CHUNK:
            if self.st != M.S_RECEIVING:
                raise ValueError("chunk outside an upload")
            seq, data, flags = M.chunk_decode(list(values))
            if seq == self.ack and seq != 0:
                return                                  # duplicate: acknowledged, not appended
            if seq != (1 if self.ack == 0xFFFF else self.ack + 1):
                raise ValueError("sequence gap")
            if len(self.buf) + len(data) > self.length:
                raise ValueError("past the announced length")
            self.buf += data
            self.ack = seq
            self.state(M.S_RECEIVING)
        else:
            raise ValueError("address %d not writable" % address)


async def main():
    ctx = ModbusServerContext(slaves=ModbusSlaveContext(hr=Upload(), zero_mode=True), single=True)
    srv = ModbusTcpServer(ctx, address=("127.0.0.1", 0), allow_reuse_address=True)
    task = asyncio.ensure_future(srv.serve_forever())
    await srv.serving
    port = srv.server.sockets[0].getsockname()[1]
    with open(port_file + ".tmp", "w") as f:
        f.write("%d\n" % port)
    os.rename(port_file + ".tmp", port_file)
    await task


asyncio.run(main())
