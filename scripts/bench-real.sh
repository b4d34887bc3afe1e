#!/bin/sh
# make bench-real: cncnet on real third-party CAD parts (docs/bench-real.md). For every mesh in
# BENCH_REAL_PARTS (../shared/parts), scaled to BENCH_REAL_SIZE mm (100) along its longest side
# (`cncnet info --scale-to`; the parts come in mm, inches, unit boxes and CAD units alike, so one
# stated size makes them comparable and keeps them inside the default vise and travel):
#   - the warm start alone (`cncnet plan --iters 1`: the corrector is zero at its first
#     iteration, so this is the classical roughing plan as decoded);
#   - `cncnet plan` with the defaults (and BENCH_REAL_PLAN_ARGS) for each budget in
#     BENCH_REAL_TIMES ("60 300" seconds);
#   - `cncnet sim` of its program against the part (errors, gouges, cycle time, tool changes);
#   - `cncnet eval --left` of its result against the part: IoU/F1/CD/NC, the stock-alone IoU,
#     the six-direction reachability bound, material left (max, 95th percentile) and where the
#     missing volume is (floors, walls, angled, narrow, corners, undercuts; docs/metrics.md).
# Prints one row per part and budget and each budget's means, and writes them to
# $BENCH_REAL_OUT/table.md. Exit 1 when any program has a simulator error or gouge.
# About (1 + sum of the budgets) x 30 parts plus ~30 s a part: 3.5 hours with the defaults.
set -eu
B=${B:-build}
C="$B/cncnet"
P=${BENCH_REAL_PARTS:-../shared/parts}
S=${BENCH_REAL_SIZE:-100}
TIMES=${BENCH_REAL_TIMES:-60 300}
O=${BENCH_REAL_OUT:-out/bench-real}
ONLY=${BENCH_REAL_ONLY:-}
TD=${BENCH_REAL_TOOL_D:-2}  # the default library's smallest mill: narrower gaps count as "narrow"
PA=${BENCH_REAL_PLAN_ARGS:-}  # more `cncnet plan` options for the timed runs (e.g. --no-holes)
if [ ! -d "$P" ]; then
    echo "bench-real: no parts folder $P (set BENCH_REAL_PARTS)" >&2
    exit 2
fi
mkdir -p "$O/parts" "$O/warm"
rows="$O/rows.tsv"
: > "$rows"
for f in "$P"/*.stl "$P"/*.obj "$P"/*.off "$P"/*.ply; do
    [ -f "$f" ] || continue
    b=$(basename "$f")
    n=${b%.*}
    if [ -n "$ONLY" ] && ! echo "$n" | grep -q -- "$ONLY"; then
        continue
    fi
    part="$O/parts/$n.stl"
    if ! "$C" info "$f" --scale-to "$S" -o "$part" > /dev/null 2> "$O/parts/$n.err"; then
        echo "bench-real: $n: unreadable: $(cat "$O/parts/$n.err")" >&2
        printf '%s\t%s\t%s\n' "$n" unreadable "$O/parts" >> "$rows"
        continue
    fi
    echo "bench-real: $n" >&2
    "$C" plan "$part" -o "$O/warm" --iters 1 --quiet --no-post > /dev/null 2>&1 || true
    for t in warm $TIMES; do
        if [ "$t" = warm ]; then
            d="$O/warm"
        else
            d="$O/t$t"
            mkdir -p "$d"
            # shellcheck disable=SC2086 # PA is a list of options
            "$C" plan "$part" -o "$d" --time "$t" --quiet $PA > "$d/$n.plan.log" 2>&1 || true
            "$C" sim "$d/$n.nc" --plan "$d/$n.plan.json" --target "$part" --json \
                > "$d/$n.sim.json" 2> "$d/$n.sim.log" || true
        fi
        if [ -f "$d/$n.result.stl" ]; then
            "$C" eval "$part" "$d/$n.result.stl" --left --tool-d "$TD" --json > "$d/$n.eval.json" 2> /dev/null || true
        fi
        printf '%s\t%s\t%s\n' "$n" "$t" "$d" >> "$rows"
    done
done
python3 - "$rows" "$O/table.md" <<'PY'
import json, os, sys

rows = [l.rstrip("\n").split("\t") for l in open(sys.argv[1]) if l.strip()]

def load(p):
    try:
        return json.load(open(p))
    except Exception:
        return None

CLASSES = ["floors", "walls", "angled", "narrow", "corners", "undercuts"]
warm = {}
table = {}
unreadable = [n for n, t, d in rows if t == "unreadable"]
rows = [r for r in rows if r[1] != "unreadable"]
for n, t, d in rows:
    e = load(os.path.join(d, n + ".eval.json"))
    if t == "warm":
        warm[n] = e["iou"] if e else None
        continue
    s = load(os.path.join(d, n + ".sim.json"))
    r = load(os.path.join(d, n + ".report.json"))
    setups = 1
    try:
        setups += sum(1 for l in open(os.path.join(d, n + ".nc")) if "(CNCNET SETUP N=" in l)
    except OSError:
        setups = None
    table.setdefault(t, []).append((n, e, s, r, setups))

out = []
def emit(line=""):
    print(line)
    out.append(line)

bad = 0
for t in sorted(table, key=int):
    emit("### %s s" % t)
    emit()
    emit("| part | IoU | F1 | CD | NC | stock | bound | warm | ops | set-ups | tool chg | cycle s | errors | gouge mm³ | left max mm | left p95 mm | " + " | ".join(c + " %" for c in CLASSES) + " | holes made |")
    emit("|" + "---|" * (17 + len(CLASSES)))
    acc = {}
    for n, e, s, r, setups in table[t]:
        if not e or not s or not r:
            emit("| %s | failed: %s |" % (n, "no result" if not e else "no program or report"))
            bad += 1
            continue
        L = e["left"]
        left = L["left_mm3"] or 1e-12
        errs = s["errors"]
        bad += errs > 0 or s["gouge_mm3"] > 0
        w = warm.get(n)
        vals = dict(iou=e["iou"], f1=e["f1"], cd=e["cd"], nc=e["nc"], stock=L["stock_iou"],
                    bound=L["bound_iou"], warm=w if w is not None else float("nan"),
                    ops=r["ops"], setups=setups or 0, tc=s["tool_changes"],
                    cycle=s["cycle_time_s"], errors=errs, gouge=s["gouge_mm3"],
                    lmax=L["left_max_mm"], p95=L["left_p95_mm"])
        for k, v in vals.items():
            acc.setdefault(k, []).append(v)
        H = r.get("holes")
        holes = "%d/%d" % (H["drilled"] + H["milled"], H["found"]) if H else "—"
        emit("| %s | %.4f | %.4f | %.3f | %.4f | %.4f | %.4f | %.4f | %d | %d | %d | %.0f | %d | %.1f | %.2f | %.2f | %s | %s |" % (
            n, vals["iou"], vals["f1"], vals["cd"], vals["nc"], vals["stock"], vals["bound"],
            vals["warm"], vals["ops"], vals["setups"], vals["tc"], vals["cycle"], errs,
            vals["gouge"], vals["lmax"], vals["p95"],
            " | ".join("%.0f" % (100 * L["where_mm3"][c] / left) for c in CLASSES), holes))
    if acc:
        m = {k: sum(v) / len(v) for k, v in acc.items()}
        emit("| **mean (%d)** | %.4f | %.4f | %.3f | %.4f | %.4f | %.4f | %.4f | %.1f | %.1f | %.1f | %.0f | %d | %.1f | %.2f | %.2f |" % (
            len(acc["iou"]), m["iou"], m["f1"], m["cd"], m["nc"], m["stock"], m["bound"],
            m["warm"], m["ops"], m["setups"], m["tc"], m["cycle"], sum(acc["errors"]),
            m["gouge"], m["lmax"], m["p95"]))
    emit()
if unreadable:
    emit("Unreadable (`cncnet info` refused them): " + ", ".join(unreadable))
    bad += len(unreadable)
open(sys.argv[2], "w").write("\n".join(out) + "\n")
sys.exit(1 if bad else 0)
PY
