# Compares our motion (cncnet post --motion: "TRAVERSE|FEED x y z a b", "ARC x y z a b cx cy dir")
# with rs274's canon output (STRAIGHT_TRAVERSE / STRAIGHT_FEED / ARC_FEED(end1, end2, ctr1, ctr2,
# rot, axis_end, a, b, c): in G17 end1/end2 = X/Y, axis_end = Z, rot +1 = G3, -1 = G2). For arcs
# the centre (within tol) and the direction must agree too. Moves that end where the previous one
# ended (within the tolerance) are dropped on both sides (rs274 prints a canned cycle's first traverse even in place).
# usage: awk -v tol=T -v atol=TA -f rs274-motion.awk ours.mot prog.canon (exit 1 on a difference)
# tol: lengths (XYZ), atol: angles (A, B; printed with their own decimals).
FNR == NR { n1++; k1[n1] = $1; for (i = 2; i <= 6; i++) v1[n1, i] = $i; if ($1 == "ARC") { c1[n1, 1] = $7; c1[n1, 2] = $8; r1[n1] = $9 } next }
/STRAIGHT_TRAVERSE|STRAIGHT_FEED|ARC_FEED/ {
    line = $0
    kind = (line ~ /TRAVERSE/) ? "TRAVERSE" : (line ~ /ARC_FEED/ ? "ARC" : "FEED")
    sub(/^[^(]*\(/, "", line); sub(/\).*$/, "", line); gsub(/,/, " ", line)
    split(line, f, " ")
    n2++; k2[n2] = kind
    if (kind == "ARC") {
        v2[n2, 2] = f[1]; v2[n2, 3] = f[2]; v2[n2, 4] = f[6]; v2[n2, 5] = f[7]; v2[n2, 6] = f[8]
        c2[n2, 1] = f[3]; c2[n2, 2] = f[4]; r2[n2] = f[5]
    } else for (i = 2; i <= 6; i++) v2[n2, i] = f[i - 1]
}
END {
    # a move within the tolerance of the previous kept end point is "in place"
    m1 = 0
    for (i = 1; i <= n1; i++) {
        if (m1 > 0) { same = 1; for (j = 2; j <= 6; j++) { d = v1[i, j] - V1[m1, j]; if (d < 0) d = -d; if (d > (j <= 4 ? tol : atol)) same = 0 } if (same) continue }
        m1++; K1[m1] = k1[i]; for (j = 2; j <= 6; j++) V1[m1, j] = v1[i, j]
        if (k1[i] == "ARC") { C1[m1, 1] = c1[i, 1]; C1[m1, 2] = c1[i, 2]; R1[m1] = r1[i] }
    }
    m2 = 0
    for (i = 1; i <= n2; i++) {
        if (m2 > 0) { same = 1; for (j = 2; j <= 6; j++) { d = v2[i, j] - V2[m2, j]; if (d < 0) d = -d; if (d > (j <= 4 ? tol : atol)) same = 0 } if (same) continue }
        m2++; K2[m2] = k2[i]; for (j = 2; j <= 6; j++) V2[m2, j] = v2[i, j]
        if (k2[i] == "ARC") { C2[m2, 1] = c2[i, 1]; C2[m2, 2] = c2[i, 2]; R2[m2] = r2[i] }
    }
    bad = 0
    if (m1 != m2) { printf "motion count differs: ours %d, rs274 %d\n", m1, m2; bad = 1 }
    m = m1 < m2 ? m1 : m2; worst = 0
    for (i = 1; i <= m && !bad; i++) {
        if (K1[i] != K2[i]) { printf "move %d: ours %s, rs274 %s\n", i, K1[i], K2[i]; bad = 1; break }
        if (K1[i] == "ARC") {
            n_arc++
            if (R1[i] + 0 != R2[i] + 0) { printf "move %d: arc direction ours %s, rs274 %s\n", i, R1[i], R2[i]; bad = 1; break }
            for (j = 1; j <= 2; j++) {
                d = C1[i, j] - C2[i, j]; if (d < 0) d = -d; if (d > worst) worst = d
                if (d > tol) { printf "move %d: arc centre %d ours %s, rs274 %s\n", i, j, C1[i, j], C2[i, j]; bad = 1 }
            }
            if (bad) break
        }
        for (j = 2; j <= 6; j++) {
            d = V1[i, j] - V2[i, j]; if (d < 0) d = -d; if (j <= 4 && d > worst) worst = d
            if (j > 4 && d > aworst) aworst = d
            if (d > (j <= 4 ? tol : atol)) { printf "move %d axis %d: ours %s, rs274 %s\n", i, j - 1, V1[i, j], V2[i, j]; bad = 1; break }
        }
    }
    printf "%d moves (%d arcs) compared, worst difference %.6f (tolerance %s), angles %.6f (%s)\n", m, n_arc, worst, tol, aworst, atol
    exit bad
}
