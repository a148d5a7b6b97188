"""What the offboard controller flies: a target pose as a function of scenario time.

Targets are in MAVLink's local frame (NED position, yaw clockwise from north), which is
what a user reads in LOCAL_POSITION_NED and writes in a waypoint file; altitude is given
up (``altitude_m = -down``) because that is how people say it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True, slots=True)
class Target:
    """Where the vehicle should be at one instant."""

    north_m: float
    east_m: float
    altitude_m: float
    """Height above the local origin (up), m."""
    yaw_rad: float
    """Heading, NED: 0 north, positive clockwise seen from above."""
    hold_position: bool = True
    """False: no x/y loop, level attitude only (the paper regulates z, phi, theta, psi)."""
    land: bool = False
    """The target is the ground: descend and, once down, hand the vehicle to AUTO.LAND."""


@dataclass(frozen=True, slots=True)
class Waypoint:
    """One leg of a waypoint scenario: fly to the point, then hold it for ``hold_s``."""

    north_m: float
    east_m: float
    altitude_m: float
    yaw_deg: float = 0.0
    hold_s: float = 5.0

    def __post_init__(self) -> None:
        values = (self.north_m, self.east_m, self.altitude_m, self.yaw_deg, self.hold_s)
        if not all(math.isfinite(v) for v in values):
            raise ValueError("waypoint values must be finite numbers")
        if self.altitude_m < 0.0 or self.hold_s <= 0.0:
            raise ValueError("waypoint altitude must be >= 0 m and hold_s > 0 s")


@dataclass(frozen=True, slots=True)
class Scenario:
    """A named sequence of targets; ``target(t)`` for 0 <= t <= ``duration_s``."""

    name: str
    legs: tuple[tuple[float, Target], ...]
    """(start time s, target) pairs, start times increasing from 0."""
    duration_s: float

    def target(self, t_s: float) -> Target:
        current = self.legs[0][1]
        for start_s, target in self.legs:
            if t_s < start_s:
                break
            current = target
        return current


def paper(duration_s: float = 200.0) -> Scenario:
    """The paper's regulation task: from z = 6 m (eq. 3.17) to z = 0, which is the ground,
    with every angle regulated to 0 and no x/y loop (the paper has none)."""
    ground = Target(0.0, 0.0, 0.0, 0.0, hold_position=False, land=True)
    return Scenario("paper", ((0.0, ground),), duration_s)


def hover(altitude_m: float = 2.5, duration_s: float = 30.0) -> Scenario:
    """Take the vehicle to ``altitude_m`` above the origin and hold it there."""
    return Scenario("hover", ((0.0, Target(0.0, 0.0, altitude_m, 0.0)),), duration_s)


def step(duration_s: float = 40.0) -> Scenario:
    """Altitude step 2.5 -> 4 m at 10 s, yaw step 0 -> 45 deg at 20 s, both back at 30 s."""
    yaw = math.radians(45.0)
    legs = (
        (0.0, Target(0.0, 0.0, 2.5, 0.0)),
        (10.0, Target(0.0, 0.0, 4.0, 0.0)),
        (20.0, Target(0.0, 0.0, 4.0, yaw)),
        (30.0, Target(0.0, 0.0, 2.5, 0.0)),
    )
    return Scenario("step", legs, duration_s)


def waypoints(points: Sequence[Waypoint], transit_s: float = 8.0) -> Scenario:
    """Fly to each waypoint in turn, allowing ``transit_s`` to get there, then hold."""
    if not points:
        raise ValueError("a waypoint scenario needs at least one waypoint")
    legs, t = [], 0.0
    for wp in points:
        legs.append((t, Target(wp.north_m, wp.east_m, wp.altitude_m, math.radians(wp.yaw_deg))))
        t += transit_s + wp.hold_s
    return Scenario("waypoints", tuple(legs), t)


def load_waypoints(path: Path) -> list[Waypoint]:
    """Read a JSON list of ``{"north_m", "east_m", "altitude_m", "yaw_deg", "hold_s"}``.

    Raises ValueError with one line that names the file and what is wrong with it.
    """
    try:
        raw = json.loads(path.read_text())
    except OSError as exc:
        raise ValueError(f"cannot read waypoint file {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(raw, list):
        raise ValueError(f"{path}: expected a JSON list of waypoints")
    points = []
    for i, item in enumerate(raw):
        try:
            points.append(Waypoint(**item))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: waypoint {i}: {exc}") from None
    return points
