# Sourced by the Modbus CLI test scripts (not a test itself: run-tests.sh runs tests/cli/*.sh
# only). C: the binary under test; PY: the Python with the peers (tests/modbus/*.py); D: those
# peers; T: a scratch directory; pids: the background processes this script started, killed by
# PID and T removed on exit; no MSG: record a failure; waitfile FILE: wait for FILE to be written
# (a server's --port-file), at most WAITFILE_TRIES x 20 ms (default 200: 4 s).
set -u
C=${CNCNET:-build/cncnet}
PY=/usr/bin/python3
export PYTHONDONTWRITEBYTECODE=1 # no __pycache__ in the tree
D=tests/modbus
T=$(mktemp -d)
pids=""
cleanup() {
    for p in $pids; do kill "$p" 2>/dev/null; done
    rm -rf "$T"
}
trap cleanup EXIT
fail=0
no() { echo "FAIL: $*"; fail=1; }
waitfile() { i=0; while [ ! -s "$1" ] && [ $i -lt "${WAITFILE_TRIES:-200}" ]; do sleep 0.02; i=$((i+1)); done; [ -s "$1" ]; }
