"""Scenario loading: defaults, overrides with type checking, and one-line errors naming the key."""

import pytest
from pydantic import ValidationError

from netsim.config import load_scenario, validate_mapping
from netsim.config.loader import parse_override
from netsim.errors import ConfigError


def err(data):
    with pytest.raises(ConfigError) as exc:
        validate_mapping(data, "x.toml")
    return str(exc.value)


def test_defaults_are_the_paper_setting():
    sc = validate_mapping({}, "x.toml")
    assert sc.region.size_m == (400.0, 400.0)
    assert sc.uavs.coverage_radius_m == 46.0
    assert sc.scenario.epoch_s == 3.0
    assert sc.radio.los.alpha_db == 69.8 and sc.radio.nlos.beta == 2.69


def test_configs_are_frozen():
    sc = validate_mapping({}, "x.toml")
    with pytest.raises(ValidationError):
        sc.users.count = 3  # type: ignore[misc]


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        ({"users": {"cout": 3}}, "x.toml: users.cout: unknown key (did you mean 'count'?)"),
        ({"uavz": {}}, "x.toml: uavz: unknown key (did you mean 'uavs'?)"),
        (
            {"uavs": {"antennas": 0}},
            "x.toml: uavs.antennas: must be greater than or equal to 1 (got 0)",
        ),
        ({"users": {"count": "ten"}}, "x.toml: users.count: must be a valid integer (got 'ten')"),
        ({"users": {"count": True}}, "x.toml: users.count:"),
        (
            {"users": {"speed_mps": float("nan")}},
            "x.toml: users.speed_mps: must be a finite number",
        ),
        ({"region": {"size_m": [100.0]}}, "x.toml: region.size_m:"),
        ({"planner": {"kind": "magic"}}, "x.toml: planner.kind:"),
        (
            {"users": {"speed_mps": 20.0}},
            "x.toml: users.speed_mps: user v_max 20.0 m/s exceeds UAV V_max",
        ),
        ({"uavs": {"altitude_m": 30.0}}, "x.toml: uavs.altitude_m: UAVs fly above every building"),
        (
            {"scenario": {"epoch_s": 1.25}},
            "x.toml: scenario.epoch_s: must be a multiple of scenario.tick_s",
        ),
        (
            {"scenario": {"duration_s": 10.0}},
            "x.toml: scenario.duration_s: must be a multiple of scenario.epoch_s",
        ),
        ({"users": {"count": 10**6}}, "x.toml: users.count:"),
        (
            {"users": {"speed_mps": 1e-300}},
            "x.toml: users.speed_mps: below 0.001 m/s (got 1e-300): use 0 for users that stand still",
        ),
        (
            {"users": {"random_waypoint": {"min_speed_mps": 5e-4}}},
            "x.toml: users.random_waypoint.min_speed_mps: below 0.001 m/s (got 0.0005)",
        ),
        (
            {"buildings": {"height_m": [50.0, 10.0]}},
            "x.toml: buildings.height_m: range is [min, max]",
        ),
    ],
)
def test_errors_name_file_and_key(data, expected):
    msg = err(data)
    assert msg.startswith(expected), msg
    assert "\n" not in msg


def test_two_d_buildings_lift_the_altitude_rule():
    sc = validate_mapping({"buildings": {"two_d": True}, "uavs": {"altitude_m": 30.0}}, "x.toml")
    assert sc.buildings.two_d


@pytest.mark.parametrize(
    ("item", "key", "value"),
    [
        ("uavs.antennas=16", ["uavs", "antennas"], 16),
        ("planner.kind=hover", ["planner", "kind"], "hover"),
        ('planner.kind="hover"', ["planner", "kind"], "hover"),
        ("region.size_m=[100.0, 50.0]", ["region", "size_m"], [100.0, 50.0]),
        ("radio.shadowing=false", ["radio", "shadowing"], False),
        ("users.speed_mps=1.5", ["users", "speed_mps"], 1.5),
    ],
)
def test_parse_override(item, key, value):
    assert parse_override(item) == (key, value)


def test_overrides_are_type_checked(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[uavs]\nantennas = 4\n")
    assert load_scenario(f, ["uavs.antennas=16"]).config.uavs.antennas == 16
    with pytest.raises(ConfigError, match=r"s.toml: uavs.antennas: must be a valid integer"):
        load_scenario(f, ["uavs.antennas=many"])
    with pytest.raises(ConfigError, match=r"uavs.antenas: unknown key \(did you mean 'antennas'\?\)"):
        load_scenario(f, ["uavs.antenas=3"])
    with pytest.raises(ConfigError, match=r"uavs.antennas: is a value, not a section"):
        load_scenario(f, ["uavs.antennas.x=3"])
    assert load_scenario(f, seed=9, duration_s=60.0).config.scenario.seed == 9


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="is a directory"):
        load_scenario(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"[users\ncount = 3\n")
    with pytest.raises(ConfigError, match=r"bad.toml: TOML syntax error: .*line 1"):
        load_scenario(bad)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"# caf\xe9\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_scenario(latin)


def test_a_table_override_merges_into_its_section():
    from netsim.config import load_scenario

    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    loaded = load_scenario(root / "scenarios" / "urban.toml", ['scenario={name="x"}'])
    sc = loaded.config.scenario
    assert sc.name == "x" and sc.duration_s == 300.0 and sc.seed == 1  # the file's other keys stay
