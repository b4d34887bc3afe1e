// mesh_decimate.cpp — error-bounded simplification on OpenMesh's TriMesh (include/mesh_decimate.h).
//
// mesh_t -> TriMesh (double precision) -> passes of halfedge collapses under a plane-quadric
// error bound -> compacted mesh_t. Everything is caught at the extern "C" boundary: no C++
// exception may unwind into C.

// OpenMesh checks the type name of a property (building a std::string) in an assert on EVERY
// point()/status() access made from its headers; NDEBUG here removes that from the code this
// file instantiates. (libOpenMeshCore's own compiled functions, e.g. is_collapse_ok, keep their
// asserts: this file avoids calling them in the inner loop.)
#ifndef NDEBUG
#define NDEBUG
#endif
#include "mesh/mesh_decimate.h"

extern "C" {
#include "util/cnc_error.h"
#include "util/cnc_util.h"
}

// OpenMesh's VectorT leaves its elements uninitialised by design; GCC 12 warns about that
// inside OpenMesh's own property code when instantiated here. Not our code, not a bug.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/Geometry/QuadricT.hh>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <new>
#include <vector>

namespace {

// Double-precision points: carved parts are in mm with sub-micrometre flat-face noise, and the
// plane quadrics below square distances, which float would round away.
typedef OpenMesh::TriMesh_ArrayKernelT<OpenMesh::DefaultTraitsDouble> Mesh;

// No collapse may leave a vertex with more than this many neighbours: it bounds the work per
// collapse (each test walks the one-rings) and keeps fans from forming on flat faces. Measured
// on the bracket at 256 cells: 24 or no limit give the same triangle count within 0.1 %.
const int MAX_VALENCE = 24;

// TriMesh::add_face reports a refused face on omerr, i.e. std::cerr; library code never prints,
// and we turn the refusal into an error message instead. Mutes std::cerr for its lifetime.
struct NullBuf : public std::streambuf {
    int overflow(int c) override { return traits_type::not_eof(c); }
};
class CerrMuffle {
  public:
    CerrMuffle() : old_(std::cerr.rdbuf(&null_)) {}
    ~CerrMuffle() { std::cerr.rdbuf(old_); }

  private:
    NullBuf null_;
    std::streambuf *old_;
};

// The collapse loop (a version of OpenMesh's DecimaterT, made fast for carved parts).
//
// Error bound: a plane quadric WITHOUT area weights (Garland & Heckbert 1997 in its plain form).
// Each vertex starts with the planes of its incident faces; a collapse v0 -> v1 adds v0's
// quadric to v1's. Q(p) = sum_i d_i(p)^2 over the accumulated planes, so Q(p) <= e^2 implies
// that p lies within e of every one of them. (OpenMesh's ModQuadricT multiplies each plane by
// its face's area, which turns the same bound into mm^4 and makes it depend on the lattice step.)
// Collapses are halfedge collapses: the surviving vertices are original vertices, unmoved.
//
// Order: DecimaterT keeps every vertex on a heap and, after each collapse, re-evaluates every
// outgoing halfedge of every vertex of the former one-ring (about valence^3 work per collapse),
// each through libOpenMeshCore's is_collapse_ok, which Debian builds with asserts (a std::string
// per property access); on a carved part's flat faces its greedy order also grew fans of
// valence 50-100. It took 88 s for 235 k triangles and did not finish 1.4 M in minutes. Here,
// passes over the vertices instead: each live vertex, in index order, is collapsed along its
// best legal outgoing halfedge (lowest plane error, errors under 1e-4 x max_error^2 counting as
// equal, then the shortest edge), with the error limit rising over the passes from 1e-4 x
// max_error^2 by x10 per pass to max_error^2 (the low-error collapses first, as the heap would
// take them), and a vertex whose one-ring changed waits for the next pass (so a flat face
// coarsens evenly instead of into one fan). Passes continue at the full limit until one makes no
// collapse. Serial and deterministic.
//
// A collapse is legal when (the tests DecimaterT's modules made, written out inline):
//   - the link condition holds (TriConnectivity::is_collapse_ok on a closed mesh: the one-rings
//     of v0 and v1 share only the two opposite vertices), and it would not fold a tetrahedron;
//   - no vertex gets more than MAX_VALENCE neighbours;
//   - no surviving face around v0 becomes (nearly) zero-area or turns by more than 60 degrees
//     (ModNormalFlippingT: no fold-overs, no sliver flipping across a 90-degree part edge);
//   - Q_v0 + Q_v1 at p1 is within max_error^2.
class Collapser {
  public:
    Collapser(Mesh &m, double max_e2, int max_valence)
        : m_(m), max_e2_(max_e2), max_val_(max_valence), q_(m.n_vertices()),
          n_(m.n_faces()), tag_(m.n_vertices(), 0), dirty_(m.n_vertices(), 0),
          val_(m.n_vertices(), 0)
    {
        for (auto v : m_.vertices()) {
            int k = 0;
            for (auto h : m_.voh_range(v)) {
                (void)h;
                k++;
            }
            val_[size_t(v.idx())] = k;
        }
        for (auto f : m_.faces()) {
            auto fv = m_.fv_iter(f);
            auto h0 = *fv, h1 = *++fv, h2 = *++fv;
            OpenMesh::Vec3d p0 = m_.point(h0), p1 = m_.point(h1), p2 = m_.point(h2);
            OpenMesh::Vec3d n = (p1 - p0) % (p2 - p0);
            double len = n.norm();
            n_[size_t(f.idx())] = len > 0 ? n / len : OpenMesh::Vec3d(0, 0, 0);
            if (!(len > 0)) // a degenerate face has no plane; its neighbours bound it
                continue;
            n /= len;
            OpenMesh::Geometry::Quadricd q(n[0], n[1], n[2], -(n | p0));
            q_[size_t(h0.idx())] += q;
            q_[size_t(h1.idx())] += q;
            q_[size_t(h2.idx())] += q;
        }
    }

    // Collapse until no legal collapse is left or at most min_faces faces remain.
    void run(size_t min_faces)
    {
        size_t nf = m_.n_faces();
        double s = 1e-4;
        for (int pass = 0; pass < 200 && nf > min_faces; pass++) {
            pass_++;
            size_t done = 0;
            for (auto v : m_.vertices()) {
                if (nf <= min_faces + 1)
                    break;
                if (m_.status(v).deleted() || dirty_[size_t(v.idx())] == pass_)
                    continue;
                Mesh::HalfedgeHandle h = best(v, s * max_e2_);
                if (!h.is_valid())
                    continue;
                collapse(h);
                nf -= 2;
                done++;
            }
            if (s >= 1 && done == 0)
                break;
            s = std::min(1.0, s * 10);
        }
    }

  private:
    int valence(Mesh::VertexHandle v) const { return val_[size_t(v.idx())]; }

    // The best legal collapse of v0 (an outgoing halfedge v0 -> v1) with error <= lim, or an
    // invalid handle.
    Mesh::HalfedgeHandle best(Mesh::VertexHandle v0, double lim)
    {
        int k0 = valence(v0);
        Mesh::HalfedgeHandle bh;
        double be = 0, bl = 0;
        const OpenMesh::Vec3d p0 = m_.point(v0);
        const double flat = 1e-4 * max_e2_; // errors below ~1% of the tolerance count as 0
        for (auto h : m_.voh_range(v0)) {
            Mesh::VertexHandle v1 = m_.to_vertex_handle(h);
            int k1 = valence(v1);
            if (k0 + k1 - 4 > max_val_)
                continue;
            const OpenMesh::Vec3d p1 = m_.point(v1);
            OpenMesh::Geometry::Quadricd q = q_[size_t(v0.idx())];
            q += q_[size_t(v1.idx())];
            double e = q(p1);
            if (!(e <= lim))
                continue;
            if (e < flat)
                e = 0;
            double l = (p1 - p0).sqrnorm();
            if (bh.is_valid() && (e > be || (e == be && l >= bl)))
                continue;
            if (!legal(h, v0, v1, k0, k1))
                continue;
            bh = h, be = e, bl = l;
        }
        return bh;
    }

    bool legal(Mesh::HalfedgeHandle h, Mesh::VertexHandle v0, Mesh::VertexHandle v1, int k0, int k1)
    {
        // Link condition (TriConnectivity::is_collapse_ok for a closed mesh): the one-rings of
        // v0 and v1 share exactly the two opposite vertices vl and vr.
        Mesh::HalfedgeHandle o = m_.opposite_halfedge_handle(h);
        Mesh::VertexHandle vl = m_.to_vertex_handle(m_.next_halfedge_handle(h));
        Mesh::VertexHandle vr = m_.to_vertex_handle(m_.next_halfedge_handle(o));
        if (vl == vr)
            return false;
        stamp_++;
        for (auto w : m_.vv_range(v1))
            tag_[size_t(w.idx())] = stamp_;
        for (auto w : m_.vv_range(v0))
            if (tag_[size_t(w.idx())] == stamp_ && w != vl && w != vr)
                return false;
        // Tetrahedron guard (BaseDecimaterT::is_collapse_legal): a collapse that would fold the
        // two faces at vl and vr onto each other.
        if (k0 == 3 && k1 == 3) // the two are a tetrahedron's
            return false;
        if (valence(vl) == 3 && valence(vr) == 3) {
            for (auto w : m_.vv_range(vl))
                if (w == vr)
                    return false;
        }
        // Geometry: every face around v0 that survives gets corner p1 instead of p0. None may
        // become (nearly) zero-area (its normal would be NaN) or turn by more than 60 degrees.
        Mesh::FaceHandle fl = m_.face_handle(h), fr = m_.face_handle(o);
        const OpenMesh::Vec3d p1 = m_.point(v1);
        for (auto f : m_.vf_range(v0)) {
            if (f == fl || f == fr)
                continue;
            OpenMesh::Vec3d c[3];
            int k = 0;
            for (auto v : m_.fv_range(f))
                c[k++] = v == v0 ? p1 : m_.point(v);
            OpenMesh::Vec3d n = (c[1] - c[0]) % (c[2] - c[0]);
            double l2 = (c[1] - c[0]).sqrnorm() + (c[2] - c[1]).sqrnorm() + (c[0] - c[2]).sqrnorm();
            double n2 = n.sqrnorm();
            if (!(n2 > 1e-12 * l2 * l2))
                return false;
            if (!((n | n_[size_t(f.idx())]) >= 0.5 * std::sqrt(n2))) // cos 60 degrees
                return false;
        }
        return true;
    }

    void collapse(Mesh::HalfedgeHandle h)
    {
        Mesh::VertexHandle v0 = m_.from_vertex_handle(h), v1 = m_.to_vertex_handle(h);
        Mesh::VertexHandle vl = m_.to_vertex_handle(m_.next_halfedge_handle(h));
        Mesh::VertexHandle vr =
            m_.to_vertex_handle(m_.next_halfedge_handle(m_.opposite_halfedge_handle(h)));
        for (auto w : m_.vv_range(v0))
            dirty_[size_t(w.idx())] = pass_;
        // on a closed mesh: v1 gains v0's neighbours but v0, vl and vr; vl and vr lose v0
        val_[size_t(v1.idx())] += val_[size_t(v0.idx())] - 4;
        val_[size_t(vl.idx())]--;
        val_[size_t(vr.idx())]--;
        m_.collapse(h);
        q_[size_t(v1.idx())] += q_[size_t(v0.idx())];
        dirty_[size_t(v1.idx())] = pass_;
        for (auto f : m_.vf_range(v1)) {
            OpenMesh::Vec3d n = m_.calc_face_normal(f);
            n_[size_t(f.idx())] = n;
        }
    }

    Mesh &m_;
    double max_e2_;
    int max_val_;
    std::vector<OpenMesh::Geometry::Quadricd> q_;
    std::vector<OpenMesh::Vec3d> n_;
    std::vector<unsigned> tag_, dirty_;
    std::vector<int> val_; // valence of each vertex, kept up to date
    unsigned stamp_ = 0, pass_ = 0;
};

int decimate(mesh_t *m, double max_error, int min_faces, int *n_removed)
{
    Mesh om;
    om.request_vertex_status();
    om.request_edge_status();
    om.request_halfedge_status();
    om.request_face_status();
    // a closed mesh has 3/2 edges per face; reserve a little more (genus) so the edge array
    // is not copied while it grows
    om.reserve(size_t(m->nv), size_t(m->nt) / 2 * 3 + 1024, size_t(m->nt));

    CerrMuffle muffle;
    std::vector<Mesh::VertexHandle> vh(size_t(m->nv));
    for (int i = 0; i < m->nv; i++) {
        const double *p = m->v + 3 * size_t(i);
        vh[size_t(i)] = om.add_vertex(Mesh::Point(p[0], p[1], p[2]));
    }
    for (int f = 0; f < m->nt; f++) {
        const int *t = m->t + 3 * size_t(f);
        for (int c = 0; c < 3; c++)
            if (t[c] < 0 || t[c] >= m->nv)
                return cnc_error_set(CNC_EINVAL, "decimate: triangle %d: vertex index %d out of "
                                                 "range 0..%d", f, t[c], m->nv - 1);
        if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2])
            return cnc_error_set(CNC_EINVAL, "decimate: triangle %d repeats a vertex (%d %d %d)",
                                 f, t[0], t[1], t[2]);
        // add_face refuses a face that would make an edge or vertex non-manifold (and prints a
        // warning through omerr, which mesh_openmesh.cpp counts; here it means bad input).
        if (!om.add_face(vh[size_t(t[0])], vh[size_t(t[1])], vh[size_t(t[2])]).is_valid())
            return cnc_error_set(CNC_EINVAL, "decimate: triangle %d (%d %d %d) makes the mesh "
                                             "non-manifold; decimation needs a 2-manifold",
                                 f, t[0], t[1], t[2]);
    }
    for (auto h : om.halfedges())
        if (om.is_boundary(h))
            return cnc_error_set(CNC_EINVAL, "decimate: the mesh is open (edge %d-%d has one "
                                             "triangle); decimation needs a closed mesh",
                                 om.from_vertex_handle(h).idx(), om.to_vertex_handle(h).idx());

    Collapser col(om, max_error * max_error, MAX_VALENCE);
    col.run(size_t(min_faces));

    // Compact in the original order (garbage_collection would reorder by swapping).
    std::vector<int> remap(size_t(m->nv), -1);
    int nv = 0, nt = 0;
    for (auto v : om.all_vertices())
        if (!om.status(v).deleted())
            remap[size_t(v.idx())] = nv++;
    for (auto f : om.all_faces())
        if (!om.status(f).deleted())
            nt++;
    mesh_t out = {0, 0, nullptr, nullptr};
    int rc = mesh_alloc(&out, nv, nt);
    if (rc < 0)
        return rc;
    for (auto v : om.all_vertices()) {
        int k = remap[size_t(v.idx())];
        if (k < 0)
            continue;
        const Mesh::Point &p = om.point(v);
        for (int c = 0; c < 3; c++)
            out.v[3 * size_t(k) + size_t(c)] = p[c];
    }
    int k = 0;
    for (auto f : om.all_faces()) {
        if (om.status(f).deleted())
            continue;
        int c = 0;
        for (auto v : om.fv_range(f))
            out.t[3 * size_t(k) + size_t(c++)] = remap[size_t(v.idx())];
        k++;
    }
    if (n_removed)
        *n_removed = m->nt - nt;
    mesh_free(m);
    *m = out;
    return 0;
}

} // namespace

extern "C" int mesh_decimate(mesh_t *m, double max_error, int min_faces, int *n_removed)
{
    if (n_removed)
        *n_removed = 0;
    if (!m || m->nt < 0 || m->nv < 0 || (m->nt > 0 && (!m->t || !m->v)))
        return cnc_error_set(CNC_EINVAL, "decimate: no mesh");
    if (!(max_error > 0) || !std::isfinite(max_error))
        return cnc_error_set(CNC_EINVAL, "decimate: tolerance %g mm must be a positive number",
                             max_error);
    if (min_faces < 4) // a tetrahedron: the smallest closed triangle mesh
        min_faces = 4;
    if (m->nt <= min_faces)
        return 0;
    try {
        return decimate(m, max_error, min_faces, n_removed);
    } catch (const std::bad_alloc &) {
        return cnc_error_set(CNC_ENOMEM, "decimate: out of memory for %d triangles", m->nt);
    } catch (const std::exception &e) {
        return cnc_error_set(CNC_EINTERNAL, "decimate: OpenMesh failed: %s", e.what());
    } catch (...) {
        return cnc_error_set(CNC_EINTERNAL, "decimate: OpenMesh failed");
    }
}

extern "C" double mesh_decimate_default_tol(double cell_mm)
{
    double t = MESH_DECIMATE_DEFAULT_CELLS * cell_mm;
    return t > 0 && t < MESH_DECIMATE_DEFAULT_MM ? t : MESH_DECIMATE_DEFAULT_MM;
}

extern "C" int mesh_simplify_result(mesh_t *m, double tol_mm, double cell_mm, double *used)
{
    if (used)
        *used = 0;
    if (tol_mm == 0 || !m || m->nt == 0)
        return 0;
    if (tol_mm < 0)
        tol_mm = mesh_decimate_default_tol(cell_mm);
    int rc = mesh_decimate(m, tol_mm, 0, NULL);
    if (rc < 0)
        return 1; // *m is untouched; cnc_last_error() says why
    if (used)
        *used = tol_mm;
    return 0;
}
