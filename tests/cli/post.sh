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
    cmp -s "$T/$d.setup.md" tests/golden/$d/asym.setup.md || { no "$d: set-up sheet differs from tests/golden/$d/asym.setup.md"; diff "$T/$d.setup.md" tests/golden/$d/asym.setup.md | head -n 10; }
done
# the mirrored-axis check of the golden files: op 1 (theta_x +90) needs A-90 with RS274 signs
# (the default machine is the A/C trunnion: C0)
grep -q "^G0 A-90.000 C0.000$" tests/golden/linuxcnc/asym.nc || no "golden linuxcnc: A-90 index"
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
# (F800 is modal: the entry ramp before it set it)
grep -q "^G3 X-17.000 Y0.000 I0.000 J12.000\( F800\)\{0,1\}$" "$T/arcs.nc" || no "arcs: the 270 deg ccw arc of op 0 (centre -5,0, radius 12)"
grep "^G[23] " "$T/arcs.nc" | grep -q "K" && no "arcs: K word in a G17 arc"
[ "$(wc -l < "$T/arcs.nc")" -lt "$(wc -l < "$T/lines.nc")" ] || no "arcs: not shorter"
echo "arcs.json: $(wc -l < "$T/lines.nc") lines without arcs, $(wc -l < "$T/arcs.nc") with --arc-tolerance 0.01"

# --- the header's tool list: the line the simulator reads, then the assembly (workcell.h) ---
grep -q "^(T5 mill D6.000 L[0-9.]* F800 S12000 " tests/golden/linuxcnc/asym.nc || no "golden: T5 tool line"
grep -q "^(T5 ASSEMBLY flute=[0-9.]* shank=[0-9.]* holder=[0-9x.,-]* doc=1.5)$" tests/golden/linuxcnc/asym.nc || no "golden: T5 assembly line (with its max_doc)"
awk 'length($0) > 80 { bad = 1 } END { exit bad }' "$T/linuxcnc.nc" || no "linuxcnc: a line over max_line 80"

# --- the set-up sheet beside the program ---
[ -s "$T/linuxcnc.setup.md" ] || no "no set-up sheet linuxcnc.setup.md"
grep -q "^## Set-up 1 of 1" "$T/linuxcnc.setup.md" && grep -q "deepest tip below stock top" "$T/linuxcnc.setup.md" || no "set-up sheet content"
grep -q "^| T5 | mill D6.000 .* | 5.000 | above the stock |$" "$T/linuxcnc.setup.md" || no "set-up sheet: T5 needs 5 mm below the stock top"
"$C" post $P $common --setup-sheet "$T/sheet.md" -o "$T/named.nc" && [ -s "$T/sheet.md" ] && [ ! -e "$T/named.setup.md" ] || no "--setup-sheet FILE"
# a set-up sheet that cannot be written: no program either (the program is written last)
"$C" post $P $common --setup-sheet "$T/no/such/dir/sheet.md" -o "$T/half.nc" 2> "$T/err"
rc=$?; [ $rc -ne 0 ] && [ ! -e "$T/half.nc" ] || no "unwritable set-up sheet: exit $rc, program left: $(ls "$T"/half.nc 2>/dev/null)"

# --- set-up 2: op 2 from below (-Z) is out of the A/C trunnion's reach (A ±120) ---
sed '14s/"theta_x": 0,/"theta_x": 3.141592653589793,/' $P > "$T/flip.json"
"$C" post "$T/flip.json" $common -o "$T/flip.nc" || no "flip: exit $?"
grep -q "^(MSG, SET-UP 2: turn the part 180 deg about X, clamp the other end)$" "$T/flip.nc" || no "flip: operator message"
[ "$(grep -A3 '^M0$' "$T/flip.nc" | tr '\n' ' ')" = "M0 (CNCNET SETUP N=2 RX=180 RY=0 RZ=0) G55 G53 G0 Z0 " ] || no "flip: M0, set-up comment, G55: $(grep -A3 '^M0$' "$T/flip.nc" | tr '\n' ' ')"
sed -n '/^G55$/,$p' "$T/flip.nc" | grep -q "^(OP 2 MILL .* A0.000 C0.000 SET-UP 2)$" || no "flip: op 2 after G55, at A0 C0"
sed -n '1,/^G55$/p' "$T/flip.nc" | grep -q "(OP 2 " && no "flip: op 2 before the flip"
grep -q "^## Set-up 2 of 2" "$T/flip.setup.md" && grep -q "G55 at the stock's top centre" "$T/flip.setup.md" || no "flip: set-up sheet set-up 2"

# --- orientation snapping: a plate with 0.3 deg tilts is a 3-axis job ---
sed 's/"theta_x": 0,/"theta_x": 0.005236,/g' samples/demo-plate.plan.json > "$T/tilt.json"
grep -q '0.005236' "$T/tilt.json" || no "tilt.json: no tilt"
"$C" post "$T/tilt.json" $common --post grbl -o "$T/tilt.nc" || no "grbl refuses a 0.3 deg tilt"
grep -q "SNAPPED WITHIN 0.5 DEG: [1-9]" "$T/tilt.nc" || no "tilt: header snap line"
"$C" post "$T/tilt.json" $common -o "$T/tilt-lc.nc" && ! grep -q "^G0 A" "$T/tilt-lc.nc" || no "tilt: index moves on a plate"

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
bad "in set-up 2 (the part turned 180 deg about X)" $P --post-dir posts --tools posts/default.tools --machine "$T/lim.machine"
bad "--angle-tolerance must be in 0..45 degrees" $P $common --angle-tolerance -1
bad "operation 0 (theta_x=0.300 deg" "$T/tilt.json" $common --post grbl --angle-tolerance 0.1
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
    swap_bc() {
        awk '{ if (match($0, /(STRAIGHT_TRAVERSE|STRAIGHT_FEED|ARC_FEED)\(/)) {
                   pre = substr($0, 1, RSTART + RLENGTH - 1); rest = substr($0, RSTART + RLENGTH)
                   i = index(rest, ")"); n = split(substr(rest, 1, i - 1), f, ", *")
                   b = ($0 ~ /ARC_FEED/) ? 8 : 5; t = f[b]; f[b] = f[b + 1]; f[b + 1] = t
                   s = f[1]; for (k = 2; k <= n; k++) s = s ", " f[k]; print pre s substr(rest, i)
               } else print }' "$1" > "$1.bc" && mv "$1.bc" "$1"
    }
    R=$(scripts/fetch-rs274.sh "$(dirname "$C")/rs274") || { no "cannot fetch rs274 (set CNCNET_NO_RS274=1 to skip)"; R=""; }
    if [ -n "$R" ]; then
        n=0
        # the arcs plan twice: with fitted G2/G3 (rs274 prints ARC_FEED) and without
        # and the two set-up program (M0, G55: rs274 has zero work offsets, so G55 = G54)
        for run in "$P" tests/data/plans/good.json samples/demo-plate.plan.json \
                   "tests/data/post/arcs.json --arc-tolerance 0.01" tests/data/post/arcs.json "$T/flip.json"; do
            plan=${run%% *}; opts=""; [ "$plan" != "$run" ] && opts=${run#* }
            for u in mm in; do
                n=$((n + 1)); W="$T/rs$n"; mkdir -p "$W"
                # Debian 12's rs274 reads tool tables in inches whatever the program says.
                "$C" post $plan $common $opts --output-units $u --tbl-units in --motion "$W/ours.mot" -o "$W/p.ngc" || { no "$plan $u: post failed"; continue; }
                (cd "$W" && HOME="$W" "$R" -t p.tbl -v "$W/run.var" -g p.ngc p.canon < /dev/null 2> p.err)
                rc=$?
                [ $rc -eq 0 ] || { no "rs274 refused $plan ($u): $(grep -v 'executing\|link (upd' "$W/p.err" | head -n 2)"; continue; }
                # rs274 prints every axis (x y z a b c) with no .ini; on an A/C machine our second
                # rotary slot is C: compare it with rs274's c (swap b and c)
                grep -q "^G0 A[-0-9.]* C" "$W/p.ngc" && swap_bc "$W/p.canon"
                # half a unit of our last printed digit, plus rs274's own 4-decimal rounding
                tol=0.00055; [ $u = in ] && tol=0.0001
                awk -v tol=$tol -v atol=0.00055 -f tests/cli/rs274-motion.awk "$W/ours.mot" "$W/p.canon" > "$W/cmp" || no "rs274 motion differs for $plan $opts ($u): $(cat "$W/cmp")"
                [ -n "$opts" ] && { grep -q "([1-9][0-9]* arcs)" "$W/cmp" || no "$plan $opts ($u): no arcs compared"; }
                echo "rs274 accepts $plan $opts ($u): $(cat "$W/cmp")"
            done
        done
    fi
fi
# --- N words past the control's five digits (line_number_max, line_number_wrap) ---
# one zigzag pass of 10,500 points: about 10,600 numbered lines at step 10, past N99999
awk 'BEGIN { n = 10500; printf "{ \"format\": \"cncnet-plan\", \"version\": 1, \"source\": { \"path\": \"long\", \"mm_per_unit\": 1 },\n";
  printf "  \"normalization\": { \"center_mm\": [0, 0, 10], \"scale_per_mm\": 0.01 }, \"stock\": { \"size_mm\": [60, 40, 20], \"allowance_mm\": 0 },\n";
  printf "  \"tools\": { \"milling_radii_mm\": [3], \"drilling_radii_mm\": [2] },\n";
  printf "  \"operations\": [ { \"type\": \"mill\", \"rotation\": { \"theta_x\": 0, \"theta_y\": 0 }, \"radius_mm\": 3, \"depth_mm\": 9, \"path_mm\": [";
  for (i = 0; i < n; i++) printf "%s[%.4f, %.4f]", i ? ", " : "", (i % 2) ? 20 : -20, -15 + 30 * i / n;
  printf "] } ] }\n" }' > "$T/long.json"
"$C" post "$T/long.json" --post fanuc $common -o "$T/long.nc" || no "long plan (fanuc): exit $?"
sed -n 's/^N\([0-9]*\) .*/\1/p' "$T/long.nc" > "$T/n.txt"
[ "$(wc -l < "$T/n.txt")" -gt 10000 ] || no "long plan: only $(wc -l < "$T/n.txt") numbered lines"
awk '$1 > 99999 { print "N" $1 " exceeds 99999"; exit 1 }' "$T/n.txt" || no "fanuc: an N word past 99999"
# wrapped once: N99990, then N10 again (line_start), the sequence going on from there
[ "$(grep -c '^99990$' "$T/n.txt")" -eq 1 ] || no "fanuc: N99990 not exactly once"
[ "$(grep -A1 '^99990$' "$T/n.txt" | tail -n 1)" = 10 ] || no "fanuc: after N99990 comes N$(grep -A1 '^99990$' "$T/n.txt" | tail -n 1), not N10"
[ "$(grep -c '^10$' "$T/n.txt")" -eq 2 ] || no "fanuc: N10 not twice (one wrap)"
grep -q '^N[0-9]* M30$' "$T/long.nc" || no "fanuc: the end is not numbered after the wrap"
# line_number_wrap 0: numbering stops after the max; a larger max: no wrap
sed 's/^name .*/name fanuc-nowrap/' posts/fanuc.post > "$T/nowrap.post"; printf 'line_number_wrap 0\n' >> "$T/nowrap.post"
"$C" post "$T/long.json" --post "$T/nowrap.post" $common -o "$T/nowrap.nc" || no "line_number_wrap 0: exit $?"
[ "$(sed -n 's/^N\([0-9]*\) .*/\1/p' "$T/nowrap.nc" | tail -n 1)" = 99990 ] || no "line_number_wrap 0: the last N word is not N99990"
[ "$(tail -n 2 "$T/nowrap.nc" | head -n 1)" = M30 ] || no "line_number_wrap 0: the end is '$(tail -n 2 "$T/nowrap.nc" | head -n 1)', not an unnumbered M30"
sed 's/^name .*/name fanuc-8/' posts/fanuc.post > "$T/eight.post"; printf 'line_number_max 99999999\n' >> "$T/eight.post"
"$C" post "$T/long.json" --post "$T/eight.post" $common -o "$T/eight.nc" || no "line_number_max 99999999: exit $?"
[ "$(sed -n 's/^N\([0-9]*\) .*/\1/p' "$T/eight.nc" | sort -n | tail -n 1)" -gt 99999 ] || no "line_number_max 99999999: no N word past 99999"
[ "$(grep -c '^N10 ' "$T/eight.nc")" -eq 1 ] || no "line_number_max 99999999: wrapped"
# the line after the max: the same program up to it, whatever the keys
cmp -s "$T/long.nc" "$T/nowrap.nc" && no "line_number_wrap 0 made no difference"
for bad in 'line_number_max 0' 'line_number_max 100000000' 'line_number_wrap 2' 'line_number_max 5'; do
    { cat posts/fanuc.post; echo "$bad"; } > "$T/bad.post"
    "$C" post $P --post "$T/bad.post" $common -o "$T/bad.nc" 2> "$T/err"; rc=$?
    [ $rc -eq 2 ] || no "'$bad': exit $rc"
    grep -q "line_number_\(max\|wrap\)\|line_start" "$T/err" || no "'$bad': message '$(cat "$T/err")'"
    [ -e "$T/bad.nc" ] && no "'$bad': a program was written"
done

# --- entry ramps and feeds from a material: bad options, one line, exit 2, nothing written ---
bad "--ramp-angle must be in 0..30 degrees, not '40'" $P $common --ramp-angle 40
bad "material 'titanium' is not in posts/materials.tbl (aluminium-6061, mild-steel, stainless-304, brass, pom)" $P $common --material titanium
bad "--engagement must be a fraction of the diameter in 0.05..1, not '0'" $P $common --material pom --engagement 0
printf 'diameters 6\nalu carbide mill 300 0.5 0\n' > "$T/mat.tbl"
bad "mat.tbl:2: chip load '0' at D6 is not mm per tooth in (0, 1]" $P $common --material alu --materials "$T/mat.tbl"

# --- feeds and speeds from a material (docs/tools.md): T5 (6 mm, 3 flutes, carbide) in
# aluminium: S = floor(300000 / (6 pi)) = 15915, F = 0.035 x 3 x 15915 = 1671 (whole mm/min);
# T25 (4 mm HSS drill): S = floor(60000 / (4 pi)) = 4774, F = fz(4) x 2 x 4774 with
# fz(4) = 0.040 + (0.075 - 0.040) / 3 = 0.05167: 493 ---
"$C" post $P $common --material aluminium-6061 -o "$T/al.nc" || no "--material: exit $?"
grep -q "^(T5 mill D6.000 L[0-9.]* F1671 S15915 " "$T/al.nc" || no "--material: T5 line $(grep '^(T5 ' "$T/al.nc")"
grep -q "^S15915 M3$" "$T/al.nc" || no "--material: no S15915 M3"
grep -q "F1671$" "$T/al.nc" || no "--material: no F1671"
grep -q "^(T25 drill D4.000 L[0-9.]* F493 S4774 " "$T/al.nc" || no "--material: T25 line $(grep '^(T25 ' "$T/al.nc")"
# without --material the output is the tool file's (the golden program)
"$C" post $P $common -o "$T/plain.nc" && cmp -s "$T/plain.nc" tests/golden/linuxcnc/asym.nc || no "no --material: not the golden program"
# feeds=fixed keeps a tool's own figures; T7 (10 mm, 3 flutes) takes S = floor(300000 /
# (10 pi)) = 9549, F = 0.055 x 3 x 9549 = 1575.6: F1576
sed 's/^\(  5   mill .*\)holder=ER16 /\1holder=ER16 feeds=fixed /' posts/default.tools > "$T/fixed.tools"
"$C" post $P --post-dir posts --tools "$T/fixed.tools" --machine posts/default.machine --quiet --material aluminium-6061 -o "$T/fx.nc" || no "feeds=fixed: exit $?"
grep -q "^(T5 mill D6.000 L[0-9.]* F800 S12000 " "$T/fx.nc" || no "feeds=fixed: T5 line $(grep '^(T5 ' "$T/fx.nc")"
grep -q "^(T7 mill D10.000 L[0-9.]* F1576 S9549 " "$T/fx.nc" || no "feeds=fixed: T7 (not fixed) $(grep '^(T7 ' "$T/fx.nc")"

[ $fail -eq 0 ] && echo "post.sh: all passed"
exit $fail
