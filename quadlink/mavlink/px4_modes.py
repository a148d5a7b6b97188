"""PX4 flight modes as HEARTBEAT ``custom_mode`` carries them.

PX4's ``union px4_custom_mode { uint16 reserved; uint8 main_mode; uint8 sub_mode; }``
(``src/modules/commander/px4_custom_mode.h``) packs a mode as
``custom_mode = main_mode << 16 | sub_mode << 24``; pymavlink's ``interpret_px4_mode`` and
MAVSDK's ``to_flight_mode_from_px4_mode`` decode it the same way (contract §1.2).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Px4MainMode(IntEnum):
    """``PX4_CUSTOM_MAIN_MODE`` values (px4_custom_mode.h)."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE_LEGACY = 8
    SIMPLE = 9
    TERMINATION = 10


class Px4AutoSubMode(IntEnum):
    """``PX4_CUSTOM_SUB_MODE_AUTO`` values, meaningful only with main mode AUTO."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6
    FOLLOW_TARGET = 8
    PRECLAND = 9
    VTOL_TAKEOFF = 10


@dataclass(frozen=True, slots=True)
class Px4Mode:
    """One PX4 flight mode: its (main, sub) pair and the name PX4/QGC show."""

    main: int
    sub: int
    name: str

    @property
    def custom_mode(self) -> int:
        return encode_custom_mode(self.main, self.sub)


def encode_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT/SET_MODE ``custom_mode`` for a (main, sub) pair."""
    if not (0 <= main <= 0xFF and 0 <= sub <= 0xFF):
        raise ValueError(f"PX4 main/sub modes are bytes, got {main}, {sub}")
    return (main << 16) | (sub << 24)


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main, sub) from a ``custom_mode``; the low 16 bits are reserved and ignored."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


MANUAL = Px4Mode(Px4MainMode.MANUAL, 0, "MANUAL")
STABILIZED = Px4Mode(Px4MainMode.STABILIZED, 0, "STABILIZED")
ACRO = Px4Mode(Px4MainMode.ACRO, 0, "ACRO")
ALTCTL = Px4Mode(Px4MainMode.ALTCTL, 0, "ALTCTL")
POSCTL = Px4Mode(Px4MainMode.POSCTL, 0, "POSCTL")
OFFBOARD = Px4Mode(Px4MainMode.OFFBOARD, 0, "OFFBOARD")
AUTO_READY = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.READY, "AUTO.READY")
AUTO_TAKEOFF = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.TAKEOFF, "AUTO.TAKEOFF")
AUTO_LOITER = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.LOITER, "AUTO.LOITER")
AUTO_MISSION = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.MISSION, "AUTO.MISSION")
AUTO_RTL = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.RTL, "AUTO.RTL")
AUTO_LAND = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.LAND, "AUTO.LAND")
AUTO_FOLLOW_TARGET = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.FOLLOW_TARGET, "AUTO.FOLLOW_TARGET")
AUTO_PRECLAND = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.PRECLAND, "AUTO.PRECLAND")
TERMINATION = Px4Mode(Px4MainMode.TERMINATION, 0, "TERMINATION")

#: Every mode PX4 defines for a multicopter, for decoding and for names.
ALL_MODES: tuple[Px4Mode, ...] = (
    MANUAL, STABILIZED, ACRO, ALTCTL, POSCTL, OFFBOARD, AUTO_READY, AUTO_TAKEOFF,
    AUTO_LOITER, AUTO_MISSION, AUTO_RTL, AUTO_LAND, AUTO_FOLLOW_TARGET, AUTO_PRECLAND,
    TERMINATION,
)  # fmt: skip

#: pymavlink/MAVProxy short names (mavutil.px4_map) for the same modes.
PYMAVLINK_NAMES: dict[str, Px4Mode] = {
    "MANUAL": MANUAL, "STABILIZED": STABILIZED, "ACRO": ACRO, "ALTCTL": ALTCTL,
    "POSCTL": POSCTL, "OFFBOARD": OFFBOARD, "TAKEOFF": AUTO_TAKEOFF, "LOITER": AUTO_LOITER,
    "MISSION": AUTO_MISSION, "RTL": AUTO_RTL, "LAND": AUTO_LAND, "FOLLOWME": AUTO_FOLLOW_TARGET,
}  # fmt: skip


def find_mode(main: int, sub: int) -> Px4Mode | None:
    """The mode for a (main, sub) pair. Outside AUTO the sub mode is ignored, as PX4's
    commander ignores it (POSCTL's sub-modes ORBIT/SLOW are not modes of their own here)."""
    for mode in ALL_MODES:
        if mode.main == main and (main != Px4MainMode.AUTO or mode.sub == sub):
            return mode
    return None


def mode_from_custom_mode(custom_mode: int) -> Px4Mode | None:
    return find_mode(*decode_custom_mode(custom_mode))


def mode_by_name(name: str) -> Px4Mode | None:
    """Look up ``AUTO.LOITER``-style or pymavlink-style (``LOITER``) names, any case."""
    key = name.strip().upper()
    for mode in ALL_MODES:
        if mode.name == key:
            return mode
    return PYMAVLINK_NAMES.get(key)
