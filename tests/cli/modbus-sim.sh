#!/bin/sh
# `cncnet controller` runs programs through the dry-run simulator (docs/modbus.md "How programs
# run"): a program that does not parse is in ERROR at COMMIT with its line (the client names the
# line and the parser's reason and exits 2, bad input: also for a syntax error on line 3, and
# for a file with a UTF-8 BOM and comments whether the reader takes them or not); a rapid plunge into
# the stock (--stock) ends the run in ERROR at that line; a good program reaches DONE after the
# simulator's cycle time (`cncnet sim --json` cycle_time_s) divided by --speed.
set -u
C=${CNCNET:-build/cncnet}
T=$(mktemp -d)
cpid=""
cleanup() { [ -n "$cpid" ] && kill "$cpid" 2>/dev/null; rm -rf "$T"; }
trap cleanup EXIT
fail=0
no() { echo "FAIL: $*"; fail=1; }
now() { date +%s.%N; }

printf '(T1 mill D6.000 L50.000)\nG21 G90\nG53 G0 Z0\nT1 M6\nM3 S10000\nG0 X0 Y0 Z5\nG1 Z-2 F300\nG1 X10 F600\nG0 Z5\nG0 X-20\nG0 Z-3\nG0 Z5\nM30\n' > "$T/crash.nc"
sed 's/^G0 Z-3$/G0 Z3/' "$T/crash.nc" > "$T/good.nc"
printf 'G21 G90\nG0 Z5\nG0 G1 X1\nM2\n' > "$T/bad.nc"
"$C" controller --listen 127.0.0.1:0 --port-file "$T/port" --speed 10 --stock 60,40,20 --res 64 \
    > "$T/log" 2>&1 &
cpid=$!
i=0; while [ ! -s "$T/port" ] && [ $i -lt 200 ]; do sleep 0.02; i=$((i+1)); done
port=$(cat "$T/port")
fast="--host 127.0.0.1 --port $port --timeout 200 --poll 10 --quiet --start --follow"

# the good program: DONE at M30 (line 13) after cycle_time_s / 10
"$C" sim "$T/good.nc" --stock 60,40,20 --res 64 --json > "$T/sim.json" || no "sim of the good program: exit $?"
cyc=$(sed -n 's/.*"cycle_time_s":[[:space:]]*\([0-9.e+-]*\).*/\1/p' "$T/sim.json")
# closed form (tests/test_modbus.c): 536 mm of rapids at 10000 mm/min, 2.4 s of feeds, a 6 s tool change
awk -v c="$cyc" 'BEGIN { exit !(c > 11.6159 && c < 11.6161) }' || no "cycle_time_s $cyc, expected 11.616"
t0=$(now)
"$C" stream "$T/good.nc" $fast > "$T/out" 2>&1 || no "good program: exit $? $(cat "$T/out")"
t1=$(now)
grep -q "^state DONE line 13$" "$T/out" || no "good program: $(tail -1 "$T/out")"
# never faster than the cycle at 10x; later only by the upload, the simulation and the polls
# (a second of slack: under AddressSanitizer on 2 loaded cores they take up to ~0.3 s more than
# the 0.25 s they take otherwise; running at 1x would take 11.6 s)
awk -v a="$t0" -v b="$t1" -v c="$cyc" 'BEGIN { d = b - a; exit !(d >= c / 10 - 0.005 && d < c / 10 + 1.0) }' \
    || no "good program took $(awk -v a="$t0" -v b="$t1" 'BEGIN{print b-a}') s, expected $cyc / 10"

# the crash: ERROR at line 11, error 17, exit 1
"$C" stream "$T/crash.nc" $fast > "$T/out" 2> "$T/err"; rc=$?
[ $rc -eq 1 ] || no "crash: exit $rc $(cat "$T/out" "$T/err")"
grep -q "^state ERROR line 11 error crash" "$T/out" || no "crash: $(cat "$T/out")"
grep -q "RUNNING -> ERROR at line 11: line 11: rapid move through material.*rapid-in-material" "$T/log" \
    || no "crash in the controller's log: $(grep ERROR "$T/log")"

# CLEAR (command 8, CMD_SEQ 1000) through mbpoll's FC16, then a parse error: ERROR at COMMIT
# with its line (3), no START; the client names the file's line and the parser's reason: exit 2
mbpoll -m tcp -a 1 -t 4 -0 -r 16 -1 -p "$port" 127.0.0.1 8 1000 > "$T/mbp" 2>&1 || no "CLEAR: $(cat "$T/mbp")"
grep -q "ERROR -> IDLE" "$T/log" || no "CLEAR did not clear: $(tail -2 "$T/log")"
"$C" stream "$T/bad.nc" $fast > "$T/out" 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "parse error: exit $rc $(cat "$T/out" "$T/err")"
grep -q "^cncnet stream: $T/bad.nc:3: G0 and G1 on one line are in the same modal group (the controller refused the program at COMMIT: error 16, G-code error)$" "$T/err" \
    || no "parse error message: $(cat "$T/err")"
[ "$(wc -l < "$T/err")" -eq 1 ] || no "parse error: not one line: $(cat "$T/err")"
grep -q "BUSY -> ERROR at line 3: program:3: " "$T/log" || no "parse error in the log: $(grep ERROR "$T/log")"
[ "$(grep -c -- '-> RUNNING' "$T/log")" -eq 2 ] || no "runs: $(grep -- '-> RUNNING' "$T/log")"
# a syntax error on line 3 whatever the parser's reason: a word given twice
"$C" stream --host 127.0.0.1 --port "$port" --clear --quiet || no "--clear after the parse error"
printf 'G21 G90\nG0 Z5\nG1 X1 X2 F100\nM2\n' > "$T/bad3.nc"
"$C" stream "$T/bad3.nc" $fast > "$T/out" 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "G1 X1 X2: exit $rc $(cat "$T/out" "$T/err")"
grep -q "^cncnet stream: $T/bad3.nc:3: .*(the controller refused the program at COMMIT: error 16, G-code error)$" "$T/err" \
    || no "G1 X1 X2 message: $(cat "$T/err")"
# a UTF-8 BOM and UTF-8 comments: never "the chunk at byte 0" any more; either the reader takes
# them (DONE) or it refuses a line, and the message names that line (exit 2)
"$C" stream --host 127.0.0.1 --port "$port" --clear --quiet || no "--clear after G1 X1 X2"
printf '\357\273\277(T1 mill D6.000 L50.000)\n(Fr\303\244ser \303\2306)\nG21 G90\nM2\n' > "$T/bom.nc"
"$C" stream "$T/bom.nc" $fast > "$T/out" 2> "$T/err"; rc=$?
if [ $rc -eq 0 ]; then
    grep -q "^state DONE line 4$" "$T/out" || no "BOM program: $(cat "$T/out")"
else
    [ $rc -eq 2 ] || no "BOM program: exit $rc $(cat "$T/out" "$T/err")"
    grep -q "^cncnet stream: $T/bom.nc:[1-4]: " "$T/err" || no "BOM message names no line: $(cat "$T/err")"
    "$C" stream --host 127.0.0.1 --port "$port" --clear --quiet || no "--clear after the BOM program"
fi
grep -q "rejected the chunk" "$T/err" && no "BOM program: a chunk rejection: $(cat "$T/err")"

"$C" controller --help | grep -q -- "--stock X,Y,Z" || no "controller --help"
"$C" controller --listen 127.0.0.1:0 --stock 1,2 2> "$T/err"; [ $? -eq 2 ] || no "--stock 1,2"
[ $fail -eq 0 ] && echo "modbus-sim: all checks passed"
exit $fail
