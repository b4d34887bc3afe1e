#!/bin/sh
# `cncnet render`, `sim --png` and the pictures `plan` writes (docs/render.md): every PNG is a
# PNG of the size asked for, bad options and inputs are refused in one line naming the value,
# nothing is left half-written, and NAME.report.html opens from disk in headless Chromium with
# every embedded image decoded (naturalWidth > 0).
. tests/cli/preamble.inc

# png_size FILE: "W H" from the IHDR chunk (after the 8-byte signature), or nothing
png_size() {
    python3 - "$1" <<'PY'
import struct, sys
d = open(sys.argv[1], "rb").read(32)
if d[:8] == b"\x89PNG\r\n\x1a\n" and d[12:16] == b"IHDR":
    print(*struct.unpack(">II", d[16:24]))
PY
}

"$C" render --help | grep -q "usage: cncnet render" || no "render --help"
"$C" --help | grep -q "^  render " || no "cncnet --help lists render"
"$C" gen --kind step --seed 4 -o "$T/step.stl" > /dev/null || no "gen"

# --- a mesh, from several views and sizes ---
"$C" render "$T/step.stl" -o "$T/iso.png" || no "render mesh: exit $?"
[ "$(png_size "$T/iso.png")" = "1600 1200" ] || no "default size: $(png_size "$T/iso.png")"
"$C" render "$T/step.stl" -o "$T/top.png" --view top --size 320x240 || no "render --view top: exit $?"
[ "$(png_size "$T/top.png")" = "320 240" ] || no "--size 320x240: $(png_size "$T/top.png")"

# --- bad options: exit 2, one line naming the value, no file ---
expect2() { # expect2 LABEL TEXT CMD...: exit 2, one line on stderr containing TEXT
    label=$1 text=$2; shift 2
    "$@" > /dev/null 2> "$T/err"; rc=$?
    [ $rc -eq 2 ] || no "$label: exit $rc, expected 2"
    grep -qF -- "$text" "$T/err" || no "$label: message '$(cat "$T/err")' lacks '$text'"
    [ "$(wc -l < "$T/err")" -eq 1 ] || no "$label: more than one line: $(cat "$T/err")"
}
expect2 "bad view" "diagonal" "$C" render "$T/step.stl" -o "$T/bad.png" --view diagonal
expect2 "bad size" "10x10" "$C" render "$T/step.stl" -o "$T/bad.png" --size 10x10
expect2 "huge size" "99999x10" "$C" render "$T/step.stl" -o "$T/bad.png" --size 99999x10
expect2 "no output" "-o" "$C" render "$T/step.stl"
expect2 "missing mesh" "missing.stl" "$C" render "$T/missing.stl" -o "$T/bad.png"
expect2 "program without stock" "--stock" "$C" render tests/data/sim/repeated-word.nc -o "$T/bad.png"
exp=$(head -n 1 tests/data/sim/repeated-word.nc | sed 's/^; EXPECT //')
expect2 "bad program" "repeated-word.nc:${exp%%:*}: " "$C" render tests/data/sim/repeated-word.nc --stock 40,20,10 -o "$T/bad.png"
expect2 "bad tol" "--tol" "$C" render "$T/step.stl" -o "$T/bad.png" --tol -1
[ ! -e "$T/bad.png" ] || no "a refused render left $T/bad.png"
"$C" render "$T/step.stl" -o "$T/nodir/x.png" 2> "$T/err"; rc=$?
[ $rc -eq 3 ] || no "unwritable output: exit $rc, expected 3 ($(cat "$T/err"))"

# --- a program: its toolpaths (render and sim --png), the machined part against a target ---
common="--post-dir posts --tools posts/default.tools --machine posts/default.machine --quiet"
"$C" post samples/demo-plate.plan.json $common -o "$T/demo.nc" || no "post demo-plate"
"$C" render "$T/demo.nc" --plan samples/demo-plate.plan.json -o "$T/paths.png" --size 800x600 || no "render program: exit $?"
[ "$(png_size "$T/paths.png")" = "800 600" ] || no "paths picture: $(png_size "$T/paths.png")"
"$C" carve samples/demo-plate.plan.json -o "$T/demo-target.stl" --res 64 > /dev/null 2>&1 || no "carve demo-plate"
"$C" sim "$T/demo.nc" --plan samples/demo-plate.plan.json --res 64 --fixture none --quiet \
    --png "$T/sim.png" --png-part "$T/part.png" --target "$T/demo-target.stl"; rc=$?
[ $rc -le 1 ] || no "sim --png: exit $rc"
[ "$(png_size "$T/sim.png")" = "1600 1200" ] || no "sim --png: $(png_size "$T/sim.png")"
[ "$(png_size "$T/part.png")" = "1600 1200" ] || no "sim --png-part: $(png_size "$T/part.png")"
"$C" render samples/demo-plate.plan.json -o "$T/plan.png" --res 48 --size 640x480 || no "render plan: exit $?"
[ "$(png_size "$T/plan.png")" = "640 480" ] || no "plan picture"

# --- plan writes the pictures and the report page; --no-pictures removes stale ones ---
"$C" plan "$T/step.stl" -o "$T/pl" --grid 16 --iters 1 --res 32 --quiet 2> "$T/err" || no "plan: exit $? ($(cat "$T/err"))"
for f in step.png step.paths.png step.ops.png step.curve.png; do
    [ "$(png_size "$T/pl/$f")" = "1600 1200" ] || no "plan wrote no $f"
done
[ -s "$T/pl/step.report.html" ] || no "plan wrote no step.report.html"
grep -q "http" "$T/pl/step.report.html" && no "the report refers to the network"
if command -v chromium > /dev/null; then
    # the page as it is, plus a script that writes each image's decoded size into the DOM
    cp "$T/pl/step.report.html" "$T/check.html"
    printf '%s\n' '<script>window.addEventListener("load", function () { var o = [];' \
        'for (const i of document.images) o.push(i.naturalWidth + "x" + i.naturalHeight);' \
        'var p = document.createElement("pre"); p.textContent = "DECODED " + o.join(" ") + " END";' \
        'document.body.appendChild(p); });</script>' >> "$T/check.html"
    timeout 120 chromium --headless --no-sandbox --disable-gpu --user-data-dir="$T/chr" \
        --virtual-time-budget=10000 --dump-dom "file://$T/check.html" > "$T/dom" 2> /dev/null
    got=$(grep -o 'DECODED [0-9x ]* END' "$T/dom")
    [ "$got" = "DECODED 1600x1200 1600x1200 1600x1200 1600x1200 END" ] || no "chromium decoded: '$got'"
    echo "render.sh: chromium: $got"
else
    no "chromium is not installed (scripts/install-deps.sh installs it)"
fi
"$C" plan "$T/step.stl" -o "$T/pl" --grid 16 --iters 1 --res 32 --no-pictures --quiet || no "plan --no-pictures"
[ ! -e "$T/pl/step.png" ] && [ ! -e "$T/pl/step.report.html" ] || no "--no-pictures left stale pictures"
exit $fail
