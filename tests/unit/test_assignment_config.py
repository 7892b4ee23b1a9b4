"""``assignment`` and ``reassign_gain_s`` in a scenario and in planner.yaml: values and errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from planner_service.config import load_config
from swarm_common.scenario import load_scenario
from swarm_common.yamlfields import ConfigError

from ..conftest import ROOT

PAPER = ROOT / "config" / "scenario-paper.yaml"
AUTO = ROOT / "config" / "scenario-paper-auto.yaml"
PLANNER = ROOT / "config" / "planner.yaml"


def edited(tmp_path: Path, source: Path, old: str, new: str, name: str = "s.yaml") -> Path:
    text = source.read_text()
    assert old in text, old
    p = tmp_path / name
    p.write_text(text.replace(old, new, 1))
    return p


def test_fixed_is_the_default_and_auto_reads_with_its_hysteresis():
    assert load_scenario(PAPER).assignment == "fixed"
    auto = load_scenario(AUTO)
    assert auto.assignment == "auto" and auto.planner.reassign_gain_s == 5.0
    assert all(o.target == "" for o in auto.own)
    for name, own, enemies in (("4v6", 4, 6), ("6v3", 6, 3)):
        s = load_scenario(ROOT / "config" / f"scenario-{name}-auto.yaml")
        assert (len(s.own), len(s.enemies), s.assignment) == (own, enemies, "auto")


def test_auto_allows_a_target_twice_and_keeps_named_ones(tmp_path):
    path = edited(tmp_path, AUTO, "heading_deg: 135}", "heading_deg: 135, target: ENEMY0}")
    path.write_text(
        path.read_text().replace("heading_deg: 45}", "heading_deg: 45, target: ENEMY0}", 1)
    )
    s = load_scenario(path)
    assert [o.target for o in s.own] == ["ENEMY0", "ENEMY0", "", ""]


@pytest.mark.parametrize(
    ("source", "old", "new", "key", "reason"),
    [
        (PAPER, "max_time_s: 300.0", "max_time_s: 300.0\nassignment: greedy", "assignment",
         "must be one of fixed, auto"),
        (PAPER, "max_time_s: 300.0", "max_time_s: 300.0\nreassign_gain_s: 3", "reassign_gain_s",
         "applies only under assignment: auto"),
        (AUTO, "reassign_gain_s: 5.0", "reassign_gain_s: -2", "reassign_gain_s", "must be >= 0"),
        (AUTO, "reassign_gain_s: 5.0", "reassign_gain_s: soon", "reassign_gain_s",
         "must be a number"),
        (AUTO, "heading_deg: 135}", "heading_deg: 135, target: NOBODY}", "own[1].target",
         "no enemy has id 'NOBODY'"),
        (PAPER, ", target: ENEMY1}", "}", "own[1].target",
         "is required under assignment: fixed"),
        (PAPER, "target: ENEMY1", "target: ENEMY0", "own[1].target",
         "assigned twice (allowed only under assignment: auto)"),
    ],
)  # fmt: skip
def test_bad_assignments_name_file_key_and_reason(tmp_path, source, old, new, key, reason):
    path = edited(tmp_path, source, old, new)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert (err.value.path, err.value.key) == (str(path), key)
    assert reason in err.value.reason


def daemon_config(tmp_path: Path, old: str, new: str) -> Path:
    shutil.copy(AUTO, tmp_path / "scenario-paper.yaml")  # planner.scenario names this file
    shutil.copy(PAPER, tmp_path / "fixed.yaml")
    text = PLANNER.read_text().replace("dir: /var/log/planner-service", f"dir: {tmp_path}")
    assert old in text, old
    p = tmp_path / "planner.yaml"
    p.write_text(text.replace(old, new, 1))
    return p


def test_planner_yaml_takes_the_scenarios_assignment_and_may_override_it(tmp_path):
    c = load_config(daemon_config(tmp_path, "dt_s: 1.0", "dt_s: 1.0"))
    assert c.planner.params.assignment == "auto"  # from the scenario it names
    assert c.planner.pins == tuple((f"UAV{i}", f"ENEMY{i}") for i in range(4))
    c = load_config(daemon_config(tmp_path, "dt_s: 1.0", "dt_s: 1.0\nassignment: fixed"))
    assert c.planner.params.assignment == "fixed"
    own = "  - {id: UAV1, sysid: 2, target: ENEMY1}"
    c = load_config(daemon_config(tmp_path, own, "  - {id: UAV1, sysid: 2}"))
    assert [u.target for u in c.own] == ["ENEMY0", "", "ENEMY2", "ENEMY3"]
    assert ("UAV1", "") not in c.planner.pins


@pytest.mark.parametrize(
    ("old", "new", "key", "reason"),
    [
        ("dt_s: 1.0", "dt_s: 1.0\nassignment: fixed\nreassign_gain_s: 2", "reassign_gain_s",
         "applies only under assignment: auto"),
        ("dt_s: 1.0", "dt_s: 1.0\nassignment: nearest", "assignment", "must be one of"),
        ("  - {id: UAV1, sysid: 2, target: ENEMY1}", "  - {id: UAV1, sysid: 2, target: ENEMY9}",
         "own[1].target", "no enemy has id"),
        ("dt_s: 1.0", "dt_s: 1.0\nassignment: fixed\n", "own[1].target", "assigned twice"),
    ],
)  # fmt: skip
def test_bad_assignments_in_planner_yaml(tmp_path, old, new, key, reason):
    path = daemon_config(tmp_path, old, new)
    if reason == "assigned twice":
        path.write_text(path.read_text().replace("target: ENEMY1", "target: ENEMY0", 1))
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert (err.value.path, err.value.key) == (str(path), key)
    assert reason in err.value.reason


def test_under_auto_planner_yaml_allows_a_target_twice(tmp_path):
    path = daemon_config(tmp_path, "target: ENEMY1", "target: ENEMY0")
    assert [u.target for u in load_config(path).own][:2] == ["ENEMY0", "ENEMY0"]
