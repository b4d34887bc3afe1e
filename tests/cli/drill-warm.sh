#!/bin/sh
# The drilling warm start (docs/training.md "Drilling warm start"): after training, the plan's
# drills lie on the generated part's holes (axis within 1 degree, axis line within 0.5 mm of
# the hole's centre: the generator's own features, not the finder's) with a drill no wider
# than the hole, and L^D is below the 4 of a drill that removes nothing; a part without
# holes gets no drilling step (the untrained heads' guesses were drills at compound angles);
# with the library, the hole stage replaces the trained drills on the holes it makes, so no
# hole is drilled twice.
. tests/cli/preamble.inc

"$C" gen --kind holes --seed 3 -o "$T/h.stl" --json > "$T/h.json" || no "gen holes"
"$C" gen --kind slot --seed 2 -o "$T/s.stl" > /dev/null || no "gen slot"
"$C" plan "$T/h.stl" -o "$T/pt" --iters 3 --paper-tools --res 64 --no-pictures --quiet ||
    no "plan --paper-tools: exit $?"
python3 - "$T/h.json" "$T/pt/h.plan.json" "$T/pt/h.curve.csv" <<'PY' || no "trained drills off the holes"
import json, math, sys
info = json.load(open(sys.argv[1]))
plan = json.load(open(sys.argv[2]))
feats = [f for f in info["features"] if f["shape"] == "circle" and not f.get("additive")]
drills = [o for o in plan["operations"] if o["type"] == "drill"]
assert drills, "no drill in the plan"
for o in drills:
    R = o["rotation"]["matrix"]
    a = R[6:9]
    x, y = o["point_mm"]
    z = o["depth_mm"]
    # the drill's axis point in the part frame (mm, about the normalisation's centre)
    p = [R[i] * x + R[3 + i] * y + R[6 + i] * z for i in range(3)]
    c0 = plan["normalization"]["center_mm"]
    p = [p[i] + c0[i] for i in range(3)]
    best = None
    for f in feats:
        n = f["normal"]
        ang = math.degrees(math.acos(min(1, abs(sum(a[i] * n[i] for i in range(3))))))
        d = [p[i] - f["center_mm"][i] for i in range(3)]
        al = sum(d[i] * n[i] for i in range(3))
        off = math.sqrt(max(0, sum(v * v for v in d) - al * al))
        if ang < 1 and off < 0.5 and o["radius_mm"] <= f["size_mm"][0] / 2 + 1e-6:
            best = f
    assert best is not None, "drill %d (r %.2f mm) on no hole" % (o["index"], o["radius_mm"])
rows = [l.split(",") for l in open(sys.argv[3]).read().split("\n")[1:] if l]
ld = [float(r[4]) for r in rows]
assert all(v < 3.99 for v in ld), "L^D %s" % ld
print("%d drills on the holes; L^D %s" % (len(drills), " ".join("%.4f" % v for v in ld)))
PY

"$C" plan "$T/s.stl" -o "$T/ps" --iters 1 --paper-tools --res 64 --no-pictures --quiet ||
    no "plan a part without holes: exit $?"
python3 - "$T/ps/s.plan.json" "$T/ps/s.curve.csv" <<'PY' || no "drills on a part without holes"
import json, sys
plan = json.load(open(sys.argv[1]))
assert not [o for o in plan["operations"] if o["type"] == "drill"], "a drill in the plan"
rows = [l.split(",") for l in open(sys.argv[2]).read().split("\n")[1:] if l]
assert all(int(r[9]) == 0 for r in rows), "drilling steps: %s" % [r[9] for r in rows]
PY

# stage_drills DIR NAME all-made|some-left: the plan's drilling operations are exactly the hole
# stage's drilled holes' operations, none of the training's beside them; all-made: the stage
# made every hole; some-left: it left at least one (whose trained drill is left out too)
stage_drills() {
    python3 - "$1/$2.report.json" "$1/$2.plan.json" posts/default.tools "$3" <<'PY'
import json, sys
rep = json.load(open(sys.argv[1]))
plan = json.load(open(sys.argv[2]))
mode = sys.argv[4]
drill_tools = set()
for line in open(sys.argv[3]):
    f = line.split()
    if len(f) > 2 and not line.lstrip().startswith("#") and f[1] == "drill":
        drill_tools.add(int(f[0]))
h = rep["holes"]
assert rep["drill_warm_start"] > 0, "no drilling warm start"
assert h["trained_drills_replaced"] >= 1, "no trained drill replaced: %s" % h
left = any(e["action"] == "left" for e in h["holes"])
if mode == "all-made":
    assert not left, "a hole left: the count below needs all made"
else:
    assert left, "no hole left: the part tests nothing"
stage = sum(e.get("ops", 0) for e in h["holes"] if e.get("tool") in drill_tools)
drills = sum(o["type"] == "drill" for o in plan["operations"])
assert drills == stage, "%d drilling operations, the hole stage's %d" % (drills, stage)
print("holes: %d found, %d ops, %d trained drills replaced, %d drilling operations" %
      (h["found"], h["ops"], h["trained_drills_replaced"], drills))
PY
}

"$C" plan "$T/h.stl" -o "$T/lib" --iters 1 --res 64 --no-pictures --no-check --quiet ||
    no "plan with the library: exit $?"
stage_drills "$T/lib" h all-made || no "a hole made twice"

# a part whose hole stage leaves some holes (the vise's faces, assemblies that would touch the
# part): the trained drills on those are left out too
"$C" gen --kind mixed --seed 4 -o "$T/m.stl" > /dev/null || no "gen mixed"
"$C" plan "$T/m.stl" -o "$T/m" --iters 1 --res 64 --no-pictures --no-check --quiet 2> /dev/null ||
    no "plan mixed: exit $?"
stage_drills "$T/m" m some-left || no "a trained drill on a hole left"
exit $fail
