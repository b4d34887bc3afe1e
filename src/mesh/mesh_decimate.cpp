// mesh_decimate.cpp — thin adapter over OpenMesh's decimater (include/mesh_decimate.h).
//
// mesh_t -> TriMesh (double precision) -> DecimaterT with an error bound -> compacted mesh_t.
// Everything is caught at the extern "C" boundary: no C++ exception may unwind into C.

// OpenMesh checks the type name of a property (building a std::string) in an assert on EVERY
// point()/normal() access; with asserts on, that was ~35% of the decimation time. Only
// OpenMesh's own asserts are affected: this file uses none of its own.
#ifndef NDEBUG
#define NDEBUG
#endif
#include "mesh_decimate.h"

extern "C" {
#include "cnc_error.h"
#include "cnc_util.h"
}

// OpenMesh's VectorT leaves its elements uninitialised by design; GCC 12 warns about that
// inside OpenMesh's own property code when instantiated here. Not our code, not a bug.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/Geometry/QuadricT.hh>
#include <OpenMesh/Tools/Decimater/DecimaterT.hh>
#include <OpenMesh/Tools/Decimater/ModBaseT.hh>
#include <OpenMesh/Tools/Decimater/ModNormalFlippingT.hh>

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
typedef OpenMesh::Decimater::DecimaterT<Mesh> Decimater;

// A plane quadric WITHOUT area weights (Garland & Heckbert 1997 in its plain form). Each vertex
// starts with the planes of its incident faces; a collapse v0 -> v1 adds v0's quadric to v1's.
// Q(p) = sum_i d_i(p)^2 over the accumulated planes, so Q(p) <= e^2 implies that p lies within e
// of every one of them. OpenMesh's ModQuadricT multiplies each plane by its face's area, which
// turns the same bound into mm^4 and makes it depend on the lattice step; hence this module.
// Binary mode: a collapse is legal iff Q(p1) <= max_err (a squared distance), and the priority
// is that error (smallest first), as in ModQuadricT.
template <class MeshT> class ModPlaneQuadricT : public OpenMesh::Decimater::ModBaseT<MeshT> {
  public:
    DECIMATING_MODULE(ModPlaneQuadricT, MeshT, PlaneQuadric);

    explicit ModPlaneQuadricT(MeshT &mesh) : Base(mesh, false) { mesh.add_property(q_); }
    ~ModPlaneQuadricT() override { Base::mesh().remove_property(q_); }

    void set_max_err(double e2) { max_err_ = e2; }

    void initialize() override
    {
        Mesh &m = Base::mesh();
        for (auto v : m.vertices())
            m.property(q_, v).clear();
        for (auto f : m.faces()) {
            auto fv = m.fv_iter(f);
            auto h0 = *fv, h1 = *++fv, h2 = *++fv;
            OpenMesh::Vec3d p0 = m.point(h0), p1 = m.point(h1), p2 = m.point(h2);
            OpenMesh::Vec3d n = (p1 - p0) % (p2 - p0);
            double len = n.norm();
            if (!(len > 0)) // a degenerate face has no plane; its neighbours bound it
                continue;
            n /= len;
            OpenMesh::Geometry::Quadricd q(n[0], n[1], n[2], -(n | p0));
            m.property(q_, h0) += q;
            m.property(q_, h1) += q;
            m.property(q_, h2) += q;
        }
    }

    float collapse_priority(const CollapseInfo &ci) override
    {
        OpenMesh::Geometry::Quadricd q = Base::mesh().property(q_, ci.v0);
        q += Base::mesh().property(q_, ci.v1);
        double err = q(ci.p1);
        if (err > max_err_)
            return float(Base::ILLEGAL_COLLAPSE);
        // No face may become (nearly) zero-area: its normal would be NaN, which
        // ModNormalFlippingT's "cos < min" test lets through. Faces around v0 that survive get
        // corner p1 instead of p0; compare the new area with its squared edge lengths.
        Mesh &m = Base::mesh();
        for (auto f : m.vf_range(ci.v0)) {
            if (f == ci.fl || f == ci.fr)
                continue;
            OpenMesh::Vec3d c[3];
            int k = 0;
            for (auto v : m.fv_range(f))
                c[k++] = v == ci.v0 ? ci.p1 : m.point(v);
            OpenMesh::Vec3d n = (c[1] - c[0]) % (c[2] - c[0]);
            double l2 = (c[1] - c[0]).sqrnorm() + (c[2] - c[1]).sqrnorm() + (c[0] - c[2]).sqrnorm();
            if (!(n.sqrnorm() > 1e-12 * l2 * l2))
                return float(Base::ILLEGAL_COLLAPSE);
        }
        return err <= max_err_ ? float(err) : float(Base::ILLEGAL_COLLAPSE);
    }

    void postprocess_collapse(const CollapseInfo &ci) override
    {
        Base::mesh().property(q_, ci.v1) += Base::mesh().property(q_, ci.v0);
    }

  private:
    OpenMesh::VPropHandleT<OpenMesh::Geometry::Quadricd> q_;
    double max_err_ = 0;
};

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

int decimate(mesh_t *m, double max_error, int min_faces, int *n_removed)
{
    Mesh om;
    om.request_vertex_status();
    om.request_edge_status();
    om.request_halfedge_status();
    om.request_face_status();
    om.request_face_normals(); // ModNormalFlippingT compares face normals before/after
    om.reserve(size_t(m->nv), size_t(m->nv) + size_t(m->nt), size_t(m->nt));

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
    om.update_face_normals();

    Decimater dec(om);
    ModPlaneQuadricT<Mesh>::Handle hq;
    OpenMesh::Decimater::ModNormalFlippingT<Mesh>::Handle hn;
    dec.add(hq);
    dec.add(hn);
    dec.module(hq).set_max_err(max_error * max_error);
    // A collapse may turn a face by at most 60 degrees: no fold-over, and no sliver flipping
    // across a sharp (90 degree) part edge.
    dec.module(hn).set_max_normal_deviation(60.0);
    // ModHausdorffT would bound the distance of every removed vertex to the new surface
    // exactly, but it keeps every removed point on its face and re-tests them all on each
    // collapse: on the 1.4 M-triangle demo plate it ran > 10 minutes. Not used.
    if (!dec.initialize())
        return cnc_error_set(CNC_EINTERNAL, "decimate: OpenMesh's decimater did not initialise");
    dec.decimate_to_faces(0, size_t(min_faces));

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
