"""Vehicle-side mission protocol over real loopback UDP, per autopilot profile."""

from __future__ import annotations

import asyncio
import time

import pytest
from conftest import running_sim
from mavgcs import Gcs, MissionError, Wp, waypoint

from sim.link import Faults
from swarm_common.mavlink import UINT16_MAX, mavlink2
from swarm_common.scenario import Scenario

PROFILES = ("spec", "px4", "ardupilot")
UAV = 1  # sysid of UAV0 in the paper scenario


def mission(profile: str, lats: list[float], current: int = 0) -> list[object]:
    """Waypoints at the given latitudes; ArduPilot's list starts with a home placeholder."""
    first = 1 if profile == "ardupilot" else 0
    items = [waypoint(UAV, 0, Wp(0.0, 0.0))] if first else []
    for i, lat in enumerate(lats):
        items.append(waypoint(UAV, first + i, Wp(lat, 8.55), current=int(i == current)))
    return items


def lats_of(items: list[object], profile: str) -> list[float]:
    first = 1 if profile == "ardupilot" else 0
    return [round(m.x / 1e7, 6) for m in items[first:]]  # type: ignore[attr-defined]


async def mission_current(gcs: Gcs, pred=lambda m: True, timeout: float = 2.0):  # type: ignore[no-untyped-def]
    return await gcs.expect("MISSION_CURRENT", pred, timeout, src=UAV)


A = [47.40, 47.41, 47.42, 47.43]
B = [47.30, 47.31, 47.32, 47.33]


@pytest.mark.parametrize("profile", PROFILES)
async def test_upload_download_set_current_clear(paper: Scenario, profile: str) -> None:
    first = 1 if profile == "ardupilot" else 0
    async with running_sim(paper, profile, speed=5) as (sim, gcs):
        assert await gcs.upload(UAV, mission(profile, A)) == mavlink2.MAV_MISSION_ACCEPTED
        down = await gcs.download(UAV)
        assert len(down) == 4 + first
        assert lats_of(down, profile) == A
        assert all(m.frame == mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT for m in down[first:])
        if first:  # ArduPilot reports its home at seq 0, not what was uploaded there
            assert down[0].x != 0
        mc = await mission_current(gcs, lambda m: m.total == 4)
        assert mc.seq == first and mc.mission_state == mavlink2.MISSION_STATE_ACTIVE

        # COMMAND_LONG, COMMAND_INT and the superseded MISSION_SET_CURRENT
        ack = await gcs.command_long(UAV, mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT, first + 2)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        await mission_current(gcs, lambda m: m.seq == first + 2)
        gcs.send(mavlink2.MAVLink_command_int_message(
            UAV, 1, 0, mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 0, first + 1, 0, 0, 0, 0, 0, 0
        ))  # fmt: skip
        ack = await gcs.expect("COMMAND_ACK", src=UAV)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        await mission_current(gcs, lambda m: m.seq == first + 1)
        gcs.send(mavlink2.MAVLink_mission_set_current_message(UAV, 1, first + 3))
        await mission_current(gcs, lambda m: m.seq == first + 3)
        assert sim.vehicles[0].uav.current == 3
        ack = await gcs.command_long(UAV, mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT, first + 4)
        assert ack.result == mavlink2.MAV_RESULT_FAILED

        assert await gcs.clear(UAV) == mavlink2.MAV_MISSION_ACCEPTED
        assert len(await gcs.download(UAV)) == first  # ArduPilot keeps home
        mc = await mission_current(gcs, lambda m: m.total == UINT16_MAX)
        assert mc.mission_state == mavlink2.MISSION_STATE_NO_MISSION


@pytest.mark.slow
@pytest.mark.parametrize("profile", PROFILES)
async def test_round_trip_under_20_percent_loss(paper: Scenario, profile: str) -> None:
    """Each upload completes or fails with an error; spec/px4 never hold a half mission."""
    faults = Faults(loss=0.2)
    async with running_sim(paper, profile, speed=5, faults=faults, seed=7) as (sim, gcs):
        accepted: list[list[float]] = []
        for lats in (A, B):
            try:
                result = await gcs.upload(UAV, mission(profile, lats), timeout=0.4, retries=8)
            except MissionError:
                result = None
            if result == mavlink2.MAV_MISSION_ACCEPTED:
                accepted.append(lats)
            stored = lats_of(await gcs.download(UAV, timeout=0.3, retries=15), profile)
            if profile != "ardupilot":
                assert stored in (A, B), f"half mission {stored}"
            if result == mavlink2.MAV_MISSION_ACCEPTED:
                assert stored == lats
        assert accepted, "no upload got through 20 % loss"
        assert sim.links.links[0]._outbound is not None
        assert sim.links.links[0]._outbound.stats.dropped > 0


@pytest.mark.parametrize("profile", ["spec", "px4"])
async def test_abandoned_upload_keeps_old_mission(paper: Scenario, profile: str) -> None:
    async with running_sim(paper, profile, speed=5) as (sim, gcs):
        assert await gcs.upload(UAV, mission(profile, A)) == mavlink2.MAV_MISSION_ACCEPTED
        new = mission(profile, B)
        gcs.send(mavlink2.MAVLink_mission_count_message(UAV, 1, 4, 0))
        for seq in (0, 1):
            req = await gcs.expect("MISSION_REQUEST_INT", lambda m, s=seq: m.seq == s, src=UAV)
            gcs.send(new[req.seq])
        await gcs.expect("MISSION_REQUEST_INT", lambda m: m.seq == 2, src=UAV)
        # Now the GCS goes silent: the vehicle gives up and keeps the old mission whole.
        timeout = sim.config.profile.timeout_s
        await asyncio.sleep(timeout + 0.5)
        assert not sim.vehicles[0].missions.uploading
        assert lats_of(await gcs.download(UAV), profile) == A


async def test_ardupilot_abandoned_upload_leaves_a_mix(paper: Scenario) -> None:
    """ArduPilot writes in place: a failed upload leaves old and new items mixed."""
    async with running_sim(paper, "ardupilot") as (_sim, gcs):
        assert await gcs.upload(UAV, mission("ardupilot", A)) == mavlink2.MAV_MISSION_ACCEPTED
        new = mission("ardupilot", B)
        gcs.send(mavlink2.MAVLink_mission_count_message(UAV, 1, 5, 0))
        for seq in (0, 1, 2):
            req = await gcs.expect("MISSION_REQUEST", lambda m, s=seq: m.seq == s, src=UAV)
            gcs.send(new[req.seq])
        ack = await gcs.expect(
            "MISSION_ACK", lambda m: m.type != mavlink2.MAV_MISSION_ACCEPTED, 10.0, src=UAV
        )
        assert ack.type == mavlink2.MAV_MISSION_OPERATION_CANCELLED
        assert lats_of(await gcs.download(UAV), "ardupilot") == [B[0], B[1], A[2], A[3]]


async def _start_upload(gcs: Gcs, profile: str, count: int) -> object:
    kind = "MISSION_REQUEST" if profile == "ardupilot" else "MISSION_REQUEST_INT"
    gcs.send(mavlink2.MAVLink_mission_count_message(UAV, 1, count, 0))
    return await gcs.expect(kind, lambda m: m.seq == 0 and m.target_system == gcs.sysid, src=UAV)


async def _finish_upload(gcs: Gcs, profile: str, items: list[object]) -> int:
    """Answer the vehicle's requests of a transfer already started, up to its final ACK."""
    kind = "MISSION_REQUEST" if profile == "ardupilot" else "MISSION_REQUEST_INT"
    gcs.send(items[0])
    while True:
        m = await gcs.expect((kind, "MISSION_ACK"), lambda m: m.target_system == gcs.sysid, src=UAV)
        if m.get_type() == "MISSION_ACK":
            return int(m.type)
        gcs.send(items[m.seq])


@pytest.mark.serial
@pytest.mark.parametrize("profile", PROFILES)
async def test_out_of_sequence_item(paper: Scenario, profile: str) -> None:
    items = mission(profile, A)
    kind = "MISSION_REQUEST" if profile == "ardupilot" else "MISSION_REQUEST_INT"
    async with running_sim(paper, profile, speed=5) as (sim, gcs):
        await _start_upload(gcs, profile, len(items))
        sent = time.monotonic()
        gcs.send(items[2])  # wrong: seq 0 was asked for
        if profile == "ardupilot":
            ack = await gcs.expect("MISSION_ACK", src=UAV)
            assert ack.type == mavlink2.MAV_MISSION_INVALID_SEQUENCE
            assert sim.vehicles[0].missions.uploading  # not terminal
        else:
            await gcs.expect(kind, lambda m: m.seq == 0, src=UAV)
            waited = time.monotonic() - sent
            if profile == "spec":
                assert waited < 0.2  # re-requested at once
            else:
                assert waited >= 0.2  # px4 ignores it; its 250 ms retry timer recovers
        # The transfer goes on to a normal end.
        for seq in range(len(items)):
            if seq:
                await gcs.expect(kind, lambda m, s=seq: m.seq == s, src=UAV)
            gcs.send(items[seq])
        ack = await gcs.expect("MISSION_ACK", src=UAV)
        assert ack.type == mavlink2.MAV_MISSION_ACCEPTED
        assert lats_of(await gcs.download(UAV), profile) == A


@pytest.mark.parametrize("profile", PROFILES)
async def test_second_uploader_is_denied(paper: Scenario, profile: str) -> None:
    items = mission(profile, A)
    async with running_sim(paper, profile, speed=5) as (_sim, gcs):
        other = Gcs(sysid=246)
        await other.open()
        try:
            await _start_upload(gcs, profile, len(items))
            other.sim_addr = gcs.sim_addr
            other.send(mavlink2.MAVLink_mission_count_message(UAV, 1, 2, 0))
            ack = await other.expect("MISSION_ACK", lambda m: m.target_system == 246, src=UAV)
            assert ack.type == mavlink2.MAV_MISSION_DENIED
            other.send(mavlink2.MAVLink_mission_request_list_message(UAV, 1, 0))
            ack = await other.expect("MISSION_ACK", lambda m: m.target_system == 246, src=UAV)
            assert ack.type == mavlink2.MAV_MISSION_DENIED
        finally:
            other.close()
        # The first partner's transfer is untouched and completes.
        assert await _finish_upload(gcs, profile, items) == mavlink2.MAV_MISSION_ACCEPTED
        assert lats_of(await gcs.download(UAV), profile) == A


@pytest.mark.parametrize("profile", PROFILES)
async def test_lost_final_ack_is_sent_again(paper: Scenario, profile: str) -> None:
    items = mission(profile, A)
    async with running_sim(paper, profile, speed=5) as (_, gcs):
        assert await gcs.upload(UAV, items) == mavlink2.MAV_MISSION_ACCEPTED
        gcs.send(items[-1])  # as if our ACK had been lost
        ack = await gcs.expect("MISSION_ACK", src=UAV)
        assert ack.type == mavlink2.MAV_MISSION_ACCEPTED


async def test_px4_current_after_upload(paper: Scenario) -> None:
    """PX4: the item flagged current=1 becomes current; without one the old index is kept."""
    async with running_sim(paper, "px4", speed=5) as (sim, gcs):
        assert await gcs.upload(UAV, mission("px4", A)) == mavlink2.MAV_MISSION_ACCEPTED
        gcs.send(mavlink2.MAVLink_mission_set_current_message(UAV, 1, 2))
        await mission_current(gcs, lambda m: m.seq == 2)
        assert await gcs.upload(UAV, mission("px4", B, current=1)) == 0
        await mission_current(gcs, lambda m: m.seq == 1 and m.total == 4)
        assert await gcs.upload(UAV, mission("px4", A[:3], current=-1)) == 0
        mc = await mission_current(gcs, lambda m: m.total == 3)
        assert mc.seq == 1
        assert sim.vehicles[0].uav.current == 1


async def test_spec_current_after_upload_is_flagged_or_first(paper: Scenario) -> None:
    async with running_sim(paper, "spec", speed=5) as (_, gcs):
        assert await gcs.upload(UAV, mission("spec", A, current=2)) == 0
        await mission_current(gcs, lambda m: m.seq == 2)
        assert await gcs.upload(UAV, mission("spec", B, current=-1)) == 0
        await mission_current(gcs, lambda m: m.seq == 0 and m.total == 4)


async def test_ardupilot_keeps_flying_its_current_command(paper: Scenario) -> None:
    """ArduPilot: after an upload the in-RAM current command is flown to completion."""
    async with running_sim(paper, "ardupilot", speed=5) as (sim, gcs):
        assert await gcs.upload(UAV, mission("ardupilot", A)) == 0
        gcs.send(mavlink2.MAVLink_mission_set_current_message(UAV, 1, 3))
        await mission_current(gcs, lambda m: m.seq == 3)
        uav = sim.vehicles[0].uav
        old_leg = uav.mission[2]
        assert await gcs.upload(UAV, mission("ardupilot", B)) == 0
        mc = await mission_current(gcs)
        assert mc.seq == 3
        assert uav.current == 2 and uav.mission[2] == old_leg  # still the old target
        assert uav.mission[3] != sim.vehicles[0].item_km(mission("ardupilot", A)[4])
        # Told otherwise, it flies the new item.
        gcs.send(mavlink2.MAVLink_mission_set_current_message(UAV, 1, 3))
        await asyncio.sleep(0.2)
        assert uav.mission[2] != old_leg


async def test_rally_is_not_modelled(paper: Scenario) -> None:
    """Rally points are not stored (fences are: tests/mavlink/test_fence_protocol.py)."""
    async with running_sim(paper) as (_, gcs):
        gcs.send(mavlink2.MAVLink_mission_count_message(UAV, 1, 3, mavlink2.MAV_MISSION_TYPE_RALLY))
        ack = await gcs.expect("MISSION_ACK", src=UAV)
        assert ack.type == mavlink2.MAV_MISSION_UNSUPPORTED
        assert ack.mission_type == mavlink2.MAV_MISSION_TYPE_RALLY
        gcs.send(mavlink2.MAVLink_mission_request_list_message(UAV, 1, 2))
        count = await gcs.expect("MISSION_COUNT", src=UAV)
        assert count.count == 0 and count.mission_type == 2


async def test_unsupported_item_is_rejected_and_logged(paper: Scenario, tmp_path) -> None:  # type: ignore[no-untyped-def]
    truth = tmp_path / "t.jsonl"
    async with running_sim(paper, "px4", truth_path=truth) as (_, gcs):
        bad = mavlink2.MAVLink_mission_item_int_message(
            UAV, 1, 0, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_CMD_NAV_WAYPOINT, 1, 1,
            0, 0, 0, 0, 0, 0, 0, 0,
        )  # fmt: skip
        assert await gcs.upload(UAV, [bad]) == mavlink2.MAV_MISSION_UNSUPPORTED_FRAME
        assert await gcs.upload(UAV, mission("px4", A)) == mavlink2.MAV_MISSION_ACCEPTED
    text = truth.read_text()
    assert '"event":"mission_rejected","id":"UAV0"' in text
    assert "MAV_MISSION_UNSUPPORTED_FRAME" in text
    assert '"event":"mission_accepted","id":"UAV0","count":4' in text
