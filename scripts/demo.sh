#!/bin/sh
# make demo: the main job on a bundled sample, end to end.
#  1. the ground floor: generate a part, carve the bundled hand-written plan (four drilled holes)
#     out of its stock, and evaluate the machined part against the generated one;
#  2. the main job: learn a plan for the bundled bracket (samples/bracket.stl) within a short
#     budget, write its G-code for LinuxCNC, and evaluate the plan's machined part.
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
echo "demo outputs are in $O/: bracket.plan.json bracket.result.stl bracket.report.json"
echo "bracket.curve.csv bracket.nc bracket.tbl, and the plate files"
