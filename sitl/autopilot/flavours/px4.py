"""The PX4 face: the core as it is (PX4's heartbeat, modes, parameter names, bytewise
encoding, OFFBOARD with its loss failsafe); see ``sitl.autopilot.messages`` and
``sitl.autopilot.commander`` for the rules and their sources."""

from __future__ import annotations

from sitl.autopilot.flavours.face import AutopilotFace


class Px4Face(AutopilotFace):
    """Every hook at its default: PX4 is what the core was written as."""

    name = "px4"
