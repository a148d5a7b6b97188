"""The demo's mission flight: a 10 m square flown in AUTO.MISSION by the vehicle itself.

A second ``quadlink sitl`` (free-running, faster than real time: a vehicle flying its own
mission sends no setpoints, so lockstep would stand still) gets a QGC ``.plan`` through
``quadlink mission upload`` and flies it after ``quadlink mission start --wait``, as a
user would with QGroundControl's Plan view. Its telemetry goes to its own ``.tlog``; the
track is plotted north/east with the waypoints, and the judge checks that the track
passed each waypoint within the acceptance radius the plan asks for.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from quadlink.geo import latlon_to_ned_m, ned_to_latlon_deg
from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mission.files import write_plan
from quadlink.mission.items import HomePosition, MissionItem, MissionPlan

#: PX4 SITL's default home (Zurich), where ``quadlink sitl`` starts: the plan's home.
HOME = HomePosition(47.397742, 8.545594, 488.0)
#: The square's side and the flight altitude above home, m.
SIDE_M = 10.0
ALTITUDE_M = 5.0
#: Acceptance radius of each waypoint (NAV_WAYPOINT param2), m: tighter than PX4's
#: NAV_ACC_RAD default of 10 m, which would count a 10 m square's corners reached early.
ACCEPT_RADIUS_M = 1.0
#: The simulated vehicle's speed-up for this flight (free-running; the bench measures
#: 100x and more, so 20x leaves room on a loaded machine).
SPEEDUP = 20


def square_plan() -> MissionPlan:
    """Take off over home, fly a SIDE_M square's corners, land at home."""
    corners = [(SIDE_M, 0.0), (SIDE_M, SIDE_M), (0.0, SIDE_M)]
    items = [MissionItem.from_params(0, M.MAV_CMD_NAV_TAKEOFF,
                                     (0, 0, 0, math.nan, HOME.lat_deg, HOME.lon_deg, ALTITUDE_M))]
    for north, east in corners:
        lat, lon = ned_to_latlon_deg(north, east, HOME.lat_deg, HOME.lon_deg)
        items.append(MissionItem.from_params(len(items), M.MAV_CMD_NAV_WAYPOINT,
                                             (0, ACCEPT_RADIUS_M, 0, math.nan, lat, lon,
                                              ALTITUDE_M)))  # fmt: skip
    items.append(MissionItem.from_params(len(items), M.MAV_CMD_NAV_LAND,
                                         (0, 0, 0, math.nan, HOME.lat_deg, HOME.lon_deg, 0)))
    return MissionPlan(tuple(items), HOME)


def write_square_plan(path: Path) -> MissionPlan:
    plan = square_plan()
    write_plan(path, plan)
    return plan


def waypoints_ned(plan: MissionPlan) -> list[tuple[int, float, float]]:
    """(seq, north, east) of each positional item, metres from the plan's home."""
    home = plan.home or HOME
    return [(item.seq, *latlon_to_ned_m(item.lat_deg, item.lon_deg, home.lat_deg, home.lon_deg))
            for item in plan.items if item.command == M.MAV_CMD_NAV_WAYPOINT]  # fmt: skip


def track_ned(records: Sequence[Any]) -> list[tuple[float, float]]:
    """(north, east) of every LOCAL_POSITION_NED in the log (the vehicle's home is its
    local origin, as PX4's)."""
    return [(r.msg.x, r.msg.y) for r in records if r.msg.get_type() == "LOCAL_POSITION_NED"]


def closest_approach_m(track: Sequence[tuple[float, float]],
                       waypoints: Sequence[tuple[int, float, float]]) -> dict[int, float]:
    """For each waypoint, how close the track came to it (m); inf with no track."""
    return {seq: min((math.hypot(n - wn, e - we) for n, e in track), default=math.inf)
            for seq, wn, we in waypoints}  # fmt: skip


def write_track_plot(records: Sequence[Any], plan: MissionPlan, path: Path) -> Path:
    """North/east track with the numbered waypoints, as ``mission_track.png``."""
    from quadlink.plotting import pyplot

    plt = pyplot()
    track = track_ned(records)
    fig, ax = plt.subplots(figsize=(4.6, 4.6), dpi=110)
    if track:
        ax.plot([e for _, e in track], [n for n, _ in track], "-", linewidth=0.9,
                label="track (LOCAL_POSITION_NED)")  # fmt: skip
    for seq, north, east in waypoints_ned(plan):
        ax.add_patch(plt.Circle((east, north), ACCEPT_RADIUS_M, fill=False, linestyle="--",
                                linewidth=0.6))  # fmt: skip
        ax.plot([east], [north], "o", markersize=4, color="C1")
        ax.annotate(str(seq), (east, north), textcoords="offset points", xytext=(5, 5),
                    fontsize=8)  # fmt: skip
    ax.plot([0.0], [0.0], "^", color="C2", label="home")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=6, loc="lower right")
    ax.set_title("Mission (AUTO.MISSION): track and waypoints", loc="left", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
