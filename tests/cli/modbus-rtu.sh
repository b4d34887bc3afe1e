#!/bin/sh
# Modbus RTU on a serial line (docs/modbus.md "Modbus RTU"): `cncnet controller --rtu` on one end
# of a pseudo-terminal pair made by socat, `cncnet stream --rtu` on the other. The CRC-32 both
# sides print must be Python's zlib.crc32 of the file (an independent implementation), and the
# program must run to DONE at its M30 line. A request for another unit id is never answered
# (RTU is a bus: silence), so the stream then gives up with exit 3.
set -u
C=${CNCNET:-build/cncnet}
T=$(mktemp -d)
spid=""; cpid=""
cleanup() {
    [ -n "$cpid" ] && kill "$cpid" 2>/dev/null
    [ -n "$spid" ] && kill "$spid" 2>/dev/null
    rm -rf "$T"
}
trap cleanup EXIT
fail=0
no() { echo "FAIL: $*"; fail=1; }

if ! command -v socat > /dev/null 2>&1; then
    echo "modbus-rtu: SKIP: socat is not installed (scripts/install-deps.sh installs it)"
    exit 0
fi
socat -d -d pty,raw,echo=0,link="$T/a" pty,raw,echo=0,link="$T/b" 2> "$T/socat" &
spid=$!
i=0; while { [ ! -e "$T/a" ] || [ ! -e "$T/b" ]; } && [ $i -lt 150 ]; do sleep 0.02; i=$((i+1)); done
if [ ! -e "$T/a" ] || [ ! -e "$T/b" ]; then
    echo "modbus-rtu: SKIP: socat could not create a pty pair: $(tail -1 "$T/socat")"
    exit 0
fi

# 13 lines; T1 tool change (6 s) + 2.4 s of feeds + rapids: about 11.6 s, at --speed 200 ~0.06 s
printf '(T1 mill D6.000 L50.000)\nG21 G90\nG53 G0 Z0\nT1 M6\nM3 S10000\nG0 X0 Y0 Z5\nG1 Z-2 F300\nG1 X10 F600\nG0 Z5\nG0 X-20\nG0 Z3\nG0 Z5\nM30\n' > "$T/p.nc"
want=$(/usr/bin/python3 -c 'import sys, zlib; print("%08x" % zlib.crc32(open(sys.argv[1], "rb").read()))' "$T/p.nc")
size=$(wc -c < "$T/p.nc")

"$C" controller --rtu "$T/a,115200,N,8,1" --unit 3 --speed 200 --frame-timeout 200 > "$T/log" 2>&1 &
cpid=$!
i=0; while ! grep -q "^serving RTU" "$T/log" && [ $i -lt 150 ]; do sleep 0.02; i=$((i+1)); done
grep -q "^serving RTU on $T/a,115200,N,8,1 (unit 3)$" "$T/log" || no "controller did not start: $(cat "$T/log")"

"$C" stream "$T/p.nc" --rtu "$T/b,115200,N,8,1" --unit 3 --timeout 300 --poll 10 --quiet \
    --start --follow > "$T/out" 2>&1 || no "stream over RTU: exit $? $(cat "$T/out")"
grep -q "^crc32 $want  $size bytes  " "$T/out" || no "stream crc32: $(head -1 "$T/out"), expected $want"
grep -q "^state DONE line 13$" "$T/out" || no "run: $(tail -1 "$T/out")"
grep -q "^loaded $size bytes, 13 lines, crc32 $want$" "$T/log" || no "controller: $(grep loaded "$T/log")"
grep -q "RUNNING -> DONE at line 13" "$T/log" || no "controller log: $(grep -- '->' "$T/log")"

# an independent RTU master (mbpoll, libmodbus-free): MAGIC "GM" = 0x474D = 18253 and map
# version 1 at holding 0..1; STATE = DONE (5) at input register 0 (FC04)
if command -v mbpoll > /dev/null 2>&1; then
    mb="mbpoll -m rtu -a 3 -b 115200 -P none -0 -1 -o 0.5"
    $mb -t 4 -r 0 -c 2 "$T/b" > "$T/mbp" 2>&1 || no "mbpoll info: $(cat "$T/mbp")"
    grep -q "^\[0\]:.*18253$" "$T/mbp" && grep -q "^\[1\]:.*1$" "$T/mbp" || no "mbpoll info: $(cat "$T/mbp")"
    $mb -t 3 -r 0 -c 1 "$T/b" > "$T/mbp" 2>&1 || no "mbpoll state: $(cat "$T/mbp")"
    grep -q "^\[0\]:.*5$" "$T/mbp" || no "mbpoll state: $(cat "$T/mbp")"
else
    echo "modbus-rtu: mbpoll not installed: its checks skipped"
fi

# another unit id: silence, then exit 3 after the retries (2 x 50 ms plus backoff)
"$C" stream "$T/p.nc" --rtu "$T/b,115200,N,8,1" --unit 4 --timeout 50 --retries 1 --backoff 10 \
    --quiet > "$T/out" 2> "$T/err"; rc=$?
[ $rc -eq 3 ] || no "unit 4: exit $rc, expected 3 $(cat "$T/out" "$T/err")"
grep -q "serial line $T/b,115200,N,8,1" "$T/err" || no "unit 4 message: $(cat "$T/err")"

# bad serial specs are usage errors (exit 2) on both sides
"$C" stream "$T/p.nc" --rtu "$T/b,9600,X" 2> "$T/err"; [ $? -eq 2 ] || no "--rtu parity X"
grep -q "parity 'X' is not N, E or O" "$T/err" || no "parity message: $(cat "$T/err")"
"$C" controller --rtu "$T/a,300" 2> "$T/err"; [ $? -eq 2 ] || no "--rtu baud 300"
"$C" controller --rtu "$T/nonexistent" 2> "$T/err"; [ $? -eq 3 ] || no "--rtu missing device: $(cat "$T/err")"
"$C" controller --help | grep -q -- "--rtu DEVICE" || no "controller --help"
"$C" stream --help | grep -q -- "--rtu DEVICE" || no "stream --help"
[ $fail -eq 0 ] && echo "modbus-rtu: all checks passed"
exit $fail
