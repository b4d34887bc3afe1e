/* clip.h — the thin Clipper adapter behind plan/finish.h (src/plan/clip_clipper.cpp): union and
 * round offset of polygons in the plane, in normalised units. Not a public header: only the
 * finishing planner uses it.
 *
 * A set of closed polygons is stored as n rings, ring i having len[i] points, the points of all
 * rings concatenated in xy ((sum len, 2) doubles). Coordinates go to Clipper's integers at
 * CLIP_SCALE per normalised unit (1e-8 of the part's diagonal: far below any tolerance here),
 * and must lie within +-CLIP_MAX_COORD. */
#ifndef CLIP_H
#define CLIP_H

#ifdef __cplusplus
extern "C" {
#endif

#define CLIP_SCALE 1e8
#define CLIP_MAX_COORD 10.0

typedef struct {
    int n;        /* rings */
    int *len;     /* points of each ring */
    double *xy;   /* all points, ring after ring */
} clip_paths_t;

void clip_paths_free(clip_paths_t *p);
/* out = the union (non-zero winding) of the rings of a and b (b may be NULL). Rings of any
 * orientation may be given: each ring of b is taken counter-clockwise (a filled polygon), those
 * of a as they are (a previous result: outer rings counter-clockwise, holes clockwise). The result
 * has outer rings counter-clockwise and holes clockwise. */
int clip_union(const clip_paths_t *a, const clip_paths_t *b, clip_paths_t *out);
/* out = in grown by delta (> 0) with round joins whose chords stay within arc_tol of the true
 * arcs (inside them): the Minkowski sum with a disk of radius delta, to arc_tol. */
int clip_offset(const clip_paths_t *in, double delta, double arc_tol, clip_paths_t *out);

#ifdef __cplusplus
}
#endif

#endif
