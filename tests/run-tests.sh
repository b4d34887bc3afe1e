#!/bin/sh
# Runs every unit-test binary and every CLI test script; exits non-zero if any fails.
B=${B:-build}
fail=0
for t in "$B"/tests/test_*; do
    [ -x "$t" ] || continue
    if "$t" > "$t.log" 2>&1; then echo "PASS $(basename "$t")"; else echo "FAIL $(basename "$t") (log: $t.log)"; tail -n 20 "$t.log"; fail=1; fi
done
for s in tests/cli/*.sh; do
    [ -f "$s" ] || continue
    log="$B/$(basename "$s").log"
    if CNCNET="$B/cncnet" sh "$s" > "$log" 2>&1; then echo "PASS $(basename "$s")"; else echo "FAIL $(basename "$s") (log: $log)"; tail -n 20 "$log"; fail=1; fi
done
[ $fail -eq 0 ] && echo "all tests passed"
exit $fail
