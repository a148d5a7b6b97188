"""Interoperability: MAVProxy flies a mission on ``quadlink sitl --autopilot ardupilot``
as ArduPilot users do: ``wp load`` (home as item 0, ArduPilot's convention), ``arm
throttle`` in GUIDED, ``mode AUTO``; the vehicle takes off, flies every waypoint
(MAVProxy follows MISSION_CURRENT), returns, lands and disarms (ArduCopter disarms at the
end of a mission on the ground).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from interop_peers import require
from sitl_harness import start_sitl
from test_mission_mavproxy import HOME, plan
from test_sitl_mavproxy import Console, mavproxy

from quadlink.mission.files import write_waypoints

require("MAVProxy", "pip install --no-deps MAVProxy==1.8.75")

pytestmark = pytest.mark.timeout(300)


#: ``wp load`` attempts: ArduCopter cancels an upload whose next item is late (its
#: MISSION_ACK OPERATION_CANCELLED, "Mission upload timeout", on the vehicle's clock; here
#: 2x wall), and MAVProxy does not start again by itself: a user loads again.
UPLOAD_ATTEMPTS = 3


def upload(mp: Console, path: Path) -> None:
    """``wp load`` until the vehicle accepts the whole mission (again only after the
    vehicle said it cancelled a late upload)."""
    for attempt in range(1, UPLOAD_ATTEMPTS + 1):
        mp.send(f"wp load {path}")
        mp.expect("Loaded 6 waypoints", 60)
        try:
            mp.expect_all(["Sent all 6 waypoints", "TYPE_MISSION: ACCEPTED"], 60)
            return
        except AssertionError:
            if "Mission upload timeout" not in mp.text or attempt == UPLOAD_ATTEMPTS:
                raise
            mp.text = ""  # what the cancelled upload printed is not the next one's


def test_mavproxy_wp_load_and_mode_auto_fly_the_mission(tmp_path: Path) -> None:
    path = tmp_path / "square.waypoints"
    write_waypoints(path, plan())  # takeoff to 5 m, three waypoints, RTL
    sitl = start_sitl(["--autopilot", "ardupilot", "--tcp-port", "0", "--gcs", "none",
                       "--home", ",".join(str(v) for v in HOME), "--speedup", "2"])  # fmt: skip
    try:
        with mavproxy(f"tcp:127.0.0.1:{sitl.ports['serial0']}", tmp_path) as mp:
            mp.expect("Detected vehicle 1:1")
            mp.expect("STABILIZE")
            upload(mp, path)
            mp.send("mode GUIDED")
            mp.expect_all(["DO_SET_MODE: ACCEPTED", "GUIDED"])
            mp.send("arm throttle")
            mp.expect_all(["COMPONENT_ARM_DISARM: ACCEPTED", "ARMED"])
            mp.send("mode AUTO")
            mp.expect_all(["DO_SET_MODE: ACCEPTED", "AUTO"])
            # MAVProxy prints "waypoint N" as MISSION_CURRENT moves on: past the takeoff (1)
            # and the first waypoint (2), each waypoint, then the RTL item (5).
            for seq in (3, 4, 5):
                mp.expect(f"waypoint {seq}", 120)
            mp.expect_all(["Mission finished, landed", "DISARMED"], 180)  # at home, disarmed
            mp.send("status GLOBAL_POSITION_INT")
            mp.expect("relative_alt : ")
            assert abs(int(mp.text.split(",", 1)[0])) < 100  # on the ground at home, mm
    finally:
        sitl.kill()
