"""Builds the firmware, the host tools and the simavr harness once per session.

The AVR toolchain and libsimavr are installed before pytest starts, by ``make test``
(its ``firmware-deps`` prerequisite runs firmware/install-deps.sh once: pytest's workers
running apt-get each from a fixture had one fail on apt's lock). When they are missing
here, tests/conftest.py sets every firmware test aside and says in one line what is
missing and how to install it; a build that fails with them present fails the tests and says why.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware"
sys.path.insert(0, str(FIRMWARE / "sim"))  # trhil, the harness client


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)


@pytest.fixture(scope="session", autouse=True)
def firmware_built() -> Path:
    # tests/conftest.py sets these tests aside when the toolchain is missing (helpers.firmware_toolchain_missing)
    r = _run(["make", "-s", "-C", "firmware", "all", "harness", "host-tools"])
    if r.returncode != 0:
        pytest.fail("make -C firmware failed:\n" + r.stdout[-3000:] + r.stderr[-3000:],
                    pytrace=False)
    return FIRMWARE / "build"
