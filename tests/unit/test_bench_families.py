"""The benchmark's route and rover families (issue 13, item 1): seeded, in range, drivable geometry."""

import math

import numpy as np

from bench.families import MIN_TURN_RADIUS_M, route_family, rover_family
from teachrepeat.geo import to_utm
from teachrepeat.sim.routes import field_route_latlon


def test_route_family_is_seeded_and_covers_the_ranges():
    a, b = route_family(5, 20), route_family(5, 20)
    assert a == b and len(a) == 20 and route_family(6, 20) != a
    rows = [p for r in a for i, p in enumerate(r.parts) if i % 2 == 0]
    turns = [p for r in a for i, p in enumerate(r.parts) if i % 2 == 1]
    assert all(10.0 <= L <= 80.0 for L, _, _ in rows)
    assert all(R is None or abs(R) >= 15.0 for _, R, _ in rows)
    assert {R is None for _, R, _ in rows} == {True, False} and any(s for _, _, s in rows)  # straight, arc, S
    assert all(2.5 <= d <= 10.0 and MIN_TURN_RADIUS_M <= r <= 8.0 for d, r, _, _ in turns)
    assert {shape for *_, shape in turns} == {"semicircle", "bulb", "omega"}
    assert {left for _, _, left, _ in turns} == {True, False}
    assert {r.lat_deg > 0 for r in a} == {True, False}  # both hemispheres


def test_a_semicircle_turn_lands_on_the_next_row():
    # 20 m north, a left semicircle of 3 m radius onto rows 6 m apart, 20 m back south.
    zone, lat, lon = field_route_latlon(-31.0, 151.0, math.pi / 2, [(20.0, None, False), (6.0, 3.0, True, "semicircle"),
                                                                   (20.0, None, False)])
    e, n = to_utm(lat, lon, zone)
    e, n = np.asarray(e) - e[0], np.asarray(n) - n[0]
    assert str(zone) == "56S"
    assert abs(e[-1] + 6.0) < 0.02 and abs(n[-1]) < 0.05  # 6 m to the left (west)
    assert abs(n.max() - 23.0) < 0.02  # the row's 20 m and the radius


def test_rover_family_spans_the_issue_ranges():
    rovers = rover_family(5, 40)
    rate = [r.sim["articulation_rate_dps"] for r in rovers]
    delay = [r.sim["valve_delay_s"] for r in rovers]
    assert 15.0 <= min(rate) and max(rate) <= 35.0 and max(rate) - min(rate) > 12.0
    assert 0.1 <= min(delay) and max(delay) <= 0.4 and max(delay) - min(delay) > 0.2
