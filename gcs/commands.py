"""The vehicle commands the GCS offers, as COMMAND_LONG requests (pure: no sending).

Encodings follow docs/sitl.md and the contract §3-4 (what MAVProxy and QGC send to PX4):
DO_SET_MODE with CUSTOM_MODE_ENABLED and PX4's (main, sub) modes, NAV_TAKEOFF with NaN
altitude (= MIS_TAKEOFF_ALT), SET_MESSAGE_INTERVAL in microseconds (-1 stops a stream).
"""

from __future__ import annotations

from gcs.reader import CommandRequest, command_request
from quadlink.mavlink import px4_modes
from quadlink.mavlink.codec import mavlink2

#: Modes offered in the mode picker (what the SITL flies; docs/sitl.md "Modes").
PICKABLE_MODES: tuple[px4_modes.Px4Mode, ...] = (
    px4_modes.POSCTL,
    px4_modes.ALTCTL,
    px4_modes.STABILIZED,
    px4_modes.MANUAL,
    px4_modes.OFFBOARD,
    px4_modes.AUTO_LOITER,
    px4_modes.AUTO_TAKEOFF,
    px4_modes.AUTO_LAND,
    px4_modes.AUTO_RTL,
)

#: MAVLink "magic" force value for arm/disarm (PX4 commander, MAVProxy's force disarm).
FORCE_MAGIC = 21196.0


def arm(system_id: int, *, force: bool = False) -> CommandRequest:
    return command_request(
        system_id,
        mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
        1.0,
        FORCE_MAGIC if force else 0.0,
        label="ARM",
    )


def disarm(system_id: int, *, force: bool = False) -> CommandRequest:
    return command_request(
        system_id,
        mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
        0.0,
        FORCE_MAGIC if force else 0.0,
        label="DISARM",
    )


def set_mode(system_id: int, mode: px4_modes.Px4Mode) -> CommandRequest:
    return command_request(
        system_id,
        mavlink2.MAV_CMD_DO_SET_MODE,
        float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
        float(mode.main),
        float(mode.sub),
        label=f"MODE {mode.name}",
    )


def takeoff(system_id: int) -> CommandRequest:
    return command_request(system_id, mavlink2.MAV_CMD_NAV_TAKEOFF, label="TAKEOFF")


def land(system_id: int) -> CommandRequest:
    return command_request(system_id, mavlink2.MAV_CMD_NAV_LAND, label="LAND")


def hold(system_id: int) -> CommandRequest:
    return set_mode(system_id, px4_modes.AUTO_LOITER)


def return_to_launch(system_id: int) -> CommandRequest:
    return command_request(system_id, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH, label="RTL")


def parse_rate(text: str) -> tuple[int, str, float]:
    """``"ATTITUDE 50"`` → (message id, name, Hz); ValueError with a one-line reason."""
    parts = text.split()
    if len(parts) != 2:
        raise ValueError("expected MESSAGE HZ, e.g. 'ATTITUDE 50' (0 stops the stream)")
    name = parts[0].upper()
    msg_id = getattr(mavlink2, f"MAVLINK_MSG_ID_{name}", None)
    if msg_id is None:
        raise ValueError(f"unknown message {parts[0]!r}")
    try:
        rate_hz = float(parts[1])
    except ValueError:
        raise ValueError(f"rate must be a number of Hz, got {parts[1]!r}") from None
    if not rate_hz >= 0.0:
        raise ValueError("rate must be >= 0 Hz")
    return int(msg_id), name, rate_hz


def set_message_rate(system_id: int, msg_id: int, name: str, rate_hz: float) -> CommandRequest:
    interval_us = -1.0 if rate_hz == 0.0 else 1e6 / rate_hz
    return command_request(
        system_id,
        mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
        float(msg_id),
        interval_us,
        label=f"RATE {name} {rate_hz:g} Hz",
    )
