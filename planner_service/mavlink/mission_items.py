"""A planned path (local km) as the MISSION_ITEM_INT list a vehicle stores.

Items: MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x/y degE7, z metres above home,
autocontinue 1, the first waypoint flagged current (MAVSDK and PX4 want exactly one). The mission is
P_1..P_m, T. ArduPilot keeps home at seq 0, so with that flavour seq 0 is a home item (the origin,
MAV_FRAME_GLOBAL, absolute altitude) and the waypoints start at seq 1.
"""

from __future__ import annotations

from collections.abc import Sequence

from planner_service.mavlink.mission_client import MissionItemInt
from swarm_common import geo
from swarm_common.mavlink import from_deg_e7, mavlink2, to_deg_e7
from swarm_common.scenario import GeoOrigin

Waypoints = Sequence[tuple[float, float]]


def first_seq(home_at_seq0: bool) -> int:
    return 1 if home_at_seq0 else 0


def home_item(origin: GeoOrigin) -> MissionItemInt:
    return MissionItemInt(
        seq=0,
        frame=mavlink2.MAV_FRAME_GLOBAL,
        command=mavlink2.MAV_CMD_NAV_WAYPOINT,
        current=0,
        autocontinue=1,
        x=to_deg_e7(origin.lat_deg),
        y=to_deg_e7(origin.lon_deg),
        z=origin.alt_m,
    )


def mission_items(
    waypoints: Waypoints, origin: GeoOrigin, altitude_m: float, home_at_seq0: bool
) -> tuple[MissionItemInt, ...]:
    start = first_seq(home_at_seq0)
    items = [home_item(origin)] if home_at_seq0 else []
    for i, (x_km, y_km) in enumerate(waypoints):
        g = geo.to_geodetic(geo.LocalPoint(x_km, y_km, altitude_m), origin)
        items.append(
            MissionItemInt(
                seq=start + i,
                frame=mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                command=mavlink2.MAV_CMD_NAV_WAYPOINT,
                current=1 if i == 0 else 0,
                autocontinue=1,
                x=to_deg_e7(g.lat_deg),
                y=to_deg_e7(g.lon_deg),
                z=altitude_m,
            )
        )
    return tuple(items)


def waypoints_km(items: Sequence[MissionItemInt], origin: GeoOrigin) -> list[tuple[float, float]]:
    """The flyable items back in the local frame (for comparing with a plan)."""
    out = []
    for it in items:
        if it.frame != mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
            continue  # home
        p = geo.to_local(
            geo.GeoPoint(from_deg_e7(it.x), from_deg_e7(it.y), it.z + origin.alt_m), origin
        )
        out.append((p.x_km, p.y_km))
    return out
