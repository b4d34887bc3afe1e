#!/bin/sh
# Runs every unit-test binary and every CLI test script; exits non-zero if any fails. A script
# that exits 77 (the automake convention) could not run here and is reported as SKIP, with its
# reason, and counted apart: a skip is never a pass.
#
# JOBS tests run at once (default: the number of CPUs), each with OMP_NUM_THREADS=1 unless the
# caller set it (JOBS single-threaded tests fill JOBS cores; train.sh and mpi.sh set their own).
# Then, one at a time with the caller's OMP_NUM_THREADS (all cores by default): the tests that
# wait on sockets and serial lines with timeouts (SERIAL), so that a neighbour's load cannot
# fail them, and those whose OpenMP loops must also be run threaded (THREADED). Verdicts print
# as tests end.
B=${B:-build}
export B
JOBS=${JOBS:-$(getconf _NPROCESSORS_ONLN 2>/dev/null || echo 1)}
case "$JOBS" in '' | *[!0-9]* | 0) JOBS=1 ;; esac
SERIAL="test_modbus modbus-ctl.sh modbus-rtu.sh modbus-sim.sh modbus.sh"
THREADED="test_machine test_sim test_conv test_nn"
OMP_CALLER=${OMP_NUM_THREADS-}

out=$(mktemp) || exit 3
pool=""
tailer=""
cleanup() { # on a signal, the pool's xargs stops starting tests (Ctrl-C reaches the tests too)
    [ -n "$pool" ] && kill $pool 2> /dev/null
    [ -n "$tailer" ] && kill $tailer 2> /dev/null
    rm -f "$out"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# list_tests pool|alone: the pool first (CLI scripts, the longer ones, before the unit tests)
list_tests() {
    for t in tests/cli/*.sh "$B"/tests/test_*; do
        case "$t" in *.log) continue ;; esac
        [ -f "$t" ] || continue
        case "$t" in "$B"/*) [ -x "$t" ] || continue ;; esac
        n=$(basename "$t")
        s=pool
        for x in $SERIAL $THREADED; do [ "$n" = "$x" ] && s=alone; done
        [ "$s" = "$1" ] && echo "$t"
    done
}
# run_list pool|alone JOBS THREADS (THREADS empty: OMP_NUM_THREADS unset, every core), in the
# background, so that a signal stops it at once (the shell runs its traps only between
# commands: a foreground pool would first run to its end)
run_list() {
    list_tests "$1" | (if [ -n "$3" ]; then export OMP_NUM_THREADS="$3"; else unset OMP_NUM_THREADS; fi
                       exec xargs -P "$2" -n 1 sh tests/run-one.sh) >> "$out" &
    pool=$!
    wait $pool
    pool=""
}
: > "$out"
tail -f "$out" 2> /dev/null &
tailer=$!
pool_threads=$OMP_CALLER
[ "$JOBS" -gt 1 ] && pool_threads=${OMP_CALLER:-1}
run_list pool "$JOBS" "$pool_threads"
run_list alone 1 "$OMP_CALLER"
sleep 1 # let tail print the last verdicts
kill $tailer 2> /dev/null
tailer=""

fail=0
grep -q '^FAIL ' "$out" && fail=1
skip=$(grep -c '^SKIP ' "$out")
ran=$(grep -cE '^(PASS|FAIL|SKIP) ' "$out")
want=$( (list_tests pool; list_tests alone) | wc -l)
if [ "$ran" -ne "$want" ]; then
    echo "FAIL: $ran verdicts for $want tests (a test runner died, or verdicts interleaved)"
    fail=1
fi
if [ $fail -eq 0 ]; then
    if [ "$skip" -gt 0 ]; then echo "all tests passed ($skip skipped: see SKIP lines)"; else echo "all tests passed"; fi
fi
exit $fail
