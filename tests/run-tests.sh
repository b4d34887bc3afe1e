#!/bin/sh
# Runs every unit-test binary and every CLI test script; exits non-zero if any fails. A script
# that exits 77 (the automake convention) could not run here and is reported as SKIP, with its
# reason, and counted apart: a skip is never a pass.
#
# JOBS tests run at once (default: the number of CPUs), each with OMP_NUM_THREADS=1 unless the
# caller set it (JOBS single-threaded tests fill JOBS cores; the scripts that test threading set
# their own), and the tests that measure latency or wall time against a bound (SERIAL below) run
# alone afterwards, so that a neighbour's load cannot fail them. Verdicts print as tests end.
B=${B:-build}
export B
JOBS=${JOBS:-$(getconf _NPROCESSORS_ONLN 2>/dev/null || echo 1)}
case "$JOBS" in '' | *[!0-9]* | 0) JOBS=1 ;; esac
[ "$JOBS" -gt 1 ] && export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
SERIAL="test_modbus modbus-ctl.sh modbus-sim.sh modbus.sh"

out=$(mktemp) || exit 3
trap 'rm -f "$out"' EXIT
trap 'exit 130' INT TERM

# the parallel pool first (CLI scripts, the longer ones, before the unit tests), then SERIAL
list_tests() { # list_tests parallel|serial
    for t in tests/cli/*.sh "$B"/tests/test_*; do
        case "$t" in *.log) continue ;; esac
        [ -f "$t" ] || continue
        case "$t" in "$B"/*) [ -x "$t" ] || continue ;; esac
        n=$(basename "$t")
        s=parallel
        for x in $SERIAL; do [ "$n" = "$x" ] && s=serial; done
        [ "$s" = "$1" ] && echo "$t"
    done
}
list_tests parallel | xargs -P "$JOBS" -n 1 sh tests/run-one.sh | tee -a "$out"
list_tests serial | xargs -P 1 -n 1 sh tests/run-one.sh | tee -a "$out"

fail=0
grep -q '^FAIL ' "$out" && fail=1
skip=$(grep -c '^SKIP ' "$out")
ran=$(grep -c '^\(PASS\|FAIL\|SKIP\) ' "$out")
want=$( (list_tests parallel; list_tests serial) | wc -l)
if [ "$ran" -ne "$want" ]; then
    echo "FAIL: $ran verdicts for $want tests (a test runner died)"
    fail=1
fi
if [ $fail -eq 0 ]; then
    if [ "$skip" -gt 0 ]; then echo "all tests passed ($skip skipped: see SKIP lines)"; else echo "all tests passed"; fi
fi
exit $fail
