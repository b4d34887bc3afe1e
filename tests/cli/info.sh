#!/bin/sh
# CLI tests of `cncnet info`: every bad-file case exits 2 with its expected message, good files
# give the closed-form figures of an L-shaped prism, --json parses and has every key.
# Stored fixtures: tests/data/bad/<file> with the expected message fragment in <file>.expect.
# Binary and large fixtures are generated here into a temporary directory (nothing big in git).
set -eu
CNCNET=${CNCNET:-build/cncnet}
BAD=tests/data/bad
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT INT TERM
fails=0

fail() { echo "FAIL: $*"; fails=$((fails + 1)); }

# expect_bad FILE FRAGMENT: exit status 2, one line on stderr containing FRAGMENT, no stdout.
expect_bad() {
    rc=0
    "$CNCNET" info "$1" > "$T/out" 2> "$T/err" || rc=$?
    lines=$(wc -l < "$T/err")
    if [ "$rc" -ne 2 ]; then fail "$1: exit $rc, want 2 ($(cat "$T/err"))"
    elif [ "$lines" -ne 1 ]; then fail "$1: $lines lines on stderr, want 1: $(cat "$T/err")"
    elif ! grep -qF -- "$2" "$T/err"; then fail "$1: message '$(cat "$T/err")' lacks '$2'"
    elif [ -s "$T/out" ]; then fail "$1: wrote to stdout"
    else echo "ok   $1: $(cat "$T/err")"; fi
}

# 1. Stored fixtures, each beside its .expect.
n=0
for f in "$BAD"/*; do
    case "$f" in *.expect) continue ;; esac
    [ -f "$f.expect" ] || { fail "$f has no $f.expect"; continue; }
    expect_bad "$f" "$(cat "$f.expect")"
    n=$((n + 1))
done
[ "$n" -ge 15 ] || fail "only $n stored bad fixtures found"

# 2. Generated cases: the file, then its expected fragment.
python3 - "$T" <<'PY'
import struct, sys, os
d = sys.argv[1]
def stl(name, tris, header=b"\0" * 80, claim=None, cut=None):
    b = header + struct.pack("<I", len(tris) if claim is None else claim)
    for t in tris:
        b += struct.pack("<12fH", 0, 0, 0, *[c for v in t for c in v], 0)
    if cut is not None:
        b = b[:cut]
    open(os.path.join(d, name), "wb").write(b)
tri = ((0, 0, 0), (1, 0, 0), (0, 1, 0))
stl("truncated.stl", [tri] * 31, claim=100, cut=84 + 50 * 30 + 25)
stl("claim_2gb.stl", [tri], claim=42949673)              # 84 + 50 n = 2.1 GB claimed
open(os.path.join(d, "short_header.stl"), "wb").write(b"\0" * 40)
stl("zero_count.stl", [], claim=0)
stl("nan_binary.stl", [((0, 0, 0), (float("nan"), 0, 0), (0, 1, 0))])
stl("inf_binary.stl", [((0, 0, 0), (1, 0, 0), (0, float("inf"), 0))])
stl("zero_area_binary.stl", [((0, 0, 0), (1, 1, 1), (2, 2, 2))] * 3)
PY
mkdir "$T/a_directory.stl"
expect_bad "$T/truncated.stl" "truncated binary STL: header claims 100 triangles (5084 bytes) but the file holds 1609 bytes (30 whole triangles)"
expect_bad "$T/claim_2gb.stl" "header claims 42949673 triangles"
expect_bad "$T/short_header.stl" "shorter than the 84-byte header"
expect_bad "$T/zero_count.stl" "no triangles (binary STL header says 0)"
expect_bad "$T/nan_binary.stl" "triangle 1 has a non-finite coordinate"
expect_bad "$T/inf_binary.stl" "triangle 1 has a non-finite coordinate"
expect_bad "$T/zero_area_binary.stl" "all 3 triangles have zero area"
expect_bad "$T/a_directory.stl" "is a directory"
expect_bad "$T/missing.stl" "No such file or directory"

# 3. Good files: the L prism (closed forms: 12 vertices, 20 triangles, area 23, volume 6,
#    bbox size 3 x 2 x 1.5) as ASCII STL, as binary STL with a "solid" header, and as OBJ.
python3 - "$T" <<'PY'
import struct, sys, os
d = sys.argv[1]
P = [(0, 0), (3, 0), (3, 1), (1, 1), (1, 2), (0, 2)]
V = [(x, y, z) for z in (0, 1.5) for (x, y) in P]
T = []
for k in range(1, 5):
    T += [(0, k + 1, k), (6, 6 + k, 7 + k)]
for i in range(6):
    j = (i + 1) % 6
    T += [(i, j, 6 + j), (i, 6 + j, 6 + i)]
with open(os.path.join(d, "l.obj"), "w") as f:
    f.write("mtllib missing.mtl\n")                      # OpenMesh warns: counted, not printed
    f.writelines("v %g %g %g\n" % v for v in V)
    f.writelines("f %d %d %d\n" % (a + 1, b + 1, c + 1) for a, b, c in T)
with open(os.path.join(d, "l_ascii.stl"), "w") as f:
    f.write("solid l\n")
    for t in T:
        f.write(" facet normal 0 0 0\n  outer loop\n")
        f.writelines("   vertex %g %g %g\n" % V[i] for i in t)
        f.write("  endloop\n endfacet\n")
    f.write("endsolid l\n")
b = b"solid binary STL from a CAD tool".ljust(80, b" ") + struct.pack("<I", len(T))
for t in T:
    b += struct.pack("<12fH", 0, 0, 0, *[c for i in t for c in V[i]], 0)
open(os.path.join(d, "l_binary_solid.stl"), "wb").write(b)
# the same part in centimetres: 0.3 x 0.2 x 0.15 cm
with open(os.path.join(d, "l_cm.obj"), "w") as f:
    f.writelines("v %g %g %g\n" % tuple(c / 10 for c in v) for v in V)
    f.writelines("f %d %d %d\n" % (a + 1, b + 1, c + 1) for a, b, c in T)
PY

check_json() { # FILE [info options...]: JSON keys and the closed-form figures
    f=$1; shift
    rc=0
    "$CNCNET" info "$f" --json "$@" > "$T/j" 2> "$T/err" || rc=$?
    if [ "$rc" -ne 0 ] || [ -s "$T/err" ]; then fail "$f: exit $rc, stderr '$(cat "$T/err")'"; return; fi
    if python3 - "$T/j" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
keys = ["file", "units", "mm_per_unit", "weld_tol_mm", "vertices_raw", "triangles_raw",
        "vertices", "triangles", "welded", "dropped", "bbox_mm", "area_mm2", "volume_mm3",
        "boundary_edges", "nonmanifold_edges", "inconsistent_edges", "degenerate_triangles",
        "components", "watertight", "consistently_oriented", "reader_warnings"]
missing = [k for k in keys if k not in j]
assert not missing, "missing keys %s" % missing
assert j["vertices"] == 12 and j["triangles"] == 20, (j["vertices"], j["triangles"])
# OpenMesh's readers hold coordinates in single precision: relative tolerance 1e-6
assert abs(j["area_mm2"] - 23) < 23e-6 and abs(j["volume_mm3"] - 6) < 6e-6, (j["area_mm2"], j["volume_mm3"])
assert all(abs(a - b) < 1e-5 for a, b in zip(j["bbox_mm"]["size"], [3, 2, 1.5])), j["bbox_mm"]
assert j["watertight"] is True and j["components"] == 1 and j["boundary_edges"] == 0
PY
    then echo "ok   $f --json $*"; else fail "$f: JSON check"; fi
}
check_json "$T/l_ascii.stl"
check_json "$T/l_binary_solid.stl"
check_json "$T/l.obj"
check_json "$T/l_cm.obj" --units cm
"$CNCNET" info "$T/l.obj" --json | grep -q '"reader_warnings":[[:space:]]*[1-9]' \
    || fail "OpenMesh's missing-material warning was not counted"
"$CNCNET" info "$T/l_ascii.stl" --json | grep -q '"vertices_raw":[[:space:]]*12' \
    || fail "ASCII STL raw vertex count"

# Binary OFF and PLY (written here, not by OpenMesh): the unit right tetrahedron, volume 1/6.
python3 - "$T" <<'PY'
import struct, sys, os
d = sys.argv[1]
V = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
F = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
b = b"OFF BINARY\n" + struct.pack("<3i", 4, 4, 0)
b += b"".join(struct.pack("<3f", *v) for v in V) + b"".join(struct.pack("<4i", 3, *f) for f in F)
open(os.path.join(d, "tet.off"), "wb").write(b)
h = (b"ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
     b"property float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n")
h += b"".join(struct.pack("<3f", *v) for v in V) + b"".join(struct.pack("<B3i", 3, *f) for f in F)
open(os.path.join(d, "tet.ply"), "wb").write(h)
PY
for f in tet.off tet.ply; do
    "$CNCNET" info "$T/$f" --json > "$T/j" || { fail "$f: exit $?"; continue; }
    python3 -c 'import json, sys; j = json.load(open(sys.argv[1]))
assert j["triangles"] == 4 and j["vertices"] == 4 and abs(j["volume_mm3"] - 1 / 6) < 1e-7 and j["watertight"], j' "$T/j" \
        && echo "ok   $f (binary)" || fail "$f: binary read"
done

# Human table: exit 0, the main rows present.
"$CNCNET" info "$T/l_binary_solid.stl" > "$T/table" 2> "$T/err" || fail "table: exit $?"
for row in "triangles            20 raw" "bbox size (mm)       3 2 1.5" "volume (mm^3)        6" \
           "area (mm^2)          23" "watertight           yes" "components           1"; do
    grep -qF "$row" "$T/table" || fail "table lacks '$row'"
done
[ -s "$T/err" ] && fail "table: stderr not empty: $(cat "$T/err")"

# A defective but readable mesh is reported, not an error: one missing triangle (exit 0).
head -n -1 "$T/l.obj" > "$T/open.obj"
"$CNCNET" info "$T/open.obj" > "$T/table" || fail "open mesh: exit $?"
grep -qF "boundary edges       3" "$T/table" || fail "open mesh: boundary edges"
grep -qF "watertight           no" "$T/table" || fail "open mesh: watertight"

# 3b. An OFF with its counts on the header line (OpenSCAD writes them so; OpenMesh's reader
# misreads it): a unit cube of six quads with a colour on one, fan-split into 12 triangles.
cat > "$T/inline.off" <<'OFF'
OFF 8 6 0
# a comment line
0 0 0
1 0 0
1 1 0
0 1 0
0 0 1
1 0 1
1 1 1
0 1 1
4 0 3 2 1
4 4 5 6 7
4 0 1 5 4 255 0 0
4 2 3 7 6
4 1 2 6 5
4 3 0 4 7
OFF
"$CNCNET" info "$T/inline.off" > "$T/table" || fail "inline OFF: exit $?"
grep -qF "triangles            12 raw, 12 kept" "$T/table" || fail "inline OFF: $(grep triangles "$T/table")"
grep -qF "watertight           yes" "$T/table" || fail "inline OFF: not watertight"
grep -qF "volume (mm^3)        1" "$T/table" || fail "inline OFF: volume $(grep volume "$T/table")"
sed 's/^4 3 0 4 7$/4 3 0 4 9/' "$T/inline.off" > "$T/inline-bad.off"
"$CNCNET" info "$T/inline-bad.off" > "$T/table" || fail "inline OFF with a bad face: exit $?"
grep -qF "triangles            10 raw" "$T/table" || fail "inline OFF, bad face: $(grep triangles "$T/table")"
grep -qF "(1 more dropped" "$T/table" || fail "inline OFF, bad face not counted: $(grep -i dropped "$T/table")"

# 4. --scale-to with -o: the written mesh's longest side is the stated size, its proportions kept.
"$CNCNET" info "$T/l.obj" --json > "$T/orig.json" || fail "json: exit $?"
"$CNCNET" info "$T/l.obj" --scale-to 250 -o "$T/scaled.stl" > /dev/null || fail "--scale-to: exit $?"
"$CNCNET" info "$T/scaled.stl" --json > "$T/scaled.json" || fail "scaled: exit $?"
python3 - "$T/orig.json" "$T/scaled.json" <<'PY' || fail "--scale-to: sizes"
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
sa, sb = a["bbox_mm"]["size"], b["bbox_mm"]["size"]
k = 250 / max(sa)
assert abs(max(sb) - 250) < 1e-3, sb
assert all(abs(x * k - y) < 1e-3 for x, y in zip(sa, sb)), (sa, sb)
assert b["triangles"] == a["triangles"], (a["triangles"], b["triangles"])
PY
[ -f "$T/scaled.stl" ] || fail "-o wrote nothing"

# 5. Usage errors exit 2; --help exits 0 on stdout.
for args in "" "--units ft $T/l.obj" "--weld -1 $T/l.obj" "--bogus $T/l.obj" "$T/l.obj $T/l.obj" "--units" \
    "--scale-to 0 $T/l.obj" "--scale-to -5 $T/l.obj" "--scale-to 1e6 $T/l.obj" "--scale-to x $T/l.obj" "-o"; do
    rc=0
    # shellcheck disable=SC2086
    "$CNCNET" info $args > /dev/null 2>&1 || rc=$?
    [ "$rc" -eq 2 ] || fail "info $args: exit $rc, want 2"
done
"$CNCNET" info --help | grep -q -- "--units" || fail "--help lacks --units"

if [ "$fails" -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "info.sh: all passed"
