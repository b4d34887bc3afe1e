#!/bin/sh
# Plan files through `cncnet carve`: a good plan carves; every bad plan in tests/data/plans/bad
# fails with exit status 2 and the message kept in its own "_expect" field, and leaves no output.
. tests/cli/preamble.inc

"$C" carve tests/data/plans/good.json -o "$T/good.stl" --res 64 --quiet || no "good plan: exit $?"
[ -s "$T/good.stl" ] || no "good plan wrote no mesh"

for f in tests/data/plans/bad/*.json; do
    if [ -s "$f" ]; then
        expect=$(sed -n 's/.*"_expect": *"\(.*\)",*$/\1/p' "$f" | head -n 1 | sed 's/\\"/"/g')
    else
        expect="empty file"
    fi
    "$C" carve "$f" -o "$T/bad.stl" --res 16 2> "$T/err"
    rc=$?
    [ $rc -eq 2 ] || no "$f: exit $rc, expected 2"
    grep -qF -- "$expect" "$T/err" || no "$f: expected '$expect', got '$(cat "$T/err")'"
    [ $(wc -l < "$T/err") -eq 1 ] || no "$f: expected one line of error"
    [ -e "$T/bad.stl" ] && no "$f: an output file was written"
done

"$C" carve tests/data/plans/missing.json -o "$T/x.stl" 2> "$T/err"; [ $? -eq 2 ] || no "missing plan file"
grep -q "missing.json" "$T/err" || no "missing plan: message names the file"
"$C" carve tests/data/plans 2>/dev/null -o "$T/x.stl"; [ $? -eq 2 ] || no "directory as plan"
"$C" carve tests/data/plans/good.json 2>/dev/null; [ $? -eq 2 ] || no "missing -o"
"$C" carve tests/data/plans/good.json -o "$T/x.stl" --res 3 2> "$T/err"; [ $? -eq 2 ] || no "--res 3"
grep -q -- "--res" "$T/err" || no "--res message"
"$C" carve --help | grep -q "usage: cncnet carve" || no "carve --help"
ls "$T" | grep -q tmp && no "temporary files left behind"

# `cncnet plan` on bad or odd parts: cubes written here as ASCII STL
cube() { # cube SIZE FILE [open]: a closed cube (open: its top two facets left out)
    awk -v s="$1" -v o="${3:-}" 'BEGIN {
        split("0 1 3 0 3 2 4 6 7 4 7 5 0 4 5 0 5 1 2 3 7 2 7 6 0 2 6 0 6 4 1 5 7 1 7 3", f, " ");
        n = o == "" ? 12 : 10; print "solid c";
        for (i = 0; i < n; i++) { print " facet normal 0 0 0"; print "  outer loop";
            for (j = 1; j <= 3; j++) { v = f[3 * i + j];
                printf "   vertex %.17g %.17g %.17g\n", int(v / 4) % 2 * s, int(v / 2) % 2 * s, v % 2 * s }
            print "  endloop"; print " endfacet" }
        print "endsolid c" }' > "$2"
}
cube 1e-30 "$T/tiny.stl"
"$C" plan "$T/tiny.stl" -o "$T/p" --time 5 --quiet 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "1e-30 mm cube: exit $rc, expected 2"
grep -q "degenerate part" "$T/err" || no "1e-30 mm cube: message '$(cat "$T/err")'"
[ $(wc -l < "$T/err") -eq 1 ] || no "1e-30 mm cube: one line of error"
# an open mesh enclosing nothing: two parallel squares, no walls
sq() { printf ' facet normal 0 0 1\n  outer loop\n   vertex %s\n   vertex %s\n   vertex %s\n  endloop\n endfacet\n' "$1" "$2" "$3"; }
{ echo "solid s"; sq "0 0 0" "10 0 0" "10 10 0"; sq "0 0 0" "10 10 0" "0 10 0"
  sq "0 0 5" "10 10 5" "10 0 5"; sq "0 0 5" "0 10 5" "10 10 5"; echo "endsolid s"; } > "$T/sheet.stl"
"$C" plan "$T/sheet.stl" -o "$T/p" --time 5 --quiet 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "open sheet: exit $rc, expected 2"
grep -q "not solid" "$T/err" || no "open sheet: message '$(cat "$T/err")'"
[ $(wc -l < "$T/err") -eq 1 ] || no "open sheet: one line of error"
# --time bounds the whole run (docs/training.md, "The time budget"). A 1 mm cube (a
# file in metres read as mm: a units hint, and the planner skips the tools larger than the part,
# so the memory stays bounded) and a bundled sample at --time 5 --res 64 (a result lattice whose
# cost --time covers): their CPU time (user + system, the bound of a shared CI box) stays within
# 2 threads x (5 s + the documented margin of 3 s), their wall time within a loose 60 s, and the
# report has the time of every stage and says what the deadline cut.
cube 1 "$T/one.stl"
timed_plan() { # timed_plan LABEL PART DIR: sets rc, wall, cpu (s) and kb (0 if unknown)
    kb=0
    if [ -x /usr/bin/time ]; then
        /usr/bin/time -f "%e %U %S %M" -o "$T/tv" "$C" plan "$2" -o "$3" --time 5 --res 64 > /dev/null \
            2> "$T/err"
        rc=$?
        tail -n 1 "$T/tv" > "$T/tv1" # after "Command exited with non-zero status N", if any
        read wall us ss kb < "$T/tv1"
    else # the shell's own `times`: the children's user and system time on its second line
        t0=$(date +%s)
        ( "$C" plan "$2" -o "$3" --time 5 --res 64 > /dev/null 2> "$T/err"; echo $? > "$T/rc"; times > "$T/tv" )
        rc=$(cat "$T/rc")
        wall=$(( $(date +%s) - t0 ))
        set -- "$1" $(sed -n 2p "$T/tv" | sed 's/m/ /g; s/s//g')
        us=$(awk -v m="$2" -v s="$3" 'BEGIN { print 60 * m + s }')
        ss=$(awk -v m="$4" -v s="$5" 'BEGIN { print 60 * m + s }')
    fi
    cpu=$(awk -v u="$us" -v s="$ss" 'BEGIN { print u + s }')
    echo "plan.sh: $1, --time 5 --res 64: ${wall} s wall, ${cpu} s CPU (user ${us}), ${kb} KB"
}
check_time() { # check_time LABEL REPORT: the bounds, and the report's account of the deadline
    awk -v c="$cpu" 'BEGIN { exit !(c <= 16) }' || no "$1: ${cpu} s CPU for --time 5 (bound 16)"
    awk -v w="$wall" 'BEGIN { exit !(w < 60) }' || no "$1: ${wall} s wall for --time 5"
    python3 - "$2" "$T/err" <<'PY' || no "$1: the report's time ($(cat "$T/err"))"
import json, sys
t = json.load(open(sys.argv[1]))["time"]
err = open(sys.argv[2]).read()
names = [s["stage"] for s in t["stages"]]
assert names == ["setup", "warm_start", "train", "tail", "holes", "finish", "result_mesh", "metrics", "post", "check", "pictures"], names
assert t["budget_s"] == 5 and t["reserve_s"] > 0 and t["over_s"] >= 0, t
assert abs(sum(s["wall_s"] for s in t["stages"]) - t["wall_s"]) < 0.5, t
# with a budget, training always ends on it, so something is always cut, and said so
assert t["deadline_cut"] and t["train"]["cut"] and t["cut"], t
assert any(c.startswith("training stopped") for c in t["cut"]), t["cut"]
assert t["warm_start"]["cut"] == any(c.startswith("warm start stopped") for c in t["cut"]), t
for c in t["cut"]:
    assert c in err, (c, err)
assert "--time 5: " in err, err
PY
}
timed_plan "1 mm cube" "$T/one.stl" "$T/p1"
[ $rc -eq 0 ] || no "1 mm cube: exit $rc ($(cat "$T/err"))"
grep -q "did you mean --units" "$T/err" || no "1 mm cube: no units hint"
[ -s "$T/p1/one.report.json" ] || no "1 mm cube: no report"
[ "$kb" -lt 2000000 ] || no "1 mm cube: ${kb} KB resident"
check_time "1 mm cube" "$T/p1/one.report.json"
timed_plan "bracket" samples/bracket.stl "$T/pb"
[ $rc -eq 0 ] || no "bracket: exit $rc ($(cat "$T/err"))"
check_time "bracket" "$T/pb/bracket.report.json"
# the dry run of the program written (docs/training.md "The program's dry run"): run, clean
python3 -c 'import json, sys; c = json.load(open(sys.argv[1]))["program_check"]
assert c["run"] and c["errors"] == 0 and "first_error" not in c, c' "$T/pb/bracket.report.json" ||
    no "bracket: the program's dry run"
# with --iters nothing is cut, and the report still has the stages' times
"$C" plan "$T/one.stl" -o "$T/pi" --iters 1 --res 32 --no-post --no-pictures --quiet 2> /dev/null || no "--iters 1: exit $?"
python3 -c 'import json, sys; t = json.load(open(sys.argv[1]))["time"]
assert t["budget_s"] is None and not t["deadline_cut"] and not t["cut"] and len(t["stages"]) == 10, t' \
    "$T/pi/one.report.json" || no "--iters 1: the report's time"
python3 -c 'import json, sys; assert json.load(open(sys.argv[1]))["program_check"] == {"run": False}' \
    "$T/pi/one.report.json" || no "--no-post: a dry run reported"
# -o makes missing parent folders (as mkdir -p); a file in the way is one clear error
"$C" plan "$T/one.stl" -o "$T/new/a/b" --iters 0 --res 32 --no-post --no-pictures --quiet 2> "$T/err" ||
    no "-o new/a/b: exit $? ($(cat "$T/err"))"
[ -s "$T/new/a/b/one.plan.json" ] || no "-o new/a/b: no plan written"
: > "$T/afile"
"$C" plan "$T/one.stl" -o "$T/afile/b" --iters 0 --res 32 --no-post --no-pictures --quiet 2> "$T/err"; rc=$?
[ $rc -eq 3 ] && grep -q "cannot create the output directory" "$T/err" ||
    no "-o through a file: exit $rc ($(cat "$T/err"))"

# tool identity from the planner to the G-code: a 30 x 20 x 36 mm block with a 14 x 4 mm pocket
# 26 mm deep. In the default library T2 (3 mm, stick-out 22) and T12 (3 mm long-reach, neck to
# 30 mm, stick-out 38) have the same diameter; only T12 reaches the floor without its holder
# entering the stock, so the warm start uses T12, the plan records "tool": 12 and the post must
# change to T12 for that operation (matching by radius alone would give T2).
awk 'function q(a, v, u0, u1, w0, w1, s,   i, P, U, W, k, x) { # quad at x_a = v, facing s e_a
        U[1] = u0; W[1] = w0; U[2] = u1; W[2] = w0; U[3] = u1; W[3] = w1; U[4] = u0; W[4] = w1
        for (i = 1; i <= 4; i++) { P[i, a] = v; P[i, (a + 1) % 3] = U[i]; P[i, (a + 2) % 3] = W[i] }
        split(s > 0 ? "1 2 3 1 3 4" : "1 3 2 1 4 3", k, " ")
        for (i = 0; i < 2; i++) {
            printf " facet normal 0 0 0\n  outer loop\n"
            for (x = 1; x <= 3; x++)
                printf "   vertex %g %g %g\n", P[k[3*i+x], 0], P[k[3*i+x], 1], P[k[3*i+x], 2]
            printf "  endloop\n endfacet\n" } }
    function t(x1, y1, x2, y2, x3, y3) {
        printf " facet normal 0 0 1\n  outer loop\n   vertex %g %g 36\n   vertex %g %g 36\n", x1, y1, x2, y2
        printf "   vertex %g %g 36\n  endloop\n endfacet\n", x3, y3 }
    BEGIN { print "solid deep"
        q(0, 0, 0, 20, 0, 36, -1); q(0, 30, 0, 20, 0, 36, 1)      # x faces (u = y, w = z)
        q(1, 0, 0, 36, 0, 30, -1); q(1, 20, 0, 36, 0, 30, 1)      # y faces (u = z, w = x)
        q(2, 0, 0, 30, 0, 20, -1)                                 # bottom (u = x, w = y)
        q(0, 8, 8, 12, 10, 36, 1); q(0, 22, 8, 12, 10, 36, -1)    # the pocket walls face in
        q(1, 8, 10, 36, 8, 22, 1); q(1, 12, 10, 36, 8, 22, -1)
        q(2, 10, 8, 22, 8, 12, 1)                                 # its floor, 26 mm down
        split("0 30 30 0", OX, " "); split("0 0 20 20", OY, " ")  # the top: a ring between
        split("8 22 22 8", IX, " "); split("8 8 12 12", IY, " ")  # the outline and the pocket
        for (i = 1; i <= 4; i++) { j = i % 4 + 1
            t(OX[i], OY[i], OX[j], OY[j], IX[j], IY[j]); t(OX[i], OY[i], IX[j], IY[j], IX[i], IY[i]) }
        print "endsolid deep" }' > "$T/deep.stl"
"$C" plan "$T/deep.stl" -o "$T/pd" --iters 1 --no-drill --no-pictures --quiet 2> "$T/err"; rc=$?
[ $rc -eq 0 ] || no "deep pocket: exit $rc ($(cat "$T/err"))"
grep -q '"tool":[[:space:]]*12,' "$T/pd/deep.plan.json" || no "deep pocket: the plan records no \"tool\": 12"
# the operation comment names the tool and the depth below the stock top: T12, deeper than T2's
# 22 mm stick-out; no tool change to the short T2
awk '/^\(OP [0-9]+ MILL T12 D3.000 Z-/ { z = $6; sub(/^Z/, "", z); if (z + 0 < -22) ok = 1 }
     END { exit !ok }' "$T/pd/deep.nc" || no "deep pocket: no T12 operation below 22 mm in deep.nc"
grep -q "^T12 M6" "$T/pd/deep.nc" || no "deep pocket: deep.nc does not change to T12"
grep -q "^T2 M6" "$T/pd/deep.nc" && no "deep pocket: deep.nc uses the short T2"
# A step of the network's own must raise the IoU to be kept (trainer.c keep_step): on this
# generated bracket (no holes asked for) the untrained drilling decoder's first guess was a
# 6 mm hole at A-5.3 B10.3 that cut nothing the grid saw, kept for not lowering it.
"$C" gen --kind bracket --seed 1 -o "$T/gb.stl" > /dev/null || no "gen bracket"
"$C" plan "$T/gb.stl" -o "$T/pg" --iters 2 --no-holes --no-post --no-pictures --quiet 2> /dev/null ||
    no "bracket --iters 2: exit $?"
python3 -c 'import json, sys
for o in json.load(open(sys.argv[1]))["operations"]:
    r = o["rotation"]
    assert o["type"] != "drill" or (r["theta_x_deg"] % 90 == 0 and r["theta_y_deg"] % 90 == 0), o
' "$T/pg/gb.plan.json" || no "bracket --iters 2: a drill at a compound angle"

# --no-rotation: one orientation for every operation, the hole stage's included (a side part's
# holes open only on its sides: before, they were milled at the trunnion's tilts and a through
# hole's lower end in set-up 2); the program has no second set-up
"$C" gen --kind side --seed 1 -o "$T/side.stl" > /dev/null || no "gen side"
"$C" plan "$T/side.stl" -o "$T/norot" --iters 0 --res 32 --no-finish --no-pictures --quiet \
    --no-rotation 2> "$T/err" || no "plan --no-rotation: $(cat "$T/err")"
python3 - "$T/norot/side.plan.json" <<'PY' || no "--no-rotation: an operation off +Z"
import json, sys
ops = json.load(open(sys.argv[1]))["operations"]
off = [i for i, o in enumerate(ops) if o["rotation"]["theta_x"] or o["rotation"]["theta_y"]]
sys.exit(1 if off or not ops else 0)
PY
[ -s "$T/norot/side.nc" ] || no "--no-rotation: no program"
grep -q "SETUP N=2" "$T/norot/side.nc" && no "--no-rotation: the program has a set-up 2"
[ $fail -eq 0 ] && echo "plan.sh: all passed"
exit $fail
