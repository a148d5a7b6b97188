"""The GCS map (pure rendering), the per-vehicle navigation state and the fleet rows.

Expected positions on the map come from the geometry of the screen, worked out here:
at 1 m per column a row spans 2 m (cells are twice as tall as wide), so a point 10 m
north is 5 rows above the centre and one 10 m east is 10 columns right of it.
"""

from __future__ import annotations

import math

from gcs_frames import _codec, _heartbeat, _wire

from gcs.model import Fleet
from gcs.widgets.fleet import fleet_row, vehicle_warnings
from gcs.widgets.map import MapVehicle, MapWaypoint, fit_zoom, render_map
from quadlink.mavlink.dialect import mavlink2

LAT0, LON0 = 47.3977420, 8.5455940
R_EARTH_M = 6378137.0  # WGS-84 semi-major axis


def offset(north_m: float, east_m: float) -> tuple[float, float]:
    """A point ``north_m``/``east_m`` from (LAT0, LON0) on the local sphere."""
    return (LAT0 + math.degrees(north_m / R_EARTH_M),
            LON0 + math.degrees(east_m / (R_EARTH_M * math.cos(math.radians(LAT0)))))  # fmt: skip


def test_waypoints_home_and_vehicles_land_where_the_metres_say() -> None:
    width, height = 41, 22  # 21 map rows (centre row 10, column 20) + the scale bar
    north10 = offset(10.0, 0.0)
    east10 = offset(0.0, 10.0)
    sw = offset(-6.0, -6.0)
    text = render_map(
        width, height, (LAT0, LON0), 1.0,
        home=offset(0.0, -4.0),
        waypoints=[MapWaypoint(1, *north10), MapWaypoint(2, *east10, state="current")],
        vehicles=[MapVehicle(1, LAT0, LON0, 90.0, shown=True), MapVehicle(7, *sw, 225.0)],
    )  # fmt: skip
    rows = text.plain.split("\n")
    assert len(rows) == height and all(len(r) == width for r in rows[:-1])
    assert rows[10][20] == "→" and rows[10][21] == "1"  # the shown vehicle, heading east
    assert rows[5][20] == "1"  # waypoint 1: 10 m north = 5 rows up
    assert rows[10][30] == "2"  # waypoint 2: 10 m east = 10 columns right
    assert rows[10][16] == "H"  # home 4 m west
    assert rows[13][14] == "↙" and rows[13][15:16] == "7"  # 6 m south = 3 rows, 6 m west
    assert "∙" in rows[7]  # the leg from 1 to 2 runs between them
    # the scale bar: a fifth of 41 columns is 8 m at 1 m/column; the nicest below is 5 m
    assert rows[-1].startswith("├───┤ 5 m")


def test_off_screen_points_are_left_out_and_fit_finds_the_closest_zoom() -> None:
    far = offset(0.0, 300.0)
    text = render_map(41, 22, (LAT0, LON0), 1.0, waypoints=[MapWaypoint(3, *far)])
    assert "3" not in "".join(text.plain.split("\n")[:-1])
    # 300 m east must fit in the 40 - 2 columns right of the centre: 300 / 38 = 7.9 m per
    # column, so the first step at least that: 10 m (index 5 of the zoom table)
    assert fit_zoom(80, 20, (LAT0, LON0), [far]) == 5
    assert fit_zoom(80, 20, (LAT0, LON0), [(LAT0, LON0)]) == 0


def _position(mav, north_m: float, east_m: float, t_ms: int):  # type: ignore[no-untyped-def]
    lat, lon = offset(north_m, east_m)
    return _wire(mav, mav.global_position_int_encode(t_ms, round(lat * 1e7), round(lon * 1e7),
                                                     488_000, 0, 0, 0, 0, 0xFFFF))  # fmt: skip


def test_track_home_and_mission_progress_per_vehicle() -> None:
    fleet = Fleet()
    mav = _codec(3)
    fleet.apply(_heartbeat(mav), 0.0)
    for i in range(11):  # 0.3 m steps north: a point each 0.5 m moved, i.e. every 2nd
        fleet.apply(_position(mav, 0.3 * i, 0.0, i), 0.1 * i)
    nav = fleet.by_sysid[3].nav
    assert len(nav.track) == 6  # 0, 0.6, 1.2, 1.8, 2.4, 3.0 m
    home = _wire(mav, mav.home_position_encode(round(LAT0 * 1e7), round(LON0 * 1e7), 488_000,
                                               0, 0, 0, [1, 0, 0, 0], 0, 0, 0))  # fmt: skip
    fleet.apply(home, 1.2)
    assert nav.home == (LAT0, LON0, 488.0)
    version = nav.mission_version
    fleet.apply(_wire(mav, mav.mission_current_encode(2, 5, mavlink2.MISSION_STATE_ACTIVE)), 1.4)
    fleet.apply(_wire(mav, mav.mission_item_reached_encode(1)), 1.5)
    assert (nav.progress.current_seq, nav.progress.total) == (2, 5)
    assert [nav.progress.item_state(s) for s in (1, 2, 3)] == ["reached", "current", "pending"]
    assert nav.mission_version > version
    # another vehicle's messages do not touch this one
    other = _codec(4)
    fleet.apply(_heartbeat(other), 1.6)
    fleet.apply(_position(other, 50.0, 0.0, 0), 1.6)
    assert len(nav.track) == 6 and len(fleet.by_sysid[4].nav.track) == 1


def test_fleet_row_and_warnings() -> None:
    fleet = Fleet()
    mav = _codec(9)
    fleet.apply(_heartbeat(mav, armed=True), 0.0)
    vehicle = fleet.by_sysid[9]
    status = mav.sys_status_encode(0, 0, 0, 500, 14_800, 1200, 15, 0, 0, 0, 0, 0, 0)
    fleet.apply(_wire(mav, status), 0.5)
    fleet.apply(_wire(mav, mav.statustext_encode(mavlink2.MAV_SEVERITY_WARNING,
                                                 b"Preflight Fail: low battery")), 1.0)  # fmt: skip
    fleet.apply(_wire(mav, mav.statustext_encode(mavlink2.MAV_SEVERITY_INFO, b"all fine")), 1.1)
    row = fleet_row(vehicle, 1.5, shown=True)
    assert row[:4] == ("▶", "9", "POSCTL", "ARMED")
    assert row[5] == "15% 14.8V" and row[6] == "0.4s"  # SYS_STATUS: mV, percent
    assert vehicle_warnings(vehicle, 1.5) == ["battery 15 %", "Preflight Fail: low battery"]
    # ten seconds on, the warning has cleared; past 3.5 s without heartbeat the link is lost
    assert vehicle_warnings(vehicle, 11.2) == ["LINK LOST", "battery 15 %"]
