// mesh_openmesh.cpp — the thin OpenMesh adapter behind mesh_om.h: the only C++ in cncnet.
//
// Reading goes through our own BaseImporter (MeshCollector) rather than a TriMesh, because a
// TriMesh refuses faces that would make an edge non-manifold ("complex edge") and prints one
// warning per refused face; CAD and scan meshes have thousands. The collector keeps every face,
// and mesh.c measures the defects instead. OpenMesh's log streams are redirected to a line
// counter for the duration of each call, so its messages are counted, never printed.
//
// Everything is caught at the extern "C" boundary: no C++ exception may unwind into C.

#include "mesh_om.h"

extern "C" {
#include "util/cnc_error.h"
#include "util/cnc_util.h"
}

// OpenMesh's VectorT leaves its elements uninitialised by design; GCC 12 warns about that
// inside OpenMesh's own property code when instantiated here. Not our code, not a bug.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/IO/importer/BaseImporter.hh>
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <iostream>
#include <mutex>
#include <new>
#include <string>
#include <vector>

namespace {

using OpenMesh::EdgeHandle;
using OpenMesh::FaceHandle;
using OpenMesh::HalfedgeHandle;
using OpenMesh::VertexHandle;
using OpenMesh::Vec2f;
using OpenMesh::Vec3d;
using OpenMesh::Vec3f;
using OpenMesh::Vec3uc;
using OpenMesh::Vec4f;
using OpenMesh::Vec4uc;

// OpenMesh's readers, writers and log streams are process-wide singletons: serialise our use
// of them so that two threads reading meshes cannot interleave (or miscount) each other.
std::mutex om_lock;

// A multiplex target for OpenMesh's mostream: it receives each flushed line as a string.
struct LineCounter {
    long n = 0;
    void operator<<(const std::string &s)
    {
        if (!s.empty())
            n++;
    }
};

// A stream buffer that drops everything.
struct NullBuf : public std::streambuf {
    int overflow(int c) override { return traits_type::not_eof(c); }
};

// Counts OpenMesh's log lines during one call and keeps them off the terminal. A LineCounter is
// connected to omerr/omlog/omout once per process (OpenMesh's mostream::disconnect leaks its
// target, so we never disconnect), and while a call runs the C++ standard streams that OpenMesh
// writes through (cerr, clog, cout) point at a NullBuf. Only this file uses C++ streams, and C
// stdio is separate, so nothing else is silenced. Callers hold om_lock.
class StreamMuffle {
  public:
    StreamMuffle()
    {
        LineCounter &c = counter();
        static bool connected = false;
        if (!connected) {
            omerr().connect(c);
            omlog().connect(c);
            omout().connect(c);
            connected = true;
        }
        old_[0] = std::cerr.rdbuf(&null_);
        old_[1] = std::clog.rdbuf(&null_);
        old_[2] = std::cout.rdbuf(&null_);
        start_ = c.n;
    }
    ~StreamMuffle()
    {
        flush(); // a last line without '\n' is still counted, and still silenced
        std::cerr.rdbuf(old_[0]);
        std::clog.rdbuf(old_[1]);
        std::cout.rdbuf(old_[2]);
    }
    long lines()
    {
        flush();
        return counter().n - start_;
    }

  private:
    static LineCounter &counter()
    {
        static LineCounter c; // lives as long as OpenMesh's own stream singletons
        return c;
    }
    static void flush()
    {
        omerr().flush();
        omlog().flush();
        omout().flush();
    }
    NullBuf null_;
    std::streambuf *old_[3];
    long start_;
};

// Collects positions and faces into flat arrays. Polygons are fanned into triangles
// (v0, vi, vi+1), which is exact for the convex planar faces CAD exporters write.
class MeshCollector : public OpenMesh::IO::BaseImporter {
  public:
    std::vector<double> v;  // x y z per vertex
    std::vector<int> t;     // a b c per triangle
    long n_bad_faces = 0;   // faces with < 3 corners or an out-of-range index
    long n_polygons = 0;    // faces as delivered by the reader

    VertexHandle add_vertex(const Vec3f &p) override { return push(p[0], p[1], p[2]); }
    VertexHandle add_vertex(const Vec3d &p) override { return push(p[0], p[1], p[2]); }
    VertexHandle add_vertex() override { return push(0, 0, 0); }
    void set_point(VertexHandle vh, const Vec3f &p) override
    {
        size_t i = (size_t)vh.idx();
        if (vh.is_valid() && 3 * i + 2 < v.size()) {
            v[3 * i] = p[0];
            v[3 * i + 1] = p[1];
            v[3 * i + 2] = p[2];
        }
    }

    FaceHandle add_face(const VHandles &idx) override
    {
        const long nv = (long)(v.size() / 3);
        bool ok = idx.size() >= 3;
        for (const VertexHandle &h : idx)
            ok = ok && h.is_valid() && h.idx() < nv;
        if (!ok) {
            n_bad_faces++;
            return FaceHandle(); // invalid: the reader skips per-face attributes
        }
        for (size_t k = 1; k + 1 < idx.size(); k++) {
            t.push_back(idx[0].idx());
            t.push_back(idx[k].idx());
            t.push_back(idx[k + 1].idx());
        }
        return FaceHandle((int)n_polygons++);
    }

    // Connectivity-level entry points (used by the .om reader only): unsupported.
    HalfedgeHandle add_edge(VertexHandle, VertexHandle) override { return HalfedgeHandle(); }
    FaceHandle add_face(HalfedgeHandle) override { return FaceHandle(); }

    // Attributes we do not keep: normals, colours, texture coordinates, status bits.
    void add_face_texcoords(FaceHandle, VertexHandle, const std::vector<Vec2f> &) override {}
    void add_face_texcoords(FaceHandle, VertexHandle, const std::vector<Vec3f> &) override {}
    void set_face_texindex(FaceHandle, int) override {}
    void set_halfedge(VertexHandle, HalfedgeHandle) override {}
    void set_normal(VertexHandle, const Vec3f &) override {}
    void set_normal(VertexHandle, const Vec3d &) override {}
    void set_color(VertexHandle, const Vec3uc &) override {}
    void set_color(VertexHandle, const Vec4uc &) override {}
    void set_color(VertexHandle, const Vec3f &) override {}
    void set_color(VertexHandle, const Vec4f &) override {}
    void set_texcoord(VertexHandle, const Vec2f &) override {}
    void set_status(VertexHandle, const OpenMesh::Attributes::StatusInfo &) override {}
    void set_next(HalfedgeHandle, HalfedgeHandle) override {}
    void set_face(HalfedgeHandle, FaceHandle) override {}
    void request_face_texcoords2D() override {}
    void set_texcoord(HalfedgeHandle, const Vec2f &) override {}
    void set_texcoord(VertexHandle, const Vec3f &) override {}
    void set_texcoord(HalfedgeHandle, const Vec3f &) override {}
    void set_status(HalfedgeHandle, const OpenMesh::Attributes::StatusInfo &) override {}
    void set_color(EdgeHandle, const Vec3uc &) override {}
    void set_color(EdgeHandle, const Vec4uc &) override {}
    void set_color(EdgeHandle, const Vec3f &) override {}
    void set_color(EdgeHandle, const Vec4f &) override {}
    void set_status(EdgeHandle, const OpenMesh::Attributes::StatusInfo &) override {}
    void set_normal(FaceHandle, const Vec3f &) override {}
    void set_normal(FaceHandle, const Vec3d &) override {}
    void set_color(FaceHandle, const Vec3uc &) override {}
    void set_color(FaceHandle, const Vec4uc &) override {}
    void set_color(FaceHandle, const Vec3f &) override {}
    void set_color(FaceHandle, const Vec4f &) override {}
    void set_status(FaceHandle, const OpenMesh::Attributes::StatusInfo &) override {}
    void add_texture_information(int, std::string) override {}

    // Deliberately no reserve(): header counts are untrusted (mesh.c checks them against the
    // file size, but a reader must never allocate from a claim alone).
    size_t n_vertices() const override { return v.size() / 3; }
    size_t n_faces() const override { return (size_t)n_polygons; }
    size_t n_edges() const override { return 0; }

  private:
    VertexHandle push(double x, double y, double z)
    {
        v.push_back(x);
        v.push_back(y);
        v.push_back(z);
        return VertexHandle((int)(v.size() / 3 - 1));
    }
};

// Writing. OpenMesh 9's writers emit single precision whatever the point type (its exporter
// hands them Vec3f); double points still keep the facet normals we compute exact.
struct DoubleTraits : public OpenMesh::DefaultTraits {
    typedef OpenMesh::Vec3d Point;
    typedef OpenMesh::Vec3d Normal;
};
typedef OpenMesh::TriMesh_ArrayKernelT<DoubleTraits> WriteMesh;

int read_impl(const char *path, const char *ext, int binary, mesh_t *out, mesh_om_report_t *rep)
{
    std::lock_guard<std::mutex> guard(om_lock);
    MeshCollector col;
    bool ok;
    long warnings;
    {
        StreamMuffle muffle;
        OpenMesh::IO::Options opt;
        if (std::strcmp(ext, "stl") == 0) {
            // We choose binary vs ASCII (mesh.c looked at the content); OpenMesh's own guess
            // calls any file whose size does not match its header "ASCII", so a truncated
            // binary STL would be parsed as text and yield garbage instead of an error.
            std::ifstream in(path, std::ios::in | std::ios::binary);
            if (!in)
                return cnc_error_set(CNC_EIO, "%s: cannot open: %s", path, std::strerror(errno));
            if (binary)
                opt += OpenMesh::IO::Options::Binary;
            ok = OpenMesh::IO::IOManager().read(in, ".stl", col, opt);
        } else {
            ok = OpenMesh::IO::IOManager().read(std::string(path), col, opt);
        }
        warnings = muffle.lines();
    }
    if (rep) {
        rep->n_warnings = warnings > 0x7fffffffL ? 0x7fffffff : (int)warnings;
        rep->n_bad_faces = col.n_bad_faces > 0x7fffffffL ? 0x7fffffff : (int)col.n_bad_faces;
        rep->n_polygons = (int)col.n_polygons;
    }
    if (!ok)
        return cnc_error_set(CNC_EFORMAT, "%s: OpenMesh's %s reader could not parse the file", path,
                             ext);
    size_t nv = col.v.size() / 3, nt = col.t.size() / 3;
    if (nv > 0x7fffffffu || nt > 0x7fffffffu)
        return cnc_error_set(CNC_ENOMEM, "%s: more than 2^31 vertices or triangles", path);
    CNC_TRY(mesh_alloc(out, (int)nv, (int)nt));
    if (nv)
        std::memcpy(out->v, col.v.data(), nv * 3 * sizeof(double));
    if (nt)
        std::memcpy(out->t, col.t.data(), nt * 3 * sizeof(int));
    return 0;
}

int write_impl(const char *path, const char *ext, const mesh_t *m, int binary, int *n_split)
{
    std::lock_guard<std::mutex> guard(om_lock);
    WriteMesh wm;
    int split = 0;
    bool ok;
    {
        StreamMuffle muffle; // TriMesh::add_face complains about every complex edge
        std::vector<WriteMesh::VertexHandle> vh((size_t)m->nv);
        for (int i = 0; i < m->nv; i++)
            vh[(size_t)i] = wm.add_vertex(WriteMesh::Point(m->v[3 * i], m->v[3 * i + 1], m->v[3 * i + 2]));
        for (int f = 0; f < m->nt; f++) {
            const int *c = m->t + 3 * f;
            FaceHandle fh;
            if (c[0] != c[1] && c[1] != c[2] && c[0] != c[2])
                fh = wm.add_face(vh[(size_t)c[0]], vh[(size_t)c[1]], vh[(size_t)c[2]]);
            if (!fh.is_valid()) {
                // Refused (non-manifold edge/vertex, or a repeated corner): give the face its own
                // vertices, so no triangle is ever lost from the output.
                WriteMesh::VertexHandle a[3];
                for (int k = 0; k < 3; k++) {
                    // a copy: point() refers into the array that add_vertex may reallocate
                    const WriteMesh::Point p = wm.point(vh[(size_t)c[k]]);
                    a[k] = wm.add_vertex(p);
                }
                fh = wm.add_face(a[0], a[1], a[2]);
                split++;
            }
            if (!fh.is_valid())
                return cnc_error_set(CNC_EINTERNAL, "%s: OpenMesh refused triangle %d", path, f);
        }
        OpenMesh::IO::Options opt;
        if (std::strcmp(ext, "stl") == 0) {
            // Facet normals from the geometry (degenerate facets get a zero normal).
            wm.request_face_normals();
            wm.update_face_normals();
            opt += OpenMesh::IO::Options::FaceNormal;
            if (binary)
                opt += OpenMesh::IO::Options::Binary;
        }
        OpenMesh::IO::ExporterT<WriteMesh> exporter(wm);
        // 10 digits: enough to give back every float exactly (9 are needed); OBJ uses fixed
        // notation, where it means 10 decimals.
        ok = OpenMesh::IO::IOManager().write(std::string(path), exporter, opt, 10);
    }
    if (n_split)
        *n_split = split;
    if (!ok)
        return cnc_error_set(CNC_EIO, "%s: OpenMesh's %s writer failed", path, ext);
    return 0;
}

} // namespace

extern "C" int mesh_om_read(const char *path, const char *ext, int binary, mesh_t *out,
                            mesh_om_report_t *rep)
{
    try {
        return read_impl(path, ext, binary, out, rep);
    } catch (const std::bad_alloc &) {
        mesh_free(out);
        return cnc_error_set(CNC_ENOMEM, "%s: out of memory while reading", path);
    } catch (const std::exception &e) {
        mesh_free(out);
        return cnc_error_set(CNC_EFORMAT, "%s: OpenMesh failed: %s", path, e.what());
    } catch (...) {
        mesh_free(out);
        return cnc_error_set(CNC_EINTERNAL, "%s: unknown C++ exception while reading", path);
    }
}

extern "C" int mesh_om_write(const char *path, const char *ext, const mesh_t *m, int binary,
                             int *n_split)
{
    try {
        return write_impl(path, ext, m, binary, n_split);
    } catch (const std::bad_alloc &) {
        return cnc_error_set(CNC_ENOMEM, "%s: out of memory while writing", path);
    } catch (const std::exception &e) {
        return cnc_error_set(CNC_EIO, "%s: OpenMesh failed: %s", path, e.what());
    } catch (...) {
        return cnc_error_set(CNC_EINTERNAL, "%s: unknown C++ exception while writing", path);
    }
}
