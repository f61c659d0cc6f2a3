"""What the whole suite shares.

Plain helpers (the CLI runner ``tr``, the numerical Jacobian ``num_jac``,
``read_csv``) are in tests/helpers.py; teaching and repeating on the simulator
through the product's factories is tests/integration/sim_passes.py. This file
makes both importable by name from any test file, whatever pytest's import mode.
"""

from __future__ import annotations

import sys
from pathlib import Path

_HERE = Path(__file__).resolve().parent
for _folder in (_HERE, _HERE / "integration"):
    if str(_folder) not in sys.path:
        sys.path.insert(0, str(_folder))

# `make test` runs on three workers (pytest-xdist, --dist loadgroup; pyproject's addopts) on a
# two-core machine. The tests that run in real time (the firmware on simavr, the live view,
# signals, the NTRIP relay's 0.2 s) go to one worker, in order, so that no two of them compete
# for the chip's wall clock: that worker waits on its ptys most of its 2.5 minutes (~40 s of CPU),
# so the simulated passes, which run as fast as the CPU allows, get two workers of their own to
# keep both cores busy (on 00ad749, idle: -n 2 4 min 52 s wall, -n 3 3 min 58 s).
REAL_TIME = ("test_live_view.py", "test_signals.py", "test_ntrip.py")


def _is_firmware_test(item) -> bool:
    return (_HERE / "firmware") in Path(str(item.fspath)).resolve().parents


def pytest_collection_modifyitems(config, items):
    import pytest

    from helpers import firmware_toolchain_missing

    # Without the AVR toolchain (a machine where `make test` could not apt-get it) the firmware tests
    # are set aside, and pytest_terminal_summary says why in one line; with it, a build that fails fails them.
    if any(_is_firmware_test(i) for i in items) and firmware_toolchain_missing():
        aside = [i for i in items if _is_firmware_test(i)]
        items[:] = [i for i in items if not _is_firmware_test(i)]
        config.hook.pytest_deselected(items=aside)
    for item in items:
        path = Path(str(item.fspath))
        if "firmware" in path.parts or path.name in REAL_TIME:
            item.add_marker(pytest.mark.xdist_group("real-time"))


def _runs_firmware_tests(config) -> bool:
    """The run's arguments include tests/firmware/ (or a file in it)."""
    fw = _HERE / "firmware"
    for a in config.args or [str(_HERE)]:
        p = Path(a.split("::")[0]).resolve()
        if p == fw or p in fw.parents or fw in p.parents:
            return True
    return False


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    from helpers import firmware_toolchain_missing

    missing = firmware_toolchain_missing()
    if missing and _runs_firmware_tests(config):
        terminalreporter.write_line(f"SKIPPED tests/firmware/ (deselected): firmware toolchain missing "
                                    f"({', '.join(missing)}): `make test` installs it (firmware/install-deps.sh, "
                                    "as root or with sudo)")


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def shared_dir(tmp_path_factory) -> Path:
    """One folder for the whole run, every xdist worker's (the parent of the workers' own temporary
    folders; without xdist, the session's): files made once a session live there (helpers.made_once)."""
    import os

    base = tmp_path_factory.getbasetemp()
    folder = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "shared"
    folder.mkdir(exist_ok=True)
    return folder


@pytest.fixture(autouse=True)
def _no_signal_outlives_its_test():
    """A test that ends a command with a signal in this process (cli.main keeps its handler and what it
    heard, as a process ending would) must not stop the next test's pass before it moves."""
    yield
    from teachrepeat.runtime.signals import forget

    forget()
