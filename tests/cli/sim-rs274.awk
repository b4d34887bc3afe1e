# Compares `cncnet sim --motion` (TRAVERSE|FEED x y z a b; ARC e1 e2 c1 c2 rot axis a b) with
# rs274's canonical calls (STRAIGHT_TRAVERSE, STRAIGHT_FEED, ARC_FEED), move by move, in program
# units. usage: awk -v tol=1e-4 -f sim-rs274.awk ours.mot prog.canon  (exit 1 on a difference)
FILENAME == ARGV[1] {
    n1++; k1[n1] = $1; c1[n1] = NF - 1; for (i = 2; i <= NF; i++) v1[n1, i - 1] = $i; next
}
/STRAIGHT_TRAVERSE\(|STRAIGHT_FEED\(|ARC_FEED\(/ {
    line = $0
    kind = (line ~ /STRAIGHT_TRAVERSE/) ? "TRAVERSE" : (line ~ /ARC_FEED/ ? "ARC" : "FEED")
    sub(/^[^(]*\(/, "", line); sub(/\)[^)]*$/, "", line); gsub(/,/, " ", line)
    nf = split(line, f, " ")
    n2++; k2[n2] = kind
    if (kind == "ARC") { c2[n2] = 8; for (i = 1; i <= 8; i++) v2[n2, i] = f[i] }
    else { c2[n2] = 5; for (i = 1; i <= 5; i++) v2[n2, i] = f[i] }
}
END {
    bad = 0; worst = 0
    if (n1 != n2) { printf "motion count differs: ours %d, rs274 %d\n", n1, n2; bad = 1 }
    m = n1 < n2 ? n1 : n2
    for (i = 1; i <= m && !bad; i++) {
        if (k1[i] != k2[i]) { printf "move %d: ours %s, rs274 %s\n", i, k1[i], k2[i]; bad = 1; break }
        for (j = 1; j <= c2[i]; j++) {
            d = v1[i, j] - v2[i, j]; if (d < 0) d = -d
            if (d > worst) worst = d
            if (d > tol) { printf "move %d (%s) value %d: ours %s, rs274 %s\n", i, k1[i], j, v1[i, j], v2[i, j]; bad = 1; break }
        }
    }
    printf "%d moves compared, worst difference %.6f (tolerance %s)\n", m, worst, tol
    exit bad
}
