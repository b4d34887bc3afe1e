#!/bin/sh
# `cncnet eval` from the command line: a mesh against itself gives IoU = F1 = 1, CD = 0, NC = 1;
# a cube against the same cube offset by d = 0.15 of its side gives IoU near (1-d)/(1+d) and a
# positive CD; the same run twice prints the same figures; bad input exits 2 with one line.
. tests/cli/preamble.inc

# A cube [X0, X0+20]x[0,20]x[0,20] (mm) as ASCII STL, 12 outward triangles.
cube_stl() {
    python3 - "$1" "$2" <<'EOF'
import sys
x0, s = float(sys.argv[1]), 20.0
V = [(x0 + s * (v & 1), s * ((v >> 1) & 1), s * ((v >> 2) & 1)) for v in range(8)]
F = [(0, 2, 3), (0, 3, 1), (4, 5, 7), (4, 7, 6), (0, 1, 5), (0, 5, 4),
     (2, 6, 7), (2, 7, 3), (0, 4, 6), (0, 6, 2), (1, 3, 7), (1, 7, 5)]
with open(sys.argv[2], "w") as f:
    f.write("solid cube\n")
    for a, b, c in F:
        f.write(" facet normal 0 0 0\n  outer loop\n")
        for i in (a, b, c):
            f.write("   vertex %g %g %g\n" % V[i])
        f.write("  endloop\n endfacet\n")
    f.write("endsolid cube\n")
EOF
}
cube_stl 0 "$T/a.stl"
cube_stl 3 "$T/b.stl"
# The same cube as OFF (another reader, same shape).
cat > "$T/a.off" <<'EOF'
OFF
8 12 0
0 0 0
20 0 0
0 20 0
20 20 0
0 0 20
20 0 20
0 20 20
20 20 20
3 0 2 3
3 0 3 1
3 4 5 7
3 4 7 6
3 0 1 5
3 0 5 4
3 2 6 7
3 2 7 3
3 0 4 6
3 0 6 2
3 1 3 7
3 1 7 5
EOF

# Sanity of the hand-written cube: closed, volume 8000 mm^3 (if `info` is built).
"$C" info "$T/a.stl" --json > "$T/info.json" 2>/dev/null &&
    python3 -c "import json,sys; d=json.load(open(sys.argv[1])); sys.exit(0 if abs(d['volume_mm3']-8000)<1e-6 else 1)" "$T/info.json" ||
    echo "note: info unavailable or cube volume unexpected"

get() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])" "$1" "$2"; }

"$C" eval "$T/a.stl" "$T/a.stl" --json > "$T/self.json" || no "eval self: exit $?"
python3 - "$T/self.json" <<'EOF' || no "eval self: expected iou 1, f1 1, cd 0, nc 1: $(cat "$T/self.json")"
import json, sys
d = json.load(open(sys.argv[1]))
for k in ("iou", "f1", "cd", "nc", "res", "points", "seed", "seconds"):
    assert k in d, k
assert d["iou"] == 1 and d["f1"] == 1 and d["cd"] == 0 and d["nc"] == 1, d
assert d["res"] == 256 and d["points"] == 8192 and d["seed"] == 1, d
EOF

# Across formats: the OFF cube against the STL cube is the same shape.
"$C" eval "$T/a.off" "$T/a.stl" --json > "$T/off.json" || no "eval off vs stl: exit $?"
[ "$(get "$T/off.json" cd)" = "0" ] || no "OFF vs STL cube: cd $(get "$T/off.json" cd)"

# Offset cube, d/s = 0.15: IoU within a cell of (1-d)/(1+d) = 0.7391, F1 of 1-d = 0.85.
"$C" eval "$T/a.stl" "$T/b.stl" --json --res 128 --points 4096 --seed 5 > "$T/off1.json" ||
    no "eval offset: exit $?"
python3 - "$T/off1.json" <<'EOF' || no "eval offset: $(cat "$T/off1.json")"
import json, sys
d = json.load(open(sys.argv[1]))
assert abs(d["iou"] - 0.85 / 1.15) < 0.02, d
assert abs(d["f1"] - 0.85) < 0.02, d
assert d["cd"] > 1 and 0 < d["nc"] < 1, d
assert d["res"] == 128 and d["points"] == 4096 and d["seed"] == 5, d
EOF
"$C" eval "$T/a.stl" "$T/b.stl" --json --res 128 --points 4096 --seed 5 > "$T/off2.json"
for k in iou f1 cd nc; do
    [ "$(get "$T/off1.json" $k)" = "$(get "$T/off2.json" $k)" ] || no "eval not reproducible ($k)"
done
# Units scale both meshes alike: the figures do not change.
"$C" eval "$T/a.stl" "$T/b.stl" --json --res 128 --points 4096 --seed 5 --units in > "$T/off3.json"
for k in iou f1 nc; do
    [ "$(get "$T/off1.json" $k)" = "$(get "$T/off3.json" $k)" ] || no "--units changed $k"
done

# The table.
"$C" eval "$T/a.stl" "$T/a.stl" --res 32 --points 256 > "$T/table" || no "table: exit $?"
for k in IoU F1 CD NC seconds; do grep -q "^$k " "$T/table" || no "table lacks $k"; done
grep -q "^CD       0.000000" "$T/table" || no "table: CD of a mesh against itself: $(cat "$T/table")"

# Bad input: exit 2 and one line naming the problem.
"$C" eval "$T/missing.stl" "$T/a.stl" 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "missing target: exit $rc"
grep -q "cncnet eval: .*missing.stl" "$T/err" || no "missing target message: $(cat "$T/err")"
[ $(wc -l < "$T/err") -eq 1 ] || no "missing target: expected one line"
printf 'solid x\nfacet normal 0 0 0\nouter loop\nvertex 1 2\n' > "$T/bad.stl"
"$C" eval "$T/a.stl" "$T/bad.stl" 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "garbage result: exit $rc ($(cat "$T/err"))"
"$C" eval "$T" "$T/a.stl" 2>/dev/null; rc=$?; [ $rc -eq 2 ] || no "directory: exit $rc"
"$C" eval "$T/a.stl" 2>/dev/null; rc=$?; [ $rc -eq 2 ] || no "one mesh: exit $rc"
"$C" eval "$T/a.stl" "$T/a.stl" "$T/a.stl" 2>/dev/null; rc=$?; [ $rc -eq 2 ] || no "three meshes: exit $rc"
"$C" eval "$T/a.stl" "$T/a.stl" --res 0 2> "$T/err"; rc=$?; [ $rc -eq 2 ] || no "--res 0: exit $rc"
grep -q -- "--res" "$T/err" || no "--res 0 message: $(cat "$T/err")"
"$C" eval "$T/a.stl" "$T/a.stl" --points x 2>/dev/null; rc=$?; [ $rc -eq 2 ] || no "--points x: exit $rc"
"$C" eval "$T/a.stl" "$T/a.stl" --units furlong 2>/dev/null; rc=$?; [ $rc -eq 2 ] || no "--units furlong: exit $rc"
"$C" eval "$T/a.stl" "$T/a.stl" --seed 2>/dev/null; rc=$?; [ $rc -eq 2 ] || no "--seed without value: exit $rc"
"$C" eval "$T/a.stl" "$T/a.stl" --bogus 2>/dev/null; rc=$?; [ $rc -eq 2 ] || no "unknown option: exit $rc"
"$C" eval "$T/a.stl" "$T/a.stl" --left --tool-d 0 2> "$T/err"; rc=$?; [ $rc -eq 2 ] || no "--tool-d 0: exit $rc"
grep -q -- "--tool-d" "$T/err" || no "--tool-d 0 message: $(cat "$T/err")"
"$C" eval "$T/a.stl" "$T/a.stl" --tool-d 3 2> "$T/err"; rc=$?; [ $rc -eq 2 ] || no "--tool-d without --left: exit $rc"

# --left: a mesh against itself leaves nothing; the keys are there.
"$C" eval "$T/a.stl" "$T/a.stl" --res 32 --points 256 --left --json > "$T/left.json" || no "--left: exit $?"
python3 - "$T/left.json" <<'PY' || no "--left: $(cat "$T/left.json")"
import json, sys
L = json.load(open(sys.argv[1]))["left"]
assert L["left_mm3"] == 0 and L["left_max_mm"] < 1e-9 and L["over_max_mm"] < 1e-9, L
assert abs(L["bound_iou"] - 1) < 1e-12, L
assert set(L["where_mm3"]) == {"floors", "walls", "angled", "narrow", "corners", "undercuts"}, L
PY
"$C" eval "$T/a.stl" "$T/a.stl" --res 32 --points 256 --left > "$T/table" || no "--left table: exit $?"
for k in stock bound left where thick; do grep -q "^$k " "$T/table" || no "--left table lacks $k"; done
"$C" eval --help > "$T/help"; rc=$?; [ $rc -eq 0 ] || no "--help: exit $rc"
for o in --json --units --res --points --seed --left --tool-d; do grep -q -- "$o" "$T/help" || no "--help lacks $o"; done
[ $fail -eq 0 ] && echo "eval.sh: all passed"
exit $fail
