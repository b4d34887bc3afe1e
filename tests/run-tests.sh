#!/bin/sh
# Runs every unit-test binary and every CLI test script; exits non-zero if any fails. A script
# that exits 77 (the automake convention) could not run here and is reported as SKIP, with its
# reason, and counted apart: a skip is never a pass.
B=${B:-build}
fail=0
skip=0
for t in "$B"/tests/test_*; do
    [ -x "$t" ] || continue
    case "$t" in *.log) continue ;; esac
    if "$t" > "$t.log" 2>&1; then echo "PASS $(basename "$t")"; else echo "FAIL $(basename "$t") (log: $t.log)"; tail -n 20 "$t.log"; fail=1; fi
done
for s in tests/cli/*.sh; do
    [ -f "$s" ] || continue
    log="$B/$(basename "$s").log"
    CNCNET="$B/cncnet" sh "$s" > "$log" 2>&1
    rc=$?
    if [ $rc -eq 0 ]; then echo "PASS $(basename "$s")"
    elif [ $rc -eq 77 ]; then echo "SKIP $(basename "$s"): $(tail -n 1 "$log")"; skip=$((skip + 1))
    else echo "FAIL $(basename "$s") (log: $log)"; tail -n 20 "$log"; fail=1; fi
done
if [ $fail -eq 0 ]; then
    if [ $skip -gt 0 ]; then echo "all tests passed ($skip skipped: see SKIP lines)"; else echo "all tests passed"; fi
fi
exit $fail
