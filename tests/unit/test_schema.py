"""The scenario and planner.yaml models: their JSON Schemas, and the errors of bad files.

The schemas are what an editor checks while the file is typed; the loaders apply them and the
rules between keys, and every error names the file, the dotted key and the reason.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from planner_service.cli import main
from planner_service.config import load_config
from planner_service.config_file import config_schema
from swarm_common.scenario import PlannerParams, Rules, load_scenario
from swarm_common.scenario_file import PlannerSection, RulesSection, scenario_schema
from swarm_common.yamlfields import ConfigError

from ..conftest import ROOT

CONFIG = ROOT / "config"
SCENARIOS = sorted(CONFIG.glob("scenario-*.yaml"))
PLANNER = CONFIG / "planner.yaml"
PAPER = CONFIG / "scenario-paper.yaml"


def validator(schema: dict[str, Any]) -> jsonschema.protocols.Validator:
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)  # a well-formed draft 2020-12 schema
    return cls(schema)


def test_the_schemas_accept_every_shipped_file() -> None:
    assert len(SCENARIOS) >= 4
    scenario = validator(scenario_schema())
    for path in SCENARIOS:
        scenario.validate(yaml.safe_load(path.read_text()))
    validator(config_schema()).validate(yaml.safe_load(PLANNER.read_text()))


def test_shipped_schema_files_are_current_and_named_by_the_files() -> None:
    """config/*.schema.json are what `planner-service schema` prints (regenerate with it)."""
    for name, schema in (("scenario", scenario_schema()), ("planner", config_schema())):
        shipped = json.loads((CONFIG / f"{name}.schema.json").read_text())
        assert shipped == schema, f"run: planner-service schema ... --out config/{name}.schema.json"
    for path in [*SCENARIOS, PLANNER]:
        first = path.read_text().splitlines()[0]
        kind = "planner" if path == PLANNER else "scenario"
        assert first == f"# yaml-language-server: $schema={kind}.schema.json", path


def edit(text: str, old: str, new: str) -> Any:
    assert old in text, old
    return yaml.safe_load(text.replace(old, new, 1))


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("speed_mps: 200.0", "speed_mps: fast"),
        ("speed_mps: 200.0", "speed_mps: 0"),
        ("max_yaw_deg: 30.0", "max_yaw_dg: 30.0"),
        ("lat_deg: 47.397742", "lat_deg: 95"),
        ("sysid: 3,", "sysid: 300,"),
        ("icao: 0xE0A001", "icao: 0x1000000"),
        ("callsign: ENEMY0", "callsign: ENEMY0-LONG"),
        ("algorithm: ifa", "algorithm: pso"),
        ("weights: [0.2, 0.2, 0.3, 0.3]", "weights: [0.2, 0.2]"),
        ("waypoints: 4", "waypoints: 4.5"),
        ("area_half_width_km: 10.0\n", ""),
    ],
)
def test_the_scenario_schema_rejects_bad_files(old: str, new: str) -> None:
    bad = edit(PAPER.read_text(), old, new)
    with pytest.raises(jsonschema.ValidationError):
        validator(scenario_schema()).validate(bad)


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("udpin:127.0.0.1:14550", "tcp:127.0.0.1:5760"),
        ("retries: 5", "retries: many"),
        ("log_level: INFO", "log_levle: INFO"),
        ("autopilot_flavour: px4", "autopilot_flavour: inav"),
        ("  keep: 20", "  keep: 0"),
        ("{id: UAV2, sysid: 3, target: ENEMY2}", "{id: UAV2, sysid: 3, target: ENEMY2, x: 1}"),
        ("{id: ENEMY3, sysid: 104, icao: 0xE0A004}", "{id: ENEMY3}"),
        ("  dir: /var/log/planner-service", "  # dir:"),
        ("  scenario: scenario-paper.yaml", "  speed_mps: 200"),
    ],
)
def test_the_config_schema_rejects_bad_files(old: str, new: str) -> None:
    bad = edit(PLANNER.read_text(), old, new)
    with pytest.raises(jsonschema.ValidationError):
        validator(config_schema()).validate(bad)


def write(tmp_path: Path, source: Path, old: str, new: str) -> Path:
    text = source.read_text()
    assert old in text, old
    path = tmp_path / source.name
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "key", "reason"),
    [
        ("sysid: 3,", "sysid: 300,", "own[2].sysid", "must be <= 255, got 300"),
        ("sysid: 3,", "sysid: 3.0,", "own[2].sysid", "must be a whole number, got 3.0"),
        ("sysid: 3,", "sysid: true,", "own[2].sysid", "must be a whole number, got True"),
        ("sysid: 103,", "sysid: 2,", "enemies[2].sysid", "sysid 2 already used by own[1] (UAV1)"),
        ("id: UAV2,", "id: UAV1,", "own[2].id", "duplicate id 'UAV1'"),
        ("icao: 0xE0A002", "icao: 0xE0A001", "enemies[1].icao", "duplicate ICAO address 0xe0a001"),
        ("heading_deg: 225", "heading_deg: .nan", "own[2].heading_deg", "must be finite, got nan"),
        ("x_km: 9.8, y_km: 9.8", "x_km: .inf, y_km: 9.8", "own[2].x_km", "must be finite"),
        ("x_km: 9.8, y_km: 9.8", "x_km: 9.8, y_km: -12", "own[2].y_km", "must be >= -10, got -12"),
        ("lon_deg: 8.545594", "lon_deg: 1000", "origin.lon_deg", "must be <= 180, got 1000"),
        ("lat_deg: 47.397742", "lat_deg: north", "origin.lat_deg", "must be a number, got 'north'"),
        ("callsign: ENEMY1,", "callsign: ENEMY1-TOO-LONG,", "enemies[1].callsign", "at most 8"),
        ("  - {id: UAV2, sysid: 3, x_km: 9.8, y_km: 9.8, heading_deg: 225, target: ENEMY2}",
         "  - UAV2", "own[2]", "must be a mapping"),
        ("weights: [0.2, 0.2, 0.3, 0.3]", "weights: [0.2, 0.2, 0.3, -1]", "planner.weights",
         "four non-negative numbers"),
        ("population: 100", "population: 1", "planner.population", "must be >= 2, got 1"),
        ("  waypoints: 4 ", "  escape_s:\n  waypoints: 4 ", "planner.escape_s", "is required"),
        ("course_change_s: 50.0", "course_change_s: 0", "enemy_patrol.course_change_s",
         "must be > 0, got 0"),
        ("enemy_patrol:             # assumption 5\n  course_change_s: 50.0", "enemy_patrol: 50",
         "enemy_patrol", "must be a mapping, got 50"),
    ],
)  # fmt: skip
def test_bad_scenarios_name_file_key_and_reason(
    tmp_path: Path, old: str, new: str, key: str, reason: str
) -> None:
    path = write(tmp_path, PAPER, old, new)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert (err.value.path, err.value.key) == (str(path), key), str(err.value)
    assert reason in err.value.reason, str(err.value)
    assert str(err.value) == f"{path}: {key}: {err.value.reason}"


def config_copy(tmp_path: Path, old: str, new: str) -> Path:
    shutil.copy(PAPER, tmp_path / PAPER.name)
    text = PLANNER.read_text().replace("dir: /var/log/planner-service", f"dir: {tmp_path}")
    assert old in text, old
    path = tmp_path / "planner.yaml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "key", "reason"),
    [
        ("{id: UAV2, sysid: 3, target: ENEMY2}", "{id: UAV2, sysid: 245, target: ENEMY2}",
         "own[2].sysid", "sysid 245 already used by identity.sysid"),
        ("{id: ENEMY1, sysid: 102, icao: 0xE0A002}", "{id: ENEMY1, sysid: 102, icao: 0xE0A001}",
         "enemies[1].icao", "duplicate ICAO address 0xe0a001"),
        ("{id: UAV2, sysid: 3, target: ENEMY2}", "{id: UAV2, sysid: 3, target: ENEMY2, tgt: 1}",
         "own[2].tgt", "unknown key"),
        ("  - url: udpin:127.0.0.1:14550", "  - url: udpin:127.0.0.1:14550\n"
         "  - url: udpin:127.0.0.1:14550", "links[1].url", "is listed twice"),
        ("retries: 5", "retries: -1", "links[0].retries", "must be >= 0, got -1"),
        ("links:                    #", "links: []\nold_links:  #", "links",
         "must be a non-empty list"),
        ("enemy_coast_s: 20.0", "enemy_coast_s: 1.0", "tracks.enemy_coast_s",
         "must be >= 1.5 (enemy_fresh_s), got 1"),
        ("enemy_coast_s: 20.0", "enemy_extrapolate_s: 20.0", "tracks.enemy_extrapolate_s",
         "replaced by enemy_fresh_s"),
        ("time_scale: 1.0", "time_scale: .inf", "time_scale", "must be finite"),
        ("lat_deg: 47.397742", "lat_deg: -91", "origin.lat_deg", "must be >= -89, got -91"),
        ("seed: 1", "seed: 1\n  params: {population: 0}", "planner.params.population",
         "must be >= 2, got 0"),
        ("seed: 1", "seed: 1\n  rules: {max_yaw_deg: 0}", "planner.rules.max_yaw_deg",
         "must be > 0, got 0"),
        ("  scenario: scenario-paper.yaml", "  speed_mps: 200", "planner.area_half_width_km",
         "is required when no scenario file is named"),
        ("log_level: INFO", "log_level: INFO\nsigning: {require: false}", "signing.require",
         "needs signing.key_file"),
        ("  keep: 20", "  kept: 20", "records.kept", "unknown key"),
        ("  retry_max_s: 30.0", "  retry_max_s: 0.5", "fence.retry_max_s",
         "must be >= 1 (retry_min_s)"),
        ("  refresh_s: 30.0", "  refresh_s: 0", "fence.refresh_s", "must be >= 1, got 0"),
    ],
)  # fmt: skip
def test_bad_configs_name_file_key_and_reason(
    tmp_path: Path, old: str, new: str, key: str, reason: str
) -> None:
    path = config_copy(tmp_path, old, new)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert (err.value.path, err.value.key) == (str(path), key), str(err.value)
    assert reason in err.value.reason, str(err.value)


def test_an_error_in_the_named_scenario_names_that_file(tmp_path: Path) -> None:
    path = config_copy(tmp_path, "seed: 1", "seed: 1")
    scenario = tmp_path / PAPER.name
    scenario.write_text(scenario.read_text().replace("sysid: 4,", "sysid: 1,"))
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert (err.value.path, err.value.key) == (str(scenario), "own[3].sysid")


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("own: [\n", "not valid YAML at line"),
        ("- 1\n- 2\n", "the top level must be a mapping"),
        ("", "the top level must be a mapping"),
        ("just words\n", "the top level must be a mapping"),
        (b"\xff\xfe\x00", "cannot read file"),
        ("name: " + "[" * 5000 + "]" * 5000, "nested too deeply"),
    ],
)
def test_unreadable_files_are_config_errors(tmp_path: Path, text: str | bytes, reason: str) -> None:
    path = tmp_path / "f.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    for load in (load_scenario, load_config):
        with pytest.raises(ConfigError, match=reason):
            load(path)


def test_empty_key_is_absent_where_it_has_a_default(tmp_path: Path) -> None:
    """``rules:`` with its keys commented out is the default rules."""
    path = write(tmp_path, PAPER, "max_yaw_deg: 30.0", "# max_yaw_deg: 30.0")
    text = path.read_text()
    head, _, rest = text.partition("rules:\n")
    rest = rest.split("\n\n", 1)[1]
    path.write_text(f"{head}rules:\n\n{rest}")
    assert load_scenario(path).rules == Rules()


def test_model_defaults_are_the_dataclass_defaults() -> None:
    assert RulesSection().rules() == Rules()
    assert PlannerSection().params("fixed", PlannerParams().reassign_gain_s) == PlannerParams()


def test_schema_command_prints_and_writes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["schema", "scenario"]) == 0
    assert json.loads(capsys.readouterr().out) == scenario_schema()
    out = tmp_path / "planner.schema.json"
    assert main(["schema", "config", "--out", str(out)]) == 0
    assert json.loads(out.read_text()) == config_schema()
    assert main(["schema", "config", "--out", str(tmp_path / "no" / "x.json")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_schema_command_as_a_process() -> None:
    r = subprocess.run(
        [sys.executable, "-c", "import sys; from planner_service.cli import main; "
         "sys.exit(main(['schema', 'config']))"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    schema = json.loads(r.stdout)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert "links" in schema["required"] and schema["additionalProperties"] is False


def test_only_readers_of_files_import_pydantic_and_the_sim_never_the_daemon() -> None:
    """The planning child (spawned, 1-3 s of imports) and the sim's world use the dataclasses;
    the models and pydantic load with the first file read. The sim reads scenarios without the
    daemon's package."""
    dataclasses_only = (
        "import sys, planner_service.plan_worker, sim.world, sim.vehicle\n"
        "assert not [m for m in sys.modules if m.startswith('pydantic')], 'pydantic'\n"
    )
    sim_reads_a_scenario = (
        "import sys, sim.cli\n"
        "from swarm_common.scenario import load_scenario\n"
        f"load_scenario({str(PAPER)!r})\n"
        "assert not [m for m in sys.modules if m.startswith('planner_service')], 'daemon'\n"
    )
    for code in (dataclasses_only, sim_reads_a_scenario):
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr


@pytest.mark.parametrize(
    ("old", "new", "key", "reason"),
    [
        ("speed_mps: 200.0", "speed_mps: " + "9" * 400, "speed_mps", "must be a number"),
        ("weights: [0.2, 0.2, 0.3, 0.3]", "weights: &w [*w]", "planner.weights", "four"),
        ("name: paper-4v4", "name: !!python/object:os.system ls", "", "not valid YAML at line 4"),
        ("name: paper-4v4", "name: 2024-01-01", "name", "must be a non-empty string"),
        ("name: paper-4v4", "name: paper-4v4\n1: one", "1", "unknown key"),
        ("own:\n", "own: {UAV0: 1}\nown_as_list:\n", "own", "must be a non-empty list"),
    ],
)
def test_wild_values_are_config_errors_cut_short(
    tmp_path: Path, old: str, new: str, key: str, reason: str
) -> None:
    path = write(tmp_path, PAPER, old, new)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert (err.value.key, reason in err.value.reason) == (key, True), str(err.value)
    assert len(str(err.value)) < len(str(path)) + 160


def test_the_fence_settings_are_read(tmp_path: Path) -> None:
    path = config_copy(tmp_path, "  refresh_s: 30.0", "  refresh_s: 12.5")
    assert load_config(path).fence.refresh_s == 12.5
