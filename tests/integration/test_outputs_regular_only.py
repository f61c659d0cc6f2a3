"""An output is a regular file; a device, FIFO, socket or directory is refused, --force or not (since issue 27
item 5).

Before the fix ``spline``, ``export`` and ``report`` renamed their temporary file over whatever
the output was (as root, ``--out /dev/ttyACM0 --force`` deleted the receiver's node), and
``record``/``repeat`` streamed CSV into it (a FIFO without a reader hung them at the open).

The device case is ``/dev/null`` reached through a symbolic link in the test's own folder: a link
to a device counts as the device, and the code before the fix only replaced the link, never the
node. Never point a test that may write at ``/dev/null`` itself: run as root, the unfixed code
replaced the machine's /dev/null with a regular file.
"""

from __future__ import annotations

import os
import shutil
import socket
import stat
import subprocess
import tempfile
from pathlib import Path

import pytest

from cli_files import TEACHREPEAT, made


def _run(*args) -> subprocess.CompletedProcess:
    # 60 s, not cli_files' 300: the code before the fix hung in the open of a FIFO.
    return subprocess.run([TEACHREPEAT, *map(str, args)], stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=60)


@pytest.fixture(scope="module")
def files(tmp_path_factory, shared_dir):
    return made(tmp_path_factory.mktemp("regular_only"), shared_dir=shared_dir)


@pytest.fixture
def nodes():
    """A FIFO, a socket, a directory and a link to /dev/null, in a short folder (a socket's name has 108 bytes)."""
    d = Path(tempfile.mkdtemp(prefix="tr27-", dir="/tmp"))
    os.mkfifo(d / "fifo")
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(d / "sock"))
    (d / "dir").mkdir()
    (d / "null").symlink_to("/dev/null")
    yield {"fifo": d / "fifo", "socket": d / "sock", "directory": d / "dir", "null": d / "null"}
    s.close()
    shutil.rmtree(d)


_KIND = {"fifo": stat.S_ISFIFO, "socket": stat.S_ISSOCK, "directory": stat.S_ISDIR, "null": stat.S_ISCHR}
_SAYS = {"fifo": "a FIFO", "socket": "a socket", "directory": "a directory", "null": "a character device"}


def _refused(r: subprocess.CompletedProcess, node: Path, what: str) -> None:
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, (r.returncode, r.stderr)
    assert str(node) in lines[0] and _SAYS[what] in lines[0], lines[0]
    assert _KIND[what](os.stat(node).st_mode), f"{node} is no longer {_SAYS[what]}"  # left as it was
    assert os.path.islink(node) == (what == "null")


@pytest.mark.parametrize("what", ["fifo", "socket", "directory", "null"])
def test_spline_with_force_refuses_an_output_that_is_not_a_regular_file(files, nodes, what):
    _refused(_run("spline", files["wp"], "--out", nodes[what], "--force"), nodes[what], what)


@pytest.mark.parametrize("what", ["fifo", "null"])
def test_export_with_force_refuses_an_output_that_is_not_a_regular_file(files, nodes, what):
    _refused(_run("export", files["path"], "--to", "geojson", "--out", nodes[what], "--force"), nodes[what], what)


@pytest.mark.parametrize("flag,what", [("--json", "fifo"), ("--json", "socket"), ("--figure", "null")])
def test_report_with_force_refuses_an_output_that_is_not_a_regular_file(files, nodes, flag, what):
    _refused(_run("report", files["run"], "--path", files["path"], flag, nodes[what], "--force"), nodes[what], what)


@pytest.mark.parametrize("what", ["fifo", "null"])
def test_record_refuses_an_output_that_is_not_a_regular_file(nodes, what):
    # Decided: refused, as every command's; a teach is a file to keep (a trial writes a file in a scratch folder).
    for extra in ((), ("--force",)):
        _refused(_run("record", "--sim", "--seed", 1, "--duration", 2, "--out", nodes[what], *extra), nodes[what],
                 what)


@pytest.mark.parametrize("what", ["fifo", "null"])
def test_repeat_refuses_a_log_that_is_not_a_regular_file(files, nodes, what):
    _refused(_run("repeat", "--sim", "--path", files["path"], "--log", nodes[what], "--force"), nodes[what], what)
