"""What real clients ask on connect, and robustness against bad datagrams."""

from __future__ import annotations

from conftest import running_sim
from mavgcs import Wp, waypoint

from swarm_common.mavlink import mavlink2
from swarm_common.scenario import Scenario

UAV = 2  # UAV1


async def test_connect_time_requests_are_answered(paper: Scenario) -> None:
    async with running_sim(paper, "px4", speed=5) as (_, gcs):
        ack = await gcs.command_long(UAV, mavlink2.MAV_CMD_REQUEST_MESSAGE,
                                     mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)  # fmt: skip
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED and ack.target_system == 245
        ver = await gcs.expect("AUTOPILOT_VERSION", src=UAV)
        assert ver.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        ack = await gcs.command_long(UAV, mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        ack = await gcs.command_long(UAV, mavlink2.MAV_CMD_NAV_TAKEOFF)
        assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED
        gcs.send(mavlink2.MAVLink_param_request_list_message(UAV, 1))
        pv = await gcs.expect("PARAM_VALUE", src=UAV)
        assert pv.param_id == "SYSID_THISMAV" and pv.param_value == UAV and pv.param_count == 2
        hb = await gcs.expect("HEARTBEAT", src=UAV)
        assert hb.type == mavlink2.MAV_TYPE_FIXED_WING
        assert hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == (4 << 16) | (4 << 24)  # PX4 AUTO.MISSION
        st = await gcs.expect("SYSTEM_TIME", src=UAV)
        assert st.time_unix_usec > 1_600_000_000 * 10**6


async def test_malformed_datagrams_are_dropped_and_counted(paper: Scenario) -> None:
    async with running_sim(paper, "spec", speed=5) as (sim, gcs):
        good = gcs.encoder.encode(mavlink2.MAVLink_mission_request_list_message(UAV, 1, 0))
        bad_crc = good[:-2] + bytes([good[-2] ^ 0xFF, good[-1]])
        for junk in (b"\x00garbage", good[:-3], bad_crc, b"\xfd" + b"\xff" * 300):
            gcs.send_raw(junk)
        item = waypoint(UAV, 0, Wp(47.4, 8.5), current=1)
        assert await gcs.upload(UAV, [item]) == mavlink2.MAV_MISSION_ACCEPTED  # still serving
        assert sim.malformed_datagrams() == 4
        gcs.send_raw(good)
        count = await gcs.expect("MISSION_COUNT", src=UAV)
        assert count.count == 1


async def test_messages_for_other_systems_are_ignored(paper: Scenario) -> None:
    async with running_sim(paper, "spec", speed=5) as (sim, gcs):
        gcs.send(mavlink2.MAVLink_mission_clear_all_message(77, 1, 0))  # no such sysid
        gcs.send(mavlink2.MAVLink_mission_count_message(UAV, 5, 2, 0))  # another component
        gcs.send(mavlink2.MAVLink_mission_request_list_message(UAV, 1, 0))
        m = await gcs.expect(("MISSION_COUNT", "MISSION_REQUEST_INT", "MISSION_ACK"), src=UAV)
        assert m.get_type() == "MISSION_COUNT"
        assert not sim.vehicles[1].missions.uploading
