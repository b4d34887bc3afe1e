#!/bin/sh
# make bench-kinds: "every bundled sample and every generated kind, planned with defaults and
# simulated, give 0 errors". For every kind of `cncnet gen --list` (seed 1) and every
# samples/*.stl: `cncnet plan` with the default options but a time budget
# (BENCH_KINDS_TIME, default 60 s), then `cncnet sim PROG.nc --plan PLAN --target PART --json`
# with the default machine (vise) and tools; prints part, IoU (the simulated part against the
# target), simulator errors, gouges (findings of kind "gouge") and cycle time. Exits 1 when any
# part gives an error or a gouge, or a stage fails. tests/cli/kinds_sim.sh is the fast version
# (one iteration, small grids) that `make test` runs. PLAN_OPTS replaces the plan options (the fast
# test passes its small grids through it). NOPROG_OK=1: a part with no program is listed,
# not a failure.
set -u
B=${B:-build}
C="$B/cncnet"
TIME=${BENCH_KINDS_TIME:-60}
O=${BENCH_KINDS_OUT:-out/bench-kinds}
PLAN_OPTS=${PLAN_OPTS:---time $TIME}
SIM_OPTS=${SIM_OPTS:-}
mkdir -p "$O"
# a number from the sim's JSON report (cJSON prints `"key":<TAB>value`)
num() { sed -n "s/^[[:space:]]*\"$1\":[[:space:]]*\([-0-9.eE+]*\),*\$/\1/p" "$2" | head -n 1; }
bad=0
printf '%-16s %8s %7s %7s %10s\n' part iou errors gouges cycle_min
parts=""
for k in $("$C" gen --list | awk '{ print $1 }'); do
    "$C" gen --kind "$k" --seed 1 -o "$O/$k.stl" > /dev/null || { echo "gen $k failed"; bad=1; continue; }
    parts="$parts $O/$k.stl"
done
# KINDS_ONLY=1 (the fast test): the generated kinds only
[ "${KINDS_ONLY:-0}" = 1 ] || for s in samples/*.stl; do parts="$parts $s"; done
for p in $parts; do
    n=$(basename "$p" .stl)
    # a bundled sample shares its name with a kind (samples/plate.stl, kind plate): its own
    # row and folder
    label=$n
    case "$p" in samples/*) label="samples/$n" ;; esac
    d="$O/$(echo "$label" | tr / -)"
    # shellcheck disable=SC2086 # the option lists are word lists
    # --no-check: the simulator below runs the program in full (the plan's own dry run would do
    # the same work once more). Exit 1 with a program written (a dry run asked for in PLAN_OPTS
    # found errors) goes on to it as well.
    "$C" plan "$p" -o "$d" --no-check $PLAN_OPTS --quiet > "$d.plan.log" 2>&1
    prc=$?
    if [ $prc -ne 0 ] && ! { [ $prc -eq 1 ] && grep -q "the dry run finds" "$d.plan.log"; }; then
        printf '%-16s plan failed: %s\n' "$label" "$(tail -n 1 "$d.plan.log")"; bad=1; continue
    fi
    # No program: the planner found no operation that improves on the bare stock. A failure of
    # the claim here (nothing was machined); the fast test (NOPROG_OK=1, one iteration) lists
    # it and goes on.
    if [ ! -f "$d/$n.nc" ]; then
        printf '%-16s no program: %s\n' "$label" "$(tail -n 1 "$d.plan.log" | sed 's/.*: no operation/no operation/')"
        [ "${NOPROG_OK:-0}" = 1 ] || bad=1
        continue
    fi
    # shellcheck disable=SC2086
    "$C" sim "$d/$n.nc" --plan "$d/$n.plan.json" --target "$p" --json $SIM_OPTS > "$d.sim.json" 2> "$d.sim.err"
    rc=$?
    # 0: clean, 1: findings (counted below); anything else is a failure of the run itself
    if [ $rc -gt 1 ]; then
        printf '%-16s sim failed (%d): %s\n' "$label" $rc "$(tail -n 1 "$d.sim.err")"; bad=1; continue
    fi
    iou=$(num iou_vs_target "$d.sim.json")
    err=$(num errors "$d.sim.json")
    cyc=$(num cycle_time_s "$d.sim.json")
    gouge=$(grep -c '"kind":[[:space:]]*"gouge"' "$d.sim.json")
    printf '%-16s %8.4f %7d %7d %10.2f\n' "$label" "${iou:-0}" "${err:-0}" "$gouge" "$(echo "${cyc:-0}" | awk '{print $1 / 60}')"
    if [ "${err:-1}" != 0 ] || [ "$gouge" != 0 ]; then
        bad=1
        grep '"kind":' "$d.sim.json" | sort | uniq -c | sed "s|^|    $label: |"
    fi
done
exit $bad
