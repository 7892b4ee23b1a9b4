"""The offline closed loop, end to end: planner against the world model, judged by the referee."""

import json
import subprocess
import sys

from planner_service.cli import main
from planner_service.simulate import run_engagement

from ..conftest import PAPER


def test_improved_fa_engagement_succeeds_without_violations(paper):
    result = run_engagement(paper, algorithm="ifa", seed=2)
    s = result.summary()
    assert s["outcome"] == "success"
    assert s["violations"] == {"threat": 0, "separation": 0, "yaw": 0, "boundary": 0}
    assert all(t is not None for t in s["strike_time_s"].values())
    assert s["engagement_time_s"] == max(s["strike_time_s"].values())
    assert s["min_threat_distance_km"] > paper.rules.threat_radius_km
    assert s["max_turn_deg"] <= paper.rules.max_yaw_deg + 1e-6


def test_simulate_cli_writes_the_summary(tmp_path, capsys):
    out = tmp_path / "out.json"
    code = main(["simulate", "--scenario", str(PAPER), "--seed", "2", "--json", str(out)])
    data = json.loads(out.read_text())
    assert code == 0
    for key in (
        "outcome",
        "engagement_time_s",
        "strike_time_s",
        "violations",
        "min_threat_distance_km",
        "min_separation_km",
        "max_turn_deg",
        "cycles",
        "plan_time_ms",
    ):
        assert key in data
    assert set(data["plan_time_ms"]) == {"median", "p95", "max"}
    lines = capsys.readouterr().out.splitlines()
    assert sum(line.startswith("t=") for line in lines) == data["cycles"]


def test_bad_scenario_is_a_clear_error_with_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nspeed_mps: fast\n")
    proc = subprocess.run(
        [sys.executable, "-m", "planner_service.cli", "simulate", "--scenario", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert f"{bad}: area_half_width_km: is required" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_convergence_cli_reports_both_algorithms(tmp_path):
    out = tmp_path / "conv.json"
    assert main(["convergence", "--seeds", "2", "--json", str(out), "--quiet"]) == 0
    data = json.loads(out.read_text())
    assert set(data) == {"fa", "ifa"}
    assert data["ifa"]["feasible_fraction"] == 1.0
    assert len(data["ifa"]["curves"]["median"]) == 101
