"""The field family (bench/fields.py, issue 30): seeded, in range, on the route, loadable as scenarios."""

from __future__ import annotations

import numpy as np

from bench.families import FAMILY_SEED, route_family
from bench.fields import FieldSpec, field_family, paper_field_points_m, route_points_m, scenario_dict, scenario_toml
from teachrepeat.sim.physics import Field, Patch
from teachrepeat.sim.session import load_scenario


def test_the_family_is_seeded_in_range_and_its_patches_lie_on_the_route():
    routes = route_family(FAMILY_SEED, 6)
    fields = field_family(7, 6, routes)
    assert fields == field_family(7, 6, routes) and fields != field_family(8, 6, routes)
    for spec, route in zip(fields, routes):
        assert spec.route == route.name
        assert 3.0 <= spec.cross_slope_deg <= 10.0 and 0.0 <= spec.downhill_heading_deg < 360.0
        assert 1 <= len(spec.patches) <= 4
        pts = route_points_m(route)
        for e, n, radius, traction in spec.patches:
            assert 0.4 <= traction <= 0.8 and 1.0 <= radius <= 4.0
            # centred within half a radius of a point of the route (rounded to the cm): the route crosses it
            assert np.min(np.hypot(pts[:, 0] - e, pts[:, 1] - n)) <= 0.5 * radius + 0.01


def test_the_route_points_start_at_the_origin_the_simulator_places_a_field_from():
    route = route_family(FAMILY_SEED, 1)[0]
    np.testing.assert_array_equal(route_points_m(route)[0], [0.0, 0.0])
    np.testing.assert_array_equal(paper_field_points_m()[0], [0.0, 0.0])
    assert field_family(1, 2, ["paper"])[1].route == "paper"


def test_a_field_of_the_family_loads_as_the_scenario_it_says(tmp_path):
    spec = FieldSpec("f", "paper", 4.5, 270.0, ((0.0, 9.0, 1.5, 0.5), (1.25, -3.0, 2.0, 0.75)))
    f = tmp_path / "f.toml"
    f.write_text(scenario_toml(spec, 3), encoding="utf-8")
    assert f.read_text(encoding="utf-8").startswith("# written by bench/fields.py field_family(seed=3)")
    sc = load_scenario(f)
    assert sc.field == Field(4.5, 270.0, (Patch(0.0, 9.0, 1.5, 0.5), Patch(1.25, -3.0, 2.0, 0.75)))
    assert scenario_dict(spec)["field"]["patch"][1] == {"east_m": 1.25, "north_m": -3.0, "radius_m": 2.0,
                                                        "traction": 0.75}
    for spec in field_family(30, 4):
        g = tmp_path / f"{spec.name}.toml"
        g.write_text(scenario_toml(spec), encoding="utf-8")
        assert load_scenario(g).field.cross_slope_deg == spec.cross_slope_deg
