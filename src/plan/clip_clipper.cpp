// clip_clipper.cpp — the thin Clipper (Debian libpolyclipping, Angus Johnson's Clipper 6.4)
// adapter behind clip.h: polygon union and round offset for the finishing planner.
//
// Everything is caught at the extern "C" boundary: no C++ exception may unwind into C.

#include "clip.h"

extern "C" {
#include "util/cnc_error.h"
}

#include <polyclipping/clipper.hpp>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>

namespace {

using ClipperLib::IntPoint;
using ClipperLib::Path;
using ClipperLib::Paths;

bool to_paths(const clip_paths_t *p, bool force_ccw, Paths &out)
{
    if (!p)
        return true;
    size_t k = 0;
    for (int i = 0; i < p->n; i++) {
        Path path;
        path.reserve((size_t)p->len[i]);
        for (int j = 0; j < p->len[i]; j++, k++) {
            double x = p->xy[2 * k], y = p->xy[2 * k + 1];
            if (!(std::fabs(x) <= CLIP_MAX_COORD && std::fabs(y) <= CLIP_MAX_COORD))
                return false;
            path.push_back(IntPoint((ClipperLib::cInt)std::llround(x * CLIP_SCALE),
                                    (ClipperLib::cInt)std::llround(y * CLIP_SCALE)));
        }
        if (path.size() < 3)
            continue;
        if (force_ccw && !ClipperLib::Orientation(path))
            ClipperLib::ReversePath(path);
        out.push_back(std::move(path));
    }
    return true;
}

int from_paths(const Paths &in, clip_paths_t *out)
{
    size_t tot = 0;
    int n = 0;
    for (const Path &p : in)
        if (p.size() >= 3) {
            tot += p.size();
            n++;
        }
    out->n = 0;
    out->len = (int *)calloc((size_t)n + 1, sizeof(int));
    out->xy = (double *)calloc(2 * tot + 2, sizeof(double));
    if (!out->len || !out->xy) {
        clip_paths_free(out);
        return CNC_ENOMEM;
    }
    size_t k = 0;
    for (const Path &p : in) {
        if (p.size() < 3)
            continue;
        out->len[out->n++] = (int)p.size();
        for (const IntPoint &q : p) {
            out->xy[2 * k] = (double)q.X / CLIP_SCALE;
            out->xy[2 * k + 1] = (double)q.Y / CLIP_SCALE;
            k++;
        }
    }
    return 0;
}

} // namespace

extern "C" void clip_paths_free(clip_paths_t *p)
{
    if (!p)
        return;
    free(p->len);
    free(p->xy);
    p->len = nullptr;
    p->xy = nullptr;
    p->n = 0;
}

extern "C" int clip_union(const clip_paths_t *a, const clip_paths_t *b, clip_paths_t *out)
{
    memset(out, 0, sizeof *out);
    try {
        Paths pa, sol;
        if (!to_paths(a, false, pa) || !to_paths(b, true, pa))
            return cnc_error_set(CNC_EINVAL, "clip: a coordinate is beyond +-%g", CLIP_MAX_COORD);
        ClipperLib::Clipper c;
        c.AddPaths(pa, ClipperLib::ptSubject, true);
        if (!c.Execute(ClipperLib::ctUnion, sol, ClipperLib::pftNonZero, ClipperLib::pftNonZero))
            return cnc_error_set(CNC_EINVAL, "clip: the union failed");
        return from_paths(sol, out);
    } catch (const std::bad_alloc &) {
        return CNC_ENOMEM;
    } catch (const std::exception &e) {
        return cnc_error_set(CNC_EINVAL, "clip: %s", e.what());
    } catch (...) {
        return cnc_error_set(CNC_EINVAL, "clip: the union failed");
    }
}

extern "C" int clip_offset(const clip_paths_t *in, double delta, double arc_tol, clip_paths_t *out)
{
    memset(out, 0, sizeof *out);
    if (!(delta > 0 && delta < CLIP_MAX_COORD && arc_tol > 0 && arc_tol < delta))
        return cnc_error_set(CNC_EINVAL, "clip: offset %g (arc tolerance %g) out of range", delta,
                             arc_tol);
    try {
        Paths pa, sol;
        if (!to_paths(in, false, pa))
            return cnc_error_set(CNC_EINVAL, "clip: a coordinate is beyond +-%g", CLIP_MAX_COORD);
        ClipperLib::ClipperOffset co(2.0, arc_tol * CLIP_SCALE);
        co.AddPaths(pa, ClipperLib::jtRound, ClipperLib::etClosedPolygon);
        co.Execute(sol, delta * CLIP_SCALE);
        return from_paths(sol, out);
    } catch (const std::bad_alloc &) {
        return CNC_ENOMEM;
    } catch (const std::exception &e) {
        return cnc_error_set(CNC_EINVAL, "clip: %s", e.what());
    } catch (...) {
        return cnc_error_set(CNC_EINVAL, "clip: the offset failed");
    }
}
