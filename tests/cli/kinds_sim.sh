#!/bin/sh
# Every generated kind (seed 1), planned with the default options except one iteration and
# small grids (about 90 s of CPU in all, most of it the network's first iteration on the larger
# parts), posted for LinuxCNC and simulated against its part with the default machine (vise)
# and tools: 0 errors and 0 gouges each (scripts/bench-kinds.sh, which `make bench-kinds` runs
# with a real time budget and the bundled samples too). After one iteration a part whose stock
# no operation improves gets no program (plate, slot and side today): listed, not a failure,
# but most kinds must get one, so the check cannot pass on nothing.
. tests/cli/preamble.inc
B=$(dirname "$C") BENCH_KINDS_OUT="$T/k" PLAN_OPTS="--iters 1 --grid 32 --rough-cells 64 --res 64" \
    SIM_OPTS="--res 128" KINDS_ONLY=1 NOPROG_OK=1 sh scripts/bench-kinds.sh > "$T/table" 2>&1
rc=$?
cat "$T/table"
[ $rc -eq 0 ] || no "a kind gave simulator errors or gouges (table above)"
# the table must list every kind: a script that silently skipped parts would pass
for k in $("$C" gen --list | awk '{ print $1 }'); do
    grep -q "^$k " "$T/table" || no "kind $k missing from the table"
done
n=$(awk 'NR > 1 && $2 ~ /^[0-9.]+$/' "$T/table" | wc -l)
[ "$n" -ge 5 ] || no "only $n kinds got a program (6 of 9 when written)"
exit $fail
