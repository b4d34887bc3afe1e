#!/bin/sh
# plan's wall-finishing stage (docs/finishing.md): on a generated pocketed plate, one iteration
# and small grids, the report counts finishing operations and --no-finish has none; the program
# with them simulates against the part with 0 errors and no gouge, and the walls end closer to
# the part than without them (material left, from the simulator).
. tests/cli/preamble.inc
"$C" plan --help | grep -q -- "--no-finish" || no "plan --help: no --no-finish"
"$C" gen --kind pocket --seed 2 -o "$T/p.stl" > /dev/null || no "gen"
OPTS="--iters 1 --grid 32 --rough-cells 64 --res 64 --quiet"
"$C" plan "$T/p.stl" -o "$T/f" $OPTS 2> "$T/err" || no "plan: exit $? ($(cat "$T/err"))"
"$C" plan "$T/p.stl" -o "$T/n" $OPTS --no-finish 2> "$T/err" || no "plan --no-finish: exit $?"
python3 - "$T/f/p.report.json" "$T/n/p.report.json" <<'PY' || no "reports: finishing ops"
import json, sys
f = json.load(open(sys.argv[1]))
n = json.load(open(sys.argv[2]))
assert f["finish"]["ops"] > 0 and f["finish"]["refused"] == 0, f["finish"]
assert "finish" not in n, n.get("finish")
assert f["ops"] == n["ops"] + f["finish"]["ops"], (f["ops"], n["ops"])
assert any(s["stage"] == "finish" for s in f["time"]["stages"])
PY
for d in f n; do
    "$C" sim "$T/$d/p.nc" --plan "$T/$d/p.plan.json" --target "$T/p.stl" --res 128 --json \
        > "$T/$d.sim.json" 2> "$T/err" || no "sim $d: exit $? ($(cat "$T/err"))"
    grep -q '"errors":[[:space:]]*0,' "$T/$d.sim.json" || no "sim $d: errors"
    grep -q '"gouge_mm3":[[:space:]]*0,' "$T/$d.sim.json" || no "sim $d: gouge"
done
python3 - "$T/f.sim.json" "$T/n.sim.json" <<'PY' || no "finishing left no less material"
import json, sys
f = json.load(open(sys.argv[1]))
n = json.load(open(sys.argv[2]))
print("finish: removed %.1f vs %.1f mm3, iou %.4f vs %.4f" % (f["removed_mm3"], n["removed_mm3"],
      f["iou_vs_target"], n["iou_vs_target"]))
assert f["removed_mm3"] > n["removed_mm3"] and f["iou_vs_target"] > n["iou_vs_target"]
PY
exit $fail
