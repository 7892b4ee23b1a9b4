from pathlib import Path

import pytest

from swarm_common.scenario import default_turn_rate_dps, load_scenario
from swarm_common.yamlfields import ConfigError

from ..conftest import PAPER


def test_paper_scenario_is_table_1(paper):
    assert [(o.id, o.x_km, o.y_km, o.heading_deg) for o in paper.own] == [
        ("UAV0", -9.8, -9.8, 45),
        ("UAV1", 9.8, -9.8, 135),
        ("UAV2", 9.8, 9.8, 225),
        ("UAV3", -9.8, 9.8, 315),
    ]
    assert [(e.x_km, e.y_km, e.heading_deg) for e in paper.enemies] == [
        (4.0, 4.0, 180),
        (-4.0, 4.0, 270),
        (-4.0, -4.0, 0),
        (4.0, -4.0, 90),
    ]
    assert paper.target_indices == (0, 1, 2, 3)
    assert paper.planner.population == 100 and paper.planner.iterations == 100
    assert paper.rules.max_yaw_deg == 30 and paper.rules.min_segment_km == 0.5
    assert paper.turn_rate_dps == pytest.approx(12.0)
    assert default_turn_rate_dps(paper.rules, 200.0) == pytest.approx(12.0)


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return p


def variant(old: str, new: str) -> str:
    text = PAPER.read_text()
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize(
    ("old", "new", "key", "reason"),
    [
        ("speed_mps: 200.0", "speed_mps: fast", "speed_mps", "must be a number"),
        ("speed_mps: 200.0", "speed_mps: -1", "speed_mps", "must be >"),
        ("max_yaw_deg: 30.0", "max_yaw_dg: 30.0", "rules.max_yaw_dg", "unknown key"),
        ("sysid: 2,", "sysid: 1,", "own[1].sysid", "already used"),
        ("target: ENEMY1", "target: NOBODY", "own[1].target", "no enemy has id"),
        ("target: ENEMY1", "target: ENEMY0", "own[1].target", "assigned twice"),
        ("x_km: 4.0, y_km: 4.0", "x_km: 40.0, y_km: 4.0", "enemies[0].x_km", "must be <="),
        ("algorithm: ifa", "algorithm: pso", "planner.algorithm", "must be one of"),
        ("weights: [0.2, 0.2, 0.3, 0.3]", "weights: [1, 2]", "planner.weights", "four"),
        ("lat_deg: 47.397742", "lat_deg: 95", "origin.lat_deg", "must be <="),
    ],
)
def test_bad_values_name_file_key_and_reason(tmp_path, old, new, key, reason):
    path = write(tmp_path, variant(old, new))
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert err.value.key == key
    assert reason in err.value.reason
    assert str(path) in str(err.value)


def test_yaml_syntax_error_gives_the_line(tmp_path):
    path = write(tmp_path, "name: x\nown: [\n")
    with pytest.raises(ConfigError, match=r"not valid YAML at line \d+"):
        load_scenario(path)


def test_missing_file_and_wrong_top_level(tmp_path):
    with pytest.raises(ConfigError, match="cannot read file"):
        load_scenario(tmp_path / "absent.yaml")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_scenario(write(tmp_path, "- 1\n- 2\n"))


def test_missing_required_key(tmp_path):
    with pytest.raises(ConfigError, match="area_half_width_km: is required"):
        load_scenario(write(tmp_path, variant("area_half_width_km: 10.0\n", "")))
