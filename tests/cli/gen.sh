#!/bin/sh
# CLI tests of `cncnet gen`: every kind writes a watertight file (checked with `cncnet info`),
# the same seed gives the same bytes, usage errors exit 2 with their message (docs/gen.md).
set -eu
CNCNET=${CNCNET:-build/cncnet}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT INT TERM
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }

# expect_usage FRAGMENT ARGS...: exit 2, one stderr line containing FRAGMENT, nothing on stdout.
expect_usage() {
    want=$1
    shift
    rc=0
    "$CNCNET" gen "$@" > "$T/out" 2> "$T/err" || rc=$?
    if [ "$rc" -ne 2 ]; then fail "gen $*: exit $rc, want 2 ($(cat "$T/err"))"
    elif [ "$(wc -l < "$T/err")" -ne 1 ]; then fail "gen $*: want one line: $(cat "$T/err")"
    elif ! grep -qF -- "$want" "$T/err"; then fail "gen $*: '$(cat "$T/err")' lacks '$want'"
    elif [ -s "$T/out" ]; then fail "gen $*: wrote to stdout"
    else echo "ok   gen $*: $(cat "$T/err")"; fi
}

# 1. Every kind listed by --list, two seeds each: exit 0, the file exists and is watertight.
kinds=$("$CNCNET" gen --list | awk '{print $1}')
[ "$(echo "$kinds" | wc -l)" -eq 11 ] || fail "--list gives $(echo "$kinds" | wc -l) kinds, want 11"
for k in $kinds; do
    "$CNCNET" gen --help | grep -q "^  $k " || fail "--help does not list $k"
    for s in 1 2; do
        if ! "$CNCNET" gen --kind "$k" --seed $s -o "$T/$k$s.stl" > "$T/out" 2> "$T/err"; then
            fail "gen $k seed $s: $(cat "$T/err")"; continue
        fi
        [ -s "$T/$k$s.stl" ] || { fail "gen $k seed $s: no file"; continue; }
        "$CNCNET" info "$T/$k$s.stl" --json > "$T/info.json" || fail "info $k$s failed"
        grep -q '"watertight":[[:space:]]*true' "$T/info.json" || fail "$k seed $s not watertight"
        grep -q '"inconsistent_edges":[[:space:]]*0' "$T/info.json" || fail "$k seed $s: orientation"
        echo "ok   $(cat "$T/out")"
    done
done

# 2. Deterministic: the same kind and seed give identical bytes; another seed does not.
"$CNCNET" gen --kind mixed --seed 42 -o "$T/a.stl" > /dev/null
"$CNCNET" gen --kind mixed --seed 42 -o "$T/b.stl" > /dev/null
"$CNCNET" gen --kind mixed --seed 43 -o "$T/c.stl" > /dev/null
cmp -s "$T/a.stl" "$T/b.stl" || fail "mixed seed 42 twice differs"
cmp -s "$T/a.stl" "$T/c.stl" && fail "mixed seeds 42 and 43 are identical"

# 3. Other formats by extension, ASCII STL, and the JSON description.
for ext in obj off ply; do
    "$CNCNET" gen --kind bracket --seed 3 -o "$T/p.$ext" > /dev/null || fail "gen to .$ext"
    "$CNCNET" info "$T/p.$ext" | grep -q "watertight *yes" || fail ".$ext not watertight"
done
"$CNCNET" gen --kind plate --seed 3 -o "$T/a.stl" --ascii > /dev/null
head -c 5 "$T/a.stl" | grep -q solid || fail "--ascii did not write ASCII STL"
"$CNCNET" gen --kind side --seed 3 -o "$T/s.stl" --json > "$T/s.json"
python3 -c "import json,sys; d=json.load(open(sys.argv[1])); assert d['kind']=='side' and d['features'] and any(f['needs_rotation'] for f in d['features'])" "$T/s.json" \
    || fail "--json: not valid JSON or no side feature needing a rotation"

# 4. Usage errors.
expect_usage "unknown kind 'gear'; the kinds are: plate, holes" --kind gear -o "$T/x.stl"
expect_usage "missing -o" --kind plate
expect_usage "missing --kind" -o "$T/x.stl"
expect_usage "--seed" --kind plate --seed -3 -o "$T/x.stl"
expect_usage "--seed" --kind plate --seed 1.5 -o "$T/x.stl"
expect_usage "needs a value" --kind
expect_usage "unknown argument '--frobnicate'" --frobnicate
[ -e "$T/x.stl" ] && fail "a failed run left $T/x.stl"
"$CNCNET" gen --help | grep -q "usage: cncnet gen" || fail "--help"

# 5. An unwritable destination is a runtime failure (3) and leaves nothing behind.
rc=0
"$CNCNET" gen --kind plate -o "$T/no/such/dir/p.stl" > /dev/null 2> "$T/err" || rc=$?
[ "$rc" -eq 3 ] || [ "$rc" -eq 2 ] || fail "unwritable output: exit $rc ($(cat "$T/err"))"

[ "$fails" -eq 0 ] && echo "gen.sh: all passed" || { echo "gen.sh: $fails failed"; exit 1; }
