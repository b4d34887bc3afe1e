#!/bin/sh
# Data-parallel pretraining over Open MPI (np 2 on this machine's cores, tiny model and grid):
#  - the all-reduced gradient of np 2 (one part per rank) equals one process's gradient of the
#    same two parts as one batch (Adam's first moment after one step is (1 - beta1) g);
#  - every rank's parameter CRC-32 agrees after 5 steps, and equals the checkpoint's weights;
#  - a checkpoint written under np 2 resumes under np 1;
#  - more ranks than parts is refused (exit 2).
# Without mpirun the script is skipped (77); with mpirun but a cncnet built without MPI, the
# launch must be refused with "built without MPI" (exit 2), then skipped.
. tests/cli/preamble.inc
export OMP_NUM_THREADS=1
command -v mpirun > /dev/null 2>&1 || { echo "mpirun not installed (openmpi-bin)"; exit 77; }
# as root, and more ranks than cores on a small machine; shared memory only (no network)
MPI="mpirun --allow-run-as-root --oversubscribe --mca btl self,vader"
# Under `make asan`, Open MPI's runtime keeps allocations of MPI_Init and of components it
# dlopens and unloads (no frame of ours, "<unknown module>": not suppressible by name), so this
# script runs without leak checking; train.sh checks the single-process training for leaks.
case "${ASAN_OPTIONS:-}" in *detect_leaks=1*) export ASAN_OPTIONS="$ASAN_OPTIONS:detect_leaks=0" ;; esac
SMALL="--grid 16 --hidden 16 --width 16 --rough-cells 48 --quiet"
mkdir "$T/corpus"
for k in plate slot; do "$C" gen --kind $k --seed 3 -o "$T/corpus/$k.stl" > /dev/null || no "gen $k"; done

$MPI -np 2 "$C" train "$T/corpus" -o "$T/np2.ckpt" --iters 1 --clip 0 $SMALL 2> "$T/err"; rc=$?
if grep -q "built without MPI" "$T/err"; then
    [ $rc -eq 2 ] || no "a build without MPI under mpirun: exit $rc, expected 2"
    [ $fail -eq 0 ] || exit $fail
    echo "this cncnet is built without MPI (mpirun refused, as it should be)"; exit 77
fi
[ $rc -eq 0 ] || no "np 2: exit $rc $(cat "$T/err")"
"$C" train "$T/corpus" -o "$T/np1.ckpt" --iters 1 --clip 0 --batch 2 $SMALL || no "np 1 --batch 2"
python3 - "$T/np2.ckpt" "$T/np1.ckpt" <<'PY' || no "the np 2 all-reduced gradient differs from the single-process batch's"
import json, struct, sys
def load(p):
    b = open(p, "rb").read()
    L = struct.unpack_from("<I", b, 12)[0]
    h = json.loads(b[16:16 + L])
    P = h["n_params"]
    f = struct.unpack_from("<%df" % (3 * P), b, 16 + L)
    return h, f[:P], f[P:2 * P]
h2, p2, m2 = load(sys.argv[1]); h1, p1, m1 = load(sys.argv[2])
assert h2["iterations"] == h1["iterations"] == 1, (h2["iterations"], h1["iterations"])
g2 = [2 * x for x in m2]; g1 = [2 * x for x in m1]   # m = (1 - 0.5) g after one step
scale = max(abs(x) for x in g1)
assert scale > 0, "zero gradient: nothing tested"
diff = max(abs(a - b) for a, b in zip(g1, g2))
nz = sum(1 for x in g1 if x != 0)
print("gradient: %d of %d non-zero, max |g| %.4g, max difference %.3g" % (nz, len(g1), scale, diff))
assert diff <= 1e-5 * scale, diff
PY

# 5 steps under np 2: every rank's CRC agrees, and is the CRC of the weights saved
$MPI -np 2 "$C" train "$T/corpus" -o "$T/five_log.ckpt" --iters 5 --every 5 --grid 16 --hidden 16 --width 16 --rough-cells 48 > /dev/null 2> "$T/five.err" || no "np 2, 5 steps (logged)"
line=$(grep "checkpoint .* at iteration 5; parameter CRC-32 by rank:" "$T/five.err")
[ -n "$line" ] || no "no CRC line after 5 steps: $(cat "$T/five.err")"
python3 - "$T/five_log.ckpt" "$line" <<'PY' || no "the ranks' parameter CRCs after 5 steps"
import json, struct, sys, zlib
b = open(sys.argv[1], "rb").read()
L = struct.unpack_from("<I", b, 12)[0]
P = json.loads(b[16:16 + L])["n_params"]
crc = "%08x" % zlib.crc32(b[16 + L:16 + L + 4 * P])
ranks = sys.argv[2].split("by rank:")[1].split()
assert len(ranks) == 2 and ranks[0] == ranks[1] == crc, (ranks, crc)
PY

# written under np 2, resumed under np 1
"$C" train "$T/corpus" -o "$T/five_log.ckpt" --iters 2 --resume > "$T/resume.out" 2>&1 || no "resume under np 1: $(cat "$T/resume.out")"
grep -q "7 iterations (2 in this run)" "$T/resume.out" || no "resume under np 1: $(cat "$T/resume.out")"

# more ranks than parts
$MPI -np 3 "$C" train "$T/corpus" -o "$T/np3.ckpt" --iters 1 $SMALL 2> "$T/err"; rc=$?
[ $rc -eq 2 ] && grep -q "only 2 parts" "$T/err" || no "np 3 on 2 parts: exit $rc $(cat "$T/err")"
[ -e "$T/np3.ckpt" ] && no "np 3 on 2 parts wrote a checkpoint"
# rank 0 cannot write the checkpoint: every rank learns it and stops with it (exit 3), none waits
# for rank 0 in the next all-reduce
timeout 120 $MPI -np 2 "$C" train "$T/corpus" -o "$T/nodir/x.ckpt" --iters 2 --every 1 $SMALL 2> "$T/err"; rc=$?
[ $rc -eq 3 ] && grep -q "x.ckpt: cannot create" "$T/err" && grep -q "rank 0 could not write the checkpoint" "$T/err" ||
    no "np 2, rank 0 cannot save: exit $rc $(cat "$T/err")"
[ $fail -eq 0 ] && echo "mpi.sh: all passed"
exit $fail
