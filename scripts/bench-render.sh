#!/bin/sh
# make bench-render: the wall and CPU time of each picture at 1600x1200 (docs/render.md), each
# a whole `cncnet render` run (reading its input included), on a bundled sample planned for
# BENCH_RENDER_TIME seconds (default 20). Fails when a picture takes 2 s or more of CPU time (user
# + system, all threads: on an idle machine the wall time is at most that; on the shared
# development machine the wall time also counts other people's work, so it is printed only).
set -u
B=${B:-build}
C="$B/cncnet"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
secs=${BENCH_RENDER_TIME:-20}
echo "bench-render: planning samples/bracket.stl for $secs s (not timed)"
"$C" plan samples/bracket.stl -o "$T/p" --time "$secs" --no-pictures --quiet 2> /dev/null || { echo "plan failed"; exit 1; }
P="$T/p/bracket"
fail=0
run() { # run LABEL ARGS...: one render, timed
    label=$1; shift
    /usr/bin/time -f "%e %U %S" -o "$T/tv" "$C" render "$@" -o "$T/out.png" 2> "$T/err" || { echo "$label: failed: $(cat "$T/err")"; fail=1; return; }
    read wall us ss < "$T/tv"
    cpu=$(awk -v u="$us" -v s="$ss" 'BEGIN { print u + s }')
    kb=$(($(wc -c < "$T/out.png") / 1024))
    printf '%-34s %6.2f s wall %6.2f s CPU %6d KB\n' "$label" "$wall" "$cpu" "$kb"
    awk -v c="$cpu" 'BEGIN { exit !(c < 2) }' || { echo "  over 2 s of CPU"; fail=1; }
}
tris=$("$C" info "$P.result.stl" | awk '/^triangles/ { print $2 }')
run "part (mesh, iso)" samples/bracket.stl
run "result vs part ($tris triangles)" "$P.result.stl" --target samples/bracket.stl
run "plan (carve 96 + deviation)" "$P.plan.json"
run "operations contact sheet" "$P.plan.json" --ops
run "toolpaths ($(wc -l < "$P.nc") lines)" "$P.nc" --plan "$P.plan.json"
run "training curve" "$P.curve.csv"
exit $fail
