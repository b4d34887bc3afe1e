#!/usr/bin/python3
"""Raw Modbus TCP probes for `cncnet controller`, timed from the request's send to its reply
(no client library in the measurement). Usage:
  latency.py PORT hold N          open N connections, send nothing, print "held N", sleep
  latency.py PORT busy [READS]    wait for STATE BUSY (8), then READS status reads 10 ms apart
                                  and an FC06 STOP; print the times; exit 1 if any took 100 ms
                                  or more, or the controller was not BUSY at every read
  latency.py PORT now             one status read and one FC06 STOP on a new connection, both
                                  within 1 s (also at the connection cap)"""
import socket, struct, sys, time

port, mode = int(sys.argv[1]), sys.argv[2]
tid = 0


def conn():
    s = socket.create_connection(("127.0.0.1", port), timeout=2)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def request(s, pdu):
    """Send one PDU (unit 1), return (reply PDU, milliseconds)."""
    global tid
    tid = (tid + 1) & 0xFFFF
    t0 = time.monotonic()
    s.sendall(struct.pack(">HHHB", tid, 0, len(pdu) + 1, 1) + pdu)
    b = b""
    while len(b) < 7 or len(b) < 6 + struct.unpack(">H", b[4:6])[0]:
        r = s.recv(300)
        if not r:
            raise SystemExit("connection closed by the controller")
        b += r
    return b[7:], (time.monotonic() - t0) * 1000


def status(s):
    p, ms = request(s, struct.pack(">BHH", 3, 300, 38))
    if p[0] != 3:
        raise SystemExit("status read: exception %d" % p[1])
    regs = struct.unpack(">38H", p[2:])
    return regs, ms


def stop(s):
    p, ms = request(s, struct.pack(">BHH", 6, 16, 7))
    return p[0] == 6, ms


if mode == "hold":
    held = [conn() for _ in range(int(sys.argv[3]))]
    print("held %d" % len(held), flush=True)
    time.sleep(120)
elif mode == "busy":
    s = conn()
    t0 = time.monotonic()
    while status(s)[0][0] != 8:
        if time.monotonic() - t0 > 20:
            raise SystemExit("never BUSY")
        time.sleep(0.002)
    worst, bad = 0.0, 0
    for _ in range(int(sys.argv[3]) if len(sys.argv) > 3 else 10):
        time.sleep(0.01)
        regs, ms = status(s)
        worst = max(worst, ms)
        bad += regs[0] != 8
    ok, sms = stop(s)
    after = status(s)[0]
    print("status reads while BUSY: worst %.2f ms; STOP %.2f ms; then STATE %d JOB %d"
          % (worst, sms, after[0], after[36]))
    sys.exit(0 if worst < 100 and sms < 100 and ok and bad == 0 and after[0] == 7 else 1)
else:
    t0 = time.monotonic()
    s = conn()
    regs, ms = status(s)
    ok, sms = stop(s)
    total = (time.monotonic() - t0) * 1000
    print("connect + status read + STOP: %.2f ms (read %.2f ms, STOP %.2f ms, STATE then %d)"
          % (total, ms, sms, regs[0]))
    sys.exit(0 if total < 1000 else 1)
