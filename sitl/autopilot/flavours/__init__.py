"""The autopilot's face: what differs between the PX4 and the ArduCopter a vehicle plays.

One vehicle core (plant, inner loop, world, commander, navigator) flies both; a face is
data and small policies beside it: the heartbeat, the mode table and how each mode maps
onto the navigator's behaviours, the parameter names and their encoding, the commands
that differ, the wording of STATUSTEXT. ``make_face`` picks one from
``VehicleConfig.autopilot``. The PX4 face changes nothing (the core is PX4's already).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sitl.autopilot.flavours.face import AutopilotFace
from sitl.autopilot.flavours.px4 import Px4Face

if TYPE_CHECKING:
    from sitl.autopilot.vehicle import Vehicle

__all__ = ["AUTOPILOTS", "AutopilotFace", "Px4Face", "make_face"]

#: ``quadlink sitl --autopilot`` choices.
AUTOPILOTS = ("px4", "ardupilot")


def make_face(vehicle: Vehicle) -> AutopilotFace:
    """The face ``vehicle.config.autopilot`` names."""
    if vehicle.config.autopilot == "ardupilot":
        from sitl.autopilot.flavours.ardupilot import ArduCopterFace

        return ArduCopterFace(vehicle)
    return Px4Face(vehicle)
