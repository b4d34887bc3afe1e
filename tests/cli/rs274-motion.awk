# Compares our motion (cncnet post --motion: "TRAVERSE|FEED x y z a b") with rs274's canon
# output (STRAIGHT_TRAVERSE / STRAIGHT_FEED / ARC_FEED). Moves that end where the previous one
# ended (within the tolerance) are dropped on both sides (rs274 prints a canned cycle's first traverse even in place).
# usage: awk -v tol=T -v atol=TA -f rs274-motion.awk ours.mot prog.canon (exit 1 on a difference)
# tol: lengths (XYZ), atol: angles (A, B; printed with their own decimals).
FNR == NR { n1++; k1[n1] = $1; for (i = 2; i <= 6; i++) v1[n1, i] = $i; next }
/STRAIGHT_TRAVERSE|STRAIGHT_FEED|ARC_FEED/ {
    line = $0
    kind = (line ~ /TRAVERSE/) ? "TRAVERSE" : (line ~ /ARC_FEED/ ? "ARC" : "FEED")
    sub(/^[^(]*\(/, "", line); sub(/\).*$/, "", line); gsub(/,/, " ", line)
    split(line, f, " ")
    n2++; k2[n2] = kind; for (i = 2; i <= 6; i++) v2[n2, i] = f[i - 1]
}
END {
    # a move within the tolerance of the previous kept end point is "in place"
    m1 = 0
    for (i = 1; i <= n1; i++) {
        if (m1 > 0) { same = 1; for (j = 2; j <= 6; j++) { d = v1[i, j] - V1[m1, j]; if (d < 0) d = -d; if (d > (j <= 4 ? tol : atol)) same = 0 } if (same) continue }
        m1++; K1[m1] = k1[i]; for (j = 2; j <= 6; j++) V1[m1, j] = v1[i, j]
    }
    m2 = 0
    for (i = 1; i <= n2; i++) {
        if (m2 > 0) { same = 1; for (j = 2; j <= 6; j++) { d = v2[i, j] - V2[m2, j]; if (d < 0) d = -d; if (d > (j <= 4 ? tol : atol)) same = 0 } if (same) continue }
        m2++; K2[m2] = k2[i]; for (j = 2; j <= 6; j++) V2[m2, j] = v2[i, j]
    }
    bad = 0
    if (m1 != m2) { printf "motion count differs: ours %d, rs274 %d\n", m1, m2; bad = 1 }
    m = m1 < m2 ? m1 : m2; worst = 0
    for (i = 1; i <= m && !bad; i++) {
        if (K1[i] != K2[i]) { printf "move %d: ours %s, rs274 %s\n", i, K1[i], K2[i]; bad = 1; break }
        for (j = 2; j <= 6; j++) {
            d = V1[i, j] - V2[i, j]; if (d < 0) d = -d; if (j <= 4 && d > worst) worst = d
            if (j > 4 && d > aworst) aworst = d
            if (d > (j <= 4 ? tol : atol)) { printf "move %d axis %d: ours %s, rs274 %s\n", i, j - 1, V1[i, j], V2[i, j]; bad = 1; break }
        }
    }
    printf "%d moves compared, worst difference %.6f (tolerance %s), angles %.6f (%s)\n", m, worst, tol, aworst, atol
    exit bad
}
