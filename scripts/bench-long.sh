#!/bin/sh
# make bench-long: the training stage's quality table. For every bundled
# sample and 10 generated parts that were never used to tune anything (cncnet gen seeds 101-110:
# one per kind and a second mixed part), cncnet plan for BENCH_LONG_TIME seconds (120) each in
# three configurations:
#   default     zero-shot, warm start (the default of cncnet plan), the default tool library
#   paper       zero-shot, --paper (the network alone from its random initialisation), same tools
#   finetuned   warm start from a model pretrained by cncnet train on generated parts (seeds
#               1001-1003 of every kind, BENCH_LONG_PRETRAIN seconds, 900), whose tool set is the
#               paper's normalised one
# and prints IoU / F1 / CD x1000 / NC at 256^3 against the part, the best training-grid IoU
# after 1 and 2 minutes, operations and iterations, then each configuration's means, next to
# the paper's figures. About 95 minutes on 2 cores with the defaults.
set -eu
B=${B:-build}
C="$B/cncnet"
T=${BENCH_LONG_TIME:-120}
PT=${BENCH_LONG_PRETRAIN:-900}
O=${BENCH_LONG_OUT:-out/bench-long}
CFGS=${BENCH_LONG_CONFIGS:-default paper finetuned}
mkdir -p "$O/parts" "$O/corpus"
i=101
for k in plate holes pocket slot boss step bracket side mixed mixed; do
    "$C" gen --kind $k --seed $i -o "$O/parts/$k-$i.stl" > /dev/null
    i=$((i + 1))
done
cp samples/*.stl "$O/parts/"
CK=${BENCH_LONG_MODEL:-$O/pretrained.ckpt}
if [ ! -f "$CK" ] && echo "$CFGS" | grep -q finetuned; then
    for k in plate holes pocket slot boss step bracket side mixed; do
        for s in 1001 1002 1003; do
            "$C" gen --kind $k --seed $s -o "$O/corpus/$k-$s.stl" > /dev/null
        done
    done
    echo "pretraining on $(ls "$O/corpus" | wc -l) generated parts for $PT s ..."
    "$C" train "$O/corpus" -o "$CK" --iters 100000000 --time "$PT" --quiet
fi
printf '%-12s %-10s %7s %7s %7s %7s %7s %7s %4s %5s\n' part config iou f1 cd nc 1min 2min ops iters
for p in "$O"/parts/*.stl; do
    n=$(basename "$p" .stl)
    for cfg in $CFGS; do
        case $cfg in
        default) extra="" ;;
        paper) extra="--paper" ;;
        finetuned) extra="--model $CK" ;;
        esac
        # shellcheck disable=SC2086
        "$C" plan "$p" -o "$O/$cfg" --time "$T" --quiet --no-post $extra > /dev/null 2>&1
        python3 - "$O/$cfg/$n.report.json" "$O/$cfg/$n.curve.csv" "$n" "$cfg" <<'PY'
import csv, json, sys
r = json.load(open(sys.argv[1]))
best = {60: 0.0, 120: 0.0}
for row in csv.DictReader(open(sys.argv[2])):
    for lim in best:
        if float(row["seconds"]) <= lim:
            best[lim] = max(best[lim], float(row["best_iou"]))
print("%-12s %-10s %7.4f %7.4f %7.3f %7.4f %7.3f %7.3f %4d %5d" % (sys.argv[3], sys.argv[4], r["iou"], r["f1"], r["cd"], r["nc"], best[60], best[120], r["ops"], r["iters"]))
PY
    done
done | tee "$O/table-$(echo $CFGS | tr ' ' '-').txt"
python3 - "$O"/table-*.txt <<'PY'
import sys
rows = [l.split() for f in sys.argv[1:] for l in open(f)]
print("\nmeans (256^3 IoU, F1, CD x1000, NC):")
for cfg in ("default", "paper", "finetuned"):
    r = [x for x in rows if x[1] == cfg]
    if r:
        m = [sum(float(x[k]) for x in r) / len(r) for k in (2, 3, 4, 5)]
        ok = sum(float(x[2]) >= 0.90 for x in r)
        print("%-10s %7.4f %7.4f %7.3f %7.4f   IoU >= 0.90 on %d of %d" % (cfg, m[0], m[1], m[2], m[3], ok, len(r)))
print("paper, Table 1 (pretrained + fine-tuned, ABC): 0.824 0.901 0.509 0.893; Table 3 (zero-shot): 0.780 0.878 1.127 0.870")
PY
