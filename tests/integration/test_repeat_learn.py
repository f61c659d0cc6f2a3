"""``repeat --learn`` as a user runs it: the memory beside the path, read and updated pass by pass, ``--forget``,
the refusals (a file that is not a memory, another path's memory), and the supervisor's cross-track stop on a
learned pass driven by a bad memory."""

from __future__ import annotations

import math
import shutil

import numpy as np

from bench.common import profile_with
from cli_files import run, taught_files
from sim_passes import sim_pass
from teachrepeat.control.learning import empty_memory
from teachrepeat.control.safety import StopCode
from teachrepeat.learnio import memory_file, write_memory
from teachrepeat.logs import read_table
from teachrepeat.profile import load_profile
from teachrepeat.runtime import services
from teachrepeat.runtime.options import LearnOptions, PassOptions


def _header(file) -> dict:
    return read_table(file).meta


def test_learned_passes_keep_their_memory_beside_the_path_and_forget_starts_over(tmp_path, shared_dir):
    tmp, _, path = taught_files(tmp_path, shared_dir)
    mem = tmp / "path.learned.csv"
    r = run("repeat", "--sim", "--seed", 2, "--path", path, "--log", tmp / "r1.csv", "--learn")
    assert r.returncode == 0, r.stderr
    assert "memory " in r.stdout and "learned from 1 pass " in r.stdout
    assert _header(tmp / "r1.csv")["learned"] == "path.learned.csv: new memory (nothing learned yet)"
    m = _header(mem)
    assert m["passes"] == "1" and m["pass_1"].startswith("r1.csv sha256 ") and m["direction"] == "forward"
    assert m["path_sha256"] == _header(tmp / "r1.csv")["source_sha256"]
    r = run("repeat", "--sim", "--seed", 3, "--path", path, "--log", tmp / "r2.csv", "--learn")
    assert r.returncode == 0, r.stderr
    used = _header(tmp / "r2.csv")["learned"]
    assert used.startswith("path.learned.csv sha256 ") and used.endswith("learned from 1 pass")
    assert _header(mem)["passes"] == "2" and _header(mem)["pass_2"].startswith("r2.csv sha256 ")
    # report shows each pass against the ones before, and the memory state each drove with.
    r = run("report", tmp / "r1.csv", tmp / "r2.csv", "--path", path, "--json", tmp / "both.json")
    assert r.returncode == 0, r.stderr
    assert "Pass by pass" in r.stdout  # the memory column folds on an 80-column screen: its text from the JSON
    import json

    progress = json.loads((tmp / "both.json").read_text())["progress"]
    assert [p["pass"] for p in progress] == [1, 2] and progress[1]["learned"] == used
    assert progress[0]["learned"] == "path.learned.csv: new memory (nothing learned yet)"
    assert all(p["rows_mae_m"] > 0 for p in progress)
    r = run("repeat", "--sim", "--seed", 4, "--path", path, "--log", tmp / "r3.csv", "--learn", "--forget")
    assert r.returncode == 0, r.stderr
    assert _header(tmp / "r3.csv")["learned"].endswith("new memory (nothing learned yet)")
    assert _header(mem)["passes"] == "1" and _header(mem)["pass_1"].startswith("r3.csv ")
    # A pass without --learn neither reads nor writes it.
    before = mem.read_bytes()
    r = run("repeat", "--sim", "--seed", 5, "--path", path, "--log", tmp / "r4.csv")
    assert r.returncode == 0 and mem.read_bytes() == before and "learned" not in _header(tmp / "r4.csv")


def test_refusals_in_one_line_before_anything_moves(tmp_path, shared_dir):
    tmp, _, path = taught_files(tmp_path, shared_dir)
    mem = tmp / "path.learned.csv"
    mem.write_text("my own notes\n")
    r = run("repeat", "--sim", "--path", path, "--log", tmp / "r.csv", "--learn")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "is not a field memory" in r.stderr
    assert mem.read_text() == "my own notes\n" and not (tmp / "r.csv").exists()
    # Another path's memory (its SHA-256 line differs): refused, naming --forget.
    mem.unlink()
    assert run("repeat", "--sim", "--path", path, "--log", tmp / "r1.csv", "--learn").returncode == 0
    other = tmp / "other.csv"
    shutil.copyfile(path, other)  # the path under another name, beside a memory that says it is another path's
    text = mem.read_text().replace(_header(mem)["path_sha256"], "0" * 64)
    memory_file(other).write_text(text)
    r = run("repeat", "--sim", "--path", other, "--log", tmp / "r2.csv", "--learn")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "a memory of another path" in r.stderr and "--forget" in r.stderr and not (tmp / "r2.csv").exists()
    r = run("repeat", "--sim", "--path", path, "--log", tmp / "r3.csv", "--forget")
    assert r.returncode == 2 and "--forget starts a new memory for --learn" in r.stderr


def test_the_cross_track_stop_stops_a_learned_pass_driven_by_a_bad_memory(tmp_path, shared_dir):
    # A memory at its bound to the left all along the path (a bad one: the law cannot make one so), and a
    # cross-track stop of 0.12 m: the supervisor stops the learned pass as it stops any other.
    tmp, _, path = taught_files(tmp_path, shared_dir)
    profile = profile_with(load_profile(), safety={"max_cross_track_m": 0.12})
    taught_path = services.load_pass_path(str(path))
    plan = PassOptions(str(path), str(tmp / "bad.csv")).resolve(profile, LearnOptions())
    bound = profile.learn.bound_share * math.radians(profile.rover.max_articulation_deg)
    m = empty_memory(taught_path.path.length_m, profile.learn.bin_m)
    m = type(m)(m.s_m, np.full(len(m.s_m), bound), np.full(len(m.s_m), 0.0), 3)
    write_memory(memory_file(path), m, services.memory_owner(profile, taught_path, plan), (), profile.learn, bound)
    s = sim_pass(profile, str(path), str(tmp / "bad.csv"), seed=6, learn=LearnOptions())
    assert s.stop is not None and s.stop.code is StopCode.CROSS_TRACK, s.stop_reason
    log = read_table(tmp / "bad.csv")
    assert np.nanmax(np.abs(log.floats("true_articulation_deg"))) < profile.rover.max_articulation_deg
    # The stopped pass updated only what it drove, and the memory is still within its bound.
    u = np.radians(read_table(memory_file(path)).floats("articulation_deg"))
    assert np.max(np.abs(u)) <= bound + 1e-9
