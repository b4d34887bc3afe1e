#!/bin/sh
# Oracle: the linear layer and the LSTM cell of nn.h against PyTorch with the same weights
# (outputs and gradients). Needs Debian's python3-torch, which `make test-oracle` installs; in
# `make test` without it the script exits 77, which tests/run-tests.sh reports as SKIP (never as
# a pass).
set -eu
CNCNET=${CNCNET:-build/cncnet}
if ! /usr/bin/python3 -c 'import torch' 2>/dev/null; then
    echo "skip: /usr/bin/python3 has no torch (Debian python3-torch; make test-oracle installs it)"
    exit 77
fi
B=$(dirname "$CNCNET")
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT INT TERM
${CC:-cc} -std=c11 -O1 -fopenmp -Iinclude -o "$T/nn_dump" tests/oracle/nn_dump.c "$B/libcncnet.a" \
    -lOpenMeshTools -lOpenMeshCore -lcjson -ldnnl -lopenblas -lstdc++ -lm
"$T/nn_dump" "$T/dump.txt"
/usr/bin/python3 tests/oracle/torch_nn.py "$T/dump.txt"
