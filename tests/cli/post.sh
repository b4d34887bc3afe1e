#!/bin/sh
# `cncnet post`: golden programs per dialect for a small asymmetric plan, bad inputs (one clear
# line, exit 2, no output file), and LinuxCNC's rs274 as the judge of the linuxcnc dialect:
# every program must be accepted and its motion must equal our canonical stream.
# rs274 is fetched by scripts/fetch-rs274.sh into $B/rs274 (set CNCNET_NO_RS274=1 to skip it).
. tests/cli/preamble.inc
P=tests/data/post/asym.json
common="--post-dir posts --tools posts/default.tools --machine posts/default.machine --quiet"

# --- golden files: any change in the output shows (regenerate deliberately: docs/posts.md) ---
for d in linuxcnc fanuc haas mach3 grbl; do
    extra=""; [ $d = grbl ] && extra="--manual-setup"
    "$C" post $P --post $d $common $extra -o "$T/$d.nc" || no "$d: exit $?"
    cmp -s "$T/$d.nc" tests/golden/$d/asym.nc || { no "$d: differs from tests/golden/$d/asym.nc"; diff "$T/$d.nc" tests/golden/$d/asym.nc | head -n 10; }
    cmp -s "$T/$d.tbl" tests/golden/$d/asym.tbl || no "$d: tool table differs from the golden one"
done
# the mirrored-axis check of the golden files: op 1 (theta_x +90) needs A-90 with RS274 signs
grep -q "^G0 A-90.000 B0.000$" tests/golden/linuxcnc/asym.nc || no "golden linuxcnc: A-90 index"
grep -q "^(CNCNET SETUP A=-90.000 B=0.000)$" tests/golden/grbl/asym.nc || no "golden grbl: set-up line"
grep -v '^(' tests/golden/grbl/asym.nc | grep -q 'G8[0-3]\|G43\|A-\{0,1\}[0-9]' && no "grbl output has canned cycles, G43 or A words"
head -n 2 tests/golden/fanuc/asym.nc | tr '\n' ' ' | grep -q "^% O1000 " || no "fanuc: % and O1000 first"

# --- rotation strategies: fanuc's default is the tilted plane (G68.2 .. G53.1 .. G69) ---
grep -q "^N[0-9]* (ROTATION: TILTED-PLANE, EULER ZXZ" tests/golden/fanuc/asym.nc || no "fanuc header: strategy"
grep -q "^N[0-9]* G68.2 X0.000 Y0.000 Z-10.000 I0.000 J-90.000 K0.000$" tests/golden/fanuc/asym.nc || no "fanuc: G68.2 for theta_x 90 (Rx(-90) = ZXZ 0,-90,0)"
[ "$(grep -c '^N[0-9]* G68.2' tests/golden/fanuc/asym.nc)" -eq "$(grep -c '^N[0-9]* G69$' tests/golden/fanuc/asym.nc)" ] || no "fanuc: every G68.2 cancelled by G69"
grep -q "(ROTATION: DWO" tests/golden/linuxcnc/asym.nc || no "linuxcnc header: strategy"
"$C" post $P --post fanuc $common --rotation-strategy dwo -o "$T/fdwo.nc" || no "fanuc dwo: exit $?"
grep -v "^N[0-9]* (" "$T/fdwo.nc" | grep -q "G68.2\|G69" && no "fanuc --rotation-strategy dwo has G68.2/G69"
# the DWO program of fanuc is haas's but for the post's name, line numbers and O/N words
[ "$(sed 's/^N[0-9]* //' "$T/fdwo.nc" | grep -v '^(POST' | grep -v '^O')" = "$(grep -v '^(POST' tests/golden/haas/asym.nc | grep -v '^O')" ] || no "fanuc dwo differs from haas beyond names"
"$C" post $P --post haas $common --rotation-strategy tilted-plane -o "$T/htwp.nc" || no "haas tilted-plane: exit $?"
grep -q "^G268 X0.000 Y0.000 Z-10.000 I0.000 J-90.000 K0.000 Q313$" "$T/htwp.nc" && grep -q "^G269$" "$T/htwp.nc" || no "haas tilted-plane: G268/G269"

# --- arc fitting: fewer lines, G2/G3 with I J only (no K in G17) ---
"$C" post tests/data/post/arcs.json $common -o "$T/lines.nc" || no "arcs plan, lines: exit $?"
"$C" post tests/data/post/arcs.json $common --arc-tolerance 0.01 -o "$T/arcs.nc" || no "arcs plan: exit $?"
grep -q "^G[23] " "$T/lines.nc" && no "arcs without --arc-tolerance"
grep -q "^G3 X-17.000 Y0.000 I0.000 J12.000 F800$" "$T/arcs.nc" || no "arcs: the 270 deg ccw arc of op 0 (centre -5,0, radius 12)"
grep "^G[23] " "$T/arcs.nc" | grep -q "K" && no "arcs: K word in a G17 arc"
[ "$(wc -l < "$T/arcs.nc")" -lt "$(wc -l < "$T/lines.nc")" ] || no "arcs: not shorter"
echo "arcs.json: $(wc -l < "$T/lines.nc") lines without arcs, $(wc -l < "$T/arcs.nc") with --arc-tolerance 0.01"

# --- the same run, units and order options ---
"$C" post $P $common --output-units in -o "$T/in.nc" || no "--output-units in: exit $?"
grep -q "^G20$" "$T/in.nc" || no "inch program has no G20"
"$C" post $P $common --keep-order -o "$T/keep.nc" || no "--keep-order"
[ "$(grep -c '^G0 A' "$T/keep.nc")" -eq 6 ] || no "--keep-order: expected 5 index moves + the return to A0 B0"
[ "$(grep -c '^G0 A' "$T/linuxcnc.nc")" -eq 4 ] || no "grouped: expected 3 index moves + the return"
"$C" post $P --post-dir posts -o "$T/summary.nc" > "$T/out" || no "summary run"
grep -q "index moves 3 (plan order 5); tool changes 4 (plan order 5)" "$T/out" || no "summary: $(cat "$T/out")"

# --- bad input: one line naming the problem, exit 2, no output file ---
bad() { # bad EXPECT ARGS...
    expect=$1; shift
    rm -f "$T/bad.nc" "$T/bad.tbl"
    "$C" post "$@" -o "$T/bad.nc" 2> "$T/err"
    rc=$?
    [ $rc -eq 2 ] || no "$*: exit $rc, expected 2"
    grep -qF -- "$expect" "$T/err" || no "$*: expected '$expect', got '$(cat "$T/err")'"
    [ "$(wc -l < "$T/err")" -eq 1 ] || no "$*: expected one line of error, got $(wc -l < "$T/err")"
    [ -e "$T/bad.nc" ] || [ -e "$T/bad.tbl" ] && no "$*: an output file was written"
}
bad "is not a finite number" tests/data/plans/bad/infinite-depth.json $common
sed 's/"radius_mm": 5,/"radius_mm": 4.4,/; s/"milling_radii_mm": \[3, 5\]/"milling_radii_mm": [3, 4.4]/' $P > "$T/tool.json"
bad "operation 2 (mill, radius 4.4 mm): no mill of radius 4.4 mm" "$T/tool.json" $common
sed 's/^a_limits .*/a_limits -30 30/' posts/default.machine > "$T/lim.machine"
bad "operation 1 (theta_x=90.000 deg, theta_y=0.000 deg): needs A=-90.000" $P --post-dir posts --tools posts/default.tools --machine "$T/lim.machine"
bad "unknown post 'nosuch'" $P $common --post nosuch
printf 'name x\nrotary 1\nspeed 3\n' > "$T/bad.post"
bad "bad.post:3: unknown key 'speed'" $P $common --post "$T/bad.post"
printf '1 mill 6 50 3 1.5 800 250 12000\n2 mill 6 x 3 1.5 800 250 12000\n' > "$T/bad.tools"
bad "bad.tools:2: length: 'x' is not a number" $P --post-dir posts --tools "$T/bad.tools"
printf 'name m\nb_sign 0\n' > "$T/bad.machine"
bad "bad.machine:2: b_sign: expected 1 or -1" $P --post-dir posts --machine "$T/bad.machine"
bad "the post drives no rotary axes" $P $common --post grbl
bad "--output-units must be mm or in" $P $common --output-units cm
bad "post linuxcnc has no tilted-plane output" $P $common --rotation-strategy tilted-plane
bad "post grbl drives no rotary axes" $P $common --post grbl --manual-setup --rotation-strategy dwo
bad "--rotation-strategy must be dwo or tilted-plane" $P $common --rotation-strategy g68
sed 's/^arcs .*/arcs 0/' posts/linuxcnc.post > "$T/noarc.post"
bad "--arc-tolerance: post linuxcnc takes no arcs" $P $common --post "$T/noarc.post" --arc-tolerance 0.01
sed 's/^rotation .*/rotation tilted-plane/' posts/linuxcnc.post > "$T/twp.post"
bad "twp.post: rotation: post linuxcnc has no tilted-plane output" $P $common --post "$T/twp.post"
bad "missing.json" tests/data/plans/missing.json $common
"$C" post --help | grep -q "usage: cncnet post" || no "post --help"
ls "$T" | grep -q tmp && no "temporary files left behind"

# --- LinuxCNC's rs274 judges the linuxcnc dialect ---
if [ "${CNCNET_NO_RS274:-0}" = 1 ]; then
    echo "SKIP rs274 (CNCNET_NO_RS274=1)"
else
    R=$(scripts/fetch-rs274.sh "$(dirname "$C")/rs274") || { no "cannot fetch rs274 (set CNCNET_NO_RS274=1 to skip)"; R=""; }
    if [ -n "$R" ]; then
        n=0
        # the arcs plan twice: with fitted G2/G3 (rs274 prints ARC_FEED) and without
        for run in "$P" tests/data/plans/good.json samples/demo-plate.plan.json \
                   "tests/data/post/arcs.json --arc-tolerance 0.01" tests/data/post/arcs.json; do
            plan=${run%% *}; opts=""; [ "$plan" != "$run" ] && opts=${run#* }
            for u in mm in; do
                n=$((n + 1)); W="$T/rs$n"; mkdir -p "$W"
                # Debian 12's rs274 reads tool tables in inches whatever the program says.
                "$C" post $plan $common $opts --output-units $u --tbl-units in --motion "$W/ours.mot" -o "$W/p.ngc" || { no "$plan $u: post failed"; continue; }
                (cd "$W" && HOME="$W" "$R" -t p.tbl -v "$W/run.var" -g p.ngc p.canon < /dev/null 2> p.err)
                rc=$?
                [ $rc -eq 0 ] || { no "rs274 refused $plan ($u): $(grep -v 'executing\|link (upd' "$W/p.err" | head -n 2)"; continue; }
                # half a unit of our last printed digit, plus rs274's own 4-decimal rounding
                tol=0.00055; [ $u = in ] && tol=0.0001
                awk -v tol=$tol -v atol=0.00055 -f tests/cli/rs274-motion.awk "$W/ours.mot" "$W/p.canon" > "$W/cmp" || no "rs274 motion differs for $plan $opts ($u): $(cat "$W/cmp")"
                [ -n "$opts" ] && { grep -q "([1-9][0-9]* arcs)" "$W/cmp" || no "$plan $opts ($u): no arcs compared"; }
                echo "rs274 accepts $plan $opts ($u): $(cat "$W/cmp")"
            done
        done
    fi
fi
[ $fail -eq 0 ] && echo "post.sh: all passed"
exit $fail
