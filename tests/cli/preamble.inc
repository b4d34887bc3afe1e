# Sourced by the CLI test scripts (not a test itself: run-tests.sh runs tests/cli/*.sh only).
# C: the binary under test; T: a scratch directory removed on exit; no MSG: record a failure.
set -u
C=${CNCNET:-build/cncnet}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail=0
no() { echo "FAIL: $*"; fail=1; }
