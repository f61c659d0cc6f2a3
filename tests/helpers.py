"""Helpers shared by the test files: the CLI runner, a numerical Jacobian, a CSV reader.

Import them as ``from helpers import tr`` (tests/conftest.py puts this folder on
``sys.path``). Fixtures live in tests/conftest.py.
"""

from __future__ import annotations

import csv
import io
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

#: The installed console script of this virtualenv.
EXE = Path(sys.executable).parent / "teachrepeat"


class StepClock:
    """A clock that moves only when slept on: the injected clock of a test that feeds the ports itself."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)


def tr(args, cwd, timeout: float = 180, columns: int = 120) -> subprocess.CompletedProcess:
    """Run ``teachrepeat *args`` in ``cwd`` as a user would; never a traceback, whatever the exit code.

    ``columns`` sets the terminal width rich lays the output out for.
    """
    assert EXE.exists(), f"{EXE} not found: run `make install`"
    res = subprocess.run([str(EXE), *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                         env=dict(os.environ, COLUMNS=str(columns)))
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout, res.stderr
    return res


def num_jac(f, x, eps: float = 1e-6) -> np.ndarray:
    """Central differences, column by column: ``J[:, j] = (f(x + e_j h) - f(x - e_j h)) / 2h``, ``h = eps``."""
    x = np.asarray(x, dtype=float)
    f0 = np.atleast_1d(f(x))
    jac = np.zeros((f0.size, x.size))
    for j in range(x.size):
        xp, xm = x.copy(), x.copy()
        xp[j] += eps
        xm[j] -= eps
        jac[:, j] = (np.atleast_1d(f(xp)) - np.atleast_1d(f(xm))) / (2 * eps)
    return jac


def read_csv(file) -> tuple[dict[str, str], list[dict[str, str]]]:
    """``(meta, rows as dicts)`` of a teachrepeat CSV: ``# key: value`` header lines, then a CSV table."""
    meta, body = {}, []
    with open(file, encoding="utf-8") as f:
        for line in f:
            if line.startswith("#"):
                if ":" in line:
                    k, v = line[1:].split(":", 1)
                    meta[k.strip()] = v.strip()
            else:
                body.append(line)
    return meta, list(csv.DictReader(io.StringIO("".join(body))))


# --------------------------------------------------------------------------- waiting for events, never for a fixed time

#: The longest one event may take on a loaded machine before a test gives up (normally milliseconds).
EVENT_TIMEOUT_S = 30.0


def wait_until(what: str, done, proc=None, timeout_s: float = EVENT_TIMEOUT_S) -> None:
    """Poll ``done()`` every 5 ms until it is true; fail naming ``what`` after ``timeout_s``, or at once when
    ``proc`` (a Popen) has exited meanwhile."""
    import time

    end = time.monotonic() + timeout_s
    while not done():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the process exited ({proc.returncode}) while waiting for {what}")
        if time.monotonic() > end:
            raise AssertionError(f"not within {timeout_s:g} s: {what}")
        time.sleep(0.005)


def wait_for_output(proc, pattern: bytes, what: str, timeout_s: float = EVENT_TIMEOUT_S) -> bytes:
    """Read ``proc.stderr`` (a pipe) until ``pattern`` has appeared; return what was read."""
    import select

    seen = bytearray()

    def arrived() -> bool:
        if select.select([proc.stderr], [], [], 0.05)[0]:
            seen.extend(os.read(proc.stderr.fileno(), 65536))
        return pattern in seen

    wait_until(what, arrived, proc, timeout_s)
    return bytes(seen)


def wait_until_reading(proc, device: str) -> bytes:
    """Wait until ``proc`` (a Popen of ``record --gnss DEVICE`` with ``stderr=PIPE``, without ``--quiet``)
    reads ``device``; return what it wrote to stderr meanwhile.

    pyserial empties the port's input queue as it opens it, so bytes written before that are lost.
    The recorder says ``record: reading the GNSS receiver at DEVICE`` once the port is open and set
    (teachrepeat/cli.py): from that line on every byte written is read.
    """
    said = f"record: reading the GNSS receiver at {device} ".encode()
    return wait_for_output(proc, said, f"the recorder to say it reads {device}")


def record_on_pty(out: Path, *extra: str):
    """Start ``teachrepeat record --gnss <a pty> --out OUT EXTRA...``; return (proc, master fd, slave fd) once
    the recorder reads its port (:func:`wait_until_reading`)."""
    import pty

    master, slave = pty.openpty()
    port = os.ttyname(slave)
    proc = subprocess.Popen([str(EXE), "record", "--gnss", port, "--out", str(out), *extra],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        wait_until_reading(proc, port)
    except BaseException:
        proc.kill()
        proc.wait()
        os.close(master)
        os.close(slave)
        raise
    return proc, master, slave


#: What the firmware tests need on the machine: tools, and headers of Arduino, simavr, avr-libc, libelf.
FIRMWARE_TOOLS = ("avr-gcc", "avr-g++", "avr-objcopy", "avr-size", "g++", "gcc", "make")
FIRMWARE_HEADERS = ("/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h", "/usr/include/simavr/sim_avr.h",
                    "/usr/include/avr/io.h", "/usr/include/libelf.h")


def firmware_toolchain_missing() -> list[str]:
    """The firmware tests' tools and headers this machine lacks (firmware/install-deps.sh installs them)."""
    import shutil

    missing = [t for t in FIRMWARE_TOOLS if shutil.which(t) is None]
    missing += [f for f in FIRMWARE_HEADERS if not os.path.exists(f)]
    # avr-libc installs its headers under /usr/lib/avr/include
    if "/usr/include/avr/io.h" in missing and os.path.exists("/usr/lib/avr/include/avr/io.h"):
        missing.remove("/usr/include/avr/io.h")
    return missing


# --------------------------------------------------------------------------- files made once a session


def made_once(shared_dir: Path, key: str, make) -> Path:
    """The folder ``shared_dir / key`` after ``make(folder)`` has filled it, run once in the whole session.

    ``shared_dir`` is the ``shared_dir`` fixture's (tests/conftest.py), one folder for every xdist
    worker of the run, so the first worker to ask makes the files and the others wait on the lock
    (an flock on ``KEY.lock``) and read them: a simulated teach costs seconds of CPU, and a dozen
    modules start from the same one. Callers copy the files into their own folder: nothing
    mutable is shared. A ``make`` that failed leaves no ``.done`` mark, so the next caller tries
    again (and fails the same way, in its own test).
    """
    import fcntl
    import shutil

    folder = shared_dir / key
    with open(shared_dir / f"{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if not (folder / ".done").exists():
            shutil.rmtree(folder, ignore_errors=True)  # what a failed maker left
            folder.mkdir()
            make(folder)
            (folder / ".done").touch()
    return folder


def copy_in(folder: Path, names, into: Path) -> None:
    """Copy the files ``names`` of a ``made_once`` folder into ``into``, bytes and times as they are."""
    import shutil

    for name in names:
        shutil.copy2(folder / name, into / name)
