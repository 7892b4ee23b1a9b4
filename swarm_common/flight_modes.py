"""Flight modes as HEARTBEAT encodes them, per autopilot: one table each, and a pure codec.

Both sides use it: the SITL to report and accept modes as PX4 and ArduPlane do, the daemon to tell
whether a vehicle is in the mode in which it flies its uploaded mission (the only mode in which the
daemon may command it; any other mode is the operator's).

- PX4 (px4_custom_mode.h): ``custom_mode`` bits 16-23 are the main mode, bits 24-31 the sub mode
  under AUTO; the low 16 bits are reserved. Names are pymavlink's (``interpret_px4_mode``,
  ``px4_map``: AUTO.MISSION is "MISSION", AUTO.LOITER "LOITER", which QGC and MAVSDK call Hold),
  and so are the base_mode flags (``px4_map``). As in pymavlink, the sub mode is read under AUTO
  only (PX4's POSCTL.ORBIT reads as POSCTL). Mission mode: AUTO.MISSION.
- ArduPilot: ``custom_mode`` is the mode number. The table is ArduPlane's (``mode.h``, pymavlink's
  ``mode_mapping_apm``): every own UAV is a fixed-wing, and ArduCopter/Rover number their modes
  differently, so an ArduPilot HEARTBEAT of another MAV_TYPE decodes to no known mode. base_mode
  flags follow ``GCS_MAVLINK_Plane::base_mode()`` with the default stick mixing. Mission mode: AUTO.
- Every other autopilot (MAV_AUTOPILOT_GENERIC, the ``spec`` profile): the mode is the base_mode
  flags alone, the MAV_MODE enum of common.xml; the mission mode is any base_mode with
  MAV_MODE_FLAG_AUTO_ENABLED.

MAV_MODE_FLAG_SAFETY_ARMED is a state, not a mode: ``encode`` never sets it and ``decode`` ignores
it (the vehicle adds it to its HEARTBEAT while armed). Decoding is total: a mode outside the table
gives a non-mission FlightMode named after its numbers, e.g. "PX4(main=12,sub=0)".
"""

from __future__ import annotations

from dataclasses import dataclass

from swarm_common.mavlink import mavlink2

PX4 = mavlink2.MAV_AUTOPILOT_PX4
ARDUPILOT = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA

_CUSTOM = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_TEST = mavlink2.MAV_MODE_FLAG_TEST_ENABLED
_AUTO = mavlink2.MAV_MODE_FLAG_AUTO_ENABLED
_GUIDED = mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
_STABILIZE = mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
_MANUAL = mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED

_PX4_AUTO = 4  # PX4_CUSTOM_MAIN_MODE_AUTO: the only main mode whose sub mode means something


@dataclass(frozen=True)
class FlightMode:
    name: str  # canonical, upper case: "MISSION", "AUTO", "LOITER", "RTL", "MANUAL", ...
    mission: bool  # the mode in which the vehicle flies its uploaded mission


@dataclass(frozen=True)
class ModeCode:
    """One row of a table: a mode and how HEARTBEAT.base_mode / custom_mode carry it."""

    name: str
    base_mode: int  # MAV_MODE_FLAG bits of this mode, SAFETY_ARMED excluded
    custom_mode: int
    mission: bool = False


class UnknownMode(ValueError):
    """``encode`` was asked for a mode the autopilot's table does not hold."""


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode from its main and sub mode (px4_custom_mode.h: bytes 2 and 3)."""
    return ((main & 0xFF) << 16) | ((sub & 0xFF) << 24)


def _px4(name: str, base: int, main: int, sub: int = 0, mission: bool = False) -> ModeCode:
    return ModeCode(name, base, px4_custom_mode(main, sub), mission)


_PX4_MANUAL_FLAGS = _CUSTOM | _STABILIZE | _MANUAL
_PX4_AUTO_FLAGS = _CUSTOM | _AUTO | _STABILIZE | _GUIDED

PX4_MODES: tuple[ModeCode, ...] = (
    _px4("MANUAL", _PX4_MANUAL_FLAGS, 1),
    _px4("ALTCTL", _PX4_MANUAL_FLAGS, 2),
    _px4("POSCTL", _PX4_MANUAL_FLAGS, 3),
    _px4("READY", _PX4_AUTO_FLAGS, _PX4_AUTO, 1),
    _px4("TAKEOFF", _PX4_AUTO_FLAGS, _PX4_AUTO, 2),
    _px4("LOITER", _PX4_AUTO_FLAGS, _PX4_AUTO, 3),
    _px4("MISSION", _PX4_AUTO_FLAGS, _PX4_AUTO, 4, mission=True),
    _px4("RTL", _PX4_AUTO_FLAGS, _PX4_AUTO, 5),
    _px4("LAND", _PX4_AUTO_FLAGS, _PX4_AUTO, 6),
    _px4("RTGS", _PX4_AUTO_FLAGS, _PX4_AUTO, 7),  # retired by PX4 in 2020; pymavlink names it
    _px4("FOLLOWME", _PX4_AUTO_FLAGS, _PX4_AUTO, 8),
    _px4("PRECLAND", _PX4_AUTO_FLAGS, _PX4_AUTO, 9),
    _px4("ACRO", _CUSTOM | _MANUAL, 5),
    _px4("OFFBOARD", _PX4_AUTO_FLAGS, 6),
    _px4("STABILIZED", _PX4_MANUAL_FLAGS, 7),
    _px4("RATTITUDE", _CUSTOM | _MANUAL, 8),
)

# ArduPlane: every mode but INITIALISING has MANUAL_INPUT (stick mixing, on by default) and every
# mode but MANUAL and INITIALISING has STABILIZE; the navigating modes add GUIDED. ArduPilot never
# sets AUTO_ENABLED ("system finds its own goal positions", which it does not do).
_AP_MANUAL = _CUSTOM | _MANUAL
_AP_STAB = _CUSTOM | _MANUAL | _STABILIZE
_AP_NAV = _CUSTOM | _MANUAL | _STABILIZE | _GUIDED

ARDUPLANE_MODES: tuple[ModeCode, ...] = (
    ModeCode("MANUAL", _AP_MANUAL, 0),
    ModeCode("CIRCLE", _AP_NAV, 1),
    ModeCode("STABILIZE", _AP_STAB, 2),
    ModeCode("TRAINING", _AP_STAB, 3),
    ModeCode("ACRO", _AP_STAB, 4),
    ModeCode("FBWA", _AP_STAB, 5),
    ModeCode("FBWB", _AP_STAB, 6),
    ModeCode("CRUISE", _AP_STAB, 7),
    ModeCode("AUTOTUNE", _AP_STAB, 8),
    ModeCode("AUTO", _AP_NAV, 10, mission=True),
    ModeCode("RTL", _AP_NAV, 11),
    ModeCode("LOITER", _AP_NAV, 12),
    ModeCode("TAKEOFF", _AP_NAV, 13),
    ModeCode("AVOID_ADSB", _AP_NAV, 14),
    ModeCode("GUIDED", _AP_NAV, 15),
    ModeCode("INITIALISING", _CUSTOM, 16),
    ModeCode("QSTABILIZE", _AP_STAB, 17),
    ModeCode("QHOVER", _AP_STAB, 18),
    ModeCode("QLOITER", _AP_STAB, 19),
    ModeCode("QLAND", _AP_STAB, 20),
    ModeCode("QRTL", _AP_NAV, 21),
    ModeCode("QAUTOTUNE", _AP_STAB, 22),
    ModeCode("QACRO", _AP_MANUAL, 23),
    ModeCode("THERMAL", _AP_NAV, 24),
    ModeCode("LOITERALTQLAND", _AP_NAV, 25),
    ModeCode("AUTOLAND", _AP_STAB, 26),
)

# common.xml MAV_MODE without its *_ARMED twins (armed is a state). Decoding goes by the most
# autonomous flag present (``_GENERIC_ORDER``), so every base_mode has a name.
GENERIC_MODES: tuple[ModeCode, ...] = (
    ModeCode("PREFLIGHT", mavlink2.MAV_MODE_PREFLIGHT, 0),
    ModeCode("MANUAL", mavlink2.MAV_MODE_MANUAL_DISARMED, 0),
    ModeCode("TEST", mavlink2.MAV_MODE_TEST_DISARMED, 0),
    ModeCode("STABILIZE", mavlink2.MAV_MODE_STABILIZE_DISARMED, 0),
    ModeCode("GUIDED", mavlink2.MAV_MODE_GUIDED_DISARMED, 0),
    ModeCode("AUTO", mavlink2.MAV_MODE_AUTO_DISARMED, 0, mission=True),
)
_GENERIC_ORDER = ((_AUTO, "AUTO"), (_GUIDED, "GUIDED"), (_STABILIZE, "STABILIZE"),
                  (_TEST, "TEST"), (_MANUAL, "MANUAL"))  # fmt: skip

# Names other software uses for the same mode (QGC and MAVSDK: Hold, Return, Mission).
_ALIASES: dict[int, dict[str, str]] = {
    PX4: {"HOLD": "LOITER", "AUTO": "MISSION", "RETURN": "RTL", "AUTO.LOITER": "LOITER",
          "AUTO.MISSION": "MISSION", "AUTO.RTL": "RTL"},
}  # fmt: skip


def _table(autopilot: int) -> tuple[ModeCode, ...]:
    if autopilot == PX4:
        return PX4_MODES
    if autopilot == ARDUPILOT:
        return ARDUPLANE_MODES
    return GENERIC_MODES


def _by_name(autopilot: int) -> dict[str, ModeCode]:
    return {m.name: m for m in _table(autopilot)}


_PX4_BY_KEY = {(m.custom_mode >> 16 & 0xFF, m.custom_mode >> 24 & 0xFF): m for m in PX4_MODES}
_ARDUPLANE_BY_NUMBER = {m.custom_mode: m for m in ARDUPLANE_MODES}
_GENERIC_BY_NAME = {m.name: m for m in GENERIC_MODES}


def mode_names(autopilot: int) -> tuple[str, ...]:
    """The canonical names of the autopilot's table, in table order."""
    return tuple(m.name for m in _table(autopilot))


def decode(
    autopilot: int,
    base_mode: int,
    custom_mode: int,
    mav_type: int = mavlink2.MAV_TYPE_FIXED_WING,
) -> FlightMode:
    """The mode a HEARTBEAT (autopilot, base_mode, custom_mode) reports; never raises."""
    if autopilot == PX4:
        return _decode_px4(custom_mode)
    if autopilot == ARDUPILOT:
        return _decode_ardupilot(custom_mode, mav_type)
    return _decode_generic(base_mode)


def _decode_px4(custom_mode: int) -> FlightMode:
    # PX4 identifies the mode by custom_mode alone; base_mode no longer does (pymavlink #793).
    main, sub = custom_mode >> 16 & 0xFF, custom_mode >> 24 & 0xFF
    row = _PX4_BY_KEY.get((main, sub if main == _PX4_AUTO else 0))
    if row is None:
        return FlightMode(f"PX4(main={main},sub={sub})", False)
    return FlightMode(row.name, row.mission)


def _decode_ardupilot(custom_mode: int, mav_type: int) -> FlightMode:
    if mav_type not in _ARDUPLANE_TYPES:
        return FlightMode(f"ARDUPILOT(type={mav_type},mode={custom_mode})", False)
    row = _ARDUPLANE_BY_NUMBER.get(custom_mode)
    if row is None:
        return FlightMode(f"ARDUPILOT(mode={custom_mode})", False)
    return FlightMode(row.name, row.mission)


# MAV_TYPEs for which ArduPilot reports ArduPlane's mode numbers (pymavlink's mode map choice).
_ARDUPLANE_TYPES = frozenset(
    getattr(mavlink2, t)
    for t in ("MAV_TYPE_FIXED_WING", "MAV_TYPE_VTOL_TILTROTOR", "MAV_TYPE_VTOL_DUOROTOR",
              "MAV_TYPE_VTOL_QUADROTOR", "MAV_TYPE_VTOL_TAILSITTER_DUOROTOR",
              "MAV_TYPE_VTOL_TAILSITTER_QUADROTOR", "MAV_TYPE_VTOL_TAILSITTER",
              "MAV_TYPE_VTOL_FIXEDROTOR")
    if hasattr(mavlink2, t)
)  # fmt: skip


def _decode_generic(base_mode: int) -> FlightMode:
    for flag, name in _GENERIC_ORDER:
        if base_mode & flag:
            return FlightMode(name, _GENERIC_BY_NAME[name].mission)
    return FlightMode("PREFLIGHT", False)


def encode(autopilot: int, name: str) -> tuple[int, int]:
    """(base_mode, custom_mode) of the named mode, SAFETY_ARMED not set; raises UnknownMode."""
    key = name.strip().upper()
    key = _ALIASES.get(autopilot, {}).get(key, key)
    row = _by_name(autopilot).get(key)
    if row is None:
        raise UnknownMode(f"{_autopilot_name(autopilot)} has no flight mode {name!r}")
    return row.base_mode, row.custom_mode


def _autopilot_name(autopilot: int) -> str:
    if autopilot == PX4:
        return "PX4"
    if autopilot == ARDUPILOT:
        return "ArduPlane"
    return f"MAV_AUTOPILOT {autopilot} (generic)"


def command_custom_mode(autopilot: int, param2: float, param3: float) -> int:
    """HEARTBEAT custom_mode named by MAV_CMD_DO_SET_MODE's param2 and param3.

    PX4 takes param2 = main mode and param3 = sub mode (what QGC and MAVSDK send); ArduPilot takes
    param2 = mode number; for a generic autopilot param1 (base mode) alone is the mode.
    """
    if autopilot == PX4:
        return px4_custom_mode(_byte(param2), _byte(param3))
    if autopilot == ARDUPILOT:
        return _uint32(param2)
    return 0


def _byte(value: float) -> int:
    return _uint32(value) & 0xFF


def _uint32(value: float) -> int:
    # Command params are floats from the wire: NaN, negative or huge ones name no mode.
    if value != value or not 0.0 <= value < 2.0**32:
        return 0xFFFFFFFF
    return int(value)
