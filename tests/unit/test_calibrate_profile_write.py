"""Writing calibration results into a profile: comments kept, stamp replaced, validated first, atomic (issue 6)."""

import tomllib
from datetime import datetime

import pytest

from teachrepeat.calibrate.profile_write import write_profile
from teachrepeat.errors import ProfileError
from teachrepeat.profile import DEFAULT_PROFILE, load_profile, profile_from_dict


def test_write_keeps_comments_replaces_stamp_and_backs_up(tmp_path):
    p = tmp_path / "r.toml"
    p.write_text(DEFAULT_PROFILE.read_text())
    up = {"pot": {"centre_count": 497.2}}
    r1 = write_profile(p, up, {"pot": "first"}, now=datetime(2026, 1, 2, 3, 4, 5))
    assert r1.written and r1.backup.endswith("r.toml.bak-20260102-030405")
    r2 = write_profile(p, {"pot": {"centre_count": 497.4}}, {"pot": "second"}, now=datetime(2026, 1, 2, 3, 4, 6))
    text = p.read_text()
    assert "# calibrated second" in text and "# calibrated first" not in text
    assert "centre_count = 497.4  # ADC reading with the rover straight, counts" in text
    lines = text.splitlines()
    i = lines.index("[pot]")
    assert lines[i + 1].startswith("# Articulation potentiometer") and lines[i + 2] == "# calibrated second"
    assert load_profile(p).pot.centre_count == 497.4
    assert r2.backup != r1.backup and not list(tmp_path.glob(".r.toml.*.tmp"))


def test_dry_run_and_invalid_values_touch_nothing(tmp_path):
    p = tmp_path / "r.toml"
    p.write_text(DEFAULT_PROFILE.read_text())
    before = p.read_bytes()
    r = write_profile(p, {"pot": {"centre_count": 500.0}}, {"pot": "x"}, dry_run=True)
    assert not r.written and "+centre_count = 500.0" in r.diff
    with pytest.raises(ProfileError, match="outside"):
        write_profile(p, {"pot": {"centre_count": 5000.0}}, {"pot": "x"})
    assert p.read_bytes() == before and not list(tmp_path.glob("r.toml.bak-*"))


def test_array_keys_are_validated():
    data = tomllib.loads(DEFAULT_PROFILE.read_text())
    data["compass"]["imu1_hard_iron"] = [0.1, 0.2]
    data["compass"]["imu2_soft_iron"] = [[1, 0, 0], [0, 1, 0], [0, 0, "x"]]
    with pytest.raises(ProfileError) as e:
        profile_from_dict(data)
    assert "imu1_hard_iron: expected a list of 3" in str(e.value) and "imu2_soft_iron" in str(e.value)
    data = tomllib.loads(DEFAULT_PROFILE.read_text())
    data["sim"]["calibration_error"] = 1
    with pytest.raises(ProfileError, match="expected true or false"):
        profile_from_dict(data)
