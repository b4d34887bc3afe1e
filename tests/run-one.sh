#!/bin/sh
# run-one.sh TEST: one unit-test binary or CLI script (tests/run-tests.sh runs these in a pool),
# its log in $B/NAME.log; prints one verdict line, PASS / FAIL (with the log's tail) / SKIP
# (exit 77, with its reason), in one write so that concurrent verdicts do not interleave.
B=${B:-build}
t=$1
n=$(basename "$t")
case "$t" in
*.sh) log="$B/$n.log"; CNCNET="$B/cncnet" sh "$t" > "$log" 2>&1 ;;
*) log="$t.log"; "$t" > "$log" 2>&1 ;;
esac
rc=$?
if [ $rc -eq 0 ]; then
    msg="PASS $n"
elif [ $rc -eq 77 ] && [ "${t%.sh}" != "$t" ]; then
    msg="SKIP $n: $(tail -n 1 "$log")"
else
    msg="FAIL $n (exit $rc, log: $log)
$(tail -n 20 "$log" | sed 's/^/    /')"
fi
printf '%s\n' "$msg"
exit 0
