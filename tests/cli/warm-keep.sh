#!/bin/sh
# Training corrects its warm start without losing it (docs/training.md, "What training keeps"):
# after every Adam step, the inference's training-grid IoU stays at the first inference's (the
# warm start's passes and drills), within 0.002. Before, a correction that moved a pass resting
# on a floor 1e-4 into it was refused with the pass: samples/bracket.stl fell from 0.976 to 0.30
# after one step.
. tests/cli/preamble.inc

"$C" plan samples/bracket.stl -o "$T/b" --iters 3 --seed 1 --res 64 --no-pictures --no-post \
    --quiet 2> "$T/err" || no "plan: exit $? ($(tail -n 1 "$T/err"))"
awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "infer_iou") c = i; next }
         NR == 2 { first = $c }
         { if ($c < first - 0.002) bad = bad " " NR - 1 ":" $c }
         END { if (!c || NR < 4) { print "no curve"; exit 1 }
               if (bad != "") { print "first " first ", below it at" bad; exit 1 }
               print "inference IoU first " first ", last " $c }' "$T/b/bracket.curve.csv" ||
    no "the trained inference lost the warm start"
exit $fail
