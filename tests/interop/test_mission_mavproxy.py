"""Interoperability: MAVProxy's ``wp`` module against ``quadlink sitl`` (PX4 flavour).

``wp load FILE`` (one MISSION_COUNT, MISSION_ITEM_INT with the file's frames, the home row
uploaded as seq 0 as MAVProxy does), ``wp list`` (pipelined MISSION_REQUEST_INTs, no
final ACK: the vehicle must serve any order, §3 of shared/reference/missions.md) saving
the list, and ``wp clear``. Flying the file with ``mode AUTO`` needs the ArduPilot flavour
(ArduCopter's mode numbers), which is not built yet.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from interop_peers import require
from sitl_harness import free_udp_port, start_sitl
from test_sitl_mavproxy import mavproxy

from quadlink.geo import ned_to_latlon_deg
from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mission.files import read_mission, write_waypoints
from quadlink.mission.items import HomePosition, MissionItem, MissionPlan, renumber

require("MAVProxy", "pip install --no-deps MAVProxy==1.8.75")
require("serial", "pip install pyserial (MAVProxy's one runtime need besides pymavlink)")

pytestmark = pytest.mark.timeout(300)
HOME = (47.397742, 8.545594, 488.0)


def plan() -> MissionPlan:
    items = [MissionItem.from_params(0, M.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, 0, HOME[0], HOME[1], 5],
                                     frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT)]  # fmt: skip
    for north, east in ((10, 0), (10, 10), (0, 10)):
        lat, lon = ned_to_latlon_deg(north, east, HOME[0], HOME[1])
        items.append(MissionItem.from_params(0, M.MAV_CMD_NAV_WAYPOINT, [0, 1, 0, 0, lat, lon, 5],
                                             frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT))
    items.append(MissionItem.from_params(0, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, [0] * 7,
                                         frame=M.MAV_FRAME_MISSION))  # fmt: skip
    return MissionPlan(renumber(items), HomePosition(*HOME))


def test_mavproxy_wp_load_list_clear(tmp_path: Path) -> None:
    path = tmp_path / "square.waypoints"
    write_waypoints(path, plan())
    port = free_udp_port()
    sitl = start_sitl(["--gcs", f"127.0.0.1:{port}", "--gcs-local-port", "0", "--api", "none"])
    try:
        with mavproxy(f"udpin:127.0.0.1:{port}", tmp_path) as mp:
            mp.expect("Detected vehicle 1:1")
            mp.send(f"wp load {path}")
            mp.expect_all(["Loaded 6 waypoints", "Sent all 6 waypoints"], 60)
            mp.expect("TYPE_MISSION: ACCEPTED", 30)
            mp.send(f"wp save {tmp_path / 'back.waypoints'}")  # the local copy, for comparison
            mp.send("wp list")
            mp.expect("Saved 6 waypoints", 60)
            saved = sorted(tmp_path.rglob("way.txt"))
            assert saved, "MAVProxy saved no way.txt"
            back = read_mission(saved[-1])
            sent = read_mission(path)
            # PX4 returns frames 0/3 as 5/6 (its INT mode, §3); everything else as sent, but
            # MAVProxy writes degrees with 6 decimals (pymavlink's %f): 5 x 1e-7 deg of rounding.
            assert [(i.command, i.z) for i in back.items] == [(i.command, i.z) for i in sent.items]
            for got, want in zip(back.items, sent.items, strict=True):
                assert abs(got.x - want.x) <= 5 and abs(got.y - want.y) <= 5
            assert back.home is not None and math.isclose(back.home.alt_m, HOME[2])
            assert {i.frame for i in back.items} == {M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                     M.MAV_FRAME_MISSION}  # fmt: skip
            mp.send("wp clear")
            mp.send("wp list")
            mp.expect("Requesting 0 waypoints", 30)
    finally:
        sitl.kill()
