"""What the vehicles actually hold: download every vehicle's mission over the mission protocol.

For ``planner-service missions --from-vehicles URL``. It speaks as its own ground station
(default 246/190, so that a vehicle busy with the daemon's upload does not mix the two partners up)
and, unless sysids are given, downloads from every autopilot that sends a HEARTBEAT within the
discovery window (HEARTBEAT.autopilot is not MAV_AUTOPILOT_INVALID: enemies and GCSs are skipped).
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence

from planner_service.config import Endpoint, Identity, LinkConfig
from planner_service.mavlink.link import Link
from planner_service.mavlink.mission_client import MissionClient, MissionItemInt
from swarm_common.mavlink import MAV_COMP_ID_AUTOPILOT1, mavlink2

DISCOVERY_S = 3.0


async def download_missions(
    endpoint: Endpoint,
    sysids: Sequence[int],
    identity: Identity | None = None,
    timing: LinkConfig | None = None,
    discovery_s: float = DISCOVERY_S,
) -> dict[int, list[MissionItemInt]]:
    """sysid -> items; raises MissionError for a vehicle that does not answer."""
    link = Link((endpoint,), identity or Identity(246, 190))
    await link.open()
    try:
        wanted = list(sysids) or await _discover(link, discovery_s)
        await _wait_heard(link, wanted, discovery_s)
        timing = timing or LinkConfig(endpoint)

        async def one(sysid: int) -> list[MissionItemInt]:
            with MissionClient(link, sysid, MAV_COMP_ID_AUTOPILOT1, timing) as client:
                return await client.download()

        results = await asyncio.gather(*(one(s) for s in wanted))
        return dict(zip(wanted, results, strict=True))
    finally:
        await link.aclose()


async def _discover(link: Link, window_s: float) -> list[int]:
    await asyncio.sleep(window_s)
    return sorted(
        s.sysid
        for s in link.systems.values()
        if s.autopilot is not None and s.autopilot != mavlink2.MAV_AUTOPILOT_INVALID
    )


async def _wait_heard(link: Link, sysids: Sequence[int], window_s: float) -> None:
    """A udpin link can only answer a vehicle it has heard."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + window_s
    while loop.time() < deadline and not all(s in link.systems for s in sysids):
        await asyncio.sleep(0.05)
