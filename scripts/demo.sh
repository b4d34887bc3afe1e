#!/bin/sh
# make demo: the main job on a bundled sample, end to end.
#  1. the ground floor: generate a part, carve the bundled hand-written plan (four drilled holes)
#     out of its stock, and evaluate the machined part against the generated one;
#  2. the main job: learn a plan for the bundled bracket (samples/bracket.stl) within a short
#     budget, write its G-code for LinuxCNC and its set-up sheet, evaluate the plan's machined
#     part, and dry-run the program in the simulator (holder, shank, vise and table included)
#     against the part; the demo fails if the simulator finds an error.
set -eu
B=${B:-build}
C="$B/cncnet"
O=out/demo
T=${DEMO_TIME:-60}
mkdir -p "$O"
echo "== cncnet gen --kind plate --seed 1"
"$C" gen --kind plate --seed 1 -o "$O/plate.stl"
echo "== cncnet carve samples/demo-plate.plan.json"
"$C" carve samples/demo-plate.plan.json -o "$O/plate.result.stl"
echo "== cncnet eval (the hand-written plan against the part)"
"$C" eval "$O/plate.stl" "$O/plate.result.stl"
echo "== cncnet info samples/bracket.stl"
"$C" info samples/bracket.stl | sed -n '1p;/bbox size/p;/volume/p;/watertight/p'
echo "== cncnet plan samples/bracket.stl --time $T (learning the operations; progress below)"
"$C" plan samples/bracket.stl -o "$O" --time "$T" --manual-setup
echo "== the learned plan's G-code (LinuxCNC), first lines"
grep -v '^(' "$O/bracket.nc" | head -n 12
echo "== the set-up sheet, first lines"
head -n 12 "$O/bracket.setup.md"
echo "== cncnet sim (dry run against the part, on the default A/C trunnion with its vise)"
"$C" sim "$O/bracket.nc" --plan "$O/bracket.plan.json" --target samples/bracket.stl > "$O/bracket.sim.txt"
tail -n 5 "$O/bracket.sim.txt"
echo "demo outputs are in $O/: bracket.plan.json bracket.result.stl bracket.report.json"
echo "bracket.curve.csv bracket.nc bracket.tbl bracket.setup.md bracket.sim.txt, the pictures"
echo "bracket.png bracket.paths.png bracket.ops.png bracket.curve.png and bracket.report.html"
echo "(open it in a browser), and the plate files"
