#!/bin/sh
# `cncnet controller` + `cncnet stream` on loopback: the upload is exactly once under injected
# faults (tests/modbus/proxy.py cuts connections mid-frame, cuts and delays replies past the
# client's timeout; the client is killed and restarted; the controller is restarted before
# COMMIT): the controller's --dump of the program it runs equals the file byte for byte, it ran
# once, and the CRC-32 printed is zlib's. Then real peers: mbpoll reads the status and sends STOP;
# pymodbus uploads and starts through the documented map; cncnet stream uploads to a pymodbus
# server that implements the map's upload rules. Servers are started and stopped by PID on free
# ports (port 0 + --port-file).
. tests/cli/lib-modbus.inc
# start_ctl NAME ARGS...: a controller on 127.0.0.1 (any free port unless ARGS say --listen)
start_ctl() {
    name=$1; shift
    rm -f "$T/$name.port"
    "$C" controller --listen 127.0.0.1:0 --port-file "$T/$name.port" --dump "$T/$name.nc" "$@" \
        > "$T/$name.log" 2>&1 &
    echo $! > "$T/$name.pid"; pids="$pids $!"
    waitfile "$T/$name.port" || no "$name did not start: $(cat "$T/$name.log")"
    eval "${name}_port=\$(cat \"\$T/\$name.port\")"
}
start_proxy() { # start_proxy NAME TARGETPORT ARGS...
    name=$1; tp=$2; shift 2
    rm -f "$T/$name.port"
    $PY $D/proxy.py --target "$tp" --port-file "$T/$name.port" "$@" > "$T/$name.log" 2>&1 &
    echo $! > "$T/$name.pid"; pids="$pids $!"
    waitfile "$T/$name.port" || no "proxy $name did not start: $(cat "$T/$name.log")"
    eval "${name}_port=\$(cat \"\$T/\$name.port\")"
}
stop() { kill "$(cat "$T/$1.pid")" 2>/dev/null; wait "$(cat "$T/$1.pid")" 2>/dev/null; }
crc() { $PY -c 'import sys,zlib; print("%08x" % zlib.crc32(open(sys.argv[1],"rb").read()))' "$1"; }
# once NAME PROGRAM: the controller NAME loaded PROGRAM exactly (its dump) and ran it once
once() {
    cmp -s "$2" "$T/$1.nc" || no "$1: the program the controller holds differs from $2"
    [ "$(grep -c -- '-> RUNNING (run ' "$T/$1.log")" -eq 1 ] || \
        no "$1: expected exactly one run: $(grep RUNNING "$T/$1.log" | head -3)"
}

# a small program and a 20 kB one (about 95 chunks)
printf 'G21 G90\nG0 X10 Y0 Z5\nG1 Z-1 F600\nG1 X20 Y10 F1200\nG4 P0.2\nG0 Z5\nM2\n' > "$T/small.nc"
awk 'BEGIN { print "G21 G90"; for (i = 1; i <= 700; i++) printf "G1 X%d.%03d Y%d.5 Z-1 F6000 (line %d)\n", i % 50, i, i % 37, i; print "M2" }' > "$T/big.nc"
fast="--timeout 50 --retries 12 --backoff 10 --backoff-max 100 --poll 20 --quiet"

# --- plain upload, start, follow; CRC-32 as zlib computes it ---
start_ctl c1 --speed 1000
"$C" stream "$T/small.nc" --host 127.0.0.1 --port "$c1_port" --start --follow $fast > "$T/out" 2>&1 \
    || no "plain stream: exit $? $(cat "$T/out")"
grep -q "^crc32 $(crc "$T/small.nc")  67 bytes" "$T/out" || no "crc line: $(head -1 "$T/out")"
grep -q "^state DONE line 7$" "$T/out" || no "final state: $(tail -1 "$T/out")"
once c1 "$T/small.nc"
"$C" stream "$T/big.nc" --host 127.0.0.1 --port "$c1_port" --start --follow $fast > "$T/out" 2>&1 \
    || no "big stream: exit $? $(cat "$T/out")"
cmp -s "$T/big.nc" "$T/c1.nc" || no "big program differs"
# mbpoll reads the status block: STATE 5 (DONE), MAGIC "GM" = 18253 at 0
mbpoll -m tcp -a 1 -t 4 -0 -r 300 -c 5 -1 -p "$c1_port" 127.0.0.1 > "$T/mbp" 2>&1 || no "mbpoll read: $(cat "$T/mbp")"
grep -q '^\[300\]:[[:space:]]*5$' "$T/mbp" || no "mbpoll: STATE is not DONE: $(grep '^\[' "$T/mbp")"
mbpoll -m tcp -a 1 -t 3 -0 -r 0 -c 1 -1 -p "$c1_port" 127.0.0.1 | grep -q '^\[0\]:[[:space:]]*5$' || no "mbpoll: input register mirror"
mbpoll -m tcp -a 1 -t 4 -0 -r 0 -c 1 -1 -p "$c1_port" 127.0.0.1 | grep -q '^\[0\]:[[:space:]]*18253$' || no "mbpoll: MAGIC"
mbpoll -m tcp -a 1 -t 4 -0 -r 300 -c 1 -1 -p "$c1_port" 127.0.0.1 1 > "$T/mbp" 2>&1 && no "mbpoll wrote a status register"
stop c1

# --- IPv6 loopback ---
rm -f "$T/c6.port"
"$C" controller --listen "[::1]:0" --port-file "$T/c6.port" --dump "$T/c6.nc" --speed 1000 > "$T/c6.log" 2>&1 &
echo $! > "$T/c6.pid"; pids="$pids $!"
if waitfile "$T/c6.port"; then
    "$C" stream "$T/small.nc" --host ::1 --port "$(cat "$T/c6.port")" --start --follow $fast > "$T/out" 2>&1 \
        || no "::1 stream: exit $? $(cat "$T/out")"
    once c6 "$T/small.nc"
else
    echo "note: no IPv6 loopback here: $(cat "$T/c6.log")"
fi
stop c6

# --- faults: requests cut mid-frame, replies cut, replies delayed past the 50 ms timeout ---
for f in "cut-request 7" "cut-reply 5" "delay-reply 15 --delay-ms 80" "cut-request 5 --cut-reply 6"; do
    start_ctl cf --speed 1000
    start_proxy px "$cf_port" $(echo "--$f")
    "$C" stream "$T/big.nc" --host 127.0.0.1 --port "$px_port" --start --follow $fast > "$T/out" 2>&1 \
        || no "fault '$f': exit $? $(cat "$T/out")"
    once cf "$T/big.nc"
    stop px
    grep -q " [1-9][0-9]* \(cuts\|delayed\)" "$T/px.log" || no "fault '$f' injected nothing: $(cat "$T/px.log")"
    grep -q "retransmits" "$T/out" || no "fault '$f': no summary"
    stop cf
done

# --- the client killed mid-upload and restarted: it resumes where the controller's ACK_SEQ is ---
start_ctl ck --speed 1000 --buffer 1000 --drain-rate 40000
"$C" stream "$T/big.nc" --host 127.0.0.1 --port "$ck_port" $fast > "$T/out1" 2>&1 &
sp=$!
sleep 0.2
kill -9 $sp 2>/dev/null
wait $sp 2>/dev/null
"$C" stream "$T/big.nc" --host 127.0.0.1 --port "$ck_port" --start --follow $fast > "$T/out" 2>&1 \
    || no "restarted client: exit $? $(cat "$T/out")"
grep -q "resumed at byte [1-9]" "$T/out" || no "the restarted client did not resume: $(cat "$T/out")"
once ck "$T/big.nc"
stop ck

# --- the controller restarted before COMMIT: the client starts the upload again, no mixing ---
start_ctl cr --speed 1000 --buffer 1000 --drain-rate 40000
p=$cr_port
"$C" stream "$T/big.nc" --host 127.0.0.1 --port "$p" --start --follow $fast > "$T/out" 2>&1 &
sp=$!
sleep 0.2
stop cr
grep -q "^loaded" "$T/cr.log" && no "controller restart came too late (already loaded)"
"$C" controller --listen "127.0.0.1:$p" --dump "$T/cr2.nc" --speed 1000 > "$T/cr2.log" 2>&1 &
echo $! > "$T/cr2.pid"; pids="$pids $!"
wait $sp || no "stream across a controller restart: exit $? $(cat "$T/out")"
once cr2 "$T/big.nc"
stop cr2

# --- failures are clear: unreachable (3), a byte the controller refuses (2, naming the line),
# busy machine (3) ---
start_ctl cb --speed 0.01
"$C" stream "$T/small.nc" --host 127.0.0.1 --port 1 $fast --retries 2 > "$T/out" 2>&1
[ $? -eq 3 ] || no "unreachable: expected exit 3"
grep -q "cncnet stream: cannot reach 127.0.0.1 port 1 after" "$T/out" || no "unreachable message: $(cat "$T/out")"
printf 'G0 X1\nG0 Y\0001\n' > "$T/nul.nc"
"$C" stream "$T/nul.nc" --host 127.0.0.1 --port "$cb_port" $fast > "$T/out" 2>&1
[ $? -eq 2 ] || no "NUL byte: expected exit 2"
grep -q "^cncnet stream: $T/nul.nc:2: byte 0x00 at offset 10: the controller refused it (error 8: byte not allowed in a program)$" "$T/out" || no "NUL message: $(cat "$T/out")"
awk 'BEGIN { printf "G0 X1\nG0 Y1 ("; for (i = 0; i < 300; i++) printf "x"; print ")" }' > "$T/long.nc"
"$C" stream "$T/long.nc" --host 127.0.0.1 --port "$cb_port" $fast > "$T/out" 2>&1
[ $? -eq 2 ] || no "long line: expected exit 2"
grep -q "^cncnet stream: $T/long.nc:2: line longer than 256 bytes" "$T/out" || no "long line message: $(cat "$T/out")"
"$C" stream --host 127.0.0.1 --port "$cb_port" --clear --quiet || no "--clear of the refused upload"
# mbpoll: STOP (FC06 to CMD) ends a running program; the following client exits 1
"$C" stream "$T/big.nc" --host 127.0.0.1 --port "$cb_port" --start --follow $fast > "$T/outf" 2>&1 &
sp=$!
i=0; while ! mbpoll -m tcp -a 1 -t 4 -0 -r 300 -c 1 -1 -p "$cb_port" 127.0.0.1 2>/dev/null | grep -q '^\[300\]:[[:space:]]*3$'; do
    i=$((i+1)); [ $i -gt 100 ] && { no "never RUNNING"; break; }; sleep 0.02; done
"$C" stream "$T/small.nc" --host 127.0.0.1 --port "$cb_port" $fast > "$T/out" 2>&1
[ $? -eq 3 ] && grep -q "controller is running a program: stop it first" "$T/out" || no "busy machine: $(cat "$T/out")"
mbpoll -m tcp -a 1 -t 4 -0 -r 16 -p "$cb_port" 127.0.0.1 7 > "$T/mbp" 2>&1 || no "mbpoll STOP: $(cat "$T/mbp")"
wait $sp
[ $? -eq 1 ] || no "stream after STOP: expected exit 1: $(cat "$T/outf")"
grep -q "^state STOPPED line" "$T/outf" || no "STOPPED: $(cat "$T/outf")"
grep -q "RUNNING -> STOPPED" "$T/cb.log" || no "controller log has no STOP"
stop cb

# --- pymodbus as an independent client: upload + start through the documented map ---
start_ctl cp --speed 1000
$PY $D/pyclient.py "$cp_port" "$T/small.nc" > "$T/out" 2>&1 || no "pymodbus client: $(cat "$T/out")"
grep -q "^DONE crc32 $(crc "$T/small.nc")$" "$T/out" || no "pymodbus client result: $(cat "$T/out")"
once cp "$T/small.nc"
stop cp

# --- pymodbus as an independent server implementing the upload rules ---
$PY $D/pyserver.py "$T/ps.port" "$T/ps.nc" > "$T/ps.log" 2>&1 &
echo $! > "$T/ps.pid"; pids="$pids $!"
waitfile "$T/ps.port" || no "pymodbus server did not start: $(cat "$T/ps.log")"
"$C" stream "$T/big.nc" --host 127.0.0.1 --port "$(cat "$T/ps.port")" --start --follow $fast > "$T/out" 2>&1 \
    || no "stream to pymodbus: exit $? $(cat "$T/out") $(cat "$T/ps.log")"
cmp -s "$T/big.nc" "$T/ps.nc" || no "pymodbus server received different bytes"
stop ps

[ $fail -eq 0 ] && echo "modbus: all checks passed"
exit $fail
