"""Flying a stored mission, sans I/O: item by item, a target for the outer loops.

``MissionExecutor.start`` takes the items and where the vehicle is; every physics step
``update(now, position, landed)`` returns a ``Target`` (fly to a NED point at a speed,
land, return home, idle on the ground) that the navigator flies with the loops it has
for every other mode, and queues ``MissionEvent``s (current item, item reached, mission
finished, STATUSTEXT) for the mission server. What differs between PX4 and ArduCopter
is data, an ``ExecutionRules`` (shared/reference/missions.md §6, §7, §8).

Positions: NED metres around the vehicle's local origin (its configured home lat/lon,
``quadlink.geo``); global frames give lat/lon x 1e7, and altitude above home (frames
3, 6) or mean sea level (0, 5).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from quadlink.geo import latlon_to_ned_m
from quadlink.mavlink.codec import mavlink2
from quadlink.mission.items import GLOBAL_FRAMES, RELATIVE_ALT_FRAMES, MissionItem

M = mavlink2

# Target kinds.
FLY = "fly"
"""Fly to ``north_m, east_m, down_m`` at ``speed_m_s``, then hold there."""
LAND = "land"
"""Descend at the landing speed over ``north_m, east_m`` until touchdown."""
RETURN = "return"
"""The vehicle's own return-to-launch, inside the mission."""
IDLE = "idle"
"""On the ground, motors at idle."""
#: NAV_LAND descends once this close to the landing point horizontally, m (ours: PX4
#: goes on to descend when the position setpoint is reached; MPC's hold accuracy).
LAND_OVERHEAD_M = 1.0


@dataclass(frozen=True, slots=True)
class ExecutionRules:
    """How one autopilot flies a mission (§6, §7, §8)."""

    name: str
    item_acceptance: bool
    """NAV_WAYPOINT p2 (acceptance radius) honoured if > 0: PX4 yes, ArduCopter no."""
    altitude_acceptance_m: float
    """Altitude error within which a point counts as reached: PX4 NAV_MC_ALT_RAD 0.8 m;
    ArduCopter's reached_wp_destination is 3D, its radius applies (here the same value)."""
    takeoff_min_m: float
    """PX4: at least MIS_TAKEOFF_ALT above ground (the parameter; this is its default,
    2.5 m); ArduCopter: at least 1 m above the current altitude (``takeoff_start``)."""
    insert_takeoff: bool
    """PX4 inserts a vertical takeoff when started on the ground without a takeoff item;
    ArduCopter refuses ("Auto: Missing Takeoff Cmd")."""
    disarm_at_end_landed: bool
    """At the end, on the ground: ArduCopter disarms; PX4 idles (COM_DISARM_LAND does the rest)."""
    skips_home: bool
    """ArduCopter: item 0 is home, never flown."""


PX4_EXECUTION = ExecutionRules(
    name="PX4", item_acceptance=True, altitude_acceptance_m=0.8, takeoff_min_m=2.5,
    insert_takeoff=True, disarm_at_end_landed=False, skips_home=False,
)  # fmt: skip
ARDUCOPTER_EXECUTION = ExecutionRules(
    name="ArduCopter", item_acceptance=False, altitude_acceptance_m=0.8, takeoff_min_m=1.0,
    insert_takeoff=False, disarm_at_end_landed=True, skips_home=True,
)  # fmt: skip


@dataclass(frozen=True, slots=True)
class Target:
    """What the navigator flies this step."""

    kind: str
    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = 0.0
    speed_m_s: float = 0.0
    """Horizontal speed limit on the way (FLY)."""
    yaw_rad: float | None = None
    """NED heading to hold; None: keep the current one."""


class MissionEvent(NamedTuple):
    kind: str
    """'current' (seq), 'reached' (seq), 'finished' (seq -1), 'text' (text)."""
    seq: int = -1
    text: str = ""


@dataclass(frozen=True, slots=True)
class MissionFrame:
    """Where the mission's coordinates are measured from."""

    origin_lat_deg: float
    origin_lon_deg: float
    origin_alt_m: float
    """The local NED origin: lat/lon/AMSL altitude at (0, 0, 0)."""
    home_ned_m: tuple[float, float, float]
    """Home, for relative altitudes and the return."""


@dataclass(slots=True)
class _Leg:
    """The item being flown."""

    seq: int
    target: Target
    acceptance_m: float = 0.0
    hold_s: float = 0.0
    arrived_s: float | None = None
    forever: bool = False
    then_land: bool = False
    inserted: bool = False
    """PX4's vertical takeoff before ``seq``: not an item, nothing is reported reached."""
    """NAV_LAND: fly over the point at the current altitude first, then descend (§6, §7)."""


@dataclass(slots=True)
class MissionExecutor:
    """Runs one mission; ``start`` again for another (or the same, from the top)."""

    rules: ExecutionRules = PX4_EXECUTION
    acceptance_radius_m: float = 10.0
    """Default horizontal acceptance: PX4 NAV_ACC_RAD (10 m), ArduCopter WPNAV_RADIUS (2 m)."""
    cruise_speed_m_s: float = 5.0
    """Default horizontal speed: PX4 MPC_XY_CRUISE (5 m/s), ArduCopter WPNAV_SPEED."""
    takeoff_alt_m: float = 2.5
    """PX4 MIS_TAKEOFF_ALT (the vehicle's parameter)."""
    items: tuple[MissionItem, ...] = ()
    frame: MissionFrame | None = None
    current_seq: int = 0
    finished: bool = False
    active: bool = False
    speed_m_s: float = 5.0
    jumps: dict[int, int] = field(default_factory=dict)
    """DO_JUMP seq -> jumps done (PX4 keeps the counter per item, §6)."""
    _leg: _Leg | None = None
    _events: list[MissionEvent] = field(default_factory=list)
    _last_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    _takeoff_first: bool = False
    _end_point: tuple[float, float, float] | None = None
    """Where the vehicle loiters once the mission is over."""

    # ---- control -------------------------------------------------------------------

    def feasibility(self, items: Sequence[MissionItem], first: int, landed: bool) -> str | None:
        """Why this mission cannot start now, or None (PX4 feasibility checker; ArduCopter
        ModeAuto::init, §6, §7)."""
        if self.rules.skips_home:
            first = max(first, 1)
        nav = [i for i in items[first:] if i.command in _NAV_COMMANDS]
        if not nav:
            return "Mission rejected: no navigation items"
        if nav[0].command == M.MAV_CMD_NAV_LAND and landed:
            return "Mission rejected: starts with land waypoint"
        if landed and not self.rules.insert_takeoff and nav[0].command != M.MAV_CMD_NAV_TAKEOFF:
            return "Auto: Missing Takeoff Cmd"
        return None

    def start(self, items: Sequence[MissionItem], first_seq: int, frame: MissionFrame,
              now: float, position_ned: tuple[float, float, float], landed: bool,
              *, reset_jumps: bool = True) -> None:  # fmt: skip
        """Fly ``items`` from ``first_seq`` (check ``feasibility`` first)."""
        self.items = tuple(items)
        self.frame = frame
        self.finished = False
        self.active = True
        self.speed_m_s = self.cruise_speed_m_s
        if reset_jumps:
            self.jumps.clear()
        self._last_position = position_ned
        if self.rules.skips_home:
            first_seq = max(first_seq, 1)
        first_nav = next((i for i in self.items[first_seq:] if i.command in _NAV_COMMANDS), None)
        self._takeoff_first = (landed and self.rules.insert_takeoff and first_nav is not None
                               and first_nav.command != M.MAV_CMD_NAV_TAKEOFF)  # fmt: skip
        self._begin(first_seq, now, position_ned)

    def go_to(self, seq: int, now: float, position_ned: tuple[float, float, float], *,
              reset_jumps: bool = False) -> None:  # fmt: skip
        """Fly ``seq`` next (DO_SET_MISSION_CURRENT): a finished mission starts again there."""
        if self.frame is None:
            return
        if reset_jumps:
            self.jumps.clear()
        self.finished = False
        self._takeoff_first = False
        self._begin(seq, now, position_ned)

    def end_here(self, position_ned: tuple[float, float, float]) -> None:
        """The mission is gone (cleared in flight): over, loitering where the vehicle is."""
        self._leg = None
        self.finished = True
        self._end_point = position_ned

    def stop(self) -> None:
        """Leave the mission (another mode); ``resume`` or ``start`` picks it up again."""
        self.active = False

    def resume(self, now: float, position_ned: tuple[float, float, float]) -> None:
        """Back into the mission at the current item (PX4 resumes where it left off)."""
        if self.frame is None or not self.items:
            return
        self.active = True
        if not self.finished:
            self._begin(self.current_seq, now, position_ned)

    def drain_events(self) -> list[MissionEvent]:
        out, self._events = self._events, []
        return out

    def update(self, now: float, position_ned: tuple[float, float, float],
               landed: bool) -> Target:  # fmt: skip
        """This step's target; moves on when the current item is done."""
        self._last_position = position_ned
        leg = self._leg
        if leg is None:  # finished
            return self._end_target(position_ned, landed)
        for _ in range(len(self.items) + 2):  # at most every item once per step
            if not self._leg_done(leg, now, position_ned, landed):
                return leg.target
            if leg.inserted:
                self._advance(leg.seq, now, position_ned)
            else:
                self._events.append(MissionEvent("reached", leg.seq))
                self._advance(leg.seq + 1, now, position_ned)
            if self._leg is None:
                return self._end_target(position_ned, landed)
            leg = self._leg
        return leg.target

    # ---- items ---------------------------------------------------------------------

    def _begin(self, seq: int, now: float, position: tuple[float, float, float]) -> None:
        """Make ``seq`` (or the first flyable item from it) the current leg."""
        self._advance(seq, now, position, first=True)

    def _advance(self, seq: int, now: float, position: tuple[float, float, float], *,
                 first: bool = False) -> None:  # fmt: skip
        if self._takeoff_first and first:
            # PX4 (do_need_vertical_takeoff): a climb before the first item, at the
            # takeoff altitude or the first item's, whichever is higher.
            self._takeoff_first = False
            nav = next(i for i in self.items[seq:] if i.command in _NAV_COMMANDS)
            down = min(self._down_of(nav), self._home_down() - self.takeoff_alt_m)
            self._set_leg(_Leg(seq, Target(FLY, position[0], position[1], down, self.speed_m_s),
                               acceptance_m=math.inf, inserted=True), seq)
            return
        guard = 0
        while 0 <= seq < len(self.items):
            guard += 1
            if guard > 10 * len(self.items) + 10:
                break  # a jump loop without a flyable item: give up
            item = self.items[seq]
            c = item.command
            if c == M.MAV_CMD_DO_JUMP:
                repeat = int(item.param2) if math.isfinite(item.param2) else 0
                done = self.jumps.get(seq, 0)
                if repeat < 0 or done < repeat:
                    self.jumps[seq] = done + 1
                    seq = int(item.param1)
                else:
                    seq += 1
                continue
            if c == M.MAV_CMD_DO_CHANGE_SPEED:
                if item.param1 in (0, 1) and item.param2 > 0:
                    self.speed_m_s = float(item.param2)
                elif item.param1 in (0, 1) and item.param2 in (-2.0, 0.0):
                    self.speed_m_s = self.cruise_speed_m_s
                seq += 1
                continue
            if c not in _NAV_COMMANDS:
                self._events.append(MissionEvent("text", seq, f"Mission: skipping item {seq}"))
                seq += 1
                continue
            self._set_leg(self._leg_for(seq, item, position), seq)
            return
        last = self._leg
        if last is not None and last.target.kind == FLY:
            t = last.target
            self._end_point = (t.north_m, t.east_m, t.down_m)
        else:
            self._end_point = position
        self._leg = None
        self.finished = True
        self._events.append(MissionEvent("finished"))

    def _set_leg(self, leg: _Leg, seq: int) -> None:
        self._leg = leg
        self.current_seq = seq
        self._events.append(MissionEvent("current", seq))

    def _leg_for(self, seq: int, item: MissionItem, position: tuple[float, float, float]) -> _Leg:
        c = item.command
        north, east = self._north_east_of(item, position)
        down = self._down_of(item)
        yaw = math.radians(item.param4) if math.isfinite(item.param4) and c != M.MAV_CMD_NAV_LAND \
            else None  # fmt: skip
        if c == M.MAV_CMD_NAV_TAKEOFF:
            # Straight up over where the vehicle is (§6 and §7: the item's lat/lon is not
            # flown), at least the flavour's minimum above the ground.
            floor = (self._home_down() - self.takeoff_alt_m if self.rules.insert_takeoff
                     else position[2] - self.rules.takeoff_min_m)  # fmt: skip
            return _Leg(seq, Target(FLY, position[0], position[1], min(down, floor),
                                    self.speed_m_s, yaw), acceptance_m=math.inf)
        if c == M.MAV_CMD_NAV_LAND:
            return _Leg(seq, Target(FLY, north, east, position[2], self.speed_m_s),
                        LAND_OVERHEAD_M, then_land=True)
        if c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return _Leg(seq, Target(RETURN))
        acceptance = self.acceptance_radius_m
        if self.rules.item_acceptance and c == M.MAV_CMD_NAV_WAYPOINT and item.param2 > 0:
            acceptance = float(item.param2)
        hold = 0.0
        if c in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME) and item.param1 > 0:
            hold = float(item.param1)
        forever = c == M.MAV_CMD_NAV_LOITER_UNLIM
        return _Leg(seq, Target(FLY, north, east, down, self.speed_m_s, yaw), acceptance, hold,
                    forever=forever)

    def _leg_done(self, leg: _Leg, now: float, position: tuple[float, float, float],
                  landed: bool) -> bool:  # fmt: skip
        t = leg.target
        if t.kind in (LAND, RETURN):
            return landed
        if leg.forever:
            return False
        horizontal = math.hypot(position[0] - t.north_m, position[1] - t.east_m)
        if leg.then_land:
            if horizontal <= leg.acceptance_m:
                leg.target = Target(LAND, t.north_m, t.east_m, t.down_m)
            return False
        vertical = abs(position[2] - t.down_m)
        if leg.arrived_s is None:
            if horizontal > leg.acceptance_m or vertical > self.rules.altitude_acceptance_m:
                return False
            leg.arrived_s = now
        return now - leg.arrived_s >= leg.hold_s

    def _end_target(self, position: tuple[float, float, float], landed: bool) -> Target:
        """PX4: loiter where the mission ended, or idle on the ground (§6)."""
        if landed or self._end_point is None:
            return Target(IDLE, *position)
        return Target(FLY, *self._end_point, self.cruise_speed_m_s)

    # ---- coordinates ---------------------------------------------------------------

    def _home_down(self) -> float:
        assert self.frame is not None
        return self.frame.home_ned_m[2]

    def _north_east_of(self, item: MissionItem,
                       position: tuple[float, float, float]) -> tuple[float, float]:  # fmt: skip
        """The item's point; lat = lon = 0 means "here" (ArduCopter ``loc_from_cmd``)."""
        f = self.frame
        assert f is not None
        if item.frame not in GLOBAL_FRAMES or (item.x == 0 and item.y == 0):
            return position[0], position[1]
        return latlon_to_ned_m(item.lat_deg, item.lon_deg, f.origin_lat_deg, f.origin_lon_deg)

    def _down_of(self, item: MissionItem) -> float:
        """Down of the item's altitude: above home (frames 3, 6) or AMSL (0, 5)."""
        f = self.frame
        assert f is not None
        if item.frame in RELATIVE_ALT_FRAMES:
            return f.home_ned_m[2] - item.z
        if item.frame in GLOBAL_FRAMES:
            return f.origin_alt_m - item.z
        return self._last_position[2]


_NAV_COMMANDS = frozenset({
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF,
})  # fmt: skip
