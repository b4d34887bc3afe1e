#!/bin/sh
# The whole chain on every bundled sample and on generated parts ("fidelity of the whole
# chain"): cncnet plan learns a plan (briefly, on a 16³ grid) and writes its G-code through the
# post-processor; cncnet sim machines that G-code and must give the part the plan predicts:
# IoU >= 0.99 on the 256 grid, and no error-level finding (crash, gouge, limit, missing retract).
. tests/cli/preamble.inc
parts=""
for s in samples/*.stl; do parts="$parts $s"; done
for k in holes slot side; do
    "$C" gen --kind $k --seed 21 -o "$T/gen-$k.stl" > /dev/null || no "gen $k"
    parts="$parts $T/gen-$k.stl"
done
chained=0
for p in $parts; do
    n=$(basename "$p" .stl)
    # --no-check: cncnet sim below machines the program in full (the plan's dry run would too)
    "$C" plan "$p" -o "$T/out" --grid 32 --iters 2 --res 32 --manual-setup --no-pictures --no-check > /dev/null 2> "$T/err" ||
        { no "$n: plan failed: $(cat "$T/err")"; continue; }
    if grep -q "no operation improves on the stock" "$T/err"; then
        # every feature smaller than this grid's tools: a plan of no operations and no program
        [ ! -e "$T/out/$n.nc" ] || no "$n: a program for an empty plan"
        echo "$n: no operation improves on the stock (no program)"
        continue
    fi
    chained=$((chained + 1))
    "$C" sim "$T/out/$n.nc" --plan "$T/out/$n.plan.json" --json > "$T/$n.json" 2> "$T/err"
    rc=$?
    [ $rc -eq 0 ] || { no "$n: sim exit $rc: $(head -c 300 "$T/err")"; continue; }
    python3 - "$T/$n.json" "$n" <<'PY' || no "$n: the simulated G-code is not the planned part"
import json, sys
d = json.load(open(sys.argv[1]))
iou = d["iou_vs_plan_grid"]
errors = [f for f in d.get("findings", []) if f.get("level") == "error"]
print("%-14s iou_vs_plan_grid %.5f  cycle %.0f s  findings %d" % (sys.argv[2], iou, d["cycle_time_s"], len(errors)))
assert iou >= 0.99 and not errors, (iou, errors[:3])
PY
done
[ $chained -ge 5 ] || no "only $chained parts went through the whole chain"
[ $fail -eq 0 ] && echo "chain.sh: all passed"
exit $fail
