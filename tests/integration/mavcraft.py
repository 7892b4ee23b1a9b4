"""Hand-made MAVLink position reports for the service tests (real pymavlink messages)."""

from __future__ import annotations

import socket

from swarm_common import geo
from swarm_common.mavlink import Encoder, Message, mavlink2, to_deg_e7
from swarm_common.scenario import GeoOrigin

ADSB_FLAGS = (
    mavlink2.ADSB_FLAGS_VALID_COORDS
    | mavlink2.ADSB_FLAGS_VALID_HEADING
    | mavlink2.ADSB_FLAGS_VALID_VELOCITY
    | mavlink2.ADSB_FLAGS_VALID_ALTITUDE
)


def gpi(
    origin: GeoOrigin,
    x_km: float,
    y_km: float,
    *,
    hdg_cdeg: int = 9000,
    vx_cms: int = 0,
    vy_cms: int = 0,
    lat_e7: int | None = None,
) -> Message:
    g = geo.to_geodetic(geo.LocalPoint(x_km, y_km, 0.0), origin)
    return mavlink2.MAVLink_global_position_int_message(
        0, to_deg_e7(g.lat_deg) if lat_e7 is None else lat_e7, to_deg_e7(g.lon_deg),
        round(g.alt_m * 1000), 0, vx_cms, vy_cms, 0, hdg_cdeg,
    )  # fmt: skip


def adsb(origin: GeoOrigin, icao: int, x_km: float, y_km: float, speed_cms: int = 0) -> Message:
    g = geo.to_geodetic(geo.LocalPoint(x_km, y_km, 0.0), origin)
    return mavlink2.MAVLink_adsb_vehicle_message(
        icao, to_deg_e7(g.lat_deg), to_deg_e7(g.lon_deg), mavlink2.ADSB_ALTITUDE_TYPE_GEOMETRIC,
        round(g.alt_m * 1000), 0, speed_cms, 0, b"ROGUE", mavlink2.ADSB_EMITTER_TYPE_UAV, 0,
        ADSB_FLAGS, 0,
    )  # fmt: skip


class Sender:
    """A plain UDP socket on loopback sending datagrams to one port."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, ("127.0.0.1", self.port))

    def send_msg(self, encoder: Encoder, msg: Message) -> bytes:
        data = encoder.encode(msg)
        self.send(data)
        return data

    def close(self) -> None:
        self.sock.close()
