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

from quadlink.mavlink.dialect import mavlink2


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


#: Modes whose horizontal position the autopilot holds or steers: HEARTBEAT ``base_mode``
#: has GUIDED_ENABLED in them (ArduCopter ``GCS_MAVLINK_Copter::base_mode``, the mode
#: list of its 4.0 sources; newer ones ask the position controller, the same set here).
POSITION_MODES = frozenset({
    CopterMode.AUTO, CopterMode.RTL, CopterMode.LOITER, CopterMode.AVOID_ADSB,
    CopterMode.FOLLOW, CopterMode.GUIDED, CopterMode.CIRCLE, CopterMode.POSHOLD,
    CopterMode.BRAKE, CopterMode.SMART_RTL,
})  # fmt: skip


def heartbeat_base_mode(mode: CopterMode, *, armed: bool) -> int:
    """HEARTBEAT ``base_mode`` as ArduCopter fills it (``GCS_MAVLINK_Copter::base_mode``):
    STABILIZE and MANUAL_INPUT always, GUIDED in POSITION_MODES, SAFETY_ARMED when armed,
    CUSTOM_MODE_ENABLED always (clients read the mode from ``custom_mode`` only)."""
    m = mavlink2
    base = (m.MAV_MODE_FLAG_STABILIZE_ENABLED | m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            | m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)  # fmt: skip
    if mode in POSITION_MODES:
        base |= m.MAV_MODE_FLAG_GUIDED_ENABLED
    if armed:
        base |= m.MAV_MODE_FLAG_SAFETY_ARMED
    return int(base)


def mode_from_number(custom_mode: int) -> CopterMode | None:
    """The mode a heartbeat's ``custom_mode`` names, or None for a number ArduCopter lacks."""
    try:
        return CopterMode(custom_mode)
    except ValueError:
        return None


def mode_by_name(name: str) -> CopterMode | None:
    """``LOITER``, ``loiter``, ``Guided_NoGPS``: any case, surrounding space ignored."""
    return CopterMode.__members__.get(name.strip().upper())
