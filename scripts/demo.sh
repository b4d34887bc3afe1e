#!/bin/sh
# make demo: the main job of the ground floor on a bundled sample, end to end:
# generate a part, inspect it, carve the bundled hand-written plan (four drilled holes) out of
# its stock, and evaluate the machined part against the generated one.
set -eu
B=${B:-build}
C="$B/cncnet"
O=out/demo
mkdir -p "$O"
echo "== cncnet gen --kind plate --seed 1"
"$C" gen --kind plate --seed 1 -o "$O/plate.stl"
echo "== cncnet info"
"$C" info "$O/plate.stl"
echo "== cncnet carve samples/demo-plate.plan.json"
"$C" carve samples/demo-plate.plan.json -o "$O/plate.result.stl"
echo "== cncnet eval (the plan against the part)"
"$C" eval "$O/plate.stl" "$O/plate.result.stl"
for s in samples/*.stl; do
    [ -f "$s" ] || continue
    echo "== cncnet info $s"
    "$C" info "$s" | sed -n '1p;/bbox size/p;/watertight/p'
done
echo "demo outputs are in $O/"
