"""The service's configuration: ``config/planner.yaml`` -> typed, validated dataclasses.

The file's shape and rules are pydantic models (``planner_service.config_file``), which also
give its JSON Schema (``planner-service schema config``).

Validated whole at start, before any socket is opened; every error names the file, the dotted key
and the reason (``swarm_common.yamlfields.ConfigError``), and ``planner-service run`` exits 2 on it.
The planner's rules and parameters may come from a scenario file (``planner.scenario``), so that the
daemon flies with exactly the parameters the offline runs were measured with; keys given inline
under ``planner:`` override the scenario's.
"""

from __future__ import annotations

import ipaddress
import logging
from dataclasses import dataclass, field
from pathlib import Path

from swarm_common.scenario import GeoOrigin, PlannerParams, Rules
from swarm_common.signing import Signing
from swarm_common.zones import Airspace

LINK_MODES = ("udpin", "udpout")
DEFAULT_CONTROL_SOCKET = "/run/planner-service/control.sock"
DEFAULT_WEB_PORT = 8470


@dataclass(frozen=True)
class Endpoint:
    """``udpin:HOST:PORT`` binds HOST:PORT and answers whoever sends; ``udpout`` sends to it."""

    mode: str
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


@dataclass(frozen=True)
class LinkConfig:
    """One MAVLink endpoint and the mission-protocol timing its radio allows."""

    endpoint: Endpoint
    mission_timeout_s: float = 1.5  # MISSION_COUNT / ACK / COMMAND_ACK wait (spec default)
    item_timeout_s: float = 0.25  # item wait on download (spec default)
    retries: int = 5


@dataclass(frozen=True)
class Identity:
    sysid: int = 245
    compid: int = 190  # MAV_COMP_ID_MISSIONPLANNER; never 0


@dataclass(frozen=True)
class OwnUavConfig:
    id: str
    sysid: int
    target: str  # "" under assignment: auto when none is named (the planner assigns one)
    compid: int = 1  # MAV_COMP_ID_AUTOPILOT1


@dataclass(frozen=True)
class EnemyConfig:
    id: str
    sysid: int | None  # GLOBAL_POSITION_INT from this system
    icao: int | None  # ADSB_VEHICLE with this ICAO address


@dataclass(frozen=True)
class TrackLimits:
    own_silent_s: float = 3.5  # wall s, QGC's link-loss time: the UAV leaves the plan
    # Vehicle seconds. A report this old, an enemy's or ours, is fresh: strikes are seen on
    # fresh tracks of both only (two ADS-B squitters at 2 Hz, or 15 GLOBAL_POSITION_INT at
    # 10 Hz, may be lost). A UAV still heard but flown on from an older report strikes nothing.
    enemy_fresh_s: float = 1.5
    # Vehicle seconds a silent enemy is flown on, its radius growing by V x age (4 km at 200
    # m/s); then it is lost: held where predicted as a no-go region, reported, never dropped.
    enemy_coast_s: float = 20.0
    # Vehicle seconds the first plan waits, from the first own UAV heard, for every vehicle to
    # be heard; then it plans with
    # what it has (at least one own UAV), naming the missing ones in every cycle's warning:
    # a daemon (re)started after an enemy was struck never hears it, and waited for good.
    first_reports_wait_s: float = 10.0
    max_speed_mps: float = 1000.0  # reports faster than this are wild values


MIN_CYCLE_TIMEOUT_WALL_S = 3.0
"""PlannerConfig.cycle_timeout_wall_s never goes below this: a plan's compute time does not shrink
when a SITL runs faster. Plans take 20-50 ms on a quiet machine; next to a speed-4 SITL on the
shared 2-core machine at load 8-11 they took 0.6-2.0 s, where 3 Δt is only 0.75 s of wall clock.
(At time scale 1 and Δt = 1 s the default, 3 Δt, is this anyway.)"""


@dataclass(frozen=True)
class PlannerConfig:
    rules: Rules
    params: PlannerParams
    speed_mps: float
    area_half_width_km: float
    altitude_m: float  # mission item z, metres above home (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    seed: int = 1
    upload_tolerance_m: float = 25.0  # a plan whose waypoints all moved less is not re-uploaded
    # Vehicle seconds, like dt_s; None is 3 x dt_s. What it bounds is how far the vehicles fly on
    # their last mission behind a hung planner, so it scales with time_scale as Δt does and one
    # file fits the aircraft and the rehearsal. 3 Δt: a plan takes 20-50 ms against Δt = 1 s,
    # and an RHC plan several Δt old is worth little anyway.
    cycle_timeout_s: float | None = None
    turn_rate_dps: float = 12.0  # the vehicles' turn-rate limit (planning/flight.py)
    # (UAV, enemy) named in own[i].target: under auto the UAVs that keep their target.
    pins: tuple[tuple[str, str], ...] = ()
    # The named scenario's no_fly: zones (every own UAV is held to them); empty: none.
    no_fly: Airspace = field(default_factory=Airspace)

    def cycle_timeout_wall_s(self, dt_s: float, time_scale: float) -> float:
        """The wall-clock wait for a cycle's plan before the planning process is replaced."""
        vehicle_s = 3.0 * dt_s if self.cycle_timeout_s is None else self.cycle_timeout_s
        return max(vehicle_s / time_scale, MIN_CYCLE_TIMEOUT_WALL_S)


@dataclass(frozen=True)
class RecordsConfig:
    """Flight records (``records.py``): a .tlog of every packet and a JSON-lines planner log per
    run in ``dir``; a tlog reaching ``max_mb`` goes on in a new file; the newest ``keep`` tlog
    files are kept."""

    dir: Path
    keep: int = 20
    max_mb: float = 64.0


@dataclass(frozen=True)
class WebConfig:
    """``web:``: the read-only live map (``planner_service.web``), off when the section is absent.

    Loopback only unless ``allow_remote``: the page shows where every aircraft is, and the
    server has no authentication (it is read-only, but positions are sensitive)."""

    host: str = "127.0.0.1"
    port: int = DEFAULT_WEB_PORT  # 0: any free port (tests, the demo)
    allow_remote: bool = False

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"


@dataclass(frozen=True)
class FenceConfig:
    """When the daemon reads each vehicle's geofence (MAV_MISSION_TYPE_FENCE), wall seconds."""

    # Neither autopilot tells a GCS that another one changed the fence in a form pymavlink
    # 2.4.50 decodes (PX4's MISSION_CURRENT.fence_id is a newer extension), so it is re-read.
    refresh_s: float = 30.0
    retry_min_s: float = 1.0  # a failed read is retried after this, doubling each time
    retry_max_s: float = 30.0
    max_distance_km: float = 200.0  # a fence point further from the origin refuses the fence


@dataclass(frozen=True)
class Config:
    path: str
    identity: Identity
    links: tuple[LinkConfig, ...]
    autopilot_flavour: str
    origin: GeoOrigin
    own: tuple[OwnUavConfig, ...]
    enemies: tuple[EnemyConfig, ...]
    planner: PlannerConfig
    dt_s: float
    tracks: TrackLimits
    control_socket: Path
    log_level: str
    time_scale: float = 1.0  # vehicle seconds per wall second: 1 for aircraft, --speed for SITL
    signing: Signing | None = None  # MAVLink 2 signing on every link (key read at load time)
    records: RecordsConfig | None = None  # flight records; None: none kept
    web: WebConfig | None = None  # the live map; None: not served
    fence: FenceConfig = FenceConfig()  # reading the vehicles' geofences

    @property
    def home_at_seq0(self) -> bool:
        return self.autopilot_flavour == "ardupilot"

    @property
    def log_level_number(self) -> int:
        return int(logging.getLevelName(self.log_level))


def _address(
    host: str, port_text: str, lowest_port: int
) -> tuple[ipaddress.IPv4Address | ipaddress.IPv6Address, int]:
    """HOST (an IP address or localhost, IPv6 in brackets or not) and PORT parsed; ValueError
    says why. Port 0 (any free one) only with ``lowest_port`` 0."""
    host = "127.0.0.1" if host == "localhost" else host.strip("[]")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"port {port_text!r} is not a number") from None
    if not lowest_port <= port <= 65535:
        hint = " (0: any free port)" if lowest_port == 0 else ""
        raise ValueError(f"port must be {lowest_port}..65535{hint}, got {port}")
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        raise ValueError(f"{host!r} is not an IP address (or localhost)") from None
    return ip, port


def parse_endpoint(text: str) -> Endpoint:
    """``udpin:HOST:PORT`` or ``udpout:HOST:PORT`` with a loopback HOST; ValueError says why."""
    mode, sep, rest = text.partition(":")
    host, sep2, port_text = rest.rpartition(":")
    if mode not in LINK_MODES or not sep or not sep2 or not host:
        raise ValueError(f"expected udpin:HOST:PORT or udpout:HOST:PORT, got {text!r}")
    ip, port = _address(host, port_text, lowest_port=1)
    if not ip.is_loopback:
        # The daemon runs next to ground control; radios and routers sit behind mavlink-router.
        raise ValueError(f"{host} is not a loopback address (127.0.0.0/8, ::1)")
    return Endpoint(mode, str(ip), port)


def parse_listen(text: str, *, allow_remote: bool = False) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:PORT`` for IPv6) -> (host, port); ValueError says why. A host that
    is not loopback is refused unless ``allow_remote``."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"expected HOST:PORT, e.g. 127.0.0.1:{DEFAULT_WEB_PORT}, got {text!r}")
    ip, port = _address(host, port_text, lowest_port=0)
    if not ip.is_loopback and not allow_remote:
        raise ValueError(
            f"{host} is not a loopback address: the live map has no authentication; set "
            "web.allow_remote: true to serve it there anyway"
        )
    return str(ip), port


def load_config(path: str | Path) -> Config:
    """Read and validate the service configuration; raises ConfigError."""
    from planner_service.config_file import read_config  # pydantic only where files are read

    return read_config(path)
