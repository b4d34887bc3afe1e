#!/bin/sh
# Plan files through `cncnet carve`: a good plan carves; every bad plan in tests/data/plans/bad
# fails with exit status 2 and the message kept in its own "_expect" field, and leaves no output.
. tests/cli/preamble.inc

"$C" carve tests/data/plans/good.json -o "$T/good.stl" --res 64 --quiet || no "good plan: exit $?"
[ -s "$T/good.stl" ] || no "good plan wrote no mesh"

for f in tests/data/plans/bad/*.json; do
    if [ -s "$f" ]; then
        expect=$(sed -n 's/.*"_expect": *"\(.*\)",*$/\1/p' "$f" | head -n 1 | sed 's/\\"/"/g')
    else
        expect="empty file"
    fi
    "$C" carve "$f" -o "$T/bad.stl" --res 16 2> "$T/err"
    rc=$?
    [ $rc -eq 2 ] || no "$f: exit $rc, expected 2"
    grep -qF -- "$expect" "$T/err" || no "$f: expected '$expect', got '$(cat "$T/err")'"
    [ $(wc -l < "$T/err") -eq 1 ] || no "$f: expected one line of error"
    [ -e "$T/bad.stl" ] && no "$f: an output file was written"
done

"$C" carve tests/data/plans/missing.json -o "$T/x.stl" 2> "$T/err"; [ $? -eq 2 ] || no "missing plan file"
grep -q "missing.json" "$T/err" || no "missing plan: message names the file"
"$C" carve tests/data/plans 2>/dev/null -o "$T/x.stl"; [ $? -eq 2 ] || no "directory as plan"
"$C" carve tests/data/plans/good.json 2>/dev/null; [ $? -eq 2 ] || no "missing -o"
"$C" carve tests/data/plans/good.json -o "$T/x.stl" --res 3 2> "$T/err"; [ $? -eq 2 ] || no "--res 3"
grep -q -- "--res" "$T/err" || no "--res message"
"$C" carve --help | grep -q "usage: cncnet carve" || no "carve --help"
ls "$T" | grep -q tmp && no "temporary files left behind"
[ $fail -eq 0 ] && echo "plan.sh: all passed"
exit $fail
