#!/bin/sh
# The training stage from the command line, on small grids so it runs in seconds:
#  - plan writes plan, mesh, report and curve; carving the plan again reproduces the report's IoU;
#  - --iters N --seed S reproduces a run byte for byte;
#  - SIGINT stops a run and still writes the best plan (exit 130);
#  - train writes a checkpoint, --resume continues it, plan --model fine-tunes from it;
#  - --export-fp16 writes the weights alone in half precision: plan --model reads it, --resume
#    refuses it, a cut or garbled copy is refused;
#  - --pretrained / $CNCNET_MODEL start from a model that fits (as --model would), say why not
#    and start from scratch otherwise; --no-model and CNCNET_MODEL=none start from scratch;
#  - truncated, foreign and incompatible checkpoints and bad options are refused (exit 2).
. tests/cli/preamble.inc
export OMP_NUM_THREADS=2

"$C" gen --kind step --seed 4 -o "$T/step.stl" > /dev/null || no "gen"
"$C" plan "$T/step.stl" -o "$T/a" --grid 16 --iters 3 --res 64 --seed 7 --no-pictures --quiet || no "plan: exit $?"
for f in step.plan.json step.result.stl step.report.json step.curve.csv step.nc step.tbl; do
    [ -s "$T/a/$f" ] || no "plan did not write $f"
done
python3 - "$T/a/step.report.json" "$T/a/step.curve.csv" <<'PY' || no "report/curve content"
import json, sys
r = json.load(open(sys.argv[1]))
for k in ("iou", "f1", "cd", "nc", "seconds", "ops", "iters"):
    assert k in r, k
assert r["iters"] == 3 and 0 <= r["iou"] <= 1 and r["ops"] >= 1, r
lines = open(sys.argv[2]).read().split("\n")
assert lines[0].startswith("iter,seconds,loss"), lines[0]
assert len([l for l in lines[1:] if l]) == 3
PY
# the plan carved again gives the reported IoU exactly
"$C" carve "$T/a/step.plan.json" -o "$T/again.stl" --res 64 --quiet || no "carve the plan"
"$C" eval "$T/step.stl" "$T/again.stl" --json > "$T/ev.json" || no "eval"
python3 - "$T/a/step.report.json" "$T/ev.json" <<'PY' || no "carved plan does not reproduce the reported IoU"
import json, sys
a, b = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
assert a["iou"] == b["iou"] and a["cd"] == b["cd"], (a["iou"], b["iou"], a["cd"], b["cd"])
PY
# reproducible
"$C" plan "$T/step.stl" -o "$T/b" --grid 16 --iters 3 --res 64 --seed 7 --no-pictures --quiet || no "plan again"
cmp -s "$T/a/step.plan.json" "$T/b/step.plan.json" || no "--iters 3 --seed 7 is not reproducible"

# SIGINT: stops, writes the best plan so far, exit 130
"$C" plan "$T/step.stl" -o "$T/int" --grid 16 --time 60 --res 32 --no-pictures --quiet &
pid=$!
sleep 3
kill -INT $pid
wait $pid
rc=$?
[ $rc -eq 130 ] || no "SIGINT: exit $rc, expected 130"
[ -s "$T/int/step.plan.json" ] || no "SIGINT: no plan written"

# train, resume, fine-tune
mkdir "$T/corpus"
for k in plate slot; do "$C" gen --kind $k --seed 3 -o "$T/corpus/$k.stl" > /dev/null; done
"$C" train "$T/corpus" -o "$T/m.ckpt" --iters 2 --every 1 --grid 16 --hidden 16 --width 16 --quiet || no "train"
[ -s "$T/m.ckpt" ] || no "no checkpoint"
"$C" train "$T/corpus" -o "$T/m.ckpt" --iters 1 --resume > "$T/resume.out" || no "train --resume"
grep -q "3 iterations" "$T/resume.out" || no "resume did not continue the count: $(cat "$T/resume.out")"
# the curve: one line per step, every term, the gradient norm and its blocks (whose squares
# sum to the norm's square); the loss is the sum of its terms
"$C" train "$T/corpus" -o "$T/c.ckpt" --iters 3 --grid 16 --hidden 16 --width 16 --rough-cells 48 --curve "$T/c.csv" --quiet || no "train --curve"
python3 - "$T/c.csv" <<'PY' || no "train --curve content"
import csv, math, sys
r = list(csv.DictReader(open(sys.argv[1])))
assert len(r) == 3, len(r)
gn = [k for k in r[0] if k.startswith("gn_")]
for k in ("gn_encoder.conv_1", "gn_encoder.conv_5", "gn_lstm.0", "gn_lstm.1", "gn_mill_xy", "gn_drill_xyz"):
    assert k in gn, (k, gn)
assert len(gn) == 14, gn
for x in r:
    g = float(x["grad_norm"]); s = math.sqrt(sum(float(x[k]) ** 2 for k in gn))
    assert g > 0 and abs(s - g) <= 1e-4 * g, (s, g)
    t = sum(float(x[k]) for k in ("loss_m", "loss_d", "loss_s", "loss_c"))
    assert abs(t - float(x["loss"])) <= 1e-4 * max(1, t), (t, x["loss"])
    assert int(float(x["n_mill"])) >= 1 and x["clipped"] in ("0", "1"), x
assert [int(x["iter"]) for x in r] == [1, 2, 3]
PY
"$C" train "$T/corpus" -o "$T/x.ckpt" --warm-start fast 2>/dev/null; [ $? -eq 2 ] || no "train --warm-start fast"
"$C" train "$T/corpus" -o "$T/x.ckpt" --clip -1 2>/dev/null; [ $? -eq 2 ] || no "train --clip -1"
"$C" train "$T/corpus" -o "$T/m.ckpt" --resume --lr 0.001 2>/dev/null; [ $? -eq 2 ] || no "train --resume --lr"
"$C" plan "$T/step.stl" -o "$T/ft" --model "$T/m.ckpt" --grid 16 --iters 1 --res 32 --no-pictures --quiet || no "plan --model"
head -c 1000 "$T/m.ckpt" > "$T/trunc.ckpt"
"$C" plan "$T/step.stl" -o "$T/x" --model "$T/trunc.ckpt" --grid 16 --iters 1 2> "$T/err"; rc=$?
[ $rc -eq 2 ] || no "truncated checkpoint: exit $rc"
grep -q "truncated" "$T/err" || no "truncated checkpoint message: $(cat "$T/err")"
"$C" plan "$T/step.stl" -o "$T/x" --model "$T/step.stl" --grid 16 --iters 1 2> "$T/err"; rc=$?
[ $rc -eq 2 ] && grep -q "not a cncnet checkpoint" "$T/err" || no "foreign checkpoint: $rc $(cat "$T/err")"
"$C" plan "$T/step.stl" -o "$T/x" --model "$T/m.ckpt" --iters 1 2> "$T/err"; rc=$?
[ $rc -eq 2 ] && grep -q "16^3 grid, not 64^3" "$T/err" || no "incompatible checkpoint: $rc $(cat "$T/err")"

# weights-only float16 (docs/checkpoint.md): export, read by plan --model, refused by --resume,
# and a cut or garbled file is refused naming it
"$C" train -o "$T/m.ckpt" --export-fp16 "$T/m16.ckpt" > "$T/exp.out" || no "train --export-fp16: exit $?"
grep -q "m16.ckpt: [0-9]* parameters as float16" "$T/exp.out" || no "export line: $(cat "$T/exp.out")"
s32=$(wc -c < "$T/m.ckpt"); s16=$(wc -c < "$T/m16.ckpt")
[ $((s16 * 5)) -lt "$s32" ] || no "float16 file $s16 bytes, float32 with Adam $s32"
"$C" plan "$T/step.stl" -o "$T/ft16" --model "$T/m16.ckpt" --grid 16 --iters 1 --res 32 --no-pictures --quiet || no "plan --model float16"
"$C" train "$T/corpus" -o "$T/m16.ckpt" --resume --iters 1 2> "$T/err"; rc=$?
[ $rc -eq 2 ] && grep -q "m16.ckpt: a weights-only checkpoint (float16, no Adam moments) cannot be resumed" "$T/err" || no "--resume float16: $rc $(cat "$T/err")"
[ "$(wc -l < "$T/err")" -eq 1 ] || no "--resume float16 says more than one line: $(cat "$T/err")"
head -c 3000 "$T/m16.ckpt" > "$T/t16.ckpt"
"$C" plan "$T/step.stl" -o "$T/x" --model "$T/t16.ckpt" --grid 16 --iters 1 2> "$T/err"; rc=$?
[ $rc -eq 2 ] && grep -q "t16.ckpt: truncated or padded checkpoint" "$T/err" || no "truncated float16: $rc $(cat "$T/err")"
cp "$T/m16.ckpt" "$T/g16.ckpt"
printf '\377\377\377\377' | dd of="$T/g16.ckpt" bs=1 seek=2000 conv=notrunc 2>/dev/null
"$C" plan "$T/step.stl" -o "$T/x" --model "$T/g16.ckpt" --grid 16 --iters 1 2> "$T/err"; rc=$?
[ $rc -eq 2 ] && grep -q "g16.ckpt: checkpoint" "$T/err" || no "garbled float16: $rc $(cat "$T/err")"

# the shipped model's switch (docs/training.md): $CNCNET_MODEL or --pretrained starts from it
# when it fits, exactly as --model would; a tool set that does not fit is said and the plan
# starts from scratch; --no-model and CNCNET_MODEL=none start from scratch
"$C" plan "$T/step.stl" -o "$T/pm" --model "$T/m16.ckpt" --grid 16 --iters 1 --res 32 --no-pictures --quiet || no "plan --model (reference)"
CNCNET_MODEL="$T/m16.ckpt" "$C" plan "$T/step.stl" -o "$T/pp" --paper-tools --grid 16 --iters 1 --res 32 --no-pictures 2> "$T/err" || no "plan with CNCNET_MODEL"
grep -q "starting from the pretrained model .*m16.ckpt" "$T/err" || no "no pretrained line: $(cat "$T/err")"
cmp -s "$T/pm/step.plan.json" "$T/pp/step.plan.json" || no "CNCNET_MODEL's plan differs from --model's"
CNCNET_MODEL="$T/m16.ckpt" "$C" plan "$T/step.stl" -o "$T/pl" --grid 16 --iters 1 --res 32 --no-pictures --quiet 2> "$T/err" || no "plan with CNCNET_MODEL, library tools"
grep -q "pretrained model .*m16.ckpt not used: the model's tool set has 4 milling and 4 drilling tools, not" "$T/err" || no "no refusal line: $(cat "$T/err")"
"$C" plan "$T/step.stl" -o "$T/ps" --no-model --grid 16 --iters 1 --res 32 --no-pictures --quiet || no "plan --no-model"
cmp -s "$T/pl/step.plan.json" "$T/ps/step.plan.json" || no "a model that does not fit changed the plan"
CNCNET_MODEL="$T/m16.ckpt" "$C" plan "$T/step.stl" -o "$T/pn" --no-model --paper-tools --grid 16 --iters 1 --res 32 --no-pictures 2> "$T/err" || no "--no-model with CNCNET_MODEL"
grep -q "pretrained" "$T/err" && no "--no-model still loaded: $(cat "$T/err")"
CNCNET_MODEL=none "$C" plan "$T/step.stl" -o "$T/pn" --pretrained --paper-tools --grid 16 --iters 1 --res 32 --no-pictures 2> "$T/err" || no "CNCNET_MODEL=none"
grep -q "pretrained" "$T/err" && no "CNCNET_MODEL=none still loaded: $(cat "$T/err")"
CNCNET_MODEL="$T/m16.ckpt" "$C" plan "$T/step.stl" -o "$T/pp" --paper-tools --iters 0 --res 32 --rough-cells 48 --no-finish --no-pictures --quiet 2> "$T/err" || no "plan with CNCNET_MODEL, grid 64"
grep -q "not used: the model was trained on a 16^3 grid, not 64^3; starting from scratch" "$T/err" || no "no grid refusal line: $(cat "$T/err")"
"$C" plan "$T/step.stl" -o "$T/x" --model "$T/m16.ckpt" --no-model 2>/dev/null; [ $? -eq 2 ] || no "--model with --no-model"
# not the default (PLAN_PRETRAINED_DEFAULT 0): no flag, no $CNCNET_MODEL, no word of a model,
# although samples/pretrained.ckpt is beside the binary's tree
(unset CNCNET_MODEL; "$C" plan "$T/step.stl" -o "$T/pd" --paper-tools --grid 16 --iters 0 --res 32 --rough-cells 48 --no-finish --no-pictures 2> "$T/err") || no "plan without a model flag"
grep -q "pretrained" "$T/err" && no "the default looked for the shipped model: $(cat "$T/err")"

# plan --stream: the program goes to a controller (ours, on a free loopback port)
"$C" controller --listen 127.0.0.1:0 --port-file "$T/port" --speed 1000 --dump "$T/got.nc" --quiet > /dev/null 2>&1 &
cpid=$!
for i in 1 2 3 4 5 6 7 8 9 10; do [ -s "$T/port" ] && break; sleep 0.2; done
port=$(cat "$T/port" 2>/dev/null)
"$C" plan "$T/step.stl" -o "$T/st" --grid 16 --iters 1 --res 32 --manual-setup --no-pictures --quiet --stream "127.0.0.1:$port" > "$T/stream.out" 2>&1 || no "plan --stream: exit $? $(cat "$T/stream.out")"
cmp -s "$T/got.nc" "$T/st/step.nc" || no "plan --stream: the controller did not receive the program byte for byte"
kill $cpid 2>/dev/null; wait $cpid 2>/dev/null
"$C" plan "$T/step.stl" -o "$T/st" --grid 16 --iters 1 --res 32 --stream nowhere 2>/dev/null; [ $? -eq 2 ] || no "--stream without a port"

# usage errors
"$C" plan 2>/dev/null; [ $? -eq 2 ] || no "plan without a part"
"$C" plan "$T/step.stl" -o "$T/x" --grid 20 2>/dev/null; [ $? -eq 2 ] || no "--grid 20"
"$C" plan "$T/missing.stl" -o "$T/x" 2>/dev/null; [ $? -eq 2 ] || no "missing part"
"$C" train "$T/nothing" -o "$T/m2.ckpt" 2>/dev/null; [ $? -eq 2 ] || no "missing corpus"
"$C" plan "$T/step.stl" -o "$T/x" --warm-start fast 2> "$T/err"; rc=$?
[ $rc -eq 2 ] && grep -q "rough or none" "$T/err" || no "--warm-start fast: $rc $(cat "$T/err")"
"$C" plan "$T/step.stl" -o "$T/x" --rough-cells 4 2>/dev/null; [ $? -eq 2 ] || no "--rough-cells 4"
# the paper's configuration runs without the warm start, and its first milling step is the
# network's own (no roughing pass)
"$C" plan "$T/step.stl" -o "$T/paper" --paper --grid 16 --iters 1 --res 32 --no-post --no-pictures 2> "$T/err" || no "plan --paper"
grep -q "warm start" "$T/err" && no "--paper still warm-starts"
"$C" plan "$T/step.stl" -o "$T/warm" --grid 16 --iters 1 --res 32 --no-post --no-pictures 2> "$T/err" || no "plan (warm start)"
grep -q "warm start: [0-9]* roughing operations" "$T/err" || no "no warm-start line: $(cat "$T/err")"
# --iters 0: no training, the warm start's passes as the plan (test_job checks them exactly)
"$C" plan "$T/step.stl" -o "$T/it0" --grid 16 --iters 0 --res 32 --no-post --no-finish --no-holes 2> "$T/err" || no "plan --iters 0: $(cat "$T/err")"
nr=$(sed -n 's/.*warm start: \([0-9]*\) roughing operations.*/\1/p' "$T/err")
python3 - "$T/it0/step.report.json" "$nr" <<'PY' || no "--iters 0: the plan is not the warm start's"
import json, sys
r = json.load(open(sys.argv[1]))
assert r["iters"] == 0 and r["ops"] == int(sys.argv[2]) > 0, (r["iters"], r["ops"], sys.argv[2])
PY
"$C" plan "$T/step.stl" -o "$T/x" --iters -1 2>/dev/null; [ $? -eq 2 ] || no "--iters -1"
"$C" plan --help | grep -q -- "--model" || no "plan --help"
"$C" train --help | grep -q -- "--resume" || no "train --help"
[ $fail -eq 0 ] && echo "train.sh: all passed"
exit $fail
