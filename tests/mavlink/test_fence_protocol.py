"""The vehicle's geofence (MAV_MISSION_TYPE_FENCE) over real loopback UDP, per autopilot profile."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from conftest import running_sim
from mavgcs import Gcs, Wp, waypoint

from swarm_common import fence
from swarm_common.fence import FenceItem, fence_items
from swarm_common.mavlink import Message, mavlink2
from swarm_common.scenario import Scenario
from swarm_common.zones import Airspace, CircleZone, PolygonZone

PROFILES = ("spec", "px4", "ardupilot")
UAV = 1
FENCE = int(mavlink2.MAV_MISSION_TYPE_FENCE)
INCLUDE = PolygonZone(((-9.0, -9.0), (9.0, -9.0), (9.0, 9.0), (-9.0, 9.0)), inclusion=True)
EXCLUDE = PolygonZone(((-1.0, -1.0), (1.0, -1.0), (0.0, 1.5)))
NO_GO = CircleZone(3.0, -3.0, 0.8)
AIRSPACE = Airspace((INCLUDE, EXCLUDE, NO_GO))


def to_messages(items: list[FenceItem]) -> list[Message]:
    return [
        mavlink2.MAVLink_mission_item_int_message(
            UAV,
            1,
            i.seq,
            i.frame,
            i.command,
            0,
            0,
            i.param1,
            i.param2,
            0.0,
            0.0,
            i.x,
            i.y,
            0.0,
            FENCE,
        )
        for i in items
    ]


def mission(profile: str) -> list[Message]:
    first = 1 if profile == "ardupilot" else 0
    items = [waypoint(UAV, 0, Wp(0.0, 0.0))] if first else []
    for i, lat in enumerate([47.40, 47.41, 47.42]):
        items.append(waypoint(UAV, first + i, Wp(lat, 8.55), current=int(i == 0)))
    return items


async def download_fence(gcs: Gcs) -> list[Message]:
    return await gcs.download(UAV, mission_type=FENCE)


@pytest.mark.parametrize("profile", PROFILES)
async def test_fence_upload_download_clear(paper: Scenario, profile: str) -> None:
    async with running_sim(paper, profile) as (sim, gcs):
        vehicle = sim.vehicles[0]
        assert await gcs.upload(UAV, mission(profile)) == mavlink2.MAV_MISSION_ACCEPTED
        held = [(it.x, it.y) for it in vehicle.missions.items]
        items = fence_items(AIRSPACE, paper.origin, (0.0, -5.0))
        result = await gcs.upload(UAV, to_messages(items), mission_type=FENCE)
        assert result == mavlink2.MAV_MISSION_ACCEPTED
        # The fence went into its own store: the mission is untouched, and still flown.
        assert [(it.x, it.y) for it in vehicle.missions.items] == held
        assert len(vehicle.uav.mission) == 3
        got = await download_fence(gcs)
        assert [m.command for m in got] == [i.command for i in items]
        assert all(m.mission_type == FENCE for m in got)
        expected_frame = {"spec": 5, "px4": 5, "ardupilot": 0}[profile]
        assert {m.frame for m in got} == {expected_frame}
        parsed = fence.parse_fence([_item(m) for m in got], paper.origin)
        assert parsed.zone_count == 3
        assert vehicle.fence_airspace().zones == parsed.airspace.zones
        assert fence.allowed((5.0, 5.0), vehicle.fence_airspaces())
        assert not fence.allowed((0.0, 0.0), vehicle.fence_airspaces())  # in the exclusion
        assert not fence.allowed((9.5, 0.0), vehicle.fence_airspaces())  # outside the inclusion
        # The mission download still shows the mission only.
        assert len(await gcs.download(UAV)) == len(mission(profile))
        ack = await gcs.clear(UAV, mission_type=FENCE)
        assert ack == mavlink2.MAV_MISSION_ACCEPTED
        assert await download_fence(gcs) == []
        assert vehicle.fence_airspace() == Airspace()
        assert [(it.x, it.y) for it in vehicle.missions.items] == held


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
async def test_clear_all_clears_fence_and_mission(paper: Scenario, profile: str) -> None:
    async with running_sim(paper, profile) as (sim, gcs):
        assert await gcs.upload(UAV, mission(profile)) == mavlink2.MAV_MISSION_ACCEPTED
        items = to_messages(fence_items(AIRSPACE, paper.origin))
        assert await gcs.upload(UAV, items, mission_type=FENCE) == mavlink2.MAV_MISSION_ACCEPTED
        ack = await gcs.clear(UAV, mission_type=int(mavlink2.MAV_MISSION_TYPE_ALL))
        assert ack == mavlink2.MAV_MISSION_ACCEPTED
        assert sim.vehicles[0].missions.fence == [] and sim.vehicles[0].missions.items == []


@pytest.mark.parametrize("profile", PROFILES)
async def test_count_zero_clears_the_fence(paper: Scenario, profile: str) -> None:
    async with running_sim(paper, profile) as (sim, gcs):
        items = to_messages(fence_items(AIRSPACE, paper.origin))
        assert await gcs.upload(UAV, items, mission_type=FENCE) == mavlink2.MAV_MISSION_ACCEPTED
        assert await gcs.upload(UAV, [], mission_type=FENCE) == mavlink2.MAV_MISSION_ACCEPTED
        assert sim.vehicles[0].missions.fence == []


def _bad_vertex_count(items: list[FenceItem]) -> list[FenceItem]:
    return [dataclasses.replace(i, param1=2.0) if i.command == 5002 else i for i in items]


def _bad_run(items: list[FenceItem]) -> list[FenceItem]:
    """The inclusion polygon's second vertex says 5 vertices: an inconsistent run."""
    return [dataclasses.replace(i, param1=5.0) if i.seq == 1 else i for i in items]


def _bad_frame(items: list[FenceItem]) -> list[FenceItem]:
    return [dataclasses.replace(i, frame=1) if i.seq == 2 else i for i in items]  # LOCAL_NED


def _bad_radius(items: list[FenceItem]) -> list[FenceItem]:
    return [dataclasses.replace(i, param1=0.0) if i.command == 5004 else i for i in items]


# What each autopilot answers (sim/profiles.py cites the sources).
BAD = {
    "vertex count 2": (_bad_vertex_count, {"spec": "INVALID_PARAM1", "px4": "ERROR",
                                           "ardupilot": "ERROR"}),
    "inconsistent run": (_bad_run, {"spec": "ERROR", "px4": "ERROR", "ardupilot": "ERROR"}),
    "local frame": (_bad_frame, {"spec": "UNSUPPORTED_FRAME", "px4": "UNSUPPORTED_FRAME",
                                 "ardupilot": "UNSUPPORTED_FRAME"}),
    "zero radius": (_bad_radius, {"spec": "INVALID_PARAM1", "px4": "ERROR",
                                  "ardupilot": "ERROR"}),
}  # fmt: skip


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("case", sorted(BAD))
async def test_bad_fence_is_refused_and_the_old_one_kept(
    paper: Scenario, profile: str, case: str
) -> None:
    spoil, answers = BAD[case]
    async with running_sim(paper, profile) as (sim, gcs):
        good = fence_items(Airspace((NO_GO,)), paper.origin)
        assert await gcs.upload(UAV, to_messages(good), mission_type=FENCE) == 0
        assert await gcs.upload(UAV, mission(profile)) == mavlink2.MAV_MISSION_ACCEPTED
        held = list(sim.vehicles[0].missions.items)
        bad = spoil(fence_items(AIRSPACE, paper.origin))
        result = await gcs.upload(UAV, to_messages(bad), mission_type=FENCE)
        assert result == getattr(mavlink2, f"MAV_MISSION_{answers[profile]}")
        assert sim.vehicles[0].fence_airspace() == Airspace((_read(NO_GO, paper),))
        assert sim.vehicles[0].missions.items == held


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
async def test_too_many_fence_items(paper: Scenario, profile: str) -> None:
    async with running_sim(paper, profile) as (_, gcs):
        limit = {"px4": 64, "ardupilot": 84}[profile]
        gcs.send(mavlink2.MAVLink_mission_count_message(UAV, 1, limit + 1, FENCE))
        ack = await gcs.expect("MISSION_ACK", src=UAV)
        assert (ack.type, ack.mission_type) == (mavlink2.MAV_MISSION_NO_SPACE, FENCE)


async def test_rally_still_unsupported(paper: Scenario) -> None:
    async with running_sim(paper, "px4") as (_, gcs):
        gcs.send(mavlink2.MAVLink_mission_count_message(UAV, 1, 1, 2))
        ack = await gcs.expect("MISSION_ACK", src=UAV)
        assert ack.type == mavlink2.MAV_MISSION_UNSUPPORTED


def _read(zone: CircleZone, paper: Scenario) -> CircleZone | PolygonZone:
    """The zone as the vehicle stores it (through degE7)."""
    items = fence_items(Airspace((zone,)), paper.origin)
    return fence.parse_fence(items, paper.origin).airspace.zones[0]


def _item(m: Message) -> FenceItem:
    return FenceItem(int(m.seq), int(m.command), float(m.param1), int(m.x), int(m.y),
                     int(m.frame), float(m.param2))  # fmt: skip


async def test_fence_changes_go_to_the_truth_log(paper: Scenario, tmp_path) -> None:  # type: ignore[no-untyped-def]
    truth = tmp_path / "t.jsonl"
    async with running_sim(paper, "ardupilot", truth_path=truth) as (sim, gcs):
        items = to_messages(fence_items(AIRSPACE, paper.origin))
        assert await gcs.upload(UAV, items, mission_type=FENCE) == mavlink2.MAV_MISSION_ACCEPTED
        held = sim.vehicles[0].fence_airspaces()
        assert await gcs.clear(UAV, mission_type=FENCE) == mavlink2.MAV_MISSION_ACCEPTED
    import json

    events = [json.loads(line) for line in truth.read_text().splitlines()]
    fences = [e for e in events if e.get("event") == "fence"]
    assert [f["id"] for f in fences] == ["UAV0", "UAV0"]
    assert fences[0]["airspaces"] == json.loads(json.dumps([dataclasses.asdict(a) for a in held]))
    assert len(held) == 1  # one inclusion: intersection and union agree
    assert fences[1]["airspaces"] == []


async def test_the_referee_judges_the_track_against_the_fence(paper: Scenario) -> None:
    """An exclusion circle loaded around where UAV0 flies: the referee opens a no_fly episode
    for it (the fence's airspace, not the scenario's), and UAV1 (no fence) has none."""
    async with running_sim(paper, "px4", speed=4) as (sim, gcs):
        u0 = sim.vehicles[0].uav
        around = Airspace((CircleZone(u0.x_km, u0.y_km, 3.0),))
        items = to_messages(fence_items(around, paper.origin))
        assert await gcs.upload(UAV, items, mission_type=FENCE) == mavlink2.MAV_MISSION_ACCEPTED
        await gcs.expect("GLOBAL_POSITION_INT", src=UAV)
        await gcs.expect("GLOBAL_POSITION_INT", src=UAV)  # a tick or two judged
        episodes = [e for e in sim.referee.episodes if e.kind == "no_fly"]
        assert episodes and {e.ids[0] for e in episodes} == {"UAV0"}
        assert sim.referee.violations.get("no_fly", 0) >= 1
        assert any(k.startswith("UAV0:airspace0") for k in sim.referee.zone_clearance_km)


async def test_the_truth_judge_agrees_with_the_referee_on_a_fence(
    paper: Scenario, tmp_path: Path
) -> None:
    """The same exclusion circle, loaded once the run is under way: the judge, from the truth
    log alone, finds the referee's no_fly episode (from the tick after the fence event) and
    the same clearance; UAV1, never fenced, is held to nothing."""
    from sim.truth_judge import judge_truth

    truth = tmp_path / "t.jsonl"
    async with running_sim(paper, "px4", speed=4, truth_path=truth) as (sim, gcs):
        for _ in range(3):
            await gcs.expect("GLOBAL_POSITION_INT", src=UAV)
        u0 = sim.vehicles[0].uav
        around = Airspace((CircleZone(u0.x_km, u0.y_km, 3.0),))
        items = to_messages(fence_items(around, paper.origin))
        assert await gcs.upload(UAV, items, mission_type=FENCE) == mavlink2.MAV_MISSION_ACCEPTED
        for _ in range(3):
            await gcs.expect("GLOBAL_POSITION_INT", src=UAV)
    v = sim.referee.verdict()
    j = judge_truth(truth)
    import json

    records = [json.loads(line) for line in truth.read_text().splitlines()]
    loaded = next(r["t"] for r in records if r.get("event") == "fence")
    assert j.outcome == v.outcome and j.engagement_time_s == v.engagement_time_s
    assert j.violations == v.violations and v.violations["no_fly"] == 1
    referee_episodes = [(e.ids, e.t_start, e.t_end) for e in v.episodes if e.kind == "no_fly"]
    assert [(e.ids, e.t_start, e.t_end) for e in j.episodes] == referee_episodes
    assert j.episodes[0].ids == ("UAV0", "UAV0:airspace0") and loaded > 0.0
    assert j.episodes[0].t_start == pytest.approx(loaded + 0.1)  # held from the next tick
    assert j.episodes[0].worst == pytest.approx(v.episodes[-1].worst, abs=1e-5)
    assert j.zone_clearance_km.keys() == v.zone_clearance_km.keys() == {"UAV0:airspace0[0]"}
    assert j.zone_clearance_km["UAV0:airspace0[0]"] == pytest.approx(
        v.zone_clearance_km["UAV0:airspace0[0]"], abs=1e-5)  # fmt: skip
