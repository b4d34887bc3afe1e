#!/bin/sh
# make bench-learn: what the learned variants gain over the warm start alone (issue 14, item 5;
# docs/training.md, "The gain over the warm start"). For every real part of BENCH_LEARN_PARTS
# (../shared/parts, scaled to BENCH_LEARN_SIZE mm along its longest side as bench-real does)
# and every generated part of BENCH_LEARN_GEN ("KIND:SEED ..."), these variants:
#   warm           `plan --iters 0`: the warm start's roughing plan exactly, plus the hole and
#                  finishing stages; no training, so no seed: run once (with --seed 1, and
#                  checked to write the same plan with --seed 2)
#   warm-pt        the same with --paper-tools (the baseline of the pt-* variants; no G-code)
#   and for each budget T of BENCH_LEARN_TIMES and each seed S of BENCH_LEARN_SEEDS:
#   train          `plan --time T --seed S` (warm start + per-part training: the default)
#   pretrained     `plan --time T --seed S --pretrained` (samples/pretrained.ckpt when its tool
#                  set fits; with the default library it does not, and the plan starts from
#                  scratch: the table marks such runs "fallback")
#   pt-train       `plan --time T --seed S --paper-tools` (the only tool set the shipped model
#                  fits, from scratch; no G-code)
#   pt-pretrained  `plan --time T --seed S --paper-tools --pretrained` (fine-tunes the model)
#   paper          `plan --time T --seed S --paper` (the paper's configuration)
# The variants run interleaved (for each part, budget and seed, every variant in turn), one plan
# at a time, so that a change of the machine's load hits all of them alike. Every program is
# simulated (`cncnet sim NAME.nc --plan NAME.plan.json --target part.stl --json`) for its cycle
# time and errors. Prints and writes to $BENCH_LEARN_OUT/table.md: per part and variant the mean
# and spread (max - min) over the seeds of IoU, operations, iterations and cycle time; then per
# budget and variant the mean IoU, the gain over the warm start with its seed-to-seed spread and
# a verdict ("beats warm": gain > spread and >= +0.02 IoU, or cycle time -15 % at equal IoU).
# Exit 1 when a run wrote no report. BENCH_LEARN_REPORT_ONLY=1 runs nothing and prints the
# tables again from $BENCH_LEARN_OUT/rows.tsv. Time: about (number of parts) x (seeds x variants
# x sum of the budgets + 2 minutes): with the defaults (30 real + 11 generated parts, 3 seeds,
# 5 variants, 60 + 300 s) about 63 hours on 2 cores; restrict it with the variables below
# (docs/training.md; the reduced run measured there took 32 minutes for 3 parts at 60 s).
set -eu
B=${B:-build}
C="$B/cncnet"
P=${BENCH_LEARN_PARTS-../shared/parts}  # empty: generated parts only
S=${BENCH_LEARN_SIZE:-100}
TIMES=${BENCH_LEARN_TIMES:-60 300}
SEEDS=${BENCH_LEARN_SEEDS:-1 2 3}
ONLY=${BENCH_LEARN_ONLY:-}
O=${BENCH_LEARN_OUT:-out/bench-learn}
GEN=${BENCH_LEARN_GEN-plate:201 holes:202 pocket:203 slot:204 boss:205 step:206 bracket:207 side:208 mixed:209 chamfer:210 angled:211}
VARIANTS=${BENCH_LEARN_VARIANTS:-train pretrained pt-train pt-pretrained paper}
PA=${BENCH_LEARN_PLAN_ARGS:---no-pictures}  # more `cncnet plan` options for every run
for v in $VARIANTS; do
    case $v in
    train | pretrained | pt-train | pt-pretrained | paper) ;;
    *)
        echo "bench-learn: unknown variant '$v' (train pretrained pt-train pt-pretrained paper)" >&2
        exit 2
        ;;
    esac
done
rows="$O/rows.tsv"
if [ -z "${BENCH_LEARN_REPORT_ONLY:-}" ]; then
mkdir -p "$O/parts"
: > "$rows"
: > "$O/warm-seed.txt"
uptime > "$O/load.txt"
echo "bench-learn: $(cat "$O/load.txt")" >&2

# the parts: real ones scaled, generated ones as made
if [ -n "$P" ] && [ -d "$P" ]; then
    for f in "$P"/*.stl "$P"/*.obj "$P"/*.off "$P"/*.ply; do
        [ -f "$f" ] || continue
        b=$(basename "$f")
        n=${b%.*}
        if [ -n "$ONLY" ] && ! echo "$n" | grep -q -- "$ONLY"; then
            continue
        fi
        if ! "$C" info "$f" --scale-to "$S" -o "$O/parts/$n.stl" > /dev/null 2> "$O/parts/$n.err"; then
            echo "bench-learn: $n: unreadable: $(cat "$O/parts/$n.err")" >&2
            rm -f "$O/parts/$n.stl"
        fi
    done
elif [ -n "$P" ]; then
    echo "bench-learn: no parts folder $P (set BENCH_LEARN_PARTS; empty for generated parts only)" >&2
fi
for g in $GEN; do
    k=${g%%:*}
    s=${g#*:}
    n="$k-$s"
    if [ -n "$ONLY" ] && ! echo "$n" | grep -q -- "$ONLY"; then
        continue
    fi
    "$C" gen --kind "$k" --seed "$s" -o "$O/parts/$n.stl" > /dev/null
done

# one run: variant, budget ("-" for the warm starts), seed, directory, then plan's options
run() {
    v=$1 t=$2 sd=$3 d=$4
    shift 4
    mkdir -p "$d"
    rm -f "$d/$n.report.json" "$d/$n.nc" "$d/$n.sim.json"
    # shellcheck disable=SC2086 # PA is a list of options
    # not --quiet: the log then says whether the pretrained model was loaded
    "$C" plan "$part" -o "$d" $PA "$@" > "$d/$n.plan.log" 2>&1 || true
    if [ -f "$d/$n.nc" ]; then
        "$C" sim "$d/$n.nc" --plan "$d/$n.plan.json" --target "$part" --json \
            > "$d/$n.sim.json" 2> "$d/$n.sim.log" || true
    fi
    printf '%s\t%s\t%s\t%s\t%s\n' "$n" "$v" "$t" "$sd" "$d" >> "$rows"
}

for part in "$O"/parts/*.stl; do
    [ -f "$part" ] || continue
    n=$(basename "$part" .stl)
    echo "bench-learn: $n ($(uptime | sed 's/.*load/load/'))" >&2
    run warm - 1 "$O/warm" --iters 0 --seed 1
    # the warm start does not depend on the seed: check it on this part
    # shellcheck disable=SC2086 # PA is a list of options
    "$C" plan "$part" -o "$O/warm-seed2" --quiet --no-post $PA --iters 0 --seed 2 > /dev/null 2>&1 || true
    if cmp -s "$O/warm/$n.plan.json" "$O/warm-seed2/$n.plan.json"; then
        echo "$n same" >> "$O/warm-seed.txt"
    else
        echo "$n DIFFERENT" >> "$O/warm-seed.txt"
    fi
    case " $VARIANTS " in
    *" pt-"*) run warm-pt - 1 "$O/warm-pt" --iters 0 --seed 1 --paper-tools ;;
    esac
    for t in $TIMES; do
        for sd in $SEEDS; do
            for v in $VARIANTS; do
                d="$O/$v/t$t/s$sd"
                case $v in
                train) run "$v" "$t" "$sd" "$d" --time "$t" --seed "$sd" ;;
                pretrained) run "$v" "$t" "$sd" "$d" --time "$t" --seed "$sd" --pretrained ;;
                pt-train) run "$v" "$t" "$sd" "$d" --time "$t" --seed "$sd" --paper-tools ;;
                pt-pretrained) run "$v" "$t" "$sd" "$d" --time "$t" --seed "$sd" --paper-tools --pretrained ;;
                paper) run "$v" "$t" "$sd" "$d" --time "$t" --seed "$sd" --paper ;;
                esac
            done
        done
    done
done
uptime >> "$O/load.txt"
fi  # BENCH_LEARN_REPORT_ONLY

python3 - "$rows" "$O/table.md" "$O/load.txt" "$O/warm-seed.txt" <<'PY'
import json, os, sys

rows = [l.rstrip("\n").split("\t") for l in open(sys.argv[1]) if l.strip()]

def load(p):
    try:
        return json.load(open(p))
    except Exception:
        return None

runs = {}   # (part, variant, T) -> list of run dicts
parts = []
failed = 0
for n, v, t, sd, d in rows:
    if n not in parts:
        parts.append(n)
    r = load(os.path.join(d, n + ".report.json"))
    s = load(os.path.join(d, n + ".sim.json"))
    log = ""
    try:
        log = open(os.path.join(d, n + ".plan.log")).read()
    except OSError:
        pass
    if r is None:
        failed += 1
    run = dict(seed=int(sd), ok=r is not None,
               iou=r["iou"] if r else None, ops=r["ops"] if r else None,
               iters=r["iters"] if r else None,
               wall=(r.get("time") or {}).get("wall_s") if r else None,
               cycle=s["cycle_time_s"] if s else None,
               simiou=s["iou_vs_target"] if s else None,
               errors=s["errors"] if s else None,
               gouge=s["gouge_mm3"] if s else None,
               fallback="not used" in log and "starting from scratch" in log,
               loaded="starting from the pretrained model" in log)
    runs.setdefault((n, v, t), []).append(run)

variants = []
for n, v, t, sd, d in rows:
    if v not in variants:
        variants.append(v)
times = sorted({t for n, v, t, sd, d in rows if t != "-"}, key=int)

out = []
def emit(line=""):
    print(line)
    out.append(line)

def mean(xs):
    return sum(xs) / len(xs) if xs else None

def spread(xs):
    return max(xs) - min(xs) if xs else None

def fmt(m, sp, f):
    if m is None:
        return "n/a"
    return (f % m) + ("" if sp is None or sp == 0 else (" ± " + f.replace("+", "") % sp))

load_lines = [l.strip() for l in open(sys.argv[3]) if l.strip()]
emit("Load (`uptime`) at the start and the end: " + " / ".join(
    l[l.find("load average"):] if "load average" in l else l for l in load_lines))
try:
    ws = [l.split() for l in open(sys.argv[4]) if l.strip()]
    emit("`--iters 0` with --seed 1 and --seed 2 wrote the same plan on %d of %d parts%s" % (
        sum(1 for w in ws if w[1] == "same"), len(ws),
        "" if all(w[1] == "same" for w in ws) else
        " (different: " + ", ".join(w[0] for w in ws if w[1] != "same") + ")"))
except OSError:
    pass
emit()

def warm_of(n, pt):
    w = runs.get((n, "warm-pt" if pt else "warm", "-"))
    return w[0] if w and w[0]["ok"] else None

for t in times:
    emit("### %s s: per part (mean ± spread = max − min over the seeds)" % t)
    emit()
    emit("IoU: NAME.report.json (the plan carved at --res, against the part: docs/metrics.md); "
         "program's IoU: `cncnet sim --target`'s iou_vs_target (the G-code machined on the "
         "simulator's grid); wall s: the run's own (report.json time.wall_s).")
    emit()
    emit("| part | variant | runs | IoU | Δ IoU vs warm | program's IoU (sim) | ops | iterations | wall s | cycle s | Δ cycle vs warm | sim errors | note |")
    emit("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n in parts:
        for v in variants:
            key = (n, v, "-" if v.startswith("warm") else t)
            R = runs.get(key)
            if not R:
                continue
            ok = [r for r in R if r["ok"]]
            note = []
            if v.startswith("warm"):
                note.append("no training: seed-independent, 1 run")
            nops = sum(1 for r in ok if r["ops"] == 0)
            if nops:
                note.append("%d/%d runs with no operation (the stock)" % (nops, len(ok)))
            if len(ok) < len(R):
                note.append("%d failed" % (len(R) - len(ok)))
            fb = sum(r["fallback"] for r in ok)
            if fb:
                note.append("fallback: model not used, from scratch (%d/%d)" % (fb, len(ok)))
            if v.endswith("pretrained") and sum(r["loaded"] for r in ok):
                note.append("model loaded (%d/%d)" % (sum(r["loaded"] for r in ok), len(ok)))
            if not ok:
                emit("| %s | %s | %d | failed | | | | | | | | | %s |" % (n, v, len(R), "; ".join(note)))
                continue
            iou = [r["iou"] for r in ok]
            w = warm_of(n, False)
            d = [x - w["iou"] for x in iou] if w else []
            its = [r["iters"] for r in ok]
            cyc = [r["cycle"] for r in ok if r["cycle"] is not None]
            dc = ""
            if cyc and w and w["cycle"] and v != "warm":
                dcs = [100 * (c / w["cycle"] - 1) for c in cyc]
                dc = fmt(mean(dcs), spread(dcs), "%+.1f") + " %"
            err = [r["errors"] for r in ok if r["errors"] is not None]
            walls = [r["wall"] for r in ok if r["wall"] is not None]
            si = [r["simiou"] for r in ok if r["simiou"] is not None]
            emit("| %s | %s | %d | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
                n, v, len(ok), fmt(mean(iou), spread(iou), "%.4f"),
                fmt(mean(d), None, "%+.4f") if d and not v == "warm" else "",
                fmt(mean(si), spread(si), "%.4f") if si else "",
                fmt(mean([r["ops"] for r in ok]), spread([r["ops"] for r in ok]), "%.1f"),
                ("%d" % its[0]) if min(its) == max(its) else "%d–%d" % (min(its), max(its)),
                fmt(mean(walls), None, "%.0f") if walls else "",
                (fmt(mean(cyc), spread(cyc), "%.0f") + ("" if len(cyc) == len(ok) else
                 " (%d of %d runs; the others no program)" % (len(cyc), len(ok)))) if cyc else
                "n/a (paper tools: no G-code)" if "-pt" in v or v.startswith("pt-") else
                "n/a (no program)",
                dc, "%d" % sum(err) if err else "", "; ".join(note)))
    emit()

    emit("### %s s: per variant, over the parts" % t)
    emit()
    emit("Gain = mean over the parts of (the part's mean IoU over the seeds − its warm start's); "
         "spread = max − min over the seeds of the seed's mean gain over the parts (the largest spread of one part's IoU over the seeds is shown beside it). "
         "\"beats warm\": gain > spread and ≥ +0.02, or cycle time −15 % or more (beyond its "
         "spread) at equal IoU (gain ≥ −max(spread, 0.005)). The pt-* variants use the paper's "
         "normalised tools: their own baseline is warm-pt.")
    emit()
    emit("| variant | parts | mean IoU | warm's mean IoU (same parts) | gain vs warm ± seed spread | largest per-part IoU spread | Δ cycle vs warm ± seed spread | runs with sim errors | verdict vs warm | gain vs warm-pt ± spread | verdict vs warm-pt |")
    emit("|---|---|---|---|---|---|---|---|---|---|---|")

    def gain(v, pt):
        per_part = {}
        pspread = {}
        per_seed = {}
        cyc_seed = {}
        for n in parts:
            R = [r for r in runs.get((n, v, "-" if v.startswith("warm") else t), []) if r["ok"]]
            w = warm_of(n, pt)
            if not R or not w:
                continue
            per_part[n] = mean([r["iou"] for r in R]) - w["iou"]
            pspread[n] = spread([r["iou"] for r in R])
            for r in R:
                per_seed.setdefault(r["seed"], []).append(r["iou"] - w["iou"])
                if r["cycle"] is not None and w["cycle"]:
                    cyc_seed.setdefault(r["seed"], []).append(100 * (r["cycle"] / w["cycle"] - 1))
        if not per_part:
            return None
        g = mean(list(per_part.values()))
        sp = spread([mean(x) for x in per_seed.values()])
        cs = [mean(x) for x in cyc_seed.values()]
        return dict(parts=list(per_part), gain=g, spread=sp, pspread=max(pspread.values()),
                    cycle=mean(cs) if cs else None, cspread=spread(cs) if cs else None)

    EPS = 5e-5  # below the 4 decimals printed: no gain, no loss

    def verdict(G):
        if G is None:
            return "—"
        g, sp = G["gain"], G["spread"]
        if g > sp and g >= 0.02:
            return "**beats warm**"
        if (G["cycle"] is not None and G["cycle"] <= -15 and -G["cycle"] > G["cspread"]
                and g >= -max(sp, 0.005)):
            return "**beats warm** (cycle time)"
        if abs(g) < EPS:
            return "does not beat warm: equal to it"
        if g < -sp:
            return "does not beat warm: below it"
        if g > sp:
            return "does not beat warm: gain > spread but < +0.02"
        return "does not beat warm: within the seed spread"

    for v in variants:
        if v.startswith("warm"):
            continue
        R = [r for n in parts for r in runs.get((n, v, t), []) if r["ok"]]
        if not R:
            continue
        G = gain(v, False)
        Gp = gain(v, True) if v.startswith("pt-") else None
        wm = mean([warm_of(n, False)["iou"] for n in G["parts"]]) if G else None
        pm = [mean([r["iou"] for r in runs[(n, v, t)] if r["ok"]]) for n in parts
              if any(r["ok"] for r in runs.get((n, v, t), []))]
        sims = [r for r in R if r["errors"] is not None]
        emit("| %s | %d | %.4f | %s | %s | %s | %s | %s | %s | %s | %s |" % (
            v, len(G["parts"]) if G else 0, mean(pm),
            "%.4f" % wm if wm is not None else "",
            ("%+.4f ± %.4f" % (G["gain"], G["spread"])) if G else "",
            ("%.4f" % G["pspread"]) if G else "",
            ("%+.1f %% ± %.1f" % (G["cycle"], G["cspread"])) if G and G["cycle"] is not None else "n/a",
            ("%d of %d" % (sum(1 for r in sims if r["errors"] > 0), len(sims))) if sims else "n/a",
            verdict(G),
            ("%+.4f ± %.4f" % (Gp["gain"], Gp["spread"])) if Gp else "",
            verdict(Gp).replace("warm", "warm-pt") if Gp else ""))
    emit()
if failed:
    emit("%d runs wrote no report (see their NAME.plan.log)" % failed)
open(sys.argv[2], "w").write("\n".join(out) + "\n")
sys.exit(1 if failed else 0)
PY
