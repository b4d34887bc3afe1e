/* test_mesh.c — mesh I/O round trips, welding, statistics and units against closed forms.
 *
 * The reference solid is an L-shaped prism: the L polygon (0,0) (3,0) (3,1) (1,1) (1,2) (0,2)
 * (area 3·1 + 1·1 = 4, perimeter 10) extruded by H = 1.5, then moved by OFF = (10.25, -5.5, 2).
 * Closed forms: volume 4·1.5 = 6; area 2·4 + 10·1.5 = 23; bbox [10.25, 13.25] × [-5.5, -3.5]
 * × [2, 3.5]; 12 vertices, 20 triangles (4 per cap, 2 per side), 30 edges. It has no symmetry,
 * so a mirrored or rotated read-back would change the bbox. All offsets are exact in float, so
 * even STL round trips are exact.
 */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "mesh/mesh.h"
#include "testlib.h"

#include <dirent.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static const double H = 1.5, OFF[3] = {10.25, -5.5, 2.0};
static const double L_AREA = 23.0, L_VOL = 6.0;
static const double L_LO[3] = {10.25, -5.5, 2.0}, L_HI[3] = {13.25, -3.5, 3.5};

static char dir[256];

static void make_l_prism(mesh_t *m)
{
    static const double poly[6][2] = {{0, 0}, {3, 0}, {3, 1}, {1, 1}, {1, 2}, {0, 2}};
    mesh_alloc(m, 12, 20);
    for (int i = 0; i < 6; i++)
        for (int z = 0; z < 2; z++) {
            double *p = m->v + 3 * (6 * z + i);
            p[0] = poly[i][0] + OFF[0];
            p[1] = poly[i][1] + OFF[1];
            p[2] = z * H + OFF[2];
        }
    int *t = m->t;
    /* caps: a fan from corner 0 (the L is star-shaped from it); bottom reversed (normal -z) */
    for (int k = 1; k <= 4; k++) {
        int b[3] = {0, k + 1, k}, u[3] = {6, 6 + k, 6 + k + 1};
        memcpy(t, b, sizeof b), t += 3;
        memcpy(t, u, sizeof u), t += 3;
    }
    /* sides: for each polygon edge i -> i+1 (counter-clockwise from above) an outward quad */
    for (int i = 0; i < 6; i++) {
        int j = (i + 1) % 6;
        int a[3] = {i, j, 6 + j}, b[3] = {i, 6 + j, 6 + i};
        memcpy(t, a, sizeof a), t += 3;
        memcpy(t, b, sizeof b), t += 3;
    }
}

static void path_in(char *out, size_t n, const char *name)
{
    snprintf(out, n, "%s/%s", dir, name);
}

static void check_l_stats(const mesh_stats_t *s, double scale, double tol, const char *what)
{
    char w[128];
    snprintf(w, sizeof w, "%s area", what);
    CHECK_NEAR(s->area, L_AREA * scale * scale, tol * scale * scale, w);
    snprintf(w, sizeof w, "%s volume", what);
    CHECK_NEAR(s->volume, L_VOL * scale * scale * scale, tol * scale * scale * scale, w);
    for (int k = 0; k < 3; k++) {
        snprintf(w, sizeof w, "%s bbmin[%d]", what, k);
        CHECK_NEAR(s->bbmin[k], L_LO[k] * scale, tol * scale, w);
        snprintf(w, sizeof w, "%s bbmax[%d]", what, k);
        CHECK_NEAR(s->bbmax[k], L_HI[k] * scale, tol * scale, w);
    }
    CHECK(s->nv == 12 && s->nt == 20, "%s: %d vertices, %d triangles (want 12, 20)", what, s->nv,
          s->nt);
    CHECK(s->n_boundary_edges == 0 && s->n_nonmanifold_edges == 0 && s->n_inconsistent_edges == 0,
          "%s: boundary %d, non-manifold %d, inconsistent %d (want 0)", what, s->n_boundary_edges,
          s->n_nonmanifold_edges, s->n_inconsistent_edges);
    CHECK(s->n_components == 1 && s->n_degenerate == 0, "%s: components %d degenerate %d", what,
          s->n_components, s->n_degenerate);
}

static void test_stats_closed_form(void)
{
    mesh_t m;
    mesh_stats_t s;
    make_l_prism(&m);
    CHECK(mesh_compute_stats(&m, &s) == 0, "stats: %s", cnc_last_error());
    check_l_stats(&s, 1.0, 1e-12, "in memory");

    /* One triangle missing: its 3 edges become boundary edges; still one component. */
    m.nt--;
    mesh_compute_stats(&m, &s);
    CHECK(s.n_boundary_edges == 3, "missing triangle: %d boundary edges (want 3)", s.n_boundary_edges);
    CHECK(s.n_nonmanifold_edges == 0 && s.n_components == 1, "missing triangle: nm %d comp %d",
          s.n_nonmanifold_edges, s.n_components);
    m.nt++;

    /* A flipped triangle: each of its 3 edges is walked the same way by both faces. */
    int *f = m.t + 3 * 5, tmp = f[1];
    f[1] = f[2], f[2] = tmp;
    mesh_compute_stats(&m, &s);
    CHECK(s.n_inconsistent_edges == 3 && s.n_boundary_edges == 0,
          "flipped triangle: inconsistent %d (want 3), boundary %d", s.n_inconsistent_edges,
          s.n_boundary_edges);
    f[2] = f[1], f[1] = tmp;

    /* A fin on edge 0-1 (bottom, y = 0): that edge gets 3 faces, the fin's other 2 edges are
     * boundary; the fin is edge-connected, so still one component. Plus one repeated-corner
     * triangle, which is degenerate and adds no edges (and its own component). */
    mesh_t fin;
    mesh_alloc(&fin, 4, 2);
    memcpy(fin.v, m.v + 3 * 0, 3 * sizeof(double));
    memcpy(fin.v + 3, m.v + 3 * 1, 3 * sizeof(double));
    double apex[3] = {OFF[0] + 1.5, OFF[1] - 1.0, OFF[2] - 1.0};
    memcpy(fin.v + 6, apex, sizeof apex);
    memcpy(fin.v + 9, apex, sizeof apex);
    int ft[6] = {0, 1, 2, 2, 3, 3};
    memcpy(fin.t, ft, sizeof ft);
    mesh_t withfin;
    make_l_prism(&withfin);
    CHECK(mesh_append(&withfin, &fin) == 0, "append: %s", cnc_last_error());
    CHECK(mesh_weld(&withfin, 1e-9) == 3, "fin weld merges 3 duplicates");
    mesh_compute_stats(&withfin, &s);
    CHECK(s.n_nonmanifold_edges == 1, "fin: %d non-manifold edges (want 1)", s.n_nonmanifold_edges);
    CHECK(s.n_boundary_edges == 2, "fin: %d boundary edges (want 2)", s.n_boundary_edges);
    CHECK(s.n_degenerate == 1 && s.n_components == 2, "fin: degenerate %d (1), components %d (2)",
          s.n_degenerate, s.n_components);

    /* Non-manifold meshes survive a write/read: TriMesh refuses the fin, the adapter gives it
     * its own vertices, welding on read joins them again. */
    char p[512];
    path_in(p, sizeof p, "fin.obj");
    CHECK(mesh_write(p, &withfin, 0) == 0, "write fin: %s", cnc_last_error());
    mesh_t back;
    mesh_stats_t sb;
    CHECK(mesh_read(p, NULL, &back, &sb) == 0, "read fin: %s", cnc_last_error());
    CHECK(sb.nt == 22 && sb.n_nonmanifold_edges == 1 && sb.nv == 13,
          "fin round trip: nt %d (22) nm %d (1) nv %d (13)", sb.nt, sb.n_nonmanifold_edges, sb.nv);
    mesh_free(&back);

    /* Two disjoint copies: 2 components, twice the volume. */
    mesh_t two;
    make_l_prism(&two);
    mesh_t moved;
    make_l_prism(&moved);
    for (int i = 0; i < moved.nv; i++)
        moved.v[3 * i + 2] += 10;
    mesh_append(&two, &moved);
    mesh_compute_stats(&two, &s);
    CHECK(s.n_components == 2, "two prisms: %d components", s.n_components);
    CHECK_NEAR(s.volume, 2 * L_VOL, 1e-9, "two prisms volume");
    mesh_free(&two), mesh_free(&moved), mesh_free(&fin), mesh_free(&withfin), mesh_free(&m);
}

/* A binary STL written by hand (not by OpenMesh) whose 80-byte header starts with "solid",
 * as many CAD exporters do: it must be read as binary. */
static void write_binary_stl_solid_header(const char *p, const mesh_t *m)
{
    FILE *f = fopen(p, "wb");
    char head[80];
    memset(head, ' ', sizeof head);
    memcpy(head, "solid exported by a CAD tool", 28);
    fwrite(head, 1, 80, f);
    uint32_t n = (uint32_t)m->nt;
    fwrite(&n, 4, 1, f);
    for (int i = 0; i < m->nt; i++) {
        float rec[12] = {0};
        for (int j = 0; j < 3; j++)
            for (int k = 0; k < 3; k++)
                rec[3 + 3 * j + k] = (float)m->v[3 * m->t[3 * i + j] + k];
        fwrite(rec, 4, 12, f);
        uint16_t attr = 0;
        fwrite(&attr, 2, 1, f);
    }
    fclose(f);
}

static void write_ascii_stl(const char *p, const mesh_t *m)
{
    FILE *f = fopen(p, "w");
    fprintf(f, "solid lprism\n");
    for (int i = 0; i < m->nt; i++) {
        fprintf(f, "  facet normal 0 0 0\n    outer loop\n");
        for (int j = 0; j < 3; j++) {
            const double *v = m->v + 3 * m->t[3 * i + j];
            fprintf(f, "      vertex %.9g %.9g %.9g\n", v[0], v[1], v[2]);
        }
        fprintf(f, "    endloop\n  endfacet\n");
    }
    fprintf(f, "endsolid lprism\n");
    fclose(f);
}

static void test_round_trips(void)
{
    mesh_t m;
    make_l_prism(&m);
    static const struct {
        const char *name;
        int ascii;
    } files[] = {{"l.stl", 0}, {"l_ascii.stl", 1}, {"l.obj", 0}, {"l.off", 0}, {"l.ply", 0}};
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        char p[512];
        path_in(p, sizeof p, files[i].name);
        CHECK(mesh_write(p, &m, files[i].ascii) == 0, "write %s: %s", p, cnc_last_error());
        mesh_t r;
        mesh_stats_t s;
        int rc = mesh_read(p, NULL, &r, &s);
        CHECK(rc == 0, "read %s: %s", p, cnc_last_error());
        if (rc == 0) {
            check_l_stats(&s, 1.0, 1e-9, files[i].name);
            CHECK(s.nt_raw == 20, "%s: nt_raw %d", files[i].name, s.nt_raw);
            CHECK(s.n_reader_warnings == 0, "%s: %d reader warnings", files[i].name,
                  s.n_reader_warnings);
        }
        mesh_free(&r);
    }
    /* ASCII STL and a binary STL with a "solid" header, both written without OpenMesh. */
    const char *hand[2] = {"hand_ascii.stl", "hand_solid_binary.stl"};
    for (int i = 0; i < 2; i++) {
        char p[512];
        path_in(p, sizeof p, hand[i]);
        if (i == 0)
            write_ascii_stl(p, &m);
        else
            write_binary_stl_solid_header(p, &m);
        mesh_t r;
        mesh_stats_t s;
        int rc = mesh_read(p, NULL, &r, &s);
        CHECK(rc == 0, "read %s: %s", p, cnc_last_error());
        if (rc == 0)
            check_l_stats(&s, 1.0, 1e-9, hand[i]);
        mesh_free(&r);
    }
    /* A binary STL is exactly 84 + 50 n bytes: checks the writer wrote binary. */
    char p[512];
    long long size = 0;
    path_in(p, sizeof p, "l.stl");
    cnc_file_check(p, &size);
    CHECK(size == 84 + 50 * 20, "binary STL size %lld (want %d)", size, 84 + 50 * 20);

    /* Atomic writes leave no temporaries behind. */
    DIR *d = opendir(dir);
    struct dirent *de;
    int tmp_left = 0;
    while (d && (de = readdir(d)))
        tmp_left += strstr(de->d_name, ".tmp.") != NULL;
    if (d)
        closedir(d);
    CHECK(tmp_left == 0, "%d temporary files left", tmp_left);

    /* Writing to a missing directory fails cleanly with CNC_EIO. */
    CHECK(mesh_write("/nonexistent-dir/x.stl", &m, 0) == CNC_EIO, "write to missing dir");
    CHECK(mesh_write("x.xyz", &m, 0) == CNC_EINVAL, "write unknown extension");
    mesh_free(&m);
}

/* Units: a file in cm reads x10 (lengths), x100 (area), x1000 (volume). */
static void test_units(void)
{
    double f = 0;
    CHECK(mesh_units_parse("cm", &f) == 0 && f == 10, "cm");
    CHECK(mesh_units_parse("m", &f) == 0 && f == 1000, "m");
    CHECK(mesh_units_parse("in", &f) == 0 && f == 25.4, "in");
    CHECK(mesh_units_parse("mm", &f) == 0 && f == 1, "mm");
    CHECK(mesh_units_parse("ft", &f) == CNC_EINVAL, "ft rejected");
    CHECK(strstr(cnc_last_error(), "ft") != NULL, "message names the value: %s", cnc_last_error());

    mesh_t m, r;
    mesh_stats_t s;
    make_l_prism(&m);
    char p[512];
    path_in(p, sizeof p, "l_cm.obj");
    mesh_write(p, &m, 0);
    mesh_read_opts_t o;
    mesh_read_opts_default(&o);
    mesh_units_parse("cm", &o.mm_per_unit);
    CHECK(mesh_read(p, &o, &r, &s) == 0, "read cm: %s", cnc_last_error());
    check_l_stats(&s, 10.0, 1e-9, "cm file");
    mesh_free(&r), mesh_free(&m);
}

/* Welding: a triangle soup (every triangle with its own 3 vertices, as STL is) whose copies are
 * perturbed by up to 1e-7 x the bbox diagonal merges back to 12 vertices under the default
 * tolerance (1e-6 x diagonal); perturbed by 1e-3 x diagonal nothing merges. */
static void make_noisy_soup(mesh_t *soup, double rel, uint64_t seed)
{
    mesh_t m;
    make_l_prism(&m);
    double diag = sqrt(3 * 3 + 2 * 2 + H * H);
    mesh_alloc(soup, 3 * m.nt, m.nt);
    cnc_rng_t rng;
    cnc_rng_seed(&rng, seed);
    for (int i = 0; i < 3 * m.nt; i++) {
        for (int k = 0; k < 3; k++)
            soup->v[3 * i + k] =
                m.v[3 * m.t[i] + k] + cnc_rng_range(&rng, -1, 1) * rel * diag / sqrt(3.0);
        soup->t[i] = i;
    }
    mesh_free(&m);
}

static void test_weld(void)
{
    double diag = sqrt(3 * 3 + 2 * 2 + H * H);
    mesh_t soup;
    mesh_stats_t s;
    make_noisy_soup(&soup, 1e-7, 1);
    CHECK(mesh_weld(&soup, 1e-6 * diag) == 60 - 12, "noise 1e-7: merges 48");
    mesh_compute_stats(&soup, &s);
    CHECK(s.nv == 12 && s.n_boundary_edges == 0 && s.n_components == 1,
          "welded soup: nv %d boundary %d components %d", s.nv, s.n_boundary_edges, s.n_components);
    CHECK_NEAR(s.volume, L_VOL, 1e-5, "welded soup volume");
    mesh_free(&soup);

    make_noisy_soup(&soup, 1e-3, 2);
    CHECK(mesh_weld(&soup, 1e-6 * diag) == 0, "noise 1e-3: merges nothing");
    mesh_compute_stats(&soup, &s);
    CHECK(s.nv == 60 && s.n_boundary_edges == 60 && s.n_components == 20,
          "unwelded soup: nv %d boundary %d components %d", s.nv, s.n_boundary_edges,
          s.n_components);
    mesh_free(&soup);

    /* Through a file with the automatic tolerance; and --weld 0 keeps noisy copies apart. */
    make_noisy_soup(&soup, 1e-7, 3);
    char p[512];
    path_in(p, sizeof p, "soup.obj");
    CHECK(mesh_write(p, &soup, 0) == 0, "write soup: %s", cnc_last_error());
    mesh_t r;
    CHECK(mesh_read(p, NULL, &r, &s) == 0, "read soup: %s", cnc_last_error());
    CHECK(s.nv_raw == 60 && s.nv == 12 && s.n_welded == 48, "soup read: raw %d nv %d welded %d",
          s.nv_raw, s.nv, s.n_welded);
    mesh_free(&r), mesh_free(&soup);
    /* OpenMesh writes single precision (about 1e-6 here), so for the exact-only weld the copies
     * are 1e-5 x diagonal apart: they stay apart, while exact copies (noise 0) merge. */
    mesh_read_opts_t o;
    mesh_read_opts_default(&o);
    o.weld_tol = 0;
    make_noisy_soup(&soup, 1e-5, 4);
    mesh_write(p, &soup, 0);
    CHECK(mesh_read(p, &o, &r, &s) == 0 && s.nv == 60, "exact weld keeps 60: %d", s.nv);
    mesh_free(&r), mesh_free(&soup);
    make_noisy_soup(&soup, 0, 5);
    mesh_write(p, &soup, 0);
    CHECK(mesh_read(p, &o, &r, &s) == 0 && s.nv == 12, "exact weld of exact copies: %d", s.nv);
    mesh_free(&r), mesh_free(&soup);

    /* Unused vertices are dropped; exact duplicates merge with tol 0. */
    mesh_t m;
    mesh_alloc(&m, 5, 1);
    double v[15] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 0, 0, 7, 7, 7};
    memcpy(m.v, v, sizeof v);
    int t[3] = {0, 3, 2};
    memcpy(m.t, t, sizeof t);
    CHECK(mesh_weld(&m, 0) == 1 && m.nv == 3, "exact duplicate merged, unused dropped: nv %d", m.nv);
    CHECK(m.t[0] == 0 && m.t[1] == 1 && m.t[2] == 2, "remapped %d %d %d", m.t[0], m.t[1], m.t[2]);
    CHECK(mesh_weld(&m, -1) == CNC_EINVAL, "negative tolerance rejected");
    mesh_free(&m);
}

/* A few bad files through the C API (every case and message is in tests/cli/info.sh). */
static void test_bad_files(void)
{
    mesh_t r;
    char p[512];
    CHECK(mesh_read("/nonexistent/part.stl", NULL, &r, NULL) == CNC_ENOENT, "missing");
    CHECK(mesh_read(dir, NULL, &r, NULL) == CNC_ENOENT, "directory");
    path_in(p, sizeof p, "empty.stl");
    fclose(fopen(p, "wb"));
    CHECK(mesh_read(p, NULL, &r, NULL) == CNC_EFORMAT, "empty");
    CHECK(strstr(cnc_last_error(), "empty") != NULL, "empty message: %s", cnc_last_error());
    /* header claims 5,000,000 triangles, the file holds one: must fail before allocating */
    path_in(p, sizeof p, "claim.stl");
    FILE *f = fopen(p, "wb");
    char head[80] = {0};
    fwrite(head, 1, 80, f);
    uint32_t n = 5000000;
    fwrite(&n, 4, 1, f);
    char tri[50] = {0};
    fwrite(tri, 1, 50, f);
    fclose(f);
    CHECK(mesh_read(p, NULL, &r, NULL) == CNC_EFORMAT, "claim");
    CHECK(strstr(cnc_last_error(), "5000000") != NULL, "claim message: %s", cnc_last_error());
    CHECK(r.v == NULL && r.t == NULL, "nothing allocated on failure");
}

/* Speed: a 50k-triangle binary STL (a 125 x 100 x 2 grid surface soup). Printed, not asserted
 * (sanitizer builds are slower). */
static void test_speed(void)
{
    const int nx = 125, ny = 100;
    mesh_t m;
    mesh_alloc(&m, (nx + 1) * (ny + 1) * 2, nx * ny * 4);
    for (int z = 0; z < 2; z++)
        for (int j = 0; j <= ny; j++)
            for (int i = 0; i <= nx; i++) {
                double *v = m.v + 3 * ((z * (ny + 1) + j) * (nx + 1) + i);
                v[0] = i * 0.37, v[1] = j * 0.41, v[2] = z ? 5.0 + 0.01 * i : 0.0;
            }
    int *t = m.t;
    for (int z = 0; z < 2; z++)
        for (int j = 0; j < ny; j++)
            for (int i = 0; i < nx; i++) {
                int a = (z * (ny + 1) + j) * (nx + 1) + i, b = a + 1, c = a + nx + 1, d = c + 1;
                int q[6] = {a, c, b, b, c, d};
                if (z) /* top faces up */
                    q[1] = b, q[2] = c, q[4] = d, q[5] = c;
                memcpy(t, q, sizeof q), t += 6;
            }
    char p[512];
    path_in(p, sizeof p, "big.stl");
    CHECK(mesh_write(p, &m, 0) == 0, "write big: %s", cnc_last_error());
    mesh_t r;
    mesh_stats_t s;
    double t0 = cnc_now();
    int rc = mesh_read(p, NULL, &r, &s);
    double dt = cnc_now() - t0;
    CHECK(rc == 0 && s.nt == nx * ny * 4 && s.nv == m.nv, "big read: nt %d nv %d", s.nt, s.nv);
    printf("read + weld + stats of a %d-triangle binary STL: %.3f s\n", s.nt, dt);
    mesh_free(&r), mesh_free(&m);
}

static void rm_dir(void)
{
    DIR *d = opendir(dir);
    struct dirent *de;
    char p[800];
    while (d && (de = readdir(d)))
        if (de->d_name[0] != '.') {
            snprintf(p, sizeof p, "%s/%s", dir, de->d_name);
            remove(p);
        }
    if (d)
        closedir(d);
    rmdir(dir);
}

int main(void)
{
    snprintf(dir, sizeof dir, "/tmp/test_mesh.XXXXXX");
    if (!mkdtemp(dir)) {
        perror("mkdtemp");
        return 1;
    }
    test_stats_closed_form();
    test_round_trips();
    test_units();
    test_weld();
    test_bad_files();
    test_speed();
    rm_dir();
    return test_report("test_mesh");
}
