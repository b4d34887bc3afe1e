#!/bin/sh
# Installs the Debian 12 packages cncnet needs to build and test. Idempotent: when every package
# is present it prints nothing and exits 0. Needs root (or sudo) only when something is missing.
set -eu
# Extra packages may be named on the command line (make test-oracle: python3-torch; make
# bench-cam: freecad). `make deps` names none.
PKGS="gcc g++ make libopenmesh-dev libpolyclipping-dev libcjson-dev libdnnl-dev libopenblas-dev libmodbus-dev mbpoll python3-pymodbus python3-serial python3-serial-asyncio socat openmpi-bin libopenmpi-dev libosmesa6-dev libpng-dev libfreetype-dev fonts-dejavu-core chromium $*"
missing=""
for p in $PKGS; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
echo "install-deps: installing:$missing"
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO=sudo
$SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -q
$SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends $missing
