"""A mission's progress as the vehicle reports it: MISSION_CURRENT and MISSION_ITEM_REACHED.

Sans I/O: feed it every message from the vehicle; it keeps the current seq, the total,
MISSION_STATE and which items were reached (shared/reference/missions.md §4). What a
Mission tab or ``quadlink mission start --wait`` shows.
"""

from __future__ import annotations

from quadlink.mavlink.dialect import MavlinkMessage, mavlink2

M = mavlink2
#: MISSION_CURRENT.total when the vehicle has no mission (common.xml).
NO_MISSION_TOTAL = 0xFFFF
MISSION_STATE_NAMES = {
    M.MISSION_STATE_UNKNOWN: "unknown", M.MISSION_STATE_NO_MISSION: "no mission",
    M.MISSION_STATE_NOT_STARTED: "not started", M.MISSION_STATE_ACTIVE: "active",
    M.MISSION_STATE_PAUSED: "paused", M.MISSION_STATE_COMPLETE: "complete",
}  # fmt: skip


class MissionProgress:
    """The vehicle's view of its mission, from its MISSION_CURRENT / MISSION_ITEM_REACHED."""

    def __init__(self, system_id: int | None = None) -> None:
        self.system_id = system_id
        """Only this vehicle's messages count (None: any)."""
        self.current_seq: int | None = None
        self.total: int | None = None
        """Items the vehicle reports (without ArduPilot's home); None: not reported."""
        self.state: int = M.MISSION_STATE_UNKNOWN
        self.reached: set[int] = set()
        self.last_reached: int | None = None

    def on_message(self, msg: MavlinkMessage) -> bool:
        """Take one message; True if anything shown changed."""
        if self.system_id is not None and msg.get_srcSystem() != self.system_id:
            return False
        kind = msg.get_type()
        if kind == "MISSION_CURRENT":
            total = getattr(msg, "total", 0)
            new = (msg.seq, None if total in (0, NO_MISSION_TOTAL) else total,
                   getattr(msg, "mission_state", M.MISSION_STATE_UNKNOWN))  # fmt: skip
            changed = new != (self.current_seq, self.total, self.state)
            self.current_seq, self.total, self.state = new
            if self.state in (M.MISSION_STATE_NO_MISSION, M.MISSION_STATE_NOT_STARTED):
                changed |= bool(self.reached)
                self.reached.clear()
                self.last_reached = None
            return changed
        if kind == "MISSION_ITEM_REACHED":
            changed = msg.seq not in self.reached
            self.reached.add(msg.seq)
            self.last_reached = msg.seq
            return changed
        return False

    @property
    def finished(self) -> bool:
        return self.state == int(M.MISSION_STATE_COMPLETE)

    @property
    def state_name(self) -> str:
        return MISSION_STATE_NAMES.get(self.state, str(self.state))

    def item_state(self, seq: int) -> str:
        """'reached', 'current' or 'pending', for a per-item column."""
        if seq in self.reached:
            return "reached"
        if seq == self.current_seq and self.state == M.MISSION_STATE_ACTIVE:
            return "current"
        return "pending"
