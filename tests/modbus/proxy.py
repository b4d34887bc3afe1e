#!/usr/bin/python3
"""Fault-injecting Modbus TCP proxy for the exactly-once tests (tests/cli/modbus.sh).

Forwards loopback connections to 127.0.0.1:TARGET, frame by frame (it reads the MBAP length), and
injects faults by counting frames over all connections:
  --cut-request N   every N-th request: forward only its first half, then cut both sides
  --cut-reply N     every N-th reply: forward only its first half, then cut both sides
                    (the controller has acted on the request; the client never learns it)
  --delay-reply N --delay-ms D   hold every N-th reply D ms (later replies queue behind it)
Writes its port to --port-file and a summary line to stdout when it gets SIGTERM.
"""
import argparse, asyncio, signal, sys

ap = argparse.ArgumentParser()
ap.add_argument("--target", type=int, required=True)
ap.add_argument("--port-file", required=True)
ap.add_argument("--cut-request", type=int, default=0)
ap.add_argument("--cut-reply", type=int, default=0)
ap.add_argument("--delay-reply", type=int, default=0)
ap.add_argument("--delay-ms", type=float, default=0)
A = ap.parse_args()
N = {"req": 0, "rsp": 0, "cut": 0, "delayed": 0, "conn": 0}


class Cut(Exception):
    pass


async def frames(reader):
    buf = b""
    while True:
        while len(buf) >= 7:
            need = 6 + int.from_bytes(buf[4:6], "big")
            if len(buf) < need:
                break
            yield buf[:need]
            buf = buf[need:]
        data = await reader.read(4096)
        if not data:
            return
        buf += data


async def pump(reader, writer, kind):
    async for f in frames(reader):
        N[kind] += 1
        every = A.cut_request if kind == "req" else A.cut_reply
        if every and N[kind] % every == 0:
            writer.write(f[: len(f) // 2])
            await writer.drain()
            N["cut"] += 1
            raise Cut()
        if kind == "rsp" and A.delay_reply and N[kind] % A.delay_reply == 0:
            N["delayed"] += 1
            await asyncio.sleep(A.delay_ms / 1000.0)
        writer.write(f)
        await writer.drain()


async def handle(cr, cw):
    N["conn"] += 1
    try:
        sr, sw = await asyncio.open_connection("127.0.0.1", A.target)
    except OSError:
        cw.close()
        return
    tasks = [asyncio.ensure_future(pump(cr, sw, "req")), asyncio.ensure_future(pump(sr, cw, "rsp"))]
    await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    for t in tasks:
        t.cancel()
    for w in (cw, sw):
        try:
            w.close()
        except Exception:
            pass


async def main():
    srv = await asyncio.start_server(handle, "127.0.0.1", 0)
    port = srv.sockets[0].getsockname()[1]
    with open(A.port_file + ".tmp", "w") as f:
        f.write("%d\n" % port)
    import os
    os.rename(A.port_file + ".tmp", A.port_file)
    stop = asyncio.Event()
    asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, stop.set)
    await stop.wait()
    print("proxy: %(conn)d connections, %(req)d requests, %(rsp)d replies, %(cut)d cuts, "
          "%(delayed)d delayed" % N, flush=True)


asyncio.run(main())
