#!/bin/sh
# make bench-cam: cncnet against the classical CAM, FreeCAD 0.20's Path workbench (docs/bench-cam.md).
# For every mesh in BENCH_CAM_PARTS (a list of files; default: five plates and blocks of
# ../shared/parts), scaled to BENCH_CAM_SIZE mm (100) along its longest side as bench-real does:
#   (a) FreeCAD: scripts/freecad-path.py (Adaptive clearing with its finishing profile, band by
#       band from the top, and Drilling of the vertical round holes with the library drill of
#       their diameter; the tools and feeds of posts/default.tools; stock = the part's bounding
#       box; work zero = the stock's top centre; the linuxcnc post);
#   (b) `cncnet plan --time T --no-rotation`: the top side only, as FreeCAD;
#   (c) `cncnet plan --time T`: the default 3+2 set-ups;
# each program simulated by `cncnet sim --target PART --tools posts/default.tools --json -o
# MACHINED` (FreeCAD's with `--stock X,Y,Z`, cncnet's with `--plan`) and the machined part
# compared with the part by `cncnet eval --left`. Prints one row per part and program and
# writes them to $BENCH_CAM_OUT/table.md. Exit 1 when a cncnet program is missing; a part
# FreeCAD cannot take (mesh to solid failed or over FCP_CONVERT_S) is skipped with its reason.
# About 2 T + 2 minutes a part: 25 minutes for five parts at T = 60.
set -eu
B=${B:-build}
C="$B/cncnet"
SHARED=${BENCH_CAM_SHARED:-../shared/parts}
PARTS=${BENCH_CAM_PARTS:-"$SHARED/freecad_test_geomop_shape-cut.stl $SHARED/cgal_P.off $SHARED/cgal_cross.off $SHARED/nist_ctc_01_asme1_rd.stl $SHARED/nist_ftc_08_asme1_rc.stl"}
S=${BENCH_CAM_SIZE:-100}
T=${BENCH_CAM_TIME:-60}
O=${BENCH_CAM_OUT:-out/bench-cam}
ONLY=${BENCH_CAM_ONLY:-}
TOOLS=${BENCH_CAM_TOOLS:-posts/default.tools}
FT=${BENCH_CAM_FC_TIMEOUT:-900}   # seconds for FreeCAD's whole run on one part
TD=${BENCH_CAM_TOOL_D:-2}         # the library's smallest mill: narrower gaps count as "narrow"
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
export FCP_TOOLS="$TOOLS"
if ! command -v freecadcmd > /dev/null 2>&1; then
    scripts/install-deps.sh freecad
fi
if ! command -v freecadcmd > /dev/null 2>&1; then
    echo "bench-cam: freecadcmd not found after installing freecad" >&2
    exit 2
fi
mkdir -p "$O/parts" "$O/freecad" "$O/top" "$O/3p2"
rows="$O/rows.tsv"
: > "$rows"
for f in $PARTS; do
    if [ ! -f "$f" ]; then
        echo "bench-cam: no part $f (set BENCH_CAM_PARTS)" >&2
        exit 2
    fi
    b=$(basename "$f")
    n=${b%.*}
    if [ -n "$ONLY" ] && ! echo "$n" | grep -q -- "$ONLY"; then
        continue
    fi
    part="$O/parts/$n.stl"
    if ! "$C" info "$f" --scale-to "$S" -o "$part" > /dev/null 2> "$O/parts/$n.err"; then
        echo "bench-cam: $n: unreadable: $(cat "$O/parts/$n.err")" >&2
        continue
    fi
    echo "bench-cam: $n: FreeCAD" >&2
    d="$O/freecad"
    rm -f "$d/$n.nc" "$d/$n.nc.json"
    # freecadcmd writes progress bars to stdout: the log keeps them, the driver's lines go to stderr
    if FCP_PART="$part" FCP_OUT="$d/$n.nc" timeout "$FT" \
        freecadcmd -c "exec(open('scripts/freecad-path.py').read())" > "$d/$n.log" 2>&1 \
        && [ -f "$d/$n.nc" ] && [ -f "$d/$n.nc.json" ]; then
        stock=$(python3 -c "import json,sys; print(','.join('%.4f' % v for v in json.load(open(sys.argv[1]))['stock']))" "$d/$n.nc.json")
        "$C" sim "$d/$n.nc" --stock "$stock" --target "$d/$n.nc.work.stl" --tools "$TOOLS" --json \
            -o "$d/$n.result.stl" > "$d/$n.sim.json" 2> "$d/$n.sim.log" || true
        "$C" eval "$d/$n.nc.work.stl" "$d/$n.result.stl" --left --tool-d "$TD" --json \
            > "$d/$n.eval.json" 2> /dev/null || true
        printf '%s\t%s\t%s\n' "$n" freecad "$d" >> "$rows"
    else
        # the driver's own reason, else the last line of a Python traceback, else the time-out
        # (progress bars share the log's lines: grep -o)
        why=$(grep -o 'freecad-path: skipped: .*' "$d/$n.log" | tail -1 | sed 's/^freecad-path: skipped: [^ ]*: //')
        [ -n "$why" ] || why=$(grep -o "<class '.*" "$d/$n.log" | tail -1)
        [ -n "$why" ] || why="no program within $FT s, see $d/$n.log"
        echo "bench-cam: $n: FreeCAD skipped: $why" >&2
        printf '%s\t%s\t%s\t%s\n' "$n" freecad "$d" "$why" >> "$rows"
    fi
    for k in top 3p2; do
        d="$O/$k"
        a=""
        [ "$k" = top ] && a=--no-rotation
        echo "bench-cam: $n: cncnet $k" >&2
        # shellcheck disable=SC2086 # a is one option or none
        "$C" plan "$part" -o "$d" --time "$T" --quiet --no-pictures $a > "$d/$n.plan.log" 2>&1 || true
        if [ -f "$d/$n.nc" ]; then
            "$C" sim "$d/$n.nc" --plan "$d/$n.plan.json" --target "$part" --tools "$TOOLS" --json \
                -o "$d/$n.sim.stl" > "$d/$n.sim.json" 2> "$d/$n.sim.log" || true
            "$C" eval "$part" "$d/$n.sim.stl" --left --tool-d "$TD" --json \
                > "$d/$n.eval.json" 2> /dev/null || true
        fi
        printf '%s\t%s\t%s\n' "$n" "$k" "$d" >> "$rows"
    done
done
python3 - "$rows" "$O/table.md" "$T" <<'PY'
import json, os, sys

rows = [l.rstrip("\n").split("\t") for l in open(sys.argv[1]) if l.strip()]
NAME = {"freecad": "FreeCAD Path (3-axis)", "top": "cncnet top side only", "3p2": "cncnet 3+2"}


def load(p):
    try:
        return json.load(open(p))
    except Exception:
        return None


out = []


def emit(line=""):
    print(line)
    out.append(line)


bad = 0
emit("cncnet at --time %s s; every program simulated by `cncnet sim` against the part." % sys.argv[3])
emit()
emit("| part | program | cycle s | cutting s | air % | plunges | tool chg | removed mm³ | removed % | IoU | left max mm | left p95 mm | gouge mm³ | errors | error kinds | warnings | holes |")
emit("|" + "---|" * 17)
for r in rows:
    n, k, d = r[:3]
    if len(r) > 3:
        emit("| %s | %s | skipped: %s |" % (n, NAME[k], r[3].replace("|", "/")))
        continue
    s = load(os.path.join(d, n + ".sim.json"))
    e = load(os.path.join(d, n + ".eval.json"))
    if not s or not e:
        emit("| %s | %s | failed: %s |" % (n, NAME[k], "no program" if not s else "no machined part"))
        bad += k != "freecad"
        continue
    L = e["left"]
    need = L["stock_mm3"] - L["part_mm3"]
    if k == "freecad":
        j = load(os.path.join(d, n + ".nc.json")) or {}
        holes = "%s/%s drilled" % (j.get("holes_drilled", "?"), j.get("holes_found", "?"))
    else:
        rep = load(os.path.join(d, n + ".report.json")) or {}
        H = rep.get("holes")
        holes = "%d/%d made" % (H["drilled"] + H["milled"], H["found"]) if H else "—"
    kinds = sorted({f["kind"] for f in s["findings"] if f["level"] == "error"})
    emit("| %s | %s | %.0f | %.0f | %.1f | %d | %d | %.0f | %.1f | %.4f | %.2f | %.2f | %.1f | %d | %s | %d | %s |" % (
        n, NAME[k], s["cycle_time_s"], s["time_s"]["cutting"], 100 * s["air_fraction"],
        s["plunges"], s["tool_changes"], s["removed_mm3"], 100 * s["removed_mm3"] / need if need > 0 else 0,
        s["iou_vs_target"], L["left_max_mm"], L["left_p95_mm"], s["gouge_mm3"], s["errors"],
        ", ".join(kinds) or "—", s["warnings"], holes))
open(sys.argv[2], "w").write("\n".join(out) + "\n")
sys.exit(1 if bad else 0)
PY
