"""The scenario writer: TOML text that parses back to the same Scenario, bit for bit."""
import dataclasses

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from encomp.errors import ScenarioError
from encomp.sim import (ObjectSpec, ThreatSpec, generate, load_scenario, parse_scenario, parse_scenario_text,
                        save_scenario, scenario_names, scenario_to_toml)


def _round_trip(scn):
    back = parse_scenario_text(scenario_to_toml(scn), source=scn.source)
    assert back == scn
    assert repr(back) == repr(scn)  # also tells -0.0 from 0.0 and float from int
    return back


def test_bundled_names():
    assert scenario_names() == ["forest", "mixed", "urban"]


@pytest.mark.parametrize("name", ["urban", "forest", "mixed"])
def test_bundled_scenarios_round_trip_exactly(name):
    scn = load_scenario(name)
    back = _round_trip(scn)
    assert back.description == scn.description != ""


@pytest.mark.parametrize("kind", ["urban", "forest", "mixed"])
@pytest.mark.parametrize("seed", [0, 7])
def test_generated_worlds_round_trip_exactly(kind, seed):
    _round_trip(generate(kind, seed))


def test_save_then_load_gives_the_scenario_back(tmp_path):
    scn = generate("forest", 3)
    path = save_scenario(scn, tmp_path / "sub" / "own.toml")
    assert load_scenario(path) == dataclasses.replace(scn, source=str(path))
    assert not [p for p in path.parent.iterdir() if p != path]  # no temporary file left


def test_strings_with_quotes_backslashes_controls_and_unicode_round_trip():
    scn = dataclasses.replace(load_scenario("urban"), name='a "b" \\ c\td\ne\x7f é ☃ 𝄞',
                              description="line 1\nline 2 \\n \"q\" \x00")
    _round_trip(scn)


_coord = st.floats(min_value=20.0, max_value=80.0, allow_subnormal=False)
_pos = st.floats(min_value=5e-324, max_value=1e300)
_small = st.floats(min_value=5e-324, max_value=3.0)  # subnormals and tiny values, kept off start and goal
_any = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def _scenario_dicts(draw):
    objects = []
    for kind in draw(st.lists(st.sampled_from(["building", "box", "wall", "tree", "bush", "rock"]), max_size=6)):
        o = {"kind": kind, "center": [draw(_coord), draw(_coord)]}
        if kind in ("building", "box", "wall"):
            o.update(size=[draw(_small), draw(_small), draw(_pos)], yaw_deg=draw(_any))
        elif kind == "tree":
            o.update(trunk_radius_m=draw(_small), trunk_height_m=draw(_pos), canopy_radius_m=draw(_small),
                     canopy_base_m=draw(_pos))
        else:
            o.update(radius_m=draw(_small), height_m=draw(_pos))
        objects.append(o)
    threats = []
    for static in draw(st.lists(st.booleans(), min_size=1, max_size=3)):
        t = {"eye_height_m": draw(_pos), "range_m": draw(_pos), "fov_deg": draw(st.floats(5e-324, 360.0)),
             "heading_deg": draw(_any), "detection_time_s": draw(_pos)}
        if static:
            t["position"] = [draw(_coord), draw(_coord)]
        else:
            t["waypoints"] = [[draw(_coord), draw(_coord)] for _ in range(draw(st.integers(2, 4)))]
            t["speed_mps"] = draw(_pos)
        threats.append(t)
    hills = [[draw(_any), draw(_any), draw(_pos), draw(_any)] for _ in range(draw(st.integers(0, 3)))]
    return {
        "name": draw(st.text(st.characters(exclude_categories=("Cs",)), max_size=12)),
        "description": draw(st.text(st.characters(exclude_categories=("Cs",)), max_size=12)),
        "seed": draw(st.integers(-2**63, 2**63 - 1)), "time_limit_s": draw(_pos),
        "world": {"bounds_m": [0.0, 0.0, 100.0, 100.0],
                  "terrain": {"kind": draw(st.sampled_from(["flat", "hills"])), "seed": draw(st.integers(0, 2**31)),
                              "n_hills": draw(st.integers(0, 50)), "amplitude_m": draw(st.floats(0.0, 1e300)),
                              "sigma_m": [draw(_pos), draw(_pos)], "resolution_m": draw(_pos), "hills": hills}},
        "robot": {"start": [draw(st.floats(0.0, 5.0)), draw(st.floats(0.0, 5.0)), draw(_any)],
                  "goal": [draw(st.floats(95.0, 100.0)), draw(st.floats(95.0, 100.0))],
                  "goal_tolerance_m": draw(_pos)},
        "objects": objects, "threats": threats,
        "reference": {"covert_route": [[draw(_coord), draw(_coord)] for _ in range(draw(st.integers(0, 3)))]},
    }


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_scenario_dicts())
def test_any_valid_scenario_round_trips_bit_exactly(data):
    _round_trip(parse_scenario(data, source="gen.toml"))


def test_what_the_schema_cannot_hold_is_a_typed_error_naming_the_field():
    base = load_scenario("urban")
    one_point_patrol = dataclasses.replace(base, threats=(ThreatSpec(waypoints=((50.0, 90.0),), speed_mps=1.0),))
    with pytest.raises(ScenarioError, match=r"threats\[0\].*speed_mps=1.0"):
        scenario_to_toml(one_point_patrol)
    round_building = dataclasses.replace(
        base, objects=(ObjectSpec("building", (60.0, 100.0), size=(4.0, 4.0, 3.0), radius_m=2.0),))
    with pytest.raises(ScenarioError, match=r"objects\[0\]\.radius_m.*2\.0"):
        scenario_to_toml(round_building)


def test_malformed_text_names_the_source():
    with pytest.raises(ScenarioError, match=r"mine\.toml.*<toml>.*malformed"):
        parse_scenario_text("[world\n", source="mine.toml")
