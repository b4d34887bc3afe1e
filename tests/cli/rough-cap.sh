#!/bin/sh
# The roughing cap keeps a safe sequence (src/plan/rough.c select_safe): with --rough-ops 6 the
# mixed sample's deepest passes rely on shallower ones, which remove less, to clear room for
# their holders. Keeping only the six that remove the most used to put the holder of T11 into
# the stock (214 holder-collision errors in `cncnet sim`). The program must now run clean, keep
# passes, and the report must say some were left out (else this check tests nothing).
. tests/cli/preamble.inc
P=samples/mixed.stl
"$C" plan "$P" -o "$T" --iters 0 --rough-ops 6 --no-holes --no-finish --no-pictures --quiet \
    > "$T/out" 2>&1 || no "plan failed: $(cat "$T/out")"
"$C" sim "$T/mixed.nc" --plan "$T/mixed.plan.json" --json > "$T/sim.json" 2> "$T/sim.err"
rc=$?
python3 - "$T" "$rc" <<'PY' || fail=1
import json, sys
t, rc = sys.argv[1], int(sys.argv[2])
s = json.load(open(t + "/sim.json"))
r = json.load(open(t + "/mixed.report.json"))
def find(o, k):
    if isinstance(o, dict):
        if k in o:
            return o[k]
        for v in o.values():
            x = find(v, k)
            if x is not None:
                return x
    return None
ops = len(json.load(open(t + "/mixed.plan.json"))["operations"])
dropped, cand = find(r, "rough_dropped_unsafe"), find(r, "rough_candidates")
print("ops %d of %s planned, %s left out for their holder; sim errors %d (rc %d)"
      % (ops, cand, dropped, s["errors"], rc))
bad = 0
if s["errors"] != 0 or rc != 0:
    print("FAIL: the capped plan's program has simulator errors"); bad = 1
if not 3 <= ops <= 6:
    print("FAIL: %d operations, expected 3..6 under --rough-ops 6" % ops); bad = 1
if not dropped:
    print("FAIL: no pass was left out: this set-up no longer tests the cap's safety"); bad = 1
sys.exit(bad)
PY
[ $fail -eq 0 ] || head -5 "$T/sim.err"

# Without --rough-ops the passes beyond the cap of 30 follow, untrained (rough_tail_t): more
# operations than the cap, a clean program, and at least as much removed as with --no-tail.
for v in tail no-tail; do
    x=; [ $v = no-tail ] && x=--no-tail
    "$C" plan "$P" -o "$T/$v" --iters 0 --rough-cells 64 --res 64 --no-holes --no-finish \
        --no-pictures --quiet $x > "$T/$v.out" 2>&1 || no "$v: plan failed: $(cat "$T/$v.out")"
    "$C" sim "$T/$v/mixed.nc" --plan "$T/$v/mixed.plan.json" --res 128 --json > "$T/$v.json" \
        2> /dev/null || no "$v: sim exit $?"
done
python3 - "$T" <<'PY' || fail=1
import json, sys
t = sys.argv[1]
n = {v: len(json.load(open("%s/%s/mixed.plan.json" % (t, v)))["operations"]) for v in ("tail", "no-tail")}
s = {v: json.load(open("%s/%s.json" % (t, v))) for v in ("tail", "no-tail")}
r = json.load(open(t + "/tail/mixed.report.json"))
print("tail: %d ops (%s), removed %.0f mm3, %d errors; --no-tail: %d ops, removed %.0f mm3"
      % (n["tail"], r.get("rough_tail"), s["tail"]["removed_mm3"], s["tail"]["errors"],
         n["no-tail"], s["no-tail"]["removed_mm3"]))
bad = 0
if n["no-tail"] != 30 or n["tail"] <= 30 or not r.get("rough_tail", {}).get("ops"):
    print("FAIL: expected 30 operations with --no-tail and more with the tail"); bad = 1
if s["tail"]["errors"] or s["no-tail"]["errors"]:
    print("FAIL: simulator errors"); bad = 1
if s["tail"]["removed_mm3"] < s["no-tail"]["removed_mm3"]:
    print("FAIL: the tail removed less"); bad = 1
sys.exit(bad)
PY
exit $fail
