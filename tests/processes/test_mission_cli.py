"""``quadlink mission`` against a real ``quadlink sitl``: upload, download and clear, clean
and through ``quadlink lossy`` at 20 % loss each way; bad input is one line, exit 2."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from sitl_harness import REPO, free_udp_port, start_lossy, start_sitl

from quadlink.geo import ned_to_latlon_deg
from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mission.files import read_mission, write_mission
from quadlink.mission.items import HomePosition, MissionItem, MissionPlan, renumber

pytestmark = pytest.mark.timeout(240)
HOME = (47.397742, 8.545594, 488.0)


def plan(n: int) -> MissionPlan:
    """Takeoff, n - 2 waypoints, land; values float32 holds exactly (MISSION_ITEM_INT)."""
    items = [MissionItem.from_params(0, M.MAV_CMD_NAV_TAKEOFF,
                                     [0, 0, 0, math.nan, HOME[0], HOME[1], 5])]  # fmt: skip
    for i in range(n - 2):
        lat, lon = ned_to_latlon_deg(10.0 * (i % 7), 10.0 * (i // 7), HOME[0], HOME[1])
        items.append(MissionItem.from_params(0, M.MAV_CMD_NAV_WAYPOINT,
                                             [0.5, 1.0, 0, math.nan, lat, lon, 5 + 0.25 * (i % 4)]))
    items.append(MissionItem.from_params(0, M.MAV_CMD_NAV_LAND,
                                         [0, 0, 0, math.nan, HOME[0], HOME[1], 0]))  # fmt: skip
    return MissionPlan(renumber(items), HomePosition(*HOME))


def mission(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "quadlink.cli", "mission", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout_s)  # fmt: skip


@pytest.mark.parametrize("drop", [0.0, 0.2])
def test_upload_download_clear(tmp_path: Path, drop: float) -> None:
    cli_port, listen = free_udp_port(), free_udp_port()
    proxy = start_lossy(["--listen", f"127.0.0.1:{listen}", "--to", f"127.0.0.1:{cli_port}",
                         "--drop", str(drop), "--seed", "7"])  # fmt: skip
    sitl = start_sitl(["--gcs", f"127.0.0.1:{listen}", "--gcs-local-port", "0", "--api", "none",
                       "--bind", "127.0.0.1"])  # fmt: skip
    url = f"udpin:127.0.0.1:{cli_port}"
    try:
        sent = plan(12)
        write_mission(tmp_path / "m.plan", sent)
        up = mission("upload", str(tmp_path / "m.plan"), "--url", url)
        assert up.returncode == 0, up.stderr
        assert up.stdout.startswith("uploaded 12 items")
        down = mission("download", str(tmp_path / "back.waypoints"), "--url", url)
        assert down.returncode == 0, down.stderr
        back = read_mission(tmp_path / "back.waypoints")
        assert back.items == sent.items
        assert back.home == pytest.approx(HomePosition(*HOME))  # the vehicle's HOME_POSITION
        clear = mission("clear", "--url", url)
        assert clear.returncode == 0, clear.stderr
        empty = mission("download", str(tmp_path / "empty.plan"), "--url", url)
        assert empty.returncode == 0 and read_mission(tmp_path / "empty.plan").items == ()
        if drop:
            assert "re-sent)" in up.stdout and " 0 re-sent" not in up.stdout + down.stdout
    finally:
        sitl.stop()
        stats = proxy.stop()
    if drop:
        assert "dropped" in stats or "drop" in stats


def test_bad_input_is_one_line_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.plan"
    bad.write_text('{"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": '
                   '[{"type": "ComplexItem"}]}}')  # fmt: skip
    for args in (["upload", str(bad)], ["upload", str(tmp_path / "missing.plan")],
                 ["download", str(tmp_path / "x.json")], ["upload"],
                 ["clear", "--url", "nonsense"]):  # fmt: skip
        result = mission(*args, timeout_s=30)
        assert result.returncode == 2, (args, result.stderr)
        assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
        assert result.stderr.startswith("quadlink mission: ")


def test_start_wait_follows_the_mission_to_complete(tmp_path: Path) -> None:
    cli_port = free_udp_port()
    sitl = start_sitl(["--gcs", f"127.0.0.1:{cli_port}", "--gcs-local-port", "0", "--api", "none",
                       "--bind", "127.0.0.1", "--speedup", "2"])  # fmt: skip
    url = f"udpin:127.0.0.1:{cli_port}"
    try:
        refused = mission("start", "--url", url)  # no mission yet
        assert refused.returncode == 1 and "MISSION_START refused: DENIED" in refused.stderr
        write_mission(tmp_path / "short.plan", plan(3))
        assert mission("upload", str(tmp_path / "short.plan"), "--url", url).returncode == 0
        run = mission("start", "--wait", "--url", url, "--wait-timeout", "100")
        assert run.returncode == 0, run.stderr
        lines = run.stdout.splitlines()
        assert lines[0] == "mission started on vehicle 1"
        assert lines[-1] == "item 2 of 3: complete"  # the landing item, MISSION_STATE COMPLETE
    finally:
        sitl.stop()
