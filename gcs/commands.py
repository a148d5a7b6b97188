"""The vehicle commands the GCS offers, as COMMAND_LONG requests (pure: no sending).

Each takes the vehicle's flavour (from its heartbeat, ``VehicleModel.flavour``) and uses
its conventions (quadlink/mavlink/flavours.py): DO_SET_MODE with CUSTOM_MODE_ENABLED and
PX4's (main, sub) or ArduCopter's number; NAV_TAKEOFF on PX4 with NaN altitude
(= MIS_TAKEOFF_ALT), on ArduCopter in GUIDED, armed, with the altitude in param7; hold
is AUTO.LOITER or LOITER; unused params NaN on PX4, 0 on ArduPilot (filled by the client
core); SET_MESSAGE_INTERVAL in microseconds (-1 stops a stream).
"""

from __future__ import annotations

import dataclasses

from gcs.reader import CommandRequest, command_request
from quadlink.mavlink.client import FORCE_MAGIC
from quadlink.mavlink.codec import mavlink2
from quadlink.mavlink.flavours import Flavour, FlightMode
from quadlink.mavlink.px4_modes import Px4Mode

#: Take-off altitude where the vehicle wants one (ArduCopter's param7), m: PX4's
#: MIS_TAKEOFF_ALT default, so both flavours climb to the same height.
TAKEOFF_ALTITUDE_M = 2.5

__all__ = ["FORCE_MAGIC", "TAKEOFF_ALTITUDE_M", "arm", "disarm", "hold", "land", "parse_rate",
           "pickable_modes", "return_to_launch", "set_message_rate", "set_mode", "takeoff"]


def pickable_modes(flavour: Flavour) -> tuple[FlightMode, ...]:
    """What the mode picker lists for a vehicle: its flavour's everyday modes."""
    return flavour.pickable_modes


def arm(system_id: int, flavour: Flavour = Flavour.PX4, *, force: bool = False) -> CommandRequest:
    return command_request(system_id, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0,
                           FORCE_MAGIC if force else 0.0, label="ARM")  # fmt: skip


def disarm(system_id: int, flavour: Flavour = Flavour.PX4, *,
           force: bool = False) -> CommandRequest:  # fmt: skip
    return command_request(system_id, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0,
                           FORCE_MAGIC if force else 0.0, label="DISARM")  # fmt: skip


def set_mode(system_id: int, mode: FlightMode | Px4Mode) -> CommandRequest:
    """DO_SET_MODE to a mode of the vehicle's flavour (a PX4 table entry is taken as PX4's)."""
    if isinstance(mode, Px4Mode):
        found = Flavour.PX4.mode(mode.name)
        assert found is not None, mode
        mode = found
    return command_request(system_id, mavlink2.MAV_CMD_DO_SET_MODE, *mode.set_mode_params(),
                           label=f"MODE {mode.name}")  # fmt: skip


def takeoff(system_id: int, flavour: Flavour = Flavour.PX4) -> CommandRequest:
    """PX4: NAV_TAKEOFF (it arms and climbs to MIS_TAKEOFF_ALT). ArduCopter takes off
    only armed in GUIDED: GUIDED, then arm, then NAV_TAKEOFF to TAKEOFF_ALTITUDE_M, each
    once the one before is ACCEPTED (MAVProxy's `mode GUIDED`, `arm throttle`, `takeoff`)."""
    params = flavour.takeoff_params(None if flavour is Flavour.PX4 else TAKEOFF_ALTITUDE_M)
    if flavour is Flavour.PX4:
        return command_request(system_id, mavlink2.MAV_CMD_NAV_TAKEOFF, label="TAKEOFF")
    go = command_request(system_id, mavlink2.MAV_CMD_NAV_TAKEOFF, *params,
                         label=f"TAKEOFF {TAKEOFF_ALTITUDE_M:g} m")  # fmt: skip
    guided = set_mode(system_id, flavour.takeoff_mode)
    return dataclasses.replace(guided, then=(arm(system_id, flavour), go))


def land(system_id: int, flavour: Flavour = Flavour.PX4) -> CommandRequest:
    return command_request(system_id, mavlink2.MAV_CMD_NAV_LAND, label="LAND")


def hold(system_id: int, flavour: Flavour = Flavour.PX4) -> CommandRequest:
    return set_mode(system_id, flavour.hold_mode)


def return_to_launch(system_id: int, flavour: Flavour = Flavour.PX4) -> CommandRequest:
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
    return command_request(system_id, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id),
                           interval_us, label=f"RATE {name} {rate_hz:g} Hz")  # fmt: skip
