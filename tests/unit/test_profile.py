"""The rover profile: the shipped mpr.toml carries the paper's rover, is fully commented, and validates strictly."""

import dataclasses
import math
import re
import tomllib
from pathlib import Path

import pytest

from teachrepeat.errors import EXIT_INPUT, ProfileError
from teachrepeat.profile import DEFAULT_PROFILE, documented_keys, load_profile, profile_from_dict

MPR = Path(__file__).resolve().parents[2] / "profiles" / "mpr.toml"


@pytest.fixture(scope="module")
def mpr():
    return load_profile(MPR)


def test_shipped_profile_is_the_default():
    assert DEFAULT_PROFILE.resolve() == MPR.resolve()


def test_paper_geometry(mpr):
    # docs/design.md §6: hinge to each axle 0.91 m, wheel radius 0.3048 m, articulation +-45 deg
    r = mpr.rover
    assert r.front_hinge_to_axle_m == pytest.approx(0.91)
    assert r.rear_hinge_to_axle_m == pytest.approx(0.91)
    assert r.wheel_radius_m == pytest.approx(0.3048)
    assert r.max_articulation_deg == pytest.approx(45.0)
    # circumference 2 pi 0.3048 = 1.9151 m
    assert 2 * math.pi * r.wheel_radius_m == pytest.approx(1.9151, abs=1e-4)


def test_paper_antenna(mpr):
    # 2.46 m above ground, 0.30 m behind the front edge
    a = mpr.antenna
    assert a.height_m == pytest.approx(2.46)
    assert mpr.rover.front_axle_to_front_edge_m - a.ahead_of_front_axle_m == pytest.approx(0.30)


def test_paper_pot_and_encoders(mpr):
    p, e = mpr.pot, mpr.encoders
    assert p.centre_count == pytest.approx(493.0)
    assert p.left_slope_deg_per_count == pytest.approx(0.190225)
    assert p.right_slope_deg_per_count == pytest.approx(0.1932075)
    assert e.counts_per_rev == 1024
    # 1.9151 m / 1024 = 1.87 mm per count
    assert e.left_m_per_count == pytest.approx(1.9151 / 1024, rel=1e-6)
    assert e.right_m_per_count == pytest.approx(1.9151 / 1024, rel=1e-6)
    assert e.left_m_per_count * 1000 == pytest.approx(1.87, abs=0.005)


def test_paper_control_and_drive(mpr):
    c, s = mpr.control, mpr.swashplate
    assert mpr.gnss.rate_hz == pytest.approx(5.0)
    assert c.target_speed_mps == pytest.approx(1.2)
    assert c.speed_p_gain_pct_per_mps == pytest.approx(22.0)
    assert c.params("paper").lookahead_m == pytest.approx(3.0)
    assert c.params("paper").k_path_error == pytest.approx(1.5)
    assert c.params("paper").rate_hz == pytest.approx(1.0)
    assert s.neutral_deg == pytest.approx(90.0)
    assert s.forward_deadband_deg == pytest.approx(108.0)
    assert s.reverse_deadband_deg == pytest.approx(80.0)


def _lines_by_section(text: str):
    """(section, key, line) for every `key = value` line of a TOML file."""
    section = ""
    for line in text.splitlines():
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        m = re.match(r"^\[([A-Za-z0-9_.-]+)\]", s)
        if m:
            section = m.group(1)
            continue
        m = re.match(r"^([A-Za-z0-9_]+)\s*=", s)
        if m:
            yield section, m.group(1), line


def test_every_documented_key_is_in_mpr_with_a_comment():
    text = MPR.read_text(encoding="utf-8")
    lines = {(sec, k): line for sec, k, line in _lines_by_section(text)}
    missing, uncommented = [], []
    for section, k, doc in documented_keys():
        assert doc.strip(), f"[{section}] {k} has no documentation in profile.py"
        line = lines.get((section, k))
        if line is None:
            missing.append(f"[{section}] {k}")
            continue
        # the comment must come after the value, on the same line
        value_and_comment = line.split("=", 1)[1]
        if "#" not in value_and_comment or not value_and_comment.split("#", 1)[1].strip():
            uncommented.append(f"[{section}] {k}")
    assert not missing, f"keys missing from mpr.toml: {missing}"
    assert not uncommented, f"keys without a comment: {uncommented}"


def test_mpr_has_no_key_the_code_does_not_know():
    known = {(s, k) for s, k, _ in documented_keys()} | {("", "name")}
    text = MPR.read_text(encoding="utf-8")
    extra = [(s, k) for s, k, _ in _lines_by_section(text) if (s, k) not in known]
    assert not extra


def test_mpr_values_equal_the_dataclass_defaults_where_they_should():
    # Loading succeeds and the TOML parses to the values the profile reports.
    data = tomllib.loads(MPR.read_text(encoding="utf-8"))
    p = profile_from_dict(data)
    assert p.rover.front_hinge_to_axle_m == data["rover"]["front_hinge_to_axle_m"]
    assert p.name == data["name"]


def _write(tmp_path, text, name="p.toml"):
    f = tmp_path / name
    f.write_text(text, encoding="utf-8")
    return f


def over_mpr(tmp_path, text, name="p.toml"):
    """mpr.toml with the TOML ``text``'s sections laid over it, key by key (a profile sets every key)."""
    import tomlkit

    def lay(into: dict, over: dict) -> None:  # sub-tables ([control.paper]) key by key too
        for k, v in over.items():
            if isinstance(v, dict) and isinstance(into.get(k), dict):
                lay(into[k], v)
            else:
                into[k] = v

    data = tomllib.loads(MPR.read_text(encoding="utf-8"))
    lay(data, tomllib.loads(text))
    return _write(tmp_path, tomlkit.dumps(data), name)


def test_three_problems_reported_at_once(tmp_path):
    f = over_mpr(tmp_path, (
        "[rover]\n"
        "front_hinge_to_axle_m = 0.91\n"
        "front_hinge_to_axel_m = 0.91   # typo: unknown key\n"
        "[pot]\n"
        "centre_count = \"middle\"       # wrong type\n"
        "[control.paper]\n"
        "lookahead_m = 100.0            # out of range (0.2..20)\n"
    ))
    with pytest.raises(ProfileError) as ei:
        load_profile(f)
    exc = ei.value
    assert exc.exit_code == EXIT_INPUT == 2
    assert len(exc.problems) == 3, exc.problems
    text = str(exc)
    lines = text.splitlines()
    assert len(lines) == 3
    assert any("front_hinge_to_axel_m" in x and "unknown" in x for x in lines)
    assert any("centre_count" in x for x in lines)
    assert any("lookahead_m" in x and "100" in x for x in lines)
    # each line names the file so the user knows where to look
    assert all(str(f) in x for x in lines)


def test_a_renamed_key_names_its_new_name(tmp_path):
    f = over_mpr(tmp_path, "[control]\npreview_row_lookahead_min_m = 2.6\n")
    with pytest.raises(ProfileError) as ei:
        load_profile(f)
    (line,) = str(ei.value).splitlines()
    assert "unknown key 'preview_row_lookahead_min_m'; renamed preview_row_lookahead_m" in line


def test_three_problems_in_a_full_copy_of_mpr(tmp_path):
    text = MPR.read_text(encoding="utf-8")
    # whatever the shipped values are today, replace whole lines
    text, n1 = re.subn(r"(?m)^threshold_deg = .*$", 'threshold_deg = "one"  # wrong type', text)
    text, n2 = re.subn(r"(?m)^max_cross_track_m = .*$", "max_cross_track_m = -3.0  # out of range", text)
    text, n3 = re.subn(r"(?m)^\[sim\]$", "[sim]\nwarp_drive = true  # unknown", text)
    assert (n1, n2, n3) == (1, 1, 1)
    with pytest.raises(ProfileError) as ei:
        load_profile(_write(tmp_path, text))
    assert len(ei.value.problems) == 3, ei.value.problems
    joined = "\n".join(ei.value.problems)
    assert "threshold_deg" in joined and "max_cross_track_m" in joined and "warp_drive" in joined


def test_unknown_section_and_bad_choice(tmp_path):
    with pytest.raises(ProfileError) as ei:
        load_profile(over_mpr(tmp_path, "[turbo]\nboost = 1\n[control]\ntracker = \"stanley-ish\"\n"))
    assert len(ei.value.problems) == 2


def test_bool_is_not_a_number(tmp_path):
    with pytest.raises(ProfileError):
        load_profile(over_mpr(tmp_path, "[rover]\nwheel_radius_m = true\n"))


def test_int_where_float_is_fine_but_float_where_int_is_not(tmp_path):
    p = load_profile(over_mpr(tmp_path, "[rover]\nmax_articulation_deg = 40\n"))
    assert p.rover.max_articulation_deg == 40.0 and isinstance(p.rover.max_articulation_deg, float)
    with pytest.raises(ProfileError):
        load_profile(over_mpr(tmp_path, "[encoders]\ncounts_per_rev = 1024.5\n", "q.toml"))


def test_cross_field_rule_swash_neutral_outside_limits(tmp_path):
    f = over_mpr(tmp_path, "[controller]\nswash_min_pct = 20.0\nswash_neutral_pct = 10.0\nswash_max_pct = 90.0\n")
    with pytest.raises(ProfileError) as ei:
        load_profile(f)
    assert len(ei.value.problems) == 1
    assert "swash_neutral_pct" in ei.value.problems[0]
    f = over_mpr(tmp_path, "[controller]\nswash_neutral_pct = 95.0\nswash_max_pct = 90.0\n", "q.toml")
    with pytest.raises(ProfileError):
        load_profile(f)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ProfileError) as ei:
        load_profile(tmp_path / "nope.toml")
    assert len(str(ei.value).splitlines()) == 1
    with pytest.raises(ProfileError) as ei:
        load_profile(_write(tmp_path, "[rover\nthis is = not toml = at all\n"))
    assert len(str(ei.value).splitlines()) == 1


def test_profile_is_frozen(mpr):
    with pytest.raises(dataclasses.FrozenInstanceError):
        mpr.rover.front_hinge_to_axle_m = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        mpr.safety = None  # type: ignore[misc]
    assert mpr.rover.front_hinge_to_axle_m == pytest.approx(0.91)


@pytest.mark.parametrize("section, key", [("safety", "max_cross_track_m"), ("control.paper", "lookahead_m"),
                                          ("safety", "gnss_timeout_s")])
def test_nan_is_out_of_range(tmp_path, section, key):
    with pytest.raises(ProfileError) as ei:
        load_profile(_write(tmp_path, f"[{section}]\n{key} = nan\n"))
    assert key in str(ei.value)


def test_inf_is_out_of_range(tmp_path):
    with pytest.raises(ProfileError):
        load_profile(_write(tmp_path, "[control.paper]\nlookahead_m = inf\n"))


def test_profile_error_crosses_a_process_boundary_whole():
    # The benchmarks' process pool pickles a worker's error back to the parent.
    import pickle

    err = pickle.loads(pickle.dumps(ProfileError(["[sim] x: unknown key", "[rover] y: must be > 0"], "p.toml")))
    assert isinstance(err, ProfileError) and err.exit_code == EXIT_INPUT
    assert err.problems == ["[sim] x: unknown key", "[rover] y: must be > 0"]
    assert str(err) == "p.toml: [sim] x: unknown key\np.toml: [rover] y: must be > 0"


def test_a_profile_missing_sections_or_keys_is_refused_all_at_once(tmp_path):
    # A probe: an empty file and the first 3000 bytes of mpr.toml both loaded, exit 0, and drove
    # a pass on the paper rover's pot, encoders and compass.
    with pytest.raises(ProfileError) as ei:
        load_profile(_write(tmp_path, ""))
    (line,) = ei.value.problems
    assert line.startswith("missing sections [rover], [antenna], [pot], [encoders], [imu], [gnss], [estimate], "
                           "[controller], [swashplate], [control], [safety], [learn], [compass]: ")
    text = MPR.read_text(encoding="utf-8")
    text, n1 = re.subn(r"(?m)^centre_count = .*$", "", text)  # the pot's calibration, two keys of [imu]
    text, n2 = re.subn(r"(?m)^(gyro_bias_sd_dps|heading_interval_s) = .*$", "", text)
    text = text.replace("[compass]", "[compass_old]")  # and a whole section renamed away
    assert (n1, n2) == (1, 2)
    with pytest.raises(ProfileError) as ei:
        load_profile(_write(tmp_path, text, "q.toml"))
    assert ei.value.problems == [
        "unknown section or key 'compass_old'",
        "missing section [compass]: a profile sets every key of every section but [sim] (copy profiles/mpr.toml, "
        "then set this rover's values; calibrate writes [pot], [encoders] and [compass])",
        "[pot] missing key centre_count (profiles/mpr.toml has each, documented; an absent key is never filled in)",
        "[imu] missing keys gyro_bias_sd_dps, heading_interval_s (profiles/mpr.toml has each, documented; an absent "
        "key is never filled in)"]
    # [sim] may be left out, or partly: a real rover never reads it.
    text = MPR.read_text(encoding="utf-8")
    from teachrepeat.profile import Sim

    assert load_profile(_write(tmp_path, text[:text.index("[sim]")], "r.toml")).sim == Sim()
    assert load_profile(over_mpr(tmp_path, "[sim]\nvalve_delay_s = 0.3\n", "s.toml")).sim.valve_delay_s == 0.3
