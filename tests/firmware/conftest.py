"""Builds the firmware, the host tools and the simavr harness once per session.

Nothing is skipped: when the AVR toolchain or libsimavr is missing,
firmware/install-deps.sh installs it (apt-get); when that fails the tests fail
and say why.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware"
sys.path.insert(0, str(FIRMWARE / "sim"))  # trhil, the harness client

REQUIRED = ["avr-gcc", "avr-g++", "avr-objcopy", "avr-size", "g++", "gcc", "make"]
REQUIRED_FILES = [
    "/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h",
    "/usr/include/simavr/sim_avr.h",
    "/usr/include/avr/io.h",
    "/usr/include/libelf.h",
]


def _toolchain_missing() -> list[str]:
    missing = [t for t in REQUIRED if shutil.which(t) is None]
    missing += [f for f in REQUIRED_FILES if not os.path.exists(f)]
    # avr-libc installs its headers under /usr/lib/avr/include
    if "/usr/include/avr/io.h" in missing and os.path.exists("/usr/lib/avr/include/avr/io.h"):
        missing.remove("/usr/include/avr/io.h")
    return missing


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)


@pytest.fixture(scope="session", autouse=True)
def firmware_built() -> Path:
    missing = _toolchain_missing()
    if missing:
        r = _run([str(FIRMWARE / "install-deps.sh")])
        if r.returncode != 0:
            pytest.fail(
                "firmware toolchain missing (%s) and firmware/install-deps.sh failed "
                "(rc=%d):\n%s\n%s" % (", ".join(missing), r.returncode, r.stdout[-2000:],
                                      r.stderr[-2000:]),
                pytrace=False,
            )
        still = _toolchain_missing()
        if still:
            pytest.fail("still missing after install-deps.sh: " + ", ".join(still), pytrace=False)
    r = _run(["make", "-s", "-C", "firmware", "all", "harness", "host-tools"])
    if r.returncode != 0:
        pytest.fail("make -C firmware failed:\n" + r.stdout[-3000:] + r.stderr[-3000:],
                    pytrace=False)
    return FIRMWARE / "build"
