"""The vehicle's mission: the protocol server and the executor, joined for the navigator.

``VehicleMissions`` is what the vehicle holds: it routes mission messages to the
``MissionServer``, starts and resumes the ``MissionExecutor`` when the mission mode is
entered, turns the executor's events into MISSION_CURRENT / MISSION_ITEM_REACHED /
STATUSTEXT, and keeps MISSION_STATE (NOT_STARTED, ACTIVE, PAUSED, COMPLETE; §4, §12.9
of shared/reference/missions.md). Sans I/O, ``now`` passed in, like the rest of the vehicle.
"""

from __future__ import annotations

from quadlink.mavlink.codec import MavlinkMessage, mavlink2
from sitl.autopilot.mission_executor import (
    PX4_EXECUTION,
    ExecutionRules,
    MissionExecutor,
    MissionFrame,
    Target,
)
from sitl.autopilot.missions import PX4_RULES, MissionRules, MissionServer, Reply

M = mavlink2
Position = tuple[float, float, float]


class VehicleMissions:
    """One vehicle's mission list and its flight."""

    def __init__(self, rules: MissionRules = PX4_RULES, execution: ExecutionRules = PX4_EXECUTION,
                 *, system_id: int = 1, component_id: int = M.MAV_COMP_ID_AUTOPILOT1,
                 origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:  # fmt: skip
        self.server = MissionServer(rules, system_id=system_id, component_id=component_id)
        self.executor = MissionExecutor(execution)
        self.origin = origin
        """(lat, lon, alt AMSL) of the vehicle's local NED origin."""
        self._flown_version: int | None = None
        """``server.version`` of the mission the executor has (None: never started)."""

    HANDLED = MissionServer.HANDLED

    @property
    def flying(self) -> bool:
        return self.executor.active

    def receive(self, msg: MavlinkMessage, link: str, now: float) -> list[Reply]:
        return self.server.receive(msg, link, now)

    def tick(self, now: float) -> list[Reply]:
        return self.server.tick(now)

    def refusal(self, landed: bool, first_seq: int | None = None) -> str | None:
        """Why the mission cannot be started or resumed now, or None."""
        server = self.server
        if server.count == 0:
            return "Mission rejected: no mission"
        first = server.current_seq if first_seq is None else first_seq
        if not 0 <= first < server.count:
            return f"Mission rejected: item {first} out of range"
        if self._resumable() and first_seq is None:
            return None
        return self.executor.feasibility(server.items, first, landed)

    def _resumable(self) -> bool:
        ex = self.executor
        return (self._flown_version == self.server.version and not ex.finished
                and ex.frame is not None)  # fmt: skip

    def enter(self, now: float, position: Position, landed: bool,
              home_ned: tuple[float, float, float], *, first_seq: int | None = None,
              acceptance_m: float, cruise_m_s: float,
              takeoff_alt_m: float) -> list[Reply]:  # fmt: skip
        """The mission mode is entered (check ``refusal`` first): resume where it was left
        (PX4), or start it, from ``first_seq`` (MISSION_START p1) or the current item."""
        ex = self.executor
        ex.acceptance_radius_m = acceptance_m
        ex.cruise_speed_m_s = cruise_m_s
        ex.takeoff_alt_m = takeoff_alt_m
        server = self.server
        server.running = True
        if first_seq is None and self._resumable():
            ex.resume(now, position)
        else:
            if first_seq is None:
                # A new mission from its current item (DO_SET_MISSION_CURRENT may have
                # moved it); a finished one from the top again.
                over = ex.finished and self._flown_version == server.version
                first_seq = server.first_seq if over else server.current_seq
            ex.start(server.items, first_seq, MissionFrame(*self.origin, home_ned), now,
                     position, landed)  # fmt: skip
            self._flown_version = server.version
        return server.set_state(M.MISSION_STATE_ACTIVE, 1) + self._events(landed)

    def leave(self) -> list[Reply]:
        """Another mode: the mission pauses (PAUSED unless it was over)."""
        self.executor.stop()
        self.server.running = False
        if self._flown_version is None or self.executor.finished:
            return self.server.set_state(self.server.state, 0)
        return self.server.set_state(M.MISSION_STATE_PAUSED, 0)

    def step(self, now: float, position: Position, landed: bool) -> tuple[Target, list[Reply]]:
        """This step's target in the mission mode, and what to tell the links."""
        server = self.server
        ex = self.executor
        if self._flown_version != server.version:
            # A new mission while flying one: start it from the top (ArduCopter: "Auto
            # mission changed, restarted command"; PX4 resets to the first item too).
            if server.count == 0:  # cleared: PX4 loiters (landed: idles)
                self._flown_version = server.version
                ex.end_here(position)
                return ex.update(now, position, landed), []
            assert ex.frame is not None
            ex.start(server.items, server.first_seq, ex.frame, now, position, landed)
            self._flown_version = server.version
        target = ex.update(now, position, landed)
        return target, self._events(landed)

    def set_current(self, seq_param: float, reset_param: float, now: float,
                    position: Position) -> tuple[int, list[Reply]]:  # fmt: skip
        """MAV_CMD_DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT: the server's answer; a
        mission being flown goes on from the new item (it does not switch modes, §4)."""
        result, out = self.server.do_set_current(seq_param, reset_param)
        ex = self.executor
        if result == M.MAV_RESULT_ACCEPTED and self._flown_version == self.server.version:
            if ex.active:
                ex.go_to(self.server.current_seq, now, position, reset_jumps=reset_param >= 0.5)
                out += self._events(False)
            else:
                ex.current_seq = self.server.current_seq
                ex.finished = False
        return result, out

    def _events(self, landed: bool) -> list[Reply]:
        out: list[Reply] = []
        server = self.server
        for event in self.executor.drain_events():
            if event.kind == "current":
                out += server.set_current(event.seq)
            elif event.kind == "reached":
                out += server.reached(event.seq)
            elif event.kind == "finished":
                out += server.set_state(M.MISSION_STATE_COMPLETE, 1)
                text = "Mission finished, landed" if landed else "Mission finished, loitering"
                out.append(server.statustext(M.MAV_SEVERITY_INFO, text))
            elif event.text:
                out.append(server.statustext(M.MAV_SEVERITY_INFO, event.text))
        return out
