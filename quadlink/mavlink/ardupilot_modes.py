"""ArduCopter flight modes as HEARTBEAT ``custom_mode`` carries them: the plain number.

ArduCopter puts its ``Mode::Number`` (``ArduCopter/mode.h``) straight into
``custom_mode`` and sets ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`` in ``base_mode``; a client
switches with ``MAV_CMD_DO_SET_MODE(param1=1, param2=number)`` (MAVProxy's ``mode X``).
The numbers are those of the contract §1.3 (MAVSDK ``ardupilot_custom_mode.h``, pymavlink
``mode_mapping_acm``). One table for the client (offboard, GCS) and the vehicle's
ArduPilot flavour.
"""

from __future__ import annotations

from enum import IntEnum


class CopterMode(IntEnum):
    """ArduCopter ``Mode::Number`` values (contract §1.3); the names are MAVProxy's."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    CIRCLE = 7
    LAND = 9
    DRIFT = 11
    SPORT = 13
    FLIP = 14
    AUTOTUNE = 15
    POSHOLD = 16
    BRAKE = 17
    THROW = 18
    AVOID_ADSB = 19
    GUIDED_NOGPS = 20
    SMART_RTL = 21
    FLOWHOLD = 22
    FOLLOW = 23
    ZIGZAG = 24
    SYSTEMID = 25
    AUTOROTATE = 26
    AUTO_RTL = 27
    TURTLE = 28


#: The modes everyday ArduCopter flying uses and quadlink's ArduPilot flavour flies
#: (issue 14): what a mode picker offers first.
EVERYDAY_MODES: tuple[CopterMode, ...] = (
    CopterMode.STABILIZE, CopterMode.ALT_HOLD, CopterMode.LOITER, CopterMode.POSHOLD,
    CopterMode.GUIDED, CopterMode.GUIDED_NOGPS, CopterMode.AUTO, CopterMode.BRAKE,
    CopterMode.RTL, CopterMode.LAND,
)  # fmt: skip

#: Modes in which ArduCopter obeys SET_ATTITUDE_TARGET / SET_POSITION_TARGET_*
#: (``Mode::in_guided_mode``, contract §10).
GUIDED_MODES = frozenset({CopterMode.GUIDED, CopterMode.GUIDED_NOGPS})

#: ``GUID_OPTIONS`` bit 3 (value 8), ``SetAttitudeTarget_ThrustAsThrust``: SET_ATTITUDE_TARGET
#: ``thrust`` is thrust (-1..1), not a climb-rate demand around 0.5 (contract §10).
GUID_OPTIONS_THRUST_AS_THRUST = 1 << 3


def mode_from_number(custom_mode: int) -> CopterMode | None:
    """The mode a heartbeat's ``custom_mode`` names, or None for a number ArduCopter lacks."""
    try:
        return CopterMode(custom_mode)
    except ValueError:
        return None


def mode_by_name(name: str) -> CopterMode | None:
    """``LOITER``, ``loiter``, ``Guided_NoGPS``: any case, surrounding space ignored."""
    return CopterMode.__members__.get(name.strip().upper())
