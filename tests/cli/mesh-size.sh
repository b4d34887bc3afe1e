#!/bin/sh
# Result meshes are simplified by default (docs/mesh.md, "Result meshes"): carve's
# default output of the demo plate at 256 cells is under 2 MB (the full mesh is ~72 MB), closed
# (0 boundary and non-manifold edges), with IoU >= 0.999 against the full mesh (so its IoU
# against the part is the full mesh's within 0.001) and a Chamfer distance to it at the
# sampling level; --tolerance 0 gives the full mesh, every triangle; plan's NAME.result.stl is
# the same mesh as `carve NAME.plan.json` writes. (The 0.01 mm distance bound itself is checked
# exactly, point to triangle, by tests/test_decimate.c: eval's 8192-point Chamfer distance is
# dominated by the sample spacing, ~0.1 mm here, and cannot resolve it.) About 30-60 s.
. tests/cli/preamble.inc

size() { wc -c < "$1" | tr -d ' '; }
# "B NM": boundary and non-manifold edges, one info run
edges() { "$C" info "$1" --json | python3 -c "import json,sys; j = json.load(sys.stdin); print(j['boundary_edges'], j['nonmanifold_edges'])"; }
eval_key() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])" "$1" "$2"; }

P=samples/demo-plate.plan.json
"$C" carve "$P" -o "$T/def.stl" > "$T/def.out" || no "carve (default): exit $?"
cat "$T/def.out"
grep -q "after simplifying to 0.01 mm" "$T/def.out" || no "carve did not say it simplified to 0.01 mm"
"$C" carve "$P" -o "$T/full.stl" --tolerance 0 > "$T/full.out" || no "carve --tolerance 0: exit $?"
cat "$T/full.out"
grep -q "after simplifying" "$T/full.out" && no "--tolerance 0 simplified"

s_def=$(size "$T/def.stl"); s_full=$(size "$T/full.stl")
echo "sizes: default $s_def bytes, --tolerance 0 $s_full bytes"
[ "$s_def" -lt 2000000 ] || no "default result is $s_def bytes (limit 2 MB)"
# the full mesh: every triangle the carve reported (84-byte header + 50 bytes a triangle)
nt_full=$(sed -n 's/.* cells: \([0-9]*\) triangles.*/\1/p' "$T/full.out")
[ "$s_full" -eq $((84 + 50 * nt_full)) ] || no "--tolerance 0: $s_full bytes for $nt_full triangles"
[ "$s_full" -gt 50000000 ] || no "--tolerance 0 result only $s_full bytes: not the full mesh?"

e=$(edges "$T/def.stl")
[ "$e" = "0 0" ] || no "def.stl: boundary and non-manifold edges $e"

# The simplified mesh against the full one: IoU >= 0.999, so (the Jaccard distance being a
# metric) its IoU against the part is within 0.001 of the full mesh's; and its Chamfer distance
# to the full mesh is at the sampling level, i.e. no more than 0.01 above its CD to the part
# (two samplings of nearly one surface, ~0.11 here).
"$C" gen --kind plate --seed 1 -o "$T/part.stl" > /dev/null || no "gen plate: exit $?"
"$C" eval "$T/part.stl" "$T/def.stl" --json > "$T/e_def.json" || no "eval part def: exit $?"
"$C" eval "$T/full.stl" "$T/def.stl" --json > "$T/e_self.json" || no "eval full def: exit $?"
i_def=$(eval_key "$T/e_def.json" iou); c_def=$(eval_key "$T/e_def.json" cd)
i_self=$(eval_key "$T/e_self.json" iou); c_self=$(eval_key "$T/e_self.json" cd)
echo "vs part: IoU $i_def CD $c_def; vs the full mesh: IoU $i_self CD $c_self"
python3 -c "import sys; sys.exit(float(sys.argv[1]) < 0.999)" "$i_self" || no "IoU vs full $i_self"
python3 -c "import sys; sys.exit(float(sys.argv[1]) < 0.999)" "$i_def" || no "IoU vs part $i_def"
python3 -c "import sys; a, b = float(sys.argv[1]), float(sys.argv[2]); sys.exit(a > b + 0.01)" \
    "$c_self" "$c_def" || no "CD vs the full mesh $c_self, above the sampling level $c_def"

# plan's NAME.result.stl is carve's default mesh of the plan it wrote (a quick plan)
"$C" plan samples/plate.stl -o "$T/plan" --iters 1 --grid 32 --res 64 --rough-cells 64 --no-post --no-pictures --quiet \
    > /dev/null 2>&1 || no "plan: exit $?"
"$C" carve "$T/plan/plate.plan.json" --res 64 -o "$T/plan-carve.stl" --quiet || no "carve plan: exit $?"
cmp -s "$T/plan/plate.result.stl" "$T/plan-carve.stl" || no "plan's result.stl differs from carve's"
"$C" carve "$T/plan/plate.plan.json" --res 64 -o "$T/plan-full.stl" --tolerance 0 --quiet || no "carve plan full: exit $?"
[ "$(size "$T/plan/plate.result.stl")" -lt "$(size "$T/plan-full.stl")" ] ||
    no "plan's result.stl ($(size "$T/plan/plate.result.stl") bytes) is not smaller than the full mesh"
e=$(edges "$T/plan/plate.result.stl")
[ "$e" = "0 0" ] || no "plan's result.stl: boundary and non-manifold edges $e"

exit $fail
