#!/bin/sh
# Hardening through the binary: each bad number ends in exit status 2 and one line
# naming the field (docs/plan-format.md "Physical bounds"), leaving no output; carve refuses to
# write an empty or non-finite mesh; `cncnet --version`; units hint and open-mesh warnings.
# `post` and `sim --plan` read plans through plan_read too, so they must refuse the same plans.
. tests/cli/preamble.inc

# plan PATH_X_MM CENTER_X SCALE DRILL_RADIUS_MM MILL_DEPTH [DRILL_SET_MM] > FILE: a hand-written
# plan (the stock is 60 x 40 x 20 mm: its reach is 4 diagonals, ±299.333 mm)
plan() {
    cat <<JSON
{ "format": "cncnet-plan", "version": 1,
  "source": { "path": "hand-written", "mm_per_unit": 1 },
  "normalization": { "center_mm": [$2, -5, 20], "scale_per_mm": $3 },
  "stock": { "size_mm": [60, 40, 20], "allowance_mm": 0 },
  "tools": { "milling_radii_mm": [5], "drilling_radii_mm": [${6:-2}] },
  "operations": [
    { "type": "mill", "rotation": { "theta_x": 0, "theta_y": 0 },
      "radius_mm": 5, "depth_mm": $5, "path_mm": [[-20, 0], [0, 3], [$1, 5]] },
    { "type": "drill", "rotation": { "theta_x": 0, "theta_y": 0 },
      "radius_mm": $4, "depth_mm": 10, "point_mm": [0, 0] } ] }
JSON
}
plan 20 10 0.01 2 5 > "$T/ok.plan.json"
plan 1e10 10 0.01 2 5 > "$T/path.plan.json"
plan 20 1e308 0.01 2 5 > "$T/center.plan.json"
plan 20 10 1e-308 2 5 > "$T/scale.plan.json"
plan 20 10 0.01 1e6 5 > "$T/drill.plan.json"
plan 20 10 0.01 1e6 5 1e6 > "$T/drillset.plan.json"
plan 20 10 0.01 2 -1e300 > "$T/depth.plan.json"

"$C" carve "$T/ok.plan.json" -o "$T/ok.stl" --res 32 --quiet 2> "$T/err" ||
    no "good plan: exit $?: $(cat "$T/err")"
[ -s "$T/ok.stl" ] || no "good plan wrote no mesh"

# expect2 NAME FRAGMENT CMD...: exit 2, one line on stderr containing FRAGMENT, no x.* output
expect2() {
    name=$1 frag=$2
    shift 2
    rm -f "$T/x.stl" "$T/x.nc"
    "$@" > /dev/null 2> "$T/err"
    rc=$?
    [ $rc -eq 2 ] || no "$name: exit $rc, expected 2 ($(cat "$T/err"))"
    grep -qF -- "$frag" "$T/err" || no "$name: expected '$frag', got '$(cat "$T/err")'"
    [ "$(wc -l < "$T/err")" -eq 1 ] || no "$name: expected one line of error: $(cat "$T/err")"
    grep -qE '[0-9]{25}' "$T/err" && no "$name: a number of 25 digits or more in '$(cat "$T/err")'"
    [ -e "$T/x.stl" ] || [ -e "$T/x.nc" ] && no "$name: an output file was written"
    [ $rc -eq 2 ]
}

expect2 "carve path 1e10" \
    "operations[0].path_mm[2]: 1e+10 mm is outside the stock's reach (±299.333 mm)" \
    "$C" carve "$T/path.plan.json" -o "$T/x.stl" --res 32
expect2 "carve center 1e308" "normalization.center_mm[0]: 1e+308 mm is beyond ±1e+06 mm" \
    "$C" carve "$T/center.plan.json" -o "$T/x.stl" --res 32
expect2 "carve scale 1e-308" "normalization.scale_per_mm: 1e-308 is outside" \
    "$C" carve "$T/scale.plan.json" -o "$T/x.stl" --res 32
expect2 "carve drill 1e6" "operations[1].radius_mm: 1e+06 mm is larger than the stock's reach" \
    "$C" carve "$T/drill.plan.json" -o "$T/x.stl" --res 32
expect2 "carve drill set 1e6" \
    "tools.drilling_radii_mm[0]: 1e+06 mm is larger than the stock's reach (299.333 mm)" \
    "$C" carve "$T/drillset.plan.json" -o "$T/x.stl" --res 32
expect2 "carve depth -1e300" "operations[0].depth_mm: -1e+300 mm is outside the stock's reach" \
    "$C" carve "$T/depth.plan.json" -o "$T/x.stl" --res 32

# A plan that cuts the whole stock away (a 50 mm mill along the stock's diagonal, its tip below
# the stock): nothing is left, and carve says so instead of writing an empty STL.
cat > "$T/empty.plan.json" <<'JSON'
{ "format": "cncnet-plan", "version": 1,
  "normalization": { "center_mm": [0, 0, 0], "scale_per_mm": 0.01 },
  "stock": { "size_mm": [60, 40, 20] },
  "tools": { "milling_radii_mm": [50], "drilling_radii_mm": [2] },
  "operations": [ { "type": "mill", "rotation": { "theta_x": 0, "theta_y": 0 },
      "radius_mm": 50, "depth_mm": -30, "path_mm": [[-30, -20], [30, 20]] } ] }
JSON
expect2 "carve empty result" "refusing to write $T/x.stl: the mesh has no triangles" \
    "$C" carve "$T/empty.plan.json" -o "$T/x.stl" --res 32
expect2 "carve empty result, simplified" "the mesh has no triangles" \
    "$C" carve "$T/empty.plan.json" -o "$T/x.stl" --res 32 --tolerance auto

# post and sim --plan read the plan with plan_read: the same refusals, exit 2
printf 'G21 G90 G17\nG0 X0 Y0 Z50\nM2\n' > "$T/prog.nc"
for b in path center scale drill; do
    expect2 "post $b" "$b.plan.json: " \
        "$C" post "$T/$b.plan.json" --post linuxcnc -o "$T/x.nc"
    expect2 "sim --plan $b" "$b.plan.json: " "$C" sim "$T/prog.nc" --plan "$T/$b.plan.json"
done
expect2 "post path names path_mm" "path_mm[2]" \
    "$C" post "$T/path.plan.json" --post linuxcnc -o "$T/x.nc"
expect2 "sim path names path_mm" "path_mm[2]" "$C" sim "$T/prog.nc" --plan "$T/path.plan.json"

# --version
v=$("$C" --version 2> "$T/err") || no "--version: exit $?"
echo "$v" | grep -qE '^cncnet [0-9A-Za-z.+-]+$' || no "--version printed '$v'"
[ -s "$T/err" ] && no "--version wrote to stderr"

# info: a units hint for a 0.1 mm part (a file in metres read as mm), none for a 60 mm one
tet() { # SIZE > FILE: an ASCII STL tetrahedron SIZE across
    s=$1
    printf 'solid t\n'
    for f in "0 0 0;0 $s 0;$s 0 0" "0 0 0;$s 0 0;0 0 $s" "0 0 0;0 0 $s;0 $s 0" "$s 0 0;0 $s 0;0 0 $s"; do
        printf ' facet normal 0 0 0\n  outer loop\n'
        echo "$f" | tr ';' '\n' | sed 's/^/   vertex /'
        printf '  endloop\n endfacet\n'
    done
    printf 'endsolid t\n'
}
tet 0.1 > "$T/tiny.stl"
tet 60 > "$T/big.stl"
"$C" info "$T/tiny.stl" > "$T/out" 2> "$T/err" || no "info tiny: exit $?"
grep -qF "units hint           the part is 0.1 mm across: did you mean --units m or --units in?" \
    "$T/out" || no "info tiny: no units hint: $(cat "$T/out")"
"$C" info "$T/tiny.stl" --json | grep -qF '"units_hint":' || no "info --json: no units_hint"
"$C" info "$T/big.stl" > "$T/out" || no "info big: exit $?"
grep -q "units hint" "$T/out" && no "info big: a units hint for a 60 mm part"
"$C" info "$T/big.stl" --units m > "$T/out" || no "info big in m: exit $?"
grep -q "units hint .*6e+04 mm across" "$T/out" || no "info 60 m: no units hint: $(cat "$T/out")"

# eval: an open target (one facet off) is not a solid: a warning line, not a silent IoU of 0
head -n 22 "$T/big.stl" > "$T/open.stl"
echo "endsolid t" >> "$T/open.stl"
"$C" eval "$T/open.stl" "$T/big.stl" --res 32 --points 1000 > /dev/null 2> "$T/err" ||
    no "eval open: exit $?"
grep -qF "warning: $T/open.stl: the mesh is not closed (3 boundary edges" "$T/err" ||
    no "eval open: no warning: $(cat "$T/err")"
"$C" eval "$T/big.stl" "$T/big.stl" --res 32 --points 1000 > /dev/null 2> "$T/err" ||
    no "eval closed: exit $?"
[ -s "$T/err" ] && no "eval closed: stderr '$(cat "$T/err")'"

# --- one --res range for every command (cnc_util.h CNC_RES_MIN..CNC_RES_MAX), one
# message, exit 2 ---
printf 'G0 X0 Y0 Z5\nM2\n' > "$T/res.nc"
for r in 7 1017 1025 0 x; do
    want="--res: $r is out of range [8, 1016]"
    [ $r = x ] && want="--res: 'x' is not an integer"
    for cmd in voxel carve sim eval plan; do
        case $cmd in
            voxel) set -- samples/bracket.stl ;;
            carve) set -- "$T/ok.plan.json" -o "$T/res.stl" ;;
            sim)   set -- "$T/res.nc" --stock 10,10,10 ;;
            eval)  set -- samples/bracket.stl samples/bracket.stl ;;
            plan)  set -- samples/bracket.stl -o "$T/res-plan" ;;
        esac
        "$C" $cmd "$@" --res $r > /dev/null 2> "$T/err"; rc=$?
        [ $rc -eq 2 ] || no "$cmd --res $r: exit $rc"
        [ "$(cat "$T/err")" = "cncnet $cmd: $want" ] || no "$cmd --res $r: '$(cat "$T/err")', expected 'cncnet $cmd: $want'"
    done
done
[ -e "$T/res.stl" ] || [ -e "$T/res-plan" ] && no "--res refused, but an output was written"
# the bounds themselves are accepted (8 everywhere; 1016 costs gigabytes, so only its parse is
# checked, through sim's refusal of a later bad option)
"$C" carve "$T/ok.plan.json" -o "$T/res8.stl" --res 8 --quiet || no "carve --res 8: exit $?"
"$C" sim "$T/res.nc" --stock 10,10,10 --res 8 --quiet || no "sim --res 8: exit $?"
"$C" sim "$T/res.nc" --stock 10,10,10 --res 1016 --bogus 2> "$T/err"; [ $? -eq 2 ] && grep -q -- "--bogus" "$T/err" || no "sim --res 1016 refused: $(cat "$T/err")"

# --- numbers echoed in errors are %g-short, never 300 digits ---
short() { # FILE WHAT: exit 2 was checked by the caller; one line under 200 characters
    [ "$(wc -l < "$1")" -eq 1 ] && [ "$(wc -c < "$1")" -lt 200 ] || no "$2: not one short line: $(cut -c1-120 "$1")"
}
"$C" sim "$T/res.nc" --stock 1e300,10,10 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "sim --stock 1e300: exit $rc"; short "$T/err" "sim --stock 1e300"
grep -q "1e+300" "$T/err" || no "sim --stock 1e300: the value not named: $(cat "$T/err")"
"$C" sim "$T/res.nc" --stock 10,10,10 --origin 0,-1e300,0 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "sim --origin 1e300: exit $rc"; short "$T/err" "sim --origin -1e300"
"$C" post "$T/ok.plan.json" --post-dir posts -o "$T/wz.nc" --work-zero 1e300,0,0 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "post --work-zero 1e300: exit $rc"; short "$T/err" "post --work-zero 1e300"
[ -e "$T/wz.nc" ] && no "post --work-zero 1e300 wrote a program"
# a machine file whose pivot puts every point 1e300 mm away: the travel message
printf 'pivot 1e300 0 0\n' > "$T/far.machine"
"$C" post tests/data/post/asym.json --post-dir posts -o "$T/far.nc" --machine "$T/far.machine" 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "post, pivot 1e300: exit $rc"; short "$T/err" "post, pivot 1e300"
grep -q "e+[0-9]* mm is outside" "$T/err" || no "post, pivot 1e300: '$(cut -c1-120 "$T/err")'"
# a tool file with a 1e300 length
printf '5 mill 6 1e300 3 1.5 800 250 12000 huge\n' > "$T/huge.tools"
"$C" post "$T/ok.plan.json" --post-dir posts -o "$T/huge.nc" --tools "$T/huge.tools" 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "post, tool length 1e300: exit $rc"; short "$T/err" "post, tool length 1e300"
"$C" sim "$T/res.nc" --stock 10,10,10 --tools "$T/huge.tools" 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "sim, tool length 1e300: exit $rc"; short "$T/err" "sim, tool length 1e300"

ls "$T" | grep -q tmp && no "temporary files left behind"
[ $fail -eq 0 ] && echo "harden.sh: all passed"
exit $fail
