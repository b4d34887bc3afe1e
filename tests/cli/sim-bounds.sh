#!/bin/sh
# `cncnet sim` on hostile programs: each ends within seconds in one clear error line
# naming its line (exit 2), or in a correct result with the warning it deserves. The unit-level
# answers are in tests/test_gcode_bounds.c; this checks what a user of the command sees.
. tests/cli/preamble.inc

common="--stock 40,20,10 --tools posts/default.tools"
# the preamble our post writes (7 lines), then the body, then a retract and the end
pre() {
    printf '%%\nG21 G90 G17\nG53 G0 Z0\nT5 M6\nG43 H5\nS1000 M3\nG0 X0 Y0 Z5\n'
}
post() {
    printf 'G53 G0 Z0\nM30\n%%\n'
}
now() { date +%s.%N; }
# refused NAME LINE MESSAGE: the program $T/NAME.nc is refused on LINE with MESSAGE, exit 2, one
# line shorter than 200 characters, within 5 s
refused() {
    t0=$(now)
    "$C" sim "$T/$1.nc" $common > /dev/null 2> "$T/err"; rc=$?
    dt=$(awk -v a="$t0" -v b="$(now)" 'BEGIN { printf "%.2f", b - a }')
    [ $rc -eq 2 ] || no "$1: exit $rc, expected 2 ($(head -c 300 "$T/err"))"
    grep -qF -- "cncnet sim: $T/$1.nc:$2: $3" "$T/err" || no "$1: expected '$1.nc:$2: $3', got '$(head -c 300 "$T/err")'"
    [ "$(wc -l < "$T/err")" -eq 1 ] || no "$1: more than one line of error"
    [ "$(wc -c < "$T/err")" -lt 200 ] || no "$1: error of $(wc -c < "$T/err") bytes"
    awk -v d="$dt" 'BEGIN { exit !(d < 5) }' || no "$1: took $dt s"
    echo "$1: refused in $dt s: $(cat "$T/err")"
}
# accepted NAME: read and simulated (exit 0 or 1, not 2) within 10 s; the output is in $T/out
accepted() {
    t0=$(now)
    "$C" sim "$T/$1.nc" $common --json > "$T/out" 2> "$T/err"; rc=$?
    dt=$(awk -v a="$t0" -v b="$(now)" 'BEGIN { printf "%.2f", b - a }')
    [ $rc -eq 0 ] || [ $rc -eq 1 ] || no "$1: exit $rc: $(head -c 300 "$T/err")"
    awk -v d="$dt" 'BEGIN { exit !(d < 10) }' || no "$1: took $dt s"
    echo "$1: accepted (exit $rc) in $dt s"
}

# --- 1. canned-cycle expansion: a G83 line that once took 4 GB and a minute ---
{ pre; echo 'G83 X0 Y0 Z-500 R1 Q0.000001 F100'; post; } > "$T/g83.nc"
refused g83 8 "G83 would need 5.01e+08 pecks (Q1e-06 over 501 mm); at most 10000"
{ pre; echo 'G73 X0 Y0 Z-5 R1 Q0.5 F100'; post; } > "$T/g73.nc"
refused g73 8 "G73 is not supported"
{ pre; echo 'G83 X0 Y0 Z-2 R1 Q0.5 F100'; echo 'G80'; post; } > "$T/g83ok.nc"
accepted g83ok

# --- 2. huge arcs: one motion entry, no unbounded work in the reader ---
{ pre; echo 'G1 Z-1 F100'; echo 'G2 X0 Y0 I400'; post; } > "$T/arc400.nc"
accepted arc400

# --- 3. UTF-8: a byte-order mark and comments in any language; not outside comments ---
{ printf '\357\273\277'; pre; echo '(Fräser Ø6 — 工具)'; echo 'G1 Z-1 F100 ; Schlichten ✓'; echo 'G1 X5'; post; } > "$T/utf8.nc"
accepted utf8
grep -q '"errors":[[:space:]]*0,' "$T/out" || no "utf8: findings: $(grep -A3 '"findings"' "$T/out" | head -n 5)"
{ pre; printf 'G1 X1\302\265 F100\n'; post; } > "$T/word.nc"
refused word 8 "bad character 0xc2 (column 6): non-ASCII text is allowed in comments only"
{ pre; printf '(Fr\344ser)\n'; post; } > "$T/latin1.nc"
refused latin1 8 "bad UTF-8 byte 0xe4 in a comment (column 4)"

# --- 4. huge numbers: short messages ---
{ pre; printf 'G0 X1'; awk 'BEGIN { for (i = 0; i < 240; i++) printf "0"; print "" }'; post; } > "$T/digits.nc"
refused digits 8 "number after 'X' is too long"
{ pre; echo 'G0 Y1000000000000000000000000000000'; post; } > "$T/big.nc"
refused big 8 "number 1e+30 after 'Y' is too large (limit 1e+09)"

# --- 5. work offsets and the N= set-up comment ---
{ pre; echo 'G55 G1 Z-1 F100'; echo 'G53 G0 Z0'; echo 'M5'; echo '(CNCNET SETUP N=2 RX=90 RY=0 RZ=-45)'; echo 'M3'; echo 'G54 G1 X5'; post; } > "$T/setup.nc"
accepted setup
grep -q '"kind":[[:space:]]*"work-offset"' "$T/out" || no "setup: no work-offset warning"
{ pre; echo '(CNCNET SETUP N=2 RX=90 RY=0)'; post; } > "$T/setupbad.nc"
refused setupbad 8 "incomplete set-up comment"

# --- 6. rotary letters: the machine file's (A/B, A/C, B/C trunnions in posts/) ---
{ pre; echo 'G0 C10'; post; } > "$T/caxis.nc"
{ pre; echo 'G0 B10'; post; } > "$T/baxis.nc"
{ pre; echo 'G0 A10'; post; } > "$T/aaxis.nc"
for m in posts/*.machine; do
    letters=$(sed -n 's/^axes[[:space:]]*XYZ\([A-C]*\).*/\1/p' "$m")
    [ ${#letters} -eq 2 ] || continue
    l0=$(echo "$letters" | cut -c1); l1=$(echo "$letters" | cut -c2)
    for w in A B C; do
        case "$letters" in
        *$w*) "$C" sim "$T/$(echo $w | tr ABC abc)axis.nc" $common --machine "$m" > /dev/null 2> "$T/err"
              [ $? -ne 2 ] || no "$m: $w refused on an $letters machine: $(cat "$T/err")" ;;
        *) common_save=$common; common="$common --machine $m"
           refused "$(echo $w | tr ABC abc)axis" 8 "$w: this machine has no $w axis (axes $l0, $l1)"
           common=$common_save ;;
        esac
    done
done

# --- 7. feeds: warned below 0.1 mm/min, refused at 0 ---
{ pre; echo 'G1 Z4 F0.000001'; post; } > "$T/slow.nc"
accepted slow
grep -q '"kind":[[:space:]]*"feed"' "$T/out" || no "slow: no feed warning in the JSON"
"$C" sim "$T/slow.nc" $common > "$T/out"
grep -q "slow.nc:8: warning: F1e-06 is 1e-06 mm/min, below 0.1 mm/min.*\[feed\]" "$T/out" || no "slow: no feed warning on line 8: $(head -n 3 "$T/out")"
[ "$(grep -c '\[feed\]' "$T/out")" -eq 1 ] || no "slow: more than one feed warning"
# a full circle of radius 5e8 at F100 (a year): warned about, read at once
{ pre; echo 'G1 Z4 F100'; echo 'G2 X0 Y0 I500000000'; post; } > "$T/hugearc.nc"
t0=$(now)
"$C" sim "$T/hugearc.nc" $common --res 16 > "$T/out" 2>&1
grep -q "hugearc.nc:9: warning: this move of 3.14159e+09 mm at 100 mm/min takes .* h \[feed\]" "$T/out" || no "hugearc: no long-move warning: $(head -n 3 "$T/out")"
echo "hugearc: $(awk -v a="$t0" -v b="$(now)" 'BEGIN { printf "%.2f", b - a }') s (the simulator's part included)"
{ pre; echo 'G1 Z4 F0'; post; } > "$T/f0.nc"
refused f0 8 "F0: the feed rate must be positive"

[ $fail -eq 0 ] && echo "sim-bounds.sh: all passed"
exit $fail
