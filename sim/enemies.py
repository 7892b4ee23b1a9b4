"""Enemy reports: GLOBAL_POSITION_INT from each enemy's sysid and/or ADSB_VEHICLE by ICAO address.

``--enemy-feed sysid``: each enemy is a MAVLink system (compid 1) sending HEARTBEAT at 1 Hz
(MAV_AUTOPILOT_INVALID: it is not an autopilot a GCS should take control of) and
GLOBAL_POSITION_INT at 10 Hz.
``--enemy-feed adsb``: ADSB_VEHICLE at 2 Hz, the rate of ADS-B position squitters, sent by the ADS-B
receiver component (MAV_COMP_ID_ADSB) on the first own UAV's system.
A struck enemy stops flying and stops reporting.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence

from sim.vehicle import SLOW_STREAM_EVERY, Transmit
from sim.world import Aircraft
from swarm_common import geo
from swarm_common.mavlink import (
    MAV_COMP_ID_ADSB,
    MAV_COMP_ID_AUTOPILOT1,
    Encoder,
    Message,
    mavlink2,
    to_deg_e7,
)
from swarm_common.scenario import EnemySpec, Scenario
from swarm_common.signing import Signing

ADSB_EVERY_TICKS = 5  # 2 Hz
ADSB_FLAGS = (
    mavlink2.ADSB_FLAGS_VALID_COORDS
    | mavlink2.ADSB_FLAGS_VALID_ALTITUDE
    | mavlink2.ADSB_FLAGS_VALID_HEADING
    | mavlink2.ADSB_FLAGS_VALID_VELOCITY
    | mavlink2.ADSB_FLAGS_VALID_CALLSIGN
    | mavlink2.ADSB_FLAGS_VERTICAL_VELOCITY_VALID
    | mavlink2.ADSB_FLAGS_SIMULATED
)
"""Everything we fill in is valid; no squawk; geometric (not baro) altitude; simulated traffic."""


class EnemyFeed(enum.Enum):
    SYSID = "sysid"
    ADSB = "adsb"
    BOTH = "both"


class EnemyReporter:
    def __init__(
        self,
        enemies: Sequence[Aircraft],
        scenario: Scenario,
        feed: EnemyFeed,
        links: Transmit,
        signing: Signing | None = None,
    ) -> None:
        self._enemies = list(zip(enemies, scenario.enemies, strict=True))
        self._scenario = scenario
        self._feed = feed
        self._links = links
        self._encoders = {
            spec.sysid: Encoder(spec.sysid, MAV_COMP_ID_AUTOPILOT1, signing)
            for spec in scenario.enemies
        }
        self._adsb = Encoder(scenario.own[0].sysid, MAV_COMP_ID_ADSB, signing)
        self._t = 0.0

    def on_tick(self, tick: int, t: float) -> None:
        self._t = t
        send_sysid = self._feed in (EnemyFeed.SYSID, EnemyFeed.BOTH)
        send_adsb = self._feed in (EnemyFeed.ADSB, EnemyFeed.BOTH) and tick % ADSB_EVERY_TICKS == 0
        for enemy, spec in self._enemies:
            if not enemy.alive:
                continue
            g = geo.to_geodetic(
                geo.LocalPoint(enemy.x_km, enemy.y_km, self._scenario.altitude_m),
                self._scenario.origin,
            )
            if send_sysid:
                enc = self._encoders[spec.sysid]
                if (tick + spec.sysid) % SLOW_STREAM_EVERY == 0:
                    self._links.broadcast(enc.encode(self._heartbeat()))
                self._links.broadcast(enc.encode(self.global_position_int(enemy, g)))
            if send_adsb:
                self._links.broadcast(self._adsb.encode(self.adsb_vehicle(enemy, spec, g)))

    @staticmethod
    def _heartbeat() -> Message:
        return mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_FIXED_WING,
            mavlink2.MAV_AUTOPILOT_INVALID,
            0,
            0,
            mavlink2.MAV_STATE_ACTIVE,
            3,
        )

    def global_position_int(self, enemy: Aircraft, g: geo.GeoPoint) -> Message:
        v_north, v_east = geo.velocity_ne_from_math(enemy.speed_kmps * 1e5, enemy.heading_rad)
        rel = geo.height_above_origin(g, self._scenario.origin)
        return mavlink2.MAVLink_global_position_int_message(
            round(self._t * 1000.0),
            to_deg_e7(g.lat_deg),
            to_deg_e7(g.lon_deg),
            round(g.alt_m * 1000.0),
            round(rel * 1000.0),
            round(v_north),
            round(v_east),
            0,
            geo.compass_cdeg_from_math(enemy.heading_rad),
        )

    @staticmethod
    def adsb_vehicle(enemy: Aircraft, spec: EnemySpec, g: geo.GeoPoint) -> Message:
        return mavlink2.MAVLink_adsb_vehicle_message(
            spec.icao,
            to_deg_e7(g.lat_deg),
            to_deg_e7(g.lon_deg),
            mavlink2.ADSB_ALTITUDE_TYPE_GEOMETRIC,
            round(g.alt_m * 1000.0),
            geo.compass_cdeg_from_math(enemy.heading_rad),
            round(enemy.speed_kmps * 1e5),
            0,
            spec.callsign.encode("ascii", errors="replace"),
            mavlink2.ADSB_EMITTER_TYPE_UAV,
            0,
            ADSB_FLAGS,
            0,
        )
