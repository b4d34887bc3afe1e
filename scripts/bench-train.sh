#!/bin/sh
# make bench-train: the training stage's quality against time: for every bundled
# sample, `cncnet plan` for 10 minutes in the default configuration (warm start) and in the
# paper's (--paper), and the best training-grid IoU reached after 1, 2, 5 and 10 minutes, read
# from the training curve; then the 256^3 IoU of the final plan. About 100 minutes on 2 cores.
set -eu
B=${B:-build}
C="$B/cncnet"
T=${BENCH_TRAIN_TIME:-600}
O=${BENCH_TRAIN_OUT:-out/bench-train}
mkdir -p "$O"
printf '%-10s %-10s %7s %7s %7s %7s %9s\n' sample config 1min 2min 5min 10min iou256
for s in samples/*.stl; do
    n=$(basename "$s" .stl)
    for cfg in default paper; do
        extra=""
        [ "$cfg" = paper ] && extra="--paper"
        "$C" plan "$s" -o "$O/$cfg" --time "$T" --quiet --no-post $extra > /dev/null
        awk -F, -v n="$n" -v c="$cfg" -v rep="$(sed -n 's/.*"iou":[[:space:]]*\([0-9.]*\).*/\1/p' "$O/$cfg/$n.report.json")" '
            NR > 1 { for (k = 1; k <= 4; k++) if ($2 <= lim[k]) best[k] = $12 }
            BEGIN { lim[1] = 60; lim[2] = 120; lim[3] = 300; lim[4] = 600 }
            END { printf "%-10s %-10s %7.3f %7.3f %7.3f %7.3f %9.4f\n", n, c, best[1], best[2], best[3], best[4], rep }' \
            "$O/$cfg/$n.curve.csv"
    done
done
