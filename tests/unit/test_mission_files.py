"""Mission files: the reference's own examples read as they say (shared/reference/
missions.md §9), our files read back equal and by pymavlink's mavwp (an independent
reader), and every bad file is one MissionFileError line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mission.files import (
    MissionFileError,
    format_plan,
    format_waypoints,
    parse_mission,
    read_mission,
    write_mission,
)
from quadlink.mission.items import HomePosition, MissionItem, MissionPlan, renumber

# §9's WPL block (TAB-separated) and minimal .plan, verbatim.
REFERENCE_WPL = (
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t47.397742\t8.545594\t488.000000\t1\n"
    "1\t0\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t10.000000\t1\n"
    "2\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t47.398719\t8.545498\t10.000000\t1\n"
)
REFERENCE_PLAN = """{"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
 "geoFence": {"version": 2, "circles": [], "polygons": []},
 "rallyPoints": {"version": 2, "points": []},
 "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15, "hoverSpeed": 5,
   "globalPlanAltitudeMode": 1, "plannedHomePosition": [47.3977419, 8.545594, 488.0],
   "items": [
    {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true, "doJumpId": 1,
     "params": [0, 0, 0, null, 47.3987182, 8.5454979, 10]},
    {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true, "doJumpId": 2,
     "params": [0, 0, 0, null, 47.3987009, 8.5449242, 10]}]}}"""


def test_reference_wpl_line_0_is_home_and_items_start_at_0() -> None:
    plan = parse_mission(REFERENCE_WPL)
    assert plan.home == HomePosition(47.397742, 8.545594, 488.0)
    takeoff, waypoint = plan.items
    assert (takeoff.seq, takeoff.frame, takeoff.command, takeoff.z) == (0, 3, 22, 10.0)
    assert takeoff.current == 1
    assert (waypoint.seq, waypoint.command, waypoint.x, waypoint.y) == (1, 16, 473987190, 85454980)


def test_reference_plan() -> None:
    plan = parse_mission(REFERENCE_PLAN)
    assert plan.home == HomePosition(47.3977419, 8.545594, 488.0)
    a, b = plan.items
    assert (a.frame, a.command, a.x, a.y, a.z) == (3, 16, 473987182, 85454979, 10.0)
    assert math.isnan(a.param4)  # null -> NaN (MAVSDK's import does the same)
    assert (b.seq, b.x, b.y) == (1, 473987009, 85449242)


def _plan() -> MissionPlan:
    items = renumber([
        MissionItem.from_params(0, M.MAV_CMD_NAV_TAKEOFF,
                                [0, 0, 0, math.nan, 47.3977419, 8.545594, 10]),
        MissionItem.from_params(0, M.MAV_CMD_NAV_WAYPOINT,
                                [2, 1.5, 0, 90, 47.3987182, 8.5454979, 12.5]),
        MissionItem.from_params(0, M.MAV_CMD_DO_CHANGE_SPEED, [1, 3, -1, 0, 0, 0, 0], frame=2),
        MissionItem.from_params(0, M.MAV_CMD_NAV_LOITER_TIME, [5, 0, 0, 0, 47.3987, 8.5449, 12.5]),
        MissionItem.from_params(0, M.MAV_CMD_DO_JUMP, [1, 2, 0, 0, 0, 0, 0], frame=2),
        MissionItem.from_params(0, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, [0] * 7, frame=2),
    ])  # fmt: skip
    return MissionPlan(items, HomePosition(47.3977419, 8.545594, 488.0))


@pytest.mark.parametrize("suffix", [".plan", ".waypoints"])
def test_round_trip(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"m{suffix}"
    write_mission(path, _plan())
    assert read_mission(path) == _plan()


def test_plan_do_jump_uses_do_jump_ids() -> None:
    doc = json.loads(format_plan(_plan()))
    jump = doc["mission"]["items"][4]
    assert jump["command"] == M.MAV_CMD_DO_JUMP and jump["params"][0] == 2  # doJumpId of seq 1
    assert doc["mission"]["items"][1]["doJumpId"] == 2
    # MAVSDK's import fails without these two objects (§9).
    assert doc["geoFence"] == {"version": 2, "circles": [], "polygons": []}
    assert doc["rallyPoints"] == {"version": 2, "points": []}


def test_our_wpl_reads_in_pymavlink_mavwp_with_home_at_0(tmp_path: Path) -> None:
    from pymavlink import mavwp

    path = tmp_path / "m.waypoints"
    write_mission(path, _plan())
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == 7
    home, takeoff, waypoint = loader.wp(0), loader.wp(1), loader.wp(2)
    assert (home.x, home.y, home.z, home.frame) == pytest.approx((47.3977419, 8.545594, 488.0, 0))
    assert (takeoff.command, takeoff.z) == (M.MAV_CMD_NAV_TAKEOFF, 10.0)
    assert (waypoint.param1, waypoint.param2, waypoint.param4) == (2, 1.5, 90)
    assert (waypoint.x, waypoint.y) == pytest.approx((47.3987182, 8.5454979), abs=1e-9)
    assert loader.wp(5).param1 == 2  # DO_JUMP to seq 1 is seq 2 with home at 0 (ArduPilot)


BAD = {
    "header": "QGC WPL 100\n",
    "columns": "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t488\n",
    "number": "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tabc\t8\t488\t1\n",
    "seq": "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t488\t1\n"
           "2\t0\t3\t16\t0\t0\t0\t0\t47\t8\t10\t1\n",
    "latitude": "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t95\t8\t488\t1\n",
    "json": '{"fileType": "Plan", ',
    "filetype": '{"fileType": "Fence", "version": 1}',
    "complex": REFERENCE_PLAN.replace('"SimpleItem"', '"ComplexItem"', 1),
    "params": REFERENCE_PLAN.replace("[0, 0, 0, null, 47.3987182, 8.5454979, 10]", "[0, 0]"),
    "jump": REFERENCE_PLAN.replace('"command": 16, "frame": 3', '"command": 177, "frame": 2', 1)
    .replace("[0, 0, 0, null, 47.3987182, 8.5454979, 10]", "[9, 1, 0, 0, 0, 0, 0]"),
    "neither": "hello\n",
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_files_are_one_line(tmp_path: Path, name: str) -> None:
    path = tmp_path / f"{name}.txt"
    path.write_text(BAD[name])
    with pytest.raises(MissionFileError) as info:
        read_mission(path)
    text = str(info.value)
    assert "\n" not in text and str(path) in text


def test_missing_file_and_bad_suffix(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError, match="cannot read"):
        read_mission(tmp_path / "nope.plan")
    with pytest.raises(MissionFileError, match="name it"):
        write_mission(tmp_path / "m.json", _plan())


def test_wpl_columns_are_tabs_and_degrees() -> None:
    lines = format_waypoints(_plan()).splitlines()
    assert lines[0] == "QGC WPL 110"
    cols = lines[2].split("\t")
    assert len(cols) == 12 and cols[3] == "22" and float(cols[8]) == 47.3977419


def test_the_example_files_are_the_same_flyable_mission() -> None:
    from sitl.autopilot.mission_executor import PX4_EXECUTION, MissionExecutor

    docs = Path(__file__).resolve().parents[2] / "docs" / "examples"
    plan, wpl = read_mission(docs / "square.plan"), read_mission(docs / "square.waypoints")
    assert plan == wpl
    assert [i.command for i in plan.items] == [M.MAV_CMD_NAV_TAKEOFF, *[M.MAV_CMD_NAV_WAYPOINT] * 3,
                                               M.MAV_CMD_NAV_LAND]  # fmt: skip
    assert MissionExecutor(PX4_EXECUTION).feasibility(plan.items, 0, landed=True) is None
