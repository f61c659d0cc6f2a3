#!/bin/sh
# Install the Debian packages the firmware build and tests need, only when
# missing. Idempotent: a second run installs nothing and touches no network.
# `make test` runs it once before pytest starts (its workers share apt's lock).
# Exit 0: all present; 3: apt is not possible here (no apt-get, not root and no
# sudo), one line says so; else apt-get's own failure.
set -eu
# Two runs at once (two checkouts' `make test`) take turns instead of one failing on apt's lock.
if command -v flock >/dev/null 2>&1; then
    exec 9>"${TMPDIR:-/tmp}/teachrepeat-install-deps.lock"
    flock 9
fi
PKGS="gcc-avr avr-libc binutils-avr arduino-core-avr simavr libsimavr-dev libelf-dev g++ make pkg-config"
missing=""
for p in $PKGS; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing="$missing $p"
    fi
done
if [ -z "$missing" ]; then
    echo "install-deps: all firmware packages present"
    exit 0
fi
echo "install-deps: installing:$missing"
if ! command -v apt-get >/dev/null 2>&1; then
    echo "install-deps: no apt-get on this machine; install:$missing" >&2; exit 3
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then SUDO="sudo -n"; else
        echo "install-deps: not root and no sudo without a password; install:$missing" >&2; exit 3; fi
fi
export DEBIAN_FRONTEND=noninteractive
# Wait up to 10 min for another apt (unattended-upgrades, a second checkout) to let go of its lock.
WAIT="-o DPkg::Lock::Timeout=600"
# shellcheck disable=SC2086
$SUDO apt-get $WAIT update -qq
# shellcheck disable=SC2086
$SUDO apt-get $WAIT install -y -qq --no-install-recommends $missing
echo "install-deps: done"
