"""Mission items as MAVLink carries them, and a plan (items + planned home) as files do.

``MissionItem`` is the MISSION_ITEM_INT payload, frozen: x/y are integers, degrees x 1e7
in global frames, metres x 1e4 in local frames and the raw param5/param6 in
MAV_FRAME_MISSION (common.xml MISSION_ITEM_INT; shared/reference/missions.md §1).
``MissionPlan`` keeps the planned home apart from the items, numbered PX4's way (the
first item is seq 0); ``for_vehicle`` / ``from_vehicle`` convert to and from ArduPilot's
list, where seq 0 is home and DO_JUMP targets are one higher (§7, §9).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

from quadlink.mavlink.dialect import MavlinkMessage, mavlink2

M = mavlink2

#: Frames whose x/y are latitude/longitude x 1e7 (common.xml MAV_FRAME; §1).
GLOBAL_FRAMES = frozenset({
    M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})  # fmt: skip
#: Frames whose x/y are metres x 1e4 in MISSION_ITEM_INT (common.xml MISSION_ITEM_INT.x).
LOCAL_FRAMES = frozenset({
    M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
    M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_FRD,
    M.MAV_FRAME_LOCAL_FLU,
})  # fmt: skip
#: Global frames with the altitude above home rather than above mean sea level.
RELATIVE_ALT_FRAMES = frozenset({
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
})  # fmt: skip
#: MISSION_ITEM_INT x/y scale: degrees x 1e7 (global), metres x 1e4 (local).
DEG_E7 = 1e7
M_E4 = 1e4
#: The mission_type of the mission proper (MAV_MISSION_TYPE; fence 1, rally 2, all 255).
MISSION = M.MAV_MISSION_TYPE_MISSION


class MissionError(ValueError):
    """A malformed mission or item; ``str()`` is one line for the user."""


def position_scale(frame: int) -> float:
    """What MISSION_ITEM_INT x/y are multiplied by in ``frame`` (1: not a position)."""
    if frame in GLOBAL_FRAMES:
        return DEG_E7
    if frame in LOCAL_FRAMES:
        return M_E4
    return 1.0


@dataclass(frozen=True, slots=True, eq=False)
class MissionItem:
    """One MISSION_ITEM_INT, without its target: what a vehicle stores. Equal items have
    equal fields, NaN equal to NaN (an unset param4 yaw is NaN in QGC's and MAVSDK's)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    """Latitude x 1e7 (global frames), metres x 1e4 (local), param5 (MAV_FRAME_MISSION)."""
    y: int = 0
    """Longitude x 1e7 (global frames), metres x 1e4 (local), param6 (MAV_FRAME_MISSION)."""
    z: float = 0.0
    """Altitude, m (AMSL or above home, by frame); param7 in MAV_FRAME_MISSION."""
    mission_type: int = MISSION

    def _key(self) -> tuple[object, ...]:
        floats = (self.param1, self.param2, self.param3, self.param4, self.z)
        return (self.seq, self.frame, self.command, self.current, self.autocontinue, self.x,
                self.y, self.mission_type, *(("nan" if math.isnan(v) else v) for v in floats))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    @property
    def lat_deg(self) -> float:
        return self.x / DEG_E7

    @property
    def lon_deg(self) -> float:
        return self.y / DEG_E7

    @property
    def params(self) -> tuple[float, float, float, float, float, float, float]:
        """param1..param7 as a file shows them: x/y back in degrees or metres."""
        scale = position_scale(self.frame)
        return (self.param1, self.param2, self.param3, self.param4, self.x / scale,
                self.y / scale, self.z)  # fmt: skip

    def with_seq(self, seq: int, *, current: int | None = None) -> MissionItem:
        return replace(self, seq=seq, current=self.current if current is None else current)

    def to_message(self, target_system: int, target_component: int) -> MavlinkMessage:
        """MISSION_ITEM_INT to ``target``."""
        return M.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x,
            self.y, self.z, self.mission_type,
        )  # fmt: skip

    @classmethod
    def from_message(cls, msg: MavlinkMessage) -> MissionItem:
        """From MISSION_ITEM_INT, or the legacy float MISSION_ITEM (x/y in degrees or
        metres, scaled here; MissionError if they do not fit an int32)."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM":
            scale = position_scale(msg.frame)
            x, y = _scaled_int(x, scale, "x"), _scaled_int(y, scale, "y")
        return cls(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1,
                   msg.param2, msg.param3, msg.param4, int(x), int(y), msg.z,
                   getattr(msg, "mission_type", MISSION))  # fmt: skip

    @classmethod
    def from_params(
        cls, seq: int, command: int, params: Sequence[float], *,
        frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, current: int = 0,
        autocontinue: int = 1, mission_type: int = MISSION,
    ) -> MissionItem:  # fmt: skip
        """From param1..param7 as files write them (lat/lon in degrees, NaN allowed for
        param1..4 and, as 0, for param5..7); MissionError on a value that cannot be sent."""
        if len(params) != 7:
            raise MissionError(f"item {seq}: needs 7 params, got {len(params)}")
        p = [float(v) for v in params]
        if not (0 <= command <= 0xFFFF):
            raise MissionError(f"item {seq}: command {command} is not 0..65535")
        if not (0 <= frame <= 0xFF):
            raise MissionError(f"item {seq}: frame {frame} is not 0..255")
        scale = position_scale(frame)
        lat, lon, alt = (0.0 if math.isnan(v) else v for v in p[4:])
        if frame in GLOBAL_FRAMES and not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
            raise MissionError(f"item {seq}: latitude/longitude {lat:g}, {lon:g} out of range")
        if not math.isfinite(alt):
            raise MissionError(f"item {seq}: altitude must be finite")
        where = f"item {seq}"
        return cls(seq, frame, command, current, autocontinue, p[0], p[1], p[2], p[3],
                   _scaled_int(lat, scale, f"{where} x"), _scaled_int(lon, scale, f"{where} y"),
                   alt, mission_type)  # fmt: skip


def _scaled_int(value: float, scale: float, what: str) -> int:
    if not math.isfinite(value):
        raise MissionError(f"{what}: {value} is not a finite number")
    scaled = round(value * scale)
    if not (-(2**31) <= scaled < 2**31):
        raise MissionError(f"{what}: {value:g} does not fit MISSION_ITEM_INT")
    return scaled


def renumber(items: Iterable[MissionItem]) -> tuple[MissionItem, ...]:
    """Items numbered 0.. in order, the first one current (as MAVSDK and QGC upload)."""
    return tuple(item.with_seq(i, current=int(i == 0)) for i, item in enumerate(items))


@dataclass(frozen=True, slots=True)
class HomePosition:
    """A planned or reported home: degrees, metres above mean sea level."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def to_item(self) -> MissionItem:
        """Home as ArduPilot's item 0 (NAV_WAYPOINT, MAV_FRAME_GLOBAL: AMSL)."""
        return MissionItem(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 1, 1, 0, 0, 0, 0,
                           round(self.lat_deg * DEG_E7), round(self.lon_deg * DEG_E7),
                           self.alt_m)  # fmt: skip

    @classmethod
    def from_item(cls, item: MissionItem) -> HomePosition:
        return cls(item.lat_deg, item.lon_deg, item.z)


@dataclass(frozen=True, slots=True)
class MissionPlan:
    """What a mission file holds: the items (first is seq 0) and the planned home."""

    items: tuple[MissionItem, ...]
    home: HomePosition | None = None

    def __post_init__(self) -> None:
        for i, item in enumerate(self.items):
            if item.seq != i:
                raise MissionError(f"item {i} has seq {item.seq}: items must be numbered 0..")

    def for_vehicle(self, *, home_at_seq0: bool) -> tuple[MissionItem, ...]:
        """The list to upload: the items as they are (PX4), or home first with every
        later seq and DO_JUMP target one higher (ArduPilot, as QGC uploads it)."""
        if not home_at_seq0:
            return self.items
        home = self.home or HomePosition(*self.first_position(), 0.0)
        shifted = [home.to_item()]
        for item in self.items:
            if item.command == M.MAV_CMD_DO_JUMP:
                item = replace(item, param1=item.param1 + 1)
            shifted.append(item.with_seq(item.seq + 1, current=0))
        return tuple(shifted)

    @classmethod
    def from_vehicle(cls, items: Sequence[MissionItem], *, home_at_seq0: bool) -> MissionPlan:
        """The inverse of ``for_vehicle`` for a downloaded list."""
        if not home_at_seq0 or not items:
            return cls(tuple(items))
        rest = []
        for item in items[1:]:
            if item.command == M.MAV_CMD_DO_JUMP:
                item = replace(item, param1=item.param1 - 1)
            rest.append(item.with_seq(item.seq - 1))
        return cls(tuple(rest), HomePosition.from_item(items[0]))

    def first_position(self) -> tuple[float, float]:
        """(lat, lon) of the first global item with a position, else (0, 0)."""
        for item in self.items:
            if item.is_global and (item.x or item.y):
                return item.lat_deg, item.lon_deg
        return 0.0, 0.0


#: Short names of the commands a multicopter mission uses, for listings.
COMMAND_NAMES: dict[int, str] = {
    M.MAV_CMD_NAV_WAYPOINT: "WAYPOINT", M.MAV_CMD_NAV_LOITER_UNLIM: "LOITER_UNLIM",
    M.MAV_CMD_NAV_LOITER_TURNS: "LOITER_TURNS", M.MAV_CMD_NAV_LOITER_TIME: "LOITER_TIME",
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: "RTL", M.MAV_CMD_NAV_LAND: "LAND",
    M.MAV_CMD_NAV_TAKEOFF: "TAKEOFF", M.MAV_CMD_NAV_DELAY: "DELAY",
    M.MAV_CMD_DO_JUMP: "DO_JUMP", M.MAV_CMD_DO_CHANGE_SPEED: "CHANGE_SPEED",
    M.MAV_CMD_DO_SET_MODE: "DO_SET_MODE", M.MAV_CMD_DO_SET_HOME: "DO_SET_HOME",
}  # fmt: skip


def command_name(command: int) -> str:
    """``WAYPOINT``, ``TAKEOFF``...; pymavlink's enum name without MAV_CMD_, or the number."""
    if command in COMMAND_NAMES:
        return COMMAND_NAMES[command]
    entry = M.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else str(command)


def frame_name(frame: int) -> str:
    entry = M.enums["MAV_FRAME"].get(frame)
    return entry.name.removeprefix("MAV_FRAME_") if entry is not None else str(frame)


#: Commands with a position (NAV_* that fly somewhere) for maps and executors.
POSITION_COMMANDS = frozenset({
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TURNS,
    M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF,
})  # fmt: skip
