#!/bin/sh
# `cncnet sim`: bad programs refused on their line (tests/data/sim/*.nc: the first line holds the
# expected "LINE: message"), the whole chain plan -> post -> sim against carving the plan
# (IoU >= 0.99 at 256), findings and exit status, and LinuxCNC's rs274 as the judge of the
# interpreter's motion on our programs and on LinuxCNC's own sample programs.
. tests/cli/preamble.inc

# --- bad programs: exit 2, one line "cncnet sim: FILE:LINE: message" ---
for f in tests/data/sim/*.nc; do
    exp=$(head -n 1 "$f" | sed 's/^; EXPECT //')
    line=${exp%%:*}; msg=${exp#*: }
    "$C" sim "$f" --stock 40,20,10 > /dev/null 2> "$T/err"; rc=$?
    [ $rc -eq 2 ] || no "$f: exit $rc, expected 2"
    grep -qF -- "cncnet sim: $f:$line: " "$T/err" && grep -qF -- "$msg" "$T/err" || no "$f: expected '$f:$line: $msg', got '$(cat "$T/err")'"
    [ "$(wc -l < "$T/err")" -eq 1 ] || no "$f: more than one line of error"
done
"$C" sim --help | grep -q "usage: cncnet sim" || no "sim --help"
"$C" sim tests/data/sim/repeated-word.nc 2> /dev/null; [ $? -eq 2 ] || no "no stock: exit 2"
"$C" sim missing.nc --stock 1,1,1 2> /dev/null; [ $? -eq 2 ] || no "missing program: exit 2"

# --- the chain: every bundled plan, posted for LinuxCNC, Fanuc (G68.2) and Grbl (set-ups) ---
# --fixture none: this measures fidelity to the plan; with the default vise these programs do
# meet the fixture, rightly (demo-plate drills through into the vise body; asym's side
# orientations stand the 125 mm jaws above its 60 mm part), which the crash checks below and
# tests/test_sim_crash.c cover.
common="--post-dir posts --tools posts/default.tools --machine posts/default.machine --quiet"
for plan in tests/data/post/asym.json tests/data/plans/good.json samples/demo-plate.plan.json; do
    for d in linuxcnc fanuc grbl; do
        extra=""; [ $d = grbl ] && extra="--manual-setup"
        "$C" post $plan --post $d $common $extra -o "$T/p.nc" || { no "post $plan $d"; continue; }
        "$C" sim "$T/p.nc" --plan $plan --tools posts/default.tools --fixture none --json > "$T/j" || no "sim $plan $d: exit $?"
        iou=$(grep '"iou_vs_plan_grid"' "$T/j" | sed 's/.*:[[:space:]]*\([0-9.e-]*\).*/\1/')
        awk -v v="$iou" 'BEGIN { exit !(v >= 0.99) }' || no "$plan ($d): iou_vs_plan_grid $iou < 0.99"
        grep -q '"errors":[[:space:]]*0,' "$T/j" || no "$plan ($d): findings: $(grep -A3 '"findings"' "$T/j" | head -n 5)"
        echo "chain $plan $d: iou_vs_plan_grid $iou"
    done
done

# --- straight plunges (docs/sim.md "Plunges"): asym.json posted with --ramp-angle 0 plunges
# each end-mill pass into material: op 0 (5 mm deep, T5 max_doc 1.5: 4 passes), op 2 (2 mm,
# T7 2.5: 1), op 3 (5 mm into the -X side: 4) = 9; ramped (the default), none ---
"$C" post tests/data/post/asym.json $common --ramp-angle 0 -o "$T/r0.nc" || no "ramp 0: exit $?"
"$C" sim "$T/r0.nc" --plan tests/data/post/asym.json --tools posts/default.tools --fixture none --json > "$T/j0" || no "sim ramp 0: exit $?"
grep -q '"plunges":[[:space:]]*9,' "$T/j0" || no "ramp 0: plunges $(grep '"plunges"' "$T/j0" | head -n 1)"
[ "$(grep -c '"kind":[[:space:]]*"plunge"' "$T/j0")" -eq 9 ] || no "ramp 0: plunge findings"
"$C" post tests/data/post/asym.json $common -o "$T/r3.nc" || no "ramp 3: exit $?"
"$C" sim "$T/r3.nc" --plan tests/data/post/asym.json --tools posts/default.tools --fixture none --json > "$T/j3" || no "sim ramp 3: exit $?"
grep -q '"plunges":[[:space:]]*0,' "$T/j3" || no "ramped: plunges $(grep '"plunges"' "$T/j3" | head -n 1)"
grep -q '"air_fraction":' "$T/j3" && grep -q '"air_time_s":' "$T/j3" && grep -q '"tool_change_time_s":' "$T/j3" || no "air and tool-change keys"
"$C" sim "$T/r0.nc" --plan tests/data/post/asym.json --tools posts/default.tools --fixture none > "$T/t0"
grep -q "r0.nc:[0-9]*: warning: T5, an end mill, plunges straight into material" "$T/t0" || no "plunge text: $(grep plunge "$T/t0" | head -n 2)"
grep -q "air fraction [0-9.]* %); 9 straight plunges" "$T/t0" || no "summary: $(grep 'air fraction' "$T/t0")"

# --- overloads (docs/sim.md "Overloads"): the posted passes stay within max_doc x D (asym: T5's
# 5 mm in 4 passes of 1.25 mm, 0.83 x 1.5 x 6 mm², plus the grid), with --tools (its max_doc
# column) and with the header's doc= alone; with doc=0.5 written in, T5's passes are 2.5 times
# too deep (warnings: exit 0); without doc=, no check ---
grep -q '"overloads":[[:space:]]*0,' "$T/j3" && grep -q '"max_load_ratio":[[:space:]]*0\.8[0-9]*,' "$T/j3" || no "--tools: $(grep '"overloads"\|"max_load_ratio"' "$T/j3" | head -n 2)"
"$C" sim "$T/r3.nc" --plan tests/data/post/asym.json --fixture none --json > "$T/jh" || no "sim header: exit $?"
grep -q '"overloads":[[:space:]]*0,' "$T/jh" && grep -q '"max_load_ratio":[[:space:]]*0\.8[0-9]*,' "$T/jh" && grep -q '"max_doc_mm":[[:space:]]*1.5,' "$T/jh" || no "doc=: $(grep '"overloads"\|"max_load_ratio"' "$T/jh" | head -n 2)"
sed 's/doc=[0-9.]*/doc=0.5/' "$T/r3.nc" > "$T/half.nc"
"$C" sim "$T/half.nc" --plan tests/data/post/asym.json --fixture none > "$T/th" || no "doc=0.5: exit $?"
grep -q "half.nc:[0-9]*: warning: T5 (D6.000, max_doc 0.500) removes a section of [0-9.]* mm² .*\[overload\]$" "$T/th" || no "overload text: $(grep overload "$T/th" | head -n 2)"
grep -q "^[1-9][0-9]* overloads; heaviest section [0-9.]* x max_doc x D" "$T/th" || no "overload summary: $(grep 'overloads;' "$T/th")"
sed 's/ doc=[0-9.]*//' "$T/r3.nc" > "$T/nodoc.nc"
"$C" sim "$T/nodoc.nc" --plan tests/data/post/asym.json --fixture none --json > "$T/jn" || no "sim no doc=: exit $?"
grep -q '"overloads":[[:space:]]*0,' "$T/jn" && grep -q '"max_load_ratio":[[:space:]]*null,' "$T/jn" || no "no doc=: $(grep '"overloads"\|"max_load_ratio"' "$T/jn" | head -n 2)"

# --- findings, exit 1, the machined mesh, the target ---
printf '%%\nG21 G90\nG53 G0 Z0\nT5 M6\nG43 H5\nS1000 M3\nG0 X-30 Y0 Z-1\nX30\nG53 G0 Z0\nM30\n%%\n' > "$T/crash.nc"
"$C" sim "$T/crash.nc" --stock 40,20,10 --tools posts/default.tools -o "$T/m.stl" > "$T/out"; rc=$?
[ $rc -eq 1 ] || no "crash: exit $rc, expected 1"
grep -q "crash.nc:8: error: rapid move through material" "$T/out" || no "crash on line 8: $(cat "$T/out")"
[ -s "$T/m.stl" ] || no "no machined mesh written"
"$C" sim "$T/crash.nc" --stock 40,20,10 --tools posts/default.tools --json | grep -q '"kind":[[:space:]]*"rapid-in-material"' || no "json finding"
"$C" post tests/data/post/asym.json $common -o "$T/a.nc" && "$C" carve tests/data/post/asym.json -o "$T/target.stl" > /dev/null 2>&1
if [ -s "$T/target.stl" ]; then
    # The carve (machine.c) and the simulator both cut the drills' 118° points below the
    # full-diameter depth (docs/tools.md "Drills"), so the program machines what the plan
    # carves: no gouge, no error at all.
    "$C" sim "$T/a.nc" --plan tests/data/post/asym.json --tools posts/default.tools --fixture none --target "$T/target.stl" > "$T/out"; rc=$?
    [ $rc -eq 0 ] || no "sim vs target: exit $rc: $(grep ': error: ' "$T/out" | head -n 3)"
    grep -q "^0 errors" "$T/out" || no "sim vs target: $(tail -n 2 "$T/out")"
    "$C" sim "$T/a.nc" --plan tests/data/post/asym.json --tools posts/default.tools --fixture none --target "$T/target.stl" --json > "$T/j"
    grep -q '"iou_vs_target"' "$T/j" && grep -q '"max_overcut_mm"' "$T/j" || no "json target keys"
fi
ls "$T" | grep -q tmp && no "temporary files left behind"

# --- crashes: the tool assembly, the fixture, arcs against the travel, the cycle time ---
# the program's own tool list: a 3 mm mill of gauge length 45 (default assembly: flutes 9, a
# 6 mm shank to 15, an ER11 holder) cut 58 mm deep on line 10
printf '%%\n(T1 mill D3.000 L45.000 3mm mill)\nG21 G90\nG53 G0 Z0\nT1 M6\nG43 H1\nS16000 M3\nG0 X0 Y0\nZ2\nG1 Z-58 F100\nG0 Z2\nM5\nG53 G0 Z0\nM30\n%%\n' > "$T/deep.nc"
"$C" sim "$T/deep.nc" --stock 40,40,70 > "$T/out"; rc=$?
[ $rc -eq 1 ] || no "deep cut: exit $rc, expected 1"
for k in holder-collision shank-collision flute-length; do
    grep -q "deep.nc:10: error: .*\[$k\]" "$T/out" || no "deep cut: no $k on line 10: $(cat "$T/out")"
done
"$C" sim "$T/deep.nc" --stock 40,40,70 --json > "$T/j"
grep -q '"kind":[[:space:]]*"holder-collision"' "$T/j" && grep -q '"depth_mm":[[:space:]]*43' "$T/j" || no "deep cut: json holder-collision 43 mm deep: $(grep -A8 holder-collision "$T/j")"
# a plunge through the 10 mm stock's bottom: into the vise's grip and body; fine with no fixture
printf '%%\nG21 G90\nG53 G0 Z0\nT5 M6\nG43 H5\nS12000 M3\nG0 X0 Y0\nZ2\nG1 Z-11 F200\nG0 Z2\nM5\nG53 G0 Z0\nM30\n%%\n' > "$T/thru.nc"
"$C" sim "$T/thru.nc" --stock 40,20,10 --tools posts/default.tools > "$T/out"; rc=$?
[ $rc -eq 1 ] && grep -q "thru.nc:9: error: .*vise body.*\[fixture-collision\]" "$T/out" && grep -q "thru.nc:9: error: .*\[below-fixture\]" "$T/out" || no "through the bottom: exit $rc: $(cat "$T/out")"
"$C" sim "$T/thru.nc" --stock 40,20,10 --tools posts/default.tools --fixture none --quiet || no "through the bottom with --fixture none: exit $?"
"$C" sim "$T/thru.nc" --stock 40,20,10 --fixture clamp 2> /dev/null; [ $? -eq 2 ] || no "--fixture clamp: exit 2"
# a full circle reaching X800 (limits +-500) with both ends at X0, on line 8
printf '%%\nG21 G90\nG53 G0 Z0\nT5 M6\nG43 H5\nS12000 M3\nG0 X0 Y0 Z50\nG2 X0 Y0 I400 J0 F5000\nM5\nG53 G0 Z0\nM30\n%%\n' > "$T/arc.nc"
"$C" sim "$T/arc.nc" --stock 40,20,10 --tools posts/default.tools > "$T/out"; rc=$?
[ $rc -eq 1 ] && grep -q "arc.nc:8: error: the arc reaches X800.000 .*\[limit\]" "$T/out" || no "arc over the limit: exit $rc: $(cat "$T/out")"
# a cycle time over 24 h (299 mm at F0.1: 50 h): a warning naming the line that takes the most
# (exit 0: no error)
printf '%%\nG21 G90\nG53 G0 Z0\nT5 M6\nG43 H5\nG0 X0 Y0 Z50\nG1 X1 F1\nG1 X300 F0.1\nG53 G0 Z0\nM30\n%%\n' > "$T/slow.nc"
"$C" sim "$T/slow.nc" --stock 40,20,10 --tools posts/default.tools > "$T/out" || no "slow program: exit $?"
grep -q "slow.nc:8: warning: the estimated cycle time .*\[cycle-time\]" "$T/out" || no "cycle-time warning on line 8: $(cat "$T/out")"

# --- the plan the program was posted from (its header's PLAN CRC32) vs --plan ---
A=tests/data/post/asym.json; B=tests/data/plans/good.json
for d in linuxcnc fanuc; do
    "$C" post $A --post $d --post-dir posts --tools posts/default.tools --quiet -o "$T/h-$d.nc" || no "post $A ($d)"
    grep -qi "^\(N[0-9]* \)\{0,1\}(PLAN CRC32 [0-9a-f]\{8\})$" "$T/h-$d.nc" || no "$d: no (PLAN CRC32 ...) header line"
    # another plan: a warning named plan-mismatch, on the hash's line, in the text and the JSON; exit 0
    "$C" sim "$T/h-$d.nc" --plan $B --fixture none --res 32 > "$T/hb.out" 2>&1; rc=$?
    [ $rc -eq 0 ] || no "$d: sim with another plan: exit $rc (a warning: 0)"
    grep -q "h-$d.nc:[0-9]*: warning: .*\[plan-mismatch\]$" "$T/hb.out" || no "$d: no plan-mismatch warning: $(head -n 3 "$T/hb.out")"
    "$C" sim "$T/h-$d.nc" --plan $B --fixture none --res 32 --json > "$T/hb.json"; rc=$?
    [ $rc -eq 0 ] || no "$d: sim --json with another plan: exit $rc"
    grep -q '"kind":[[:space:]]*"plan-mismatch"' "$T/hb.json" || no "$d: --json lacks the plan-mismatch finding"
    grep -q '"level":[[:space:]]*"warning"' "$T/hb.json" || no "$d: --json: plan-mismatch is not a warning"
    grep -q '"program_plan_crc32":[[:space:]]*"[0-9a-f]\{8\}"' "$T/hb.json" || no "$d: --json lacks program_plan_crc32"
    # its own plan, also moved and reformatted (the hash is of the content, not the bytes): nothing
    tr -d '\n' < $A > "$T/flat.json"
    for p in $A "$T/flat.json"; do
        "$C" sim "$T/h-$d.nc" --plan "$p" --fixture none --res 32 --json > "$T/ha.json" || no "$d: sim with its own plan $p: exit $?"
        grep -q '"plan-' "$T/ha.json" && no "$d: a plan-... finding with its own plan $p"
        [ "$(grep -o '"plan_crc32":[[:space:]]*"[0-9a-f]*"' "$T/ha.json" | grep -o '[0-9a-f]\{8\}')" = \
          "$(grep -o '"program_plan_crc32":[[:space:]]*"[0-9a-f]*"' "$T/ha.json" | grep -o '[0-9a-f]\{8\}')" ] || no "$d: plan_crc32 differs from program_plan_crc32 with $p"
    done
done
# a hand-written program (no hash): an info note, no warning
grep -v "PLAN CRC32" "$T/h-linuxcnc.nc" > "$T/nohash.nc"
"$C" sim "$T/nohash.nc" --plan $B --fixture none --res 32 > "$T/hn.out" 2>&1 || no "no hash: exit $?"
grep -q "nohash.nc: info: .*\[plan-unverified\]$" "$T/hn.out" || no "no hash: no plan-unverified info: $(head -n 2 "$T/hn.out")"
grep -q "plan-mismatch" "$T/hn.out" && no "no hash: a plan-mismatch"

# --- rs274 judges the interpreter ---
if [ "${CNCNET_NO_RS274:-0}" = 1 ]; then
    echo "SKIP rs274 (CNCNET_NO_RS274=1)"
else
    R=$(scripts/fetch-rs274.sh "$(dirname "$C")/rs274") || { no "cannot fetch rs274 (set CNCNET_NO_RS274=1 to skip)"; R=""; }
fi
if [ -n "${R:-}" ]; then
    n=0
    for plan in tests/data/post/asym.json tests/data/plans/good.json samples/demo-plate.plan.json; do
        for u in mm in; do
            n=$((n + 1)); W="$T/rs$n"; mkdir -p "$W"
            "$C" post $plan $common --output-units $u --tbl-units in -o "$W/p.ngc" || { no "post $plan $u"; continue; }
            (cd "$W" && HOME="$W" "$R" -t p.tbl -v "$W/run.var" -g p.ngc p.canon < /dev/null 2> p.err) || { no "rs274 refused $plan ($u)"; continue; }
            "$C" sim "$W/p.ngc" --plan $plan --tools posts/default.tools --motion "$W/ours.mot" --quiet > /dev/null
            awk -v tol=1e-4 -f tests/cli/sim-rs274.awk "$W/ours.mot" "$W/p.canon" > "$W/cmp" || no "motion differs from rs274 for $plan ($u): $(cat "$W/cmp")"
            echo "rs274 $plan ($u): $(cat "$W/cmp")"
        done
    done
    # LinuxCNC's sample programs: ours must equal rs274's motion, or refuse with FILE:LINE
    ND="$(dirname "$R")/root/usr/share/linuxcnc/ncfiles"
    TB="$(dirname "$R")/root/usr/share/doc/linuxcnc/examples/sample-configs/common/tool.tbl"
    awk '/^T/ { n = substr($1, 2); d = 1; z = 0; for (i = 2; i <= NF; i++) { if ($i ~ /^D/) d = substr($i, 2) * 25.4; if ($i ~ /^Z/) z = substr($i, 2) * 25.4 } printf "%s mill %.6f %.6f 2 1 100 100 1000\n", n, d, z }' "$TB" > "$T/lc.tools"
    acc=0; ref=0
    for f in "$ND"/*.ngc; do
        b=$(basename "$f" .ngc); W="$T/nc-$b"; mkdir -p "$W"; cp "$f" "$W/p.ngc"
        "$C" sim "$W/p.ngc" --stock 100,100,50 --res 16 --tools "$T/lc.tools" --motion "$W/ours.mot" --quiet > /dev/null 2> "$W/err"; rc=$?
        if [ $rc -eq 2 ]; then
            grep -q "p.ngc:[0-9]*: " "$W/err" || no "$b refused without a line: $(cat "$W/err")"
            ref=$((ref + 1)); continue
        fi
        (cd "$W" && HOME="$W" "$R" -t "$TB" -v "$W/run.var" -g p.ngc p.canon < /dev/null 2> p.err) || { no "$b: we accept it, rs274 refuses it: $(head -n 2 "$W/p.err")"; continue; }
        awk -v tol=1e-4 -f tests/cli/sim-rs274.awk "$W/ours.mot" "$W/p.canon" > "$W/cmp" || no "$b: motion differs from rs274: $(cat "$W/cmp")"
        acc=$((acc + 1)); echo "rs274 sample $b: $(cat "$W/cmp")"
    done
    echo "LinuxCNC samples: $acc accepted and equal to rs274, $ref refused with a line number"
    [ $acc -ge 5 ] || no "only $acc LinuxCNC samples accepted"
fi
[ $fail -eq 0 ] && echo "sim.sh: all passed"
exit $fail
