#!/bin/sh
# Recovering a controller without mbpoll: `cncnet stream --stop`, `--clear`,
# `--status [--json]` against a `cncnet controller` started here: usage errors exit 2, an
# unreachable controller exits 3 with one line, nothing to do is exit 0, --clear of a running
# program is refused (1). Then the controller's own limits: eight idle connections fill the cap
# and a new client still reads the status and sends STOP within 1 s; and while COMMIT parses a
# long program, status reads and a STOP are answered within 100 ms (tests/modbus/latency.py
# times raw requests).
WAITFILE_TRIES=250 # the controller's start and the holder below get 5 s
. tests/cli/lib-modbus.inc
now() { date +%s.%N; }

"$C" controller --listen 127.0.0.1:0 --port-file "$T/port" --max-conn 8 > "$T/log" 2>&1 &
cpid=$!; pids="$pids $cpid"
waitfile "$T/port" || no "controller did not start: $(cat "$T/log")"
port=$(cat "$T/port")
H="--host 127.0.0.1 --port $port --timeout 500 --retries 2"
S() { "$C" stream $H "$@"; }
# a program that runs for minutes at --speed 1 (G1 Z-1 at F1: 60 s a line) and a faulty one
printf 'G21 G90\nG0 X1 Y2\nG1 Z-1 F1\nG1 Z-2\nM2\n' > "$T/slow.nc"
printf 'G21 G90\nG1 X10\nM2\n' > "$T/nofeed.nc"

# --- usage errors: 2 ---
S --stop "$T/slow.nc" > "$T/out" 2>&1; [ $? -eq 2 ] || no "--stop with a PROGRAM: not exit 2"
grep -q "take no PROGRAM" "$T/out" || no "--stop with a PROGRAM: $(cat "$T/out")"
S --json > /dev/null 2>&1; [ $? -eq 2 ] || no "--json without --status: not exit 2"
S --status --start > /dev/null 2>&1; [ $? -eq 2 ] || no "--status --start: not exit 2"
"$C" stream > /dev/null 2>&1; [ $? -eq 2 ] || no "no PROGRAM, no --status: not exit 2"
"$C" stream --host 127.0.0.1:http --status > /dev/null 2>&1; [ $? -eq 2 ] || no "--host H:http: not exit 2"
"$C" stream --help | grep -q -- "--status  *print the controller's state" || no "--help has no --status"

# --- unreachable: 3, one line ---
"$C" stream --host 127.0.0.1 --port 1 --retries 0 --status > "$T/out" 2> "$T/err"; rc=$?
[ $rc -eq 3 ] || no "unreachable --status: exit $rc"
[ "$(wc -l < "$T/err")" -eq 1 ] && grep -q "^cncnet stream: cannot reach 127.0.0.1 port 1 after 1 attempts: connect: Connection refused$" "$T/err" \
    || no "unreachable message: $(cat "$T/err")"
"$C" stream --host 127.0.0.1 --port 1 --retries 0 --stop > /dev/null 2>&1; [ $? -eq 3 ] || no "unreachable --stop: not exit 3"

# --- status of an idle controller; HOST:PORT; nothing to stop or clear ---
S --status > "$T/out" || no "--status: exit $?"
grep -q "^state IDLE$" "$T/out" && grep -q "^error 0 none$" "$T/out" && grep -q "^heartbeat [0-9]*$" "$T/out" \
    && grep -q "^job none$" "$T/out" || no "--status: $(cat "$T/out")"
"$C" stream --host "127.0.0.1:$port" --status | grep -q "^state IDLE$" || no "--host HOST:PORT"
S --status --json > "$T/out" || no "--status --json: exit $?"
$PY -c 'import json,sys; d=json.load(open(sys.argv[1])); assert d["state"] == "IDLE" and d["job"] == "none" and d["x"] == 0 and "heartbeat" in d, d' "$T/out" \
    || no "--json: $(cat "$T/out")"
S --stop > "$T/out" || no "--stop on IDLE: exit $?"
grep -q "^nothing to stop: the controller is IDLE$" "$T/out" || no "--stop on IDLE: $(cat "$T/out")"
S --clear > "$T/out" || no "--clear on IDLE: exit $?"
grep -q "^nothing to clear: the controller is IDLE$" "$T/out" || no "--clear on IDLE: $(cat "$T/out")"

# --- a loaded program: --clear forgets it ---
S "$T/slow.nc" --quiet > "$T/out" 2>&1 || no "upload: exit $? $(cat "$T/out")"
S --status | grep -q "^state LOADED$" || no "not LOADED"
S --clear > "$T/out" && grep -q "^cleared: LOADED -> IDLE$" "$T/out" || no "--clear LOADED: $(cat "$T/out")"
S --status | grep -q "^bytes_rx 0$" || no "--clear kept the program"

# --- a running program: --clear refused (1), --stop stops it; --stop --clear --status at once ---
S "$T/slow.nc" --quiet --start > "$T/out" 2>&1 || no "start: exit $? $(cat "$T/out")"
S --status | grep -q "^state RUNNING$" || no "not RUNNING"
S --clear > "$T/out" 2>&1; [ $? -eq 1 ] || no "--clear while RUNNING: not exit 1"
grep -q "is RUNNING: --stop first" "$T/out" || no "--clear while RUNNING: $(cat "$T/out")"
S --stop > "$T/out" && grep -q "^stopped: RUNNING -> STOPPED at line [0-9]*$" "$T/out" || no "--stop: $(cat "$T/out")"
S --status | grep -q "^state STOPPED$" || no "not STOPPED after --stop"
S --stop | grep -q "^nothing to stop: the controller is STOPPED$" || no "--stop twice"
S "$T/slow.nc" --quiet --start > /dev/null 2>&1 || no "start again"
S --stop --clear --status > "$T/out" || no "--stop --clear --status: exit $?"
[ "$(sed -n 1p "$T/out")" = "stopped: RUNNING -> STOPPED at line 3" ] || [ "$(sed -n 1p "$T/out")" = "stopped: RUNNING -> STOPPED at line 2" ] \
    || no "--stop --clear --status, line 1: $(cat "$T/out")"
sed -n 2p "$T/out" | grep -q "^cleared: STOPPED -> IDLE$" && sed -n 3p "$T/out" | grep -q "^state IDLE$" \
    || no "--stop --clear --status: $(cat "$T/out")"

# --- a fault: --status names it (code, name, the controller's text); --clear clears it ---
S "$T/nofeed.nc" --quiet --start --follow > "$T/out" 2>&1; [ $? -eq 1 ] || no "no-feed program: not exit 1"
S --status > "$T/out"
grep -q "^state ERROR$" "$T/out" && grep -q "^error 22 feed move without feed$" "$T/out" && grep -q "^error_text line 2: .*zero-feed" "$T/out" \
    || no "--status of the fault: $(cat "$T/out")"
S --status --json | $PY -c 'import json,sys; d=json.load(sys.stdin); assert d["error"] == 22 and "zero-feed" in d["error_text"], d' \
    || no "--json of the fault"
S --clear > "$T/out" && grep -q "^cleared: ERROR -> IDLE$" "$T/out" || no "--clear ERROR: $(cat "$T/out")"

# --- eight idle connections fill the cap: a new client reads the status and STOPs in < 1 s ---
S "$T/slow.nc" --quiet --start > /dev/null 2>&1 || no "start for the cap test"
$PY $D/latency.py "$port" hold 8 > "$T/hold" 2>&1 &
hp=$!; pids="$pids $hp"
waitfile "$T/hold" || no "holder: $(cat "$T/hold")"
sleep 0.1
$PY $D/latency.py "$port" now > "$T/out" 2>&1 || no "at the cap: $(cat "$T/out")"
echo "at the cap of 8 idle connections: $(cat "$T/out")"
S --status | grep -q "^state STOPPED$" || no "the STOP at the cap did not stop the program"
t0=$(now)
mbpoll -m tcp -a 1 -t 4 -0 -r 300 -c 1 -1 -p "$port" 127.0.0.1 > "$T/mbp" 2>&1 || no "mbpoll at the cap: $(cat "$T/mbp")"
t1=$(now)
awk -v a="$t0" -v b="$t1" 'BEGIN { exit !(b - a < 1) }' || no "mbpoll at the cap took $(awk -v a="$t0" -v b="$t1" 'BEGIN{print b-a}') s"
kill $hp 2>/dev/null; wait $hp 2>/dev/null
S --clear --quiet || no "--clear after the cap test"

# --- a long COMMIT: status reads and STOP answered within 100 ms while it parses ---
awk 'BEGIN { print "G21 G90 G0 Z5"; for (i = 0; i < 3000; i++) printf "G83 X%d Y%d Z-10 R1 Q0.1 F100\n", i % 50, i % 37; print "G80"; print "M2" }' > "$T/long.nc"
S "$T/long.nc" --quiet --start > "$T/sout" 2> "$T/serr" &
sp=$!
$PY $D/latency.py "$port" busy 10 > "$T/out" 2>&1 || no "during the parse: $(cat "$T/out")"
echo "during COMMIT's parse of $(wc -l < "$T/long.nc") lines: $(cat "$T/out")"
wait $sp; rc=$?
[ $rc -eq 1 ] || no "stream of the stopped program: exit $rc $(cat "$T/sout" "$T/serr")"
grep -q "the controller is STOPPED: the program was not started" "$T/serr" || no "stream after the STOP: $(cat "$T/serr")"
grep -q "RECEIVING -> BUSY (parsing)" "$T/log" && grep -q "BUSY -> STOPPED" "$T/log" || no "log: $(tail -5 "$T/log")"

kill $cpid; wait $cpid
grep -q "idle ones replaced" "$T/log" && ! grep -q " 0 idle ones replaced" "$T/log" || no "summary: $(tail -1 "$T/log")"
[ $fail -eq 0 ] && echo "modbus-ctl: all checks passed"
exit $fail
