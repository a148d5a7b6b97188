"""The mission executor on a point-mass vehicle (moves at the target's speed, climbs and
descends at 1 m/s): the order items are flown in, DO_JUMP repeats, holds, acceptance
radii, DO_CHANGE_SPEED, the PX4 inserted takeoff and ArduCopter's rules, per
shared/reference/missions.md §6-§7."""

from __future__ import annotations

import math

import pytest

from quadlink.geo import ned_to_latlon_deg
from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mission.items import MissionItem, renumber
from sitl.autopilot.mission_executor import (
    ARDUCOPTER_EXECUTION,
    FLY,
    IDLE,
    LAND,
    PX4_EXECUTION,
    RETURN,
    MissionExecutor,
    MissionFrame,
    Target,
)

LAT0, LON0, ALT0 = 47.397742, 8.545594, 488.0
FRAME = MissionFrame(LAT0, LON0, ALT0, (0.0, 0.0, 0.0))
DT = 0.02


def at(north: float, east: float, command: int = M.MAV_CMD_NAV_WAYPOINT, alt: float = 10.0,
       p1: float = 0.0, p2: float = 0.0) -> MissionItem:  # fmt: skip
    lat, lon = ned_to_latlon_deg(north, east, LAT0, LON0)
    return MissionItem.from_params(0, command, [p1, p2, 0, math.nan, lat, lon, alt])


def do(command: int, p1: float = 0.0, p2: float = 0.0) -> MissionItem:
    return MissionItem.from_params(0, command, [p1, p2, 0, 0, 0, 0, 0], frame=M.MAV_FRAME_MISSION)


class PointMass:
    """Flies a Target exactly: horizontal at its speed, vertical at 1 m/s."""

    def __init__(self) -> None:
        self.n = self.e = self.d = 0.0
        self.landed = True
        self.speeds: list[float] = []

    def step(self, t: Target) -> None:
        if t.kind == IDLE:
            return
        if t.kind == RETURN:
            t = Target(LAND, 0.0, 0.0, 0.0)
        dn, de = t.north_m - self.n, t.east_m - self.e
        dist = math.hypot(dn, de)
        speed = t.speed_m_s if t.kind == FLY else 5.0
        self.speeds.append(speed)
        move = min(dist, speed * DT)
        if dist > 0:
            self.n += dn / dist * move
            self.e += de / dist * move
        goal_d = 0.0 if t.kind == LAND else t.down_m
        self.d += max(-DT, min(DT, goal_d - self.d))
        self.landed = t.kind == LAND and self.d >= -1e-9 and dist < 1e-6
        if t.kind == FLY and self.d < -0.1:
            self.landed = False


where: dict[int, tuple[float, float]] = {}
"""(north, east) where each item was reported reached, by the last ``fly``."""


def fly(ex: MissionExecutor, items: tuple[MissionItem, ...], limit_s: float = 600.0
        ) -> tuple[list[tuple[float, str, int]], PointMass]:  # fmt: skip
    body = PointMass()
    problem = ex.feasibility(items, 0, body.landed)
    assert problem is None, problem
    ex.start(items, 0, FRAME, 0.0, (body.n, body.e, body.d), body.landed)
    log: list[tuple[float, str, int]] = []
    where.clear()
    t = 0.0
    while t < limit_s:
        target = ex.update(t, (body.n, body.e, body.d), body.landed)
        for e in ex.drain_events():
            if e.kind != "text":
                log.append((t, e.kind, e.seq))
            if e.kind == "reached":
                where[e.seq] = (body.n, body.e)
        if ex.finished and body.landed:
            break
        body.step(target)
        t += DT
    return log, body


def reached(log: list[tuple[float, str, int]]) -> list[int]:
    return [seq for _, kind, seq in log if kind == "reached"]


def test_takeoff_waypoints_land_in_order_and_finish_landed() -> None:
    items = renumber([at(0, 0, M.MAV_CMD_NAV_TAKEOFF), at(30, 0, p2=1), at(30, 30, p2=1),
                      at(0, 30, M.MAV_CMD_NAV_LAND, alt=0)])  # fmt: skip
    log, body = fly(MissionExecutor(PX4_EXECUTION), items)
    assert reached(log) == [0, 1, 2, 3]
    assert log[-1][1] == "finished"
    assert (body.n, body.e) == pytest.approx((0.0, 30.0), abs=1.01)  # landed at the LAND point
    assert body.landed


def test_do_jump_repeats_p2_times_then_goes_on() -> None:
    items = renumber([at(0, 0, M.MAV_CMD_NAV_TAKEOFF), at(10, 0, p2=1), at(10, 10, p2=1),
                      do(M.MAV_CMD_DO_JUMP, 1, 2), at(0, 0, M.MAV_CMD_NAV_LAND, alt=0)])
    log, _ = fly(MissionExecutor(PX4_EXECUTION), items)
    # 1, 2 flown, then the jump twice more: 3 times in all (common.xml: repeat count).
    assert reached(log) == [0, 1, 2, 1, 2, 1, 2, 4]


def test_hold_time_and_acceptance_radius() -> None:
    items = renumber([at(0, 0, M.MAV_CMD_NAV_TAKEOFF), at(20, 0, p1=3.0, p2=0.5),
                      at(20, 20, M.MAV_CMD_NAV_LOITER_TIME, p1=2.0)])  # fmt: skip
    ex = MissionExecutor(PX4_EXECUTION, acceptance_radius_m=4.0)
    body = PointMass()
    ex.start(items, 0, FRAME, 0.0, (0.0, 0.0, 0.0), True)
    t, arrivals, leaving = 0.0, {}, {}
    while t < 200 and not ex.finished:
        target = ex.update(t, (body.n, body.e, body.d), body.landed)
        for e in ex.drain_events():
            if e.kind == "reached":
                leaving[e.seq] = (t, math.hypot(body.n - [0, 20, 20][e.seq],
                                                body.e - [0, 0, 20][e.seq]))
        for seq, (n, east) in ((1, (20, 0)), (2, (20, 20))):
            if seq not in arrivals and math.hypot(body.n - n, body.e - east) <= (
                    0.5 if seq == 1 else 4.0):  # fmt: skip
                arrivals[seq] = t
        body.step(target)
        t += DT
    assert leaving[1][0] - arrivals[1] == pytest.approx(3.0, abs=2 * DT)  # p1 hold
    assert leaving[1][1] <= 0.5  # p2 acceptance radius
    # LOITER_TIME p1, counted from entering the default radius (NAV_ACC_RAD) without p2
    assert leaving[2][0] - arrivals[2] == pytest.approx(2.0, abs=2 * DT)


def test_change_speed_sets_the_cruise_speed() -> None:
    items = renumber([at(0, 0, M.MAV_CMD_NAV_TAKEOFF), do(M.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0),
                      at(20, 0, p2=1), do(M.MAV_CMD_DO_CHANGE_SPEED, 1, -2),
                      at(40, 0, p2=1)])  # fmt: skip
    log, body = fly(MissionExecutor(PX4_EXECUTION, cruise_speed_m_s=5.0), items, limit_s=60)
    assert 2.0 in body.speeds and body.speeds[-1] == 5.0  # -2: back to the default


def test_px4_inserts_a_takeoff_and_loiters_at_the_end() -> None:
    items = renumber([at(20, 0, alt=6.0, p2=1)])
    ex = MissionExecutor(PX4_EXECUTION, takeoff_alt_m=2.5)
    body = PointMass()
    ex.start(items, 0, FRAME, 0.0, (0, 0, 0), True)
    first = ex.update(0.0, (0, 0, 0), True)
    assert first.kind == FLY and (first.north_m, first.east_m) == (0, 0)  # straight up
    assert first.down_m == pytest.approx(-6.0)  # max(MIS_TAKEOFF_ALT, the item's altitude)
    t = 0.0
    while not ex.finished and t < 100:
        body.step(ex.update(t, (body.n, body.e, body.d), body.landed))
        t += DT
    end = ex.update(t, (body.n, body.e, body.d), False)
    assert end.kind == FLY and (end.north_m, end.down_m) == pytest.approx((20.0, -6.0), abs=0.02)


def test_feasibility() -> None:
    px4, ap = MissionExecutor(PX4_EXECUTION), MissionExecutor(ARDUCOPTER_EXECUTION)
    land_first = renumber([at(0, 0, M.MAV_CMD_NAV_LAND, alt=0)])
    assert px4.feasibility(land_first, 0, True) == "Mission rejected: starts with land waypoint"
    wp_first = renumber([at(0, 0, alt=0), at(10, 0)])  # ArduPilot: item 0 is home
    assert ap.feasibility(wp_first, 1, True) == "Auto: Missing Takeoff Cmd"
    assert ap.feasibility(wp_first, 1, False) is None  # airborne: fine
    assert px4.feasibility(renumber([do(M.MAV_CMD_DO_CHANGE_SPEED, 1, 3)]), 0, True)


def test_ardupilot_never_flies_home_and_ignores_p2() -> None:
    items = renumber([at(0, 0, alt=0), at(0, 0, M.MAV_CMD_NAV_TAKEOFF, alt=5),
                      at(20, 0, alt=5, p2=0.1)])  # fmt: skip
    ex = MissionExecutor(ARDUCOPTER_EXECUTION, acceptance_radius_m=2.0)
    log, body = fly(ex, items, limit_s=40)
    assert reached(log)[:2] == [1, 2] and 0 not in reached(log)
    n, e = where[2]
    assert math.hypot(n - 20, e) == pytest.approx(2.0, abs=0.15)  # WPNAV_RADIUS, not p2


def test_rtl_item_hands_over_to_return() -> None:
    items = renumber([at(0, 0, M.MAV_CMD_NAV_TAKEOFF), at(10, 0, p2=1),
                      do(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)])  # fmt: skip
    log, body = fly(MissionExecutor(PX4_EXECUTION), items)
    assert reached(log) == [0, 1, 2] and body.landed
