"""``teachrepeat`` run as a user runs it (a subprocess), and the files a simulated teach, spline and pass make.

For the tests of what the commands do with files (headers, never overwriting, outputs, path trust): each
makes its files in its own temporary folder. Since issue 11.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

TEACHREPEAT = str(Path(sys.executable).with_name("teachrepeat"))
REPO = Path(__file__).resolve().parents[2]


def run(*args, cwd=None, stdin=subprocess.DEVNULL, preexec_fn=None) -> subprocess.CompletedProcess:
    """``teachrepeat ARGS`` as a user runs it: its exit code, stdout and stderr (``preexec_fn``: as subprocess's)."""
    return subprocess.run([TEACHREPEAT, *map(str, args)], cwd=cwd, stdin=stdin, capture_output=True, text=True,
                          timeout=300, preexec_fn=preexec_fn)


def no_room_for_files() -> None:
    """A child's ``preexec_fn``: every write to a file fails (EFBIG), as on a full card.

    ``/dev/full`` served until issue 27: an output is now a regular file, and a device is refused
    before the work. The file-size limit is 0 bytes and SIGXFSZ is ignored, so a write fails with
    "File too large" instead of killing the process.
    """
    import resource
    import signal

    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))


def _teach(folder: Path) -> None:
    """record -> spline (seed 1) into ``folder``: wp.csv and path.csv."""
    r = run("record", "--sim", "--seed", 1, "--out", folder / "wp.csv")
    assert r.returncode == 0, r.stderr
    r = run("spline", folder / "wp.csv", "--out", folder / "path.csv")
    assert r.returncode == 0, r.stderr


def _repeat(folder: Path, scenario: str | None) -> str:
    """repeat (seed 1) on ``folder``'s path.csv into its run.csv; its standard output."""
    extra = ["--sim-scenario", REPO / "profiles" / "scenarios" / scenario] if scenario else []
    r = run("repeat", "--sim", "--seed", 1, "--path", folder / "path.csv", "--log", folder / "run.csv", *extra)
    assert r.returncode == 0, r.stderr
    return r.stdout


def _taught_once(shared_dir: Path) -> Path:
    from helpers import made_once

    return made_once(shared_dir, "cli-seed-1-taught", _teach)


def taught_files(tmp: Path, shared_dir: Path | None = None) -> tuple[Path, Path, Path]:
    """record -> spline (seed 1) into ``tmp``: (tmp, the waypoint file, the path file).

    With ``shared_dir`` (the fixture's) the two files are copies of the session's one such teach:
    the same commands with the same seed write the same bytes (the run-log tests prove it), but
    for the ``written_utc`` header line.
    """
    from helpers import copy_in

    wp, path = tmp / "wp.csv", tmp / "path.csv"
    if shared_dir is None:
        _teach(tmp)
    else:
        copy_in(_taught_once(shared_dir), ("wp.csv", "path.csv"), tmp)
    return tmp, wp, path


def made(tmp: Path, scenario: str | None = None, shared_dir: Path | None = None) -> dict[str, Path]:
    """record -> spline -> repeat (seed 1) into ``tmp``; the files by name, and repeat's output.

    With ``shared_dir`` the teach is the session's one (``taught_files``), and without a scenario
    the pass is too: the files are copies, repeat's output names ``tmp``'s run.csv as its own did.
    """
    from helpers import copy_in, made_once

    f = {"wp": tmp / "wp.csv", "path": tmp / "path.csv", "run": tmp / "run.csv"}
    if shared_dir is None:
        _teach(tmp)
        f["repeat_out"] = _repeat(tmp, scenario)
    elif scenario is not None:
        copy_in(_taught_once(shared_dir), ("wp.csv", "path.csv"), tmp)
        f["repeat_out"] = _repeat(tmp, scenario)
    else:
        def make(folder: Path) -> None:
            copy_in(_taught_once(shared_dir), ("wp.csv", "path.csv"), folder)
            (folder / "repeat.out").write_text(_repeat(folder, None), encoding="utf-8")

        once = made_once(shared_dir, "cli-seed-1-made", make)
        copy_in(once, ("wp.csv", "path.csv", "run.csv"), tmp)
        f["repeat_out"] = (once / "repeat.out").read_text(encoding="utf-8").replace(str(once), str(tmp))
    return f
