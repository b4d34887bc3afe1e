/* gen_tri.c — ear-clipping triangulation of a planar polygon with holes.
 *
 * Holes are joined to the outer boundary by bridges (D. Eberly, "Triangulation by Ear Clipping",
 * 2008, §3), which turns the polygon with holes into one weakly simple polygon whose bridge
 * vertices appear twice; that polygon is then ear-clipped (the walk follows mapbox/earcut).
 * Nothing is ever added or dropped: the generator relies on every loop edge appearing in the
 * output exactly once, which is what makes its meshes watertight.
 */
#include "gen/gen_internal.h"

#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    double x, y;
    int key;  /* mesh vertex (equal keys = same point) */
    int id;   /* position in the caller's xy array */
    int prev, next;
} tnode_t;

/* Twice the signed area of (a, b, c): > 0 when counter-clockwise. */
static double area2(const tnode_t *a, const tnode_t *b, const tnode_t *c)
{
    return (b->x - a->x) * (c->y - a->y) - (b->y - a->y) * (c->x - a->x);
}

static double loop_area2(const double *xy, int s, int e)
{
    double a = 0;
    for (int i = s; i < e; i++) {
        int j = (i + 1 < e) ? i + 1 : s;
        a += xy[2 * i] * xy[2 * j + 1] - xy[2 * j] * xy[2 * i + 1];
    }
    return a;
}

/* p inside or on the boundary of triangle (a, b, c), any orientation. */
static int in_triangle(const tnode_t *a, const tnode_t *b, const tnode_t *c, const tnode_t *p)
{
    double d1 = area2(a, b, p), d2 = area2(b, c, p), d3 = area2(c, a, p);
    int neg = (d1 < 0) || (d2 < 0) || (d3 < 0);
    int pos = (d1 > 0) || (d2 > 0) || (d3 > 0);
    return !(neg && pos);
}

/* Link nodes s..e-1 into a ring in the wanted orientation (ccw != 0: counter-clockwise). */
static void link_loop(tnode_t *nd, const double *xy, const int *key, int s, int e, int ccw)
{
    int forward = (loop_area2(xy, s, e) > 0) == (ccw != 0);
    int n = e - s;
    for (int i = 0; i < n; i++) {
        tnode_t *p = &nd[s + i];
        p->x = xy[2 * (s + i)];
        p->y = xy[2 * (s + i) + 1];
        p->key = key[s + i];
        p->id = s + i;
        int nx = s + (i + 1) % n, pv = s + (i + n - 1) % n;
        p->next = forward ? nx : pv;
        p->prev = forward ? pv : nx;
    }
}

/* Is the direction from node a towards point (qx, qy) strictly inside the polygon's interior
 * wedge at a? Needed to pick the right copy of a vertex that appears twice after a bridge. */
static int locally_inside(const tnode_t *nd, int a, double qx, double qy)
{
    const tnode_t *p = &nd[nd[a].prev], *v = &nd[a], *n = &nd[nd[a].next];
    double e1x = n->x - v->x, e1y = n->y - v->y; /* outgoing edge */
    double e2x = p->x - v->x, e2y = p->y - v->y; /* incoming edge, reversed */
    double dx = qx - v->x, dy = qy - v->y;
    /* Angles measured counter-clockwise from the outgoing edge; the interior (left of every
     * edge of a CCW boundary) is the sweep from e1 to e2. */
    double ad = atan2(e1x * dy - e1y * dx, e1x * dx + e1y * dy);
    double a2 = atan2(e1x * e2y - e1y * e2x, e1x * e2x + e1y * e2y);
    if (ad < 0)
        ad += 2 * M_PI;
    if (a2 <= 0)
        a2 += 2 * M_PI;
    return ad > 0 && ad < a2;
}

/* Join the hole whose rightmost node is m to the ring that contains node `outer`. */
static int bridge_hole(tnode_t *nd, int *n_nodes, int outer, int m)
{
    const double mx = nd[m].x, my = nd[m].y;
    /* Cast a ray from m towards +x; the first boundary edge it meets goes upward (the interior
     * is on the left of every edge). Half-open in y so a vertex on the ray counts once. */
    int e = -1;
    double best = INFINITY;
    int p = outer;
    do {
        const tnode_t *a = &nd[p], *b = &nd[a->next];
        if (a->y <= my && b->y > my) {
            double x = a->x + (my - a->y) * (b->x - a->x) / (b->y - a->y);
            if (x >= mx && x < best) {
                best = x;
                e = p;
            }
        }
        p = nd[p].next;
    } while (p != outer);
    if (e < 0)
        return cnc_error_set(CNC_EINTERNAL, "gen: triangulation: a hole is not inside its face");

    tnode_t ip = {best, my, -1, -1, 0, 0};
    int cand = (nd[e].x > nd[nd[e].next].x) ? e : nd[e].next;
    if (nd[e].y == my && nd[e].x == best)
        cand = e;
    /* A reflex vertex inside triangle (m, I, cand) would hide cand from m: take instead the one
     * making the smallest angle with the ray (Eberly §3). */
    double best_tan = INFINITY, best_d = INFINITY;
    int chosen = cand;
    if (!(nd[cand].x == best && nd[cand].y == my)) {
        p = outer;
        do {
            const tnode_t *r = &nd[p];
            if (r->key != nd[cand].key && r->x > mx &&
                area2(&nd[r->prev], r, &nd[r->next]) < 0 &&
                in_triangle(&nd[m], &ip, &nd[cand], r)) {
                double t = fabs(r->y - my) / (r->x - mx);
                double d = (r->x - mx) * (r->x - mx) + (r->y - my) * (r->y - my);
                if (t < best_tan || (t == best_tan && d < best_d)) {
                    best_tan = t;
                    best_d = d;
                    chosen = p;
                }
            }
            p = nd[p].next;
        } while (p != outer);
    }
    /* The chosen vertex may appear more than once (an earlier bridge): use the copy whose
     * interior wedge contains the direction to m. */
    int pick = -1;
    p = outer;
    do {
        if (nd[p].key == nd[chosen].key && locally_inside(nd, p, mx, my)) {
            pick = p;
            break;
        }
        p = nd[p].next;
    } while (p != outer);
    if (pick < 0)
        pick = chosen;

    /* Splice: pick -> m -> (hole ring) -> m' -> pick' -> pick.next */
    int m2 = (*n_nodes)++, p2 = (*n_nodes)++;
    nd[m2] = nd[m];
    nd[p2] = nd[pick];
    int mp = nd[m].prev, pn = nd[pick].next;
    nd[pick].next = m;
    nd[m].prev = pick;
    nd[mp].next = m2;
    nd[m2].prev = mp;
    nd[m2].next = p2;
    nd[p2].prev = m2;
    nd[p2].next = pn;
    nd[pn].prev = p2;
    return 0;
}

/* p strictly inside triangle (a, b, c), any orientation. */
static int in_triangle_strict(const tnode_t *a, const tnode_t *b, const tnode_t *c,
                              const tnode_t *p)
{
    double d1 = area2(a, b, p), d2 = area2(b, c, p), d3 = area2(c, a, p);
    return (d1 > 0 && d2 > 0 && d3 > 0) || (d1 < 0 && d2 < 0 && d3 < 0);
}

/* An ear: convex at b, and no other vertex (other than copies of a, b, c) in the triangle
 * (on its boundary counts as in, unless level 2). At level 0 the ear must also not be a
 * sliver: twice its area over its longest edge squared (height / base) at least SLIVER. */
#define SLIVER 1e-4
static int is_ear(const tnode_t *nd, int b, int level)
{
    int ia = nd[b].prev, ic = nd[b].next;
    const tnode_t *A = &nd[ia], *B = &nd[b], *C = &nd[ic];
    double ar = area2(A, B, C);
    if (ar <= 0)
        return 0;
    if (level == 0) {
        double l1 = (B->x - A->x) * (B->x - A->x) + (B->y - A->y) * (B->y - A->y);
        double l2 = (C->x - B->x) * (C->x - B->x) + (C->y - B->y) * (C->y - B->y);
        double l3 = (A->x - C->x) * (A->x - C->x) + (A->y - C->y) * (A->y - C->y);
        if (ar < SLIVER * fmax(l1, fmax(l2, l3)))
            return 0;
    }
    for (int q = C->next; q != ia; q = nd[q].next) {
        const tnode_t *P = &nd[q];
        if (P->key == A->key || P->key == B->key || P->key == C->key)
            continue;
        if (level == 2 ? in_triangle_strict(A, B, C, P) : in_triangle(A, B, C, P))
            return 0;
    }
    return 1;
}

typedef struct {
    int k, rx;
    double x, y;
} hole_t;

static int cmp_hole(const void *a, const void *b)
{
    const hole_t *p = a, *q = b;
    if (p->x != q->x)
        return p->x < q->x ? 1 : -1; /* rightmost first (Eberly) */
    if (p->y != q->y)
        return p->y < q->y ? -1 : 1;
    return p->k - q->k;
}

typedef struct {
    int lo, hi; /* keys, lo < hi */
    int t, e;   /* triangle and its edge (from corner e to e + 1) */
} tedge_t;

static int cmp_tedge(const void *a, const void *b)
{
    const tedge_t *p = a, *q = b;
    if (p->lo != q->lo)
        return p->lo < q->lo ? -1 : 1;
    if (p->hi != q->hi)
        return p->hi < q->hi ? -1 : 1;
    return p->t - q->t;
}

static double xy_area2(const double *xy, int a, int b, int c)
{
    return (xy[2 * b] - xy[2 * a]) * (xy[2 * c + 1] - xy[2 * a + 1]) -
           (xy[2 * b + 1] - xy[2 * a + 1]) * (xy[2 * c] - xy[2 * a]);
}

/* > 0 when d lies inside the circumcircle of the counter-clockwise triangle (a, b, c), with a
 * relative dead band so cocircular points (every outline is a regular polygon) never flip back
 * and forth. */
static int in_circle(const double *xy, int a, int b, int c, int d)
{
    double ax = xy[2 * a] - xy[2 * d], ay = xy[2 * a + 1] - xy[2 * d + 1];
    double bx = xy[2 * b] - xy[2 * d], by = xy[2 * b + 1] - xy[2 * d + 1];
    double cx = xy[2 * c] - xy[2 * d], cy = xy[2 * c + 1] - xy[2 * d + 1];
    double a2 = ax * ax + ay * ay, b2 = bx * bx + by * by, c2 = cx * cx + cy * cy;
    double t1 = a2 * (bx * cy - cx * by), t2 = b2 * (cx * ay - ax * cy),
           t3 = c2 * (ax * by - bx * ay);
    return t1 + t2 + t3 > 1e-9 * (fabs(t1) + fabs(t2) + fabs(t3));
}

/* Lawson flips to the constrained Delaunay triangulation: ear clipping gives a valid but often
 * sliver-ridden triangulation; flipping every interior diagonal whose opposite corner lies in
 * the other triangle's circumcircle maximises the smallest angle. Loop edges (used by one
 * triangle) are never flipped, so the face keeps exactly its boundary. Diagonals are matched
 * by key, so the two sides of a hole bridge, made of copies of the same vertices, pair up. */
static int delaunay_flip(const double *xy, const int *key, int *tri, int nt)
{
    tedge_t *e = cnc_calloc((size_t)nt * 3, sizeof *e);
    unsigned char *touched = cnc_calloc((size_t)nt, 1);
    if (!e || !touched) {
        free(e);
        free(touched);
        return CNC_ENOMEM;
    }
    for (int pass = 0; pass < 200; pass++) {
        int n = 0, flips = 0;
        for (int t = 0; t < nt; t++)
            for (int k = 0; k < 3; k++) {
                int a = key[tri[3 * t + k]], b = key[tri[3 * t + (k + 1) % 3]];
                e[n++] = (tedge_t){a < b ? a : b, a < b ? b : a, t, k};
            }
        qsort(e, (size_t)n, sizeof *e, cmp_tedge);
        memset(touched, 0, (size_t)nt);
        for (int i = 0; i + 1 < n; i++) {
            if (e[i].lo != e[i + 1].lo || e[i].hi != e[i + 1].hi)
                continue;
            int t1 = e[i].t, t2 = e[i + 1].t;
            if (t1 == t2 || touched[t1] || touched[t2])
                continue;
            /* t1 = (a, b, c) with the shared edge a-b; t2 has it as b-a, opposite corner d. */
            int *T1 = tri + 3 * t1, *T2 = tri + 3 * t2, k1 = e[i].e, k2 = e[i + 1].e;
            int a = T1[k1], b = T1[(k1 + 1) % 3], c = T1[(k1 + 2) % 3], d = T2[(k2 + 2) % 3];
            if (key[c] == key[d] || !in_circle(xy, a, b, c, d))
                continue;
            /* The quad a d b c must be strictly convex for the flip to stay inside it. */
            if (xy_area2(xy, c, a, d) <= 0 || xy_area2(xy, d, b, c) <= 0)
                continue;
            T1[0] = c, T1[1] = a, T1[2] = d;
            T2[0] = d, T2[1] = b, T2[2] = c;
            touched[t1] = touched[t2] = 1;
            flips++;
        }
        if (!flips)
            break;
    }
    free(e);
    free(touched);
    return 0;
}

int gen_tri_polygon(const double *xy, const int *key, const int *start, int n_loops, int *tri)
{
    int n = start[n_loops];
    if (n_loops < 1 || start[1] - start[0] < 3)
        return cnc_error_set(CNC_EINTERNAL, "gen: triangulation: outer loop has < 3 points");
    tnode_t *nd = cnc_calloc((size_t)n + 2 * (size_t)n_loops, sizeof *nd);
    hole_t *holes = cnc_calloc((size_t)n_loops, sizeof *holes);
    if (!nd || !holes) {
        free(nd);
        free(holes);
        return CNC_ENOMEM;
    }
    int rc = 0, n_nodes = n, n_tri = 0;
    link_loop(nd, xy, key, start[0], start[1], 1);
    int nh = 0;
    for (int k = 1; k < n_loops; k++) {
        if (start[k + 1] - start[k] < 3) {
            rc = cnc_error_set(CNC_EINTERNAL, "gen: triangulation: a hole has < 3 points");
            goto done;
        }
        link_loop(nd, xy, key, start[k], start[k + 1], 0);
        int r = start[k];
        for (int i = start[k] + 1; i < start[k + 1]; i++)
            if (nd[i].x > nd[r].x || (nd[i].x == nd[r].x && nd[i].y < nd[r].y))
                r = i;
        holes[nh++] = (hole_t){k, r, nd[r].x, nd[r].y};
    }
    qsort(holes, (size_t)nh, sizeof *holes, cmp_hole);
    for (int h = 0; h < nh; h++)
        if ((rc = bridge_hole(nd, &n_nodes, start[0], holes[h].rx)) < 0)
            goto done;

    /* Ear clipping. After an ear is cut the walk skips ahead one vertex, which spreads the cuts
     * around the polygon and gives fewer slivers (as earcut does). A lap that finds no ear
     * lowers the bar one level: first slivers become acceptable, then (only possible with
     * rounding on near-degenerate input) points on an ear's boundary stop blocking it. */
    int remaining = n_nodes, cur = start[0], stop = cur, level = 0;
    while (remaining > 3) {
        int a = nd[cur].prev, c = nd[cur].next;
        if (is_ear(nd, cur, level)) {
            tri[3 * n_tri] = nd[a].id;
            tri[3 * n_tri + 1] = nd[cur].id;
            tri[3 * n_tri + 2] = nd[c].id;
            n_tri++;
            nd[a].next = c;
            nd[c].prev = a;
            remaining--;
            cur = nd[c].next;
            stop = cur;
            level = 0;
            continue;
        }
        cur = c;
        if (cur == stop && ++level > 2) {
            rc = cnc_error_set(CNC_EINTERNAL, "gen: triangulation: no ear left (%d points)",
                               remaining);
            goto done;
        }
    }
    {
        int a = nd[cur].prev, c = nd[cur].next;
        if (area2(&nd[a], &nd[cur], &nd[c]) <= 0) {
            rc = cnc_error_set(CNC_EINTERNAL, "gen: triangulation: degenerate last triangle");
            goto done;
        }
        tri[3 * n_tri] = nd[a].id;
        tri[3 * n_tri + 1] = nd[cur].id;
        tri[3 * n_tri + 2] = nd[c].id;
        n_tri++;
    }
    rc = delaunay_flip(xy, key, tri, n_tri);
    if (rc == 0)
        rc = n_tri;
done:
    free(nd);
    free(holes);
    return rc;
}
