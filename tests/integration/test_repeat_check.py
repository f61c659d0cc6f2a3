"""Issue 29 item 6: ``repeat --check``, the pass's start-up checks as a checklist, the drive never enabled.

Every check is the pass's own (``runtime/checklist.py``): each run here goes through the product's
``main`` with the simulated controller's wire recorded (``wire_tap.py``), and no command on it ever
says enable=1. A check that fails exits 1; a check nothing after it can run without ends the list
("not checked" for the rest).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from sim_passes import teach_on_sim
from teachrepeat.profile import load_profile
from teachrepeat.runtime.checklist import CHECKS

SCENARIOS = Path(__file__).resolve().parents[2] / "profiles" / "scenarios"
TAP = [sys.executable, str(Path(__file__).with_name("wire_tap.py"))]

#: A GNSS outage from the world's t = 0: the fix the pass waits for never comes.
OUTAGE_FROM_0 = 'name = "outage-from-0"\n[[events]]\nkind = "gnss_outage"\nstart_s = 0.0\nduration_s = 60.0\n'


@pytest.fixture(scope="module")
def path_file(tmp_path_factory, shared_dir):
    return teach_on_sim(load_profile(), tmp_path_factory.mktemp("check"), 1, shared_dir=shared_dir)


def check(path_file: str, work: Path, *args: str, env: dict | None = None):
    """``repeat --sim --check`` through the wire tap: (result, {name: line}, the commands the controller got)."""
    from wire_tap import commands

    wire = work / "wire.bin"
    res = subprocess.run(TAP + ["repeat", "--sim", "--check", "--path", path_file, *args], cwd=work,
                         env={**os.environ, "TR_WIRE_TAP": str(wire), **(env or {})}, capture_output=True, text=True,
                         timeout=120)
    assert "Traceback" not in res.stderr, res.stderr
    lines = {}
    for line in res.stdout.splitlines():
        if line.startswith("["):
            lines[line[7:20].strip()] = line
    sent = wire.read_bytes() if wire.exists() else b""
    return res, lines, sent, commands(sent)


def test_a_good_start_lists_every_check_passed_exits_0_and_writes_nothing(path_file, tmp_path):
    res, lines, sent, cmds = check(path_file, tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert list(lines) == list(CHECKS)  # every check, in order, one line each
    assert all(line.startswith("[PASS]") for line in lines.values()), res.stdout
    assert "(limit: " in lines["base"] and "m from the teach's" in lines["base"]  # its value and its limit
    assert b"PTRCF" in sent and b"PTRRA" in sent  # the handshake and the re-arm went out on the wire
    assert cmds == []  # and no command at all
    assert not any(c.enable for c in cmds)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["wire.bin"]  # no run log, nothing else


@pytest.mark.parametrize("case, args, failing", [
    ("moved base", ["--sim-scenario", str(SCENARIOS / "base-moved.toml")], "base"),
    ("stale fix", ["--sim-scenario", "outage.toml"], "fix"),
    ("5 m from the path", ["--sim-start-offset-m", "5"], "start"),
    ("5 m from the path, joining", ["--sim-start-offset-m", "5", "--join", "nearest"], "start"),
])
def test_each_failure_is_listed_with_its_value_and_exits_1(path_file, tmp_path, case, args, failing):
    (tmp_path / "outage.toml").write_text(OUTAGE_FROM_0)
    res, lines, _, cmds = check(path_file, tmp_path, *args)
    assert res.returncode == 1, res.stdout + res.stderr
    assert lines[failing].startswith("[FAIL]"), res.stdout
    assert list(lines) == list(CHECKS)
    assert not any(c.enable for c in cmds)
    assert "the pass would not start" in res.stdout
    if case == "stale fix":  # nothing after the fix can be checked without one
        assert "no acceptable fix" in lines["fix"]
        assert all("not checked" in lines[n] for n in CHECKS[CHECKS.index("fix") + 1:])
    if case.startswith("5 m"):
        assert "4.99 m" in lines["start"] or "5.00 m" in lines["start"]


def test_a_configuration_the_firmware_refuses_fails_the_check_and_the_pass(path_file, tmp_path):
    # A firmware built with a command timeout bound of 100 ms: the profile's 500 ms is refused.
    narrow = {"TR_FIRMWARE_TIMEOUT_MAX_MS": "100"}
    res, lines, _, cmds = check(path_file, tmp_path, env=narrow)
    assert res.returncode == 1, res.stdout + res.stderr
    assert lines["configuration"].startswith("[FAIL]") and "refused" in lines["configuration"], res.stdout
    assert lines["re-arm"].startswith("[FAIL]")  # an unconfigured controller will not re-arm either
    assert not any(c.enable for c in cmds)
    # The pass itself refuses at the same check, as before: one line, exit 3 (a link refusal).
    log = tmp_path / "a.csv"
    res = subprocess.run(TAP + ["repeat", "--sim", "--quiet", "--path", path_file, "--log", str(log)], cwd=tmp_path,
                         env={**os.environ, **narrow}, capture_output=True, text=True, timeout=120)
    assert res.returncode == 3, res.stderr
    assert "refused the profile's configuration" in res.stderr


def test_check_takes_no_log(path_file, tmp_path):
    res, _, _, _ = check(path_file, tmp_path, "--log", str(tmp_path / "a.csv"))
    assert res.returncode == 2 and "--check writes nothing" in res.stderr
    assert not (tmp_path / "a.csv").exists()


def test_a_device_that_does_not_open_ends_the_list_there(path_file, tmp_path):
    from helpers import tr

    res = tr(["repeat", "--check", "--path", path_file, "--gnss", str(tmp_path / "no-such-port"),
              "--controller", str(tmp_path / "no-such-port-2")], tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    lines = res.stdout.splitlines()
    assert lines[CHECKS.index("devices")].startswith("[FAIL] devices")
    assert all("not checked" in line for line in lines[CHECKS.index("devices") + 1:len(CHECKS)])


def test_a_profile_that_does_not_load_is_the_first_check_failed(path_file, tmp_path):
    from helpers import tr
    from teachrepeat.profile import DEFAULT_PROFILE

    text = Path(DEFAULT_PROFILE).read_text().replace("command_timeout_ms = 500", "command_timeout_ms = 5000")
    (tmp_path / "rover.toml").write_text(text)
    res = tr(["repeat", "--sim", "--check", "--path", path_file, "--profile", "rover.toml"], tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    assert res.stdout.startswith("[FAIL] profile") and "command_timeout_ms" in res.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rover.toml"]
