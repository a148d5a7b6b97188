"""Which vehicles are alive on the MAVLink side (pure: the caller passes ``now``).

A vehicle is a system whose heartbeat comes from an autopilot (not a GCS, not an
onboard computer). It becomes alive on its first heartbeat and dead after
``timeout_s`` without one; the transport turns these edges into Zenoh liveliness tokens.
"""

from __future__ import annotations

from quadlink.bridge.keys import MavlinkMessage, mavlink2
from quadlink.mavlink.client import NOT_VEHICLE_TYPES


class VehicleTracker:
    """Last heartbeat time per vehicle sysid; reports the alive/dead edges."""

    def __init__(self, timeout_s: float = 3.0) -> None:
        if not timeout_s > 0:
            raise ValueError("liveliness timeout must be > 0 s")
        self.timeout_s = timeout_s
        self._last: dict[int, float] = {}

    @property
    def alive(self) -> tuple[int, ...]:
        return tuple(sorted(self._last))

    def observe(self, msg: MavlinkMessage, now: float) -> int | None:
        """Note a message; the sysid if it is a heartbeat that made a vehicle alive."""
        if msg.get_type() != "HEARTBEAT":
            return None
        if msg.type in NOT_VEHICLE_TYPES or msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
            return None
        sysid = msg.get_srcSystem()
        new = sysid not in self._last
        self._last[sysid] = now
        return sysid if new else None

    def expired(self, now: float) -> list[int]:
        """Vehicles silent for longer than the timeout, forgotten as they are returned."""
        dead = [s for s, t in self._last.items() if now - t > self.timeout_s]
        for s in dead:
            del self._last[s]
        return dead
