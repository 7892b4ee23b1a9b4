"""MAVLink 2 signing on the vehicle side: a rogue process cannot change a vehicle's mission.

The sim runs in-process with a key (``SimConfig.signing``, as ``uav-sim --signing-key``); the
legitimate GCS signs with the same key, rogues send unsigned, with a wrong key, or replay the
legitimate GCS's own signed datagrams. Real UDP on loopback, real MAVLink bytes.
"""

from __future__ import annotations

import asyncio

import pytest
from conftest import running_sim
from mavgcs import Gcs, MissionError, Wp, waypoint

from swarm_common.mavlink import Decoder, Encoder, mavlink2
from swarm_common.scenario import Scenario
from swarm_common.signing import Signing

KEY = bytes(range(32))
WRONG_KEY = bytes(32)
UAV = 1
A = [47.40, 47.41, 47.42, 47.43]
B = [47.30, 47.31, 47.32, 47.33]
C = [47.20, 47.21, 47.22, 47.23]


def mission(lats: list[float]) -> list[object]:
    return [waypoint(UAV, i, Wp(lat, 8.55), current=int(i == 0)) for i, lat in enumerate(lats)]


def held_lats(sim: object) -> list[float]:
    items = sim.vehicles[0].missions.download_items()  # type: ignore[attr-defined]
    return [round(m.x / 1e7, 6) for m in items]


async def rogue_gcs(legit: Gcs, key: bytes | None) -> Gcs:
    """Another process on the network, claiming to be the GCS (same sysid/compid)."""
    rogue = Gcs()
    await rogue.open()
    if key is not None:
        rogue.encoder = Encoder(rogue.sysid, rogue.compid, Signing(key))
    rogue.sim_addr = legit.sim_addr  # it knows where the vehicle listens
    return rogue


async def test_only_signed_uploads_change_the_mission(paper: Scenario) -> None:
    signing = Signing(KEY)
    async with running_sim(paper, "px4", speed=5, signing=signing) as (sim, gcs):
        gcs.encoder = Encoder(gcs.sysid, gcs.compid, signing)
        gcs._decoder = Decoder(signing)
        sent: list[bytes] = []
        encode = gcs.encoder.encode
        gcs.encoder.encode = lambda m: sent.append(encode(m)) or sent[-1]  # type: ignore[method-assign]
        assert await gcs.upload(UAV, mission(A)) == mavlink2.MAV_MISSION_ACCEPTED
        assert held_lats(sim) == A
        upload_a = list(sent)

        for key in (None, WRONG_KEY):
            rogue = await rogue_gcs(gcs, key)
            try:
                with pytest.raises(MissionError):
                    await rogue.upload(UAV, mission(B), timeout=0.3, retries=2)
                # Items pushed without being asked for are refused just the same.
                for item in mission(B):
                    rogue.send(item)
            finally:
                rogue.close()
            await asyncio.sleep(0.2)
            assert held_lats(sim) == A

        assert await gcs.upload(UAV, mission(C)) == mavlink2.MAV_MISSION_ACCEPTED
        assert held_lats(sim) == C
        # Replaying the legitimate upload of A, byte for byte, from another socket.
        replayer = await rogue_gcs(gcs, None)
        try:
            for data in upload_a:
                replayer.send_raw(data)
            await asyncio.sleep(0.3)
        finally:
            replayer.close()
        assert held_lats(sim) == C

        link = sim.links.links[0]
        stats = link._decoder.signing_stats
        assert stats is not None
        assert stats.unsigned_rejected >= 3
        assert stats.bad_signature >= 3
        assert stats.replayed >= len(upload_a)
        assert link.stats.signature_rejected > 0
        assert link.stats.malformed == 0  # refused is not the same as garbled


async def test_forged_future_timestamp_does_not_lock_out_the_gcs(paper: Scenario) -> None:
    """pymavlink records a stream's timestamp before checking the signature; a forged packet
    with a far-future timestamp must not make the real GCS's packets look like replays."""
    signing = Signing(KEY)
    async with running_sim(paper, "px4", speed=5, signing=signing) as (sim, gcs):
        gcs.encoder = Encoder(gcs.sysid, gcs.compid, signing)
        forger = Encoder(gcs.sysid, gcs.compid, Signing(WRONG_KEY))
        forger._mav.signing.timestamp = 2**47  # the same stream (link 0, 245/190), far ahead
        gcs.send_raw(forger.encode(mavlink2.MAVLink_mission_clear_all_message(UAV, 1, 0)))
        assert await gcs.upload(UAV, mission(A)) == mavlink2.MAV_MISSION_ACCEPTED
        assert held_lats(sim) == A


async def test_signed_sim_streams_verify_with_the_key(paper: Scenario) -> None:
    signing = Signing(KEY)
    async with running_sim(paper, "px4", speed=5, signing=signing) as (_sim, gcs):
        gcs._decoder = Decoder(signing)
        hb = await gcs.expect("GLOBAL_POSITION_INT", timeout=3.0, src=UAV)
        assert hb.get_signed()  # pymavlink marks packets it verified
        assert gcs._decoder.signing_stats is not None
        assert gcs._decoder.signing_stats.signed_ok > 0
        assert gcs._decoder.signing_stats.unsigned_rejected == 0
