"""Every component can record its link as a standard .tlog (``--tlog``): SITL, offboard, bridge."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import subprocess  # noqa: E402
import sys  # noqa: E402
from collections import Counter  # noqa: E402
from pathlib import Path  # noqa: E402

from pymavlink import mavutil  # noqa: E402
from sitl_harness import REPO, free_udp_port, start_sitl  # noqa: E402
from test_bridge_process import Samples, open_peer, sitl_for, start_bridge  # noqa: E402


def _read(path: Path) -> tuple[Counter[str], list[float]]:
    """Message counts by type and the stamps, read back the way mavlogdump does."""
    log = mavutil.mavlink_connection(str(path), dialect="common")
    kinds: Counter[str] = Counter()
    stamps: list[float] = []
    while (msg := log.recv_match()) is not None:
        kinds[msg.get_type()] += 1
        stamps.append(msg._timestamp)
    return kinds, stamps


def test_sitl_and_offboard_record_both_directions(tmp_path: Path) -> None:
    api = free_udp_port()
    sitl_log, offboard_log = tmp_path / "sitl.tlog", tmp_path / "offboard.tlog"
    sitl = start_sitl(["--api", f"127.0.0.1:{api}", "--gcs", "none", "--api-local-port", "0",
                       "--bind", "127.0.0.1", "--lockstep", "--tlog", str(sitl_log)])  # fmt: skip
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "quadlink.cli", "offboard", "--url", f"udpin:127.0.0.1:{api}",
             "--scenario", "hover", "--duration", "5", "--lockstep", "--rate", "250",
             "--tlog", str(offboard_log)],
            cwd=REPO, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    finally:
        sitl.stop()
    for path in (sitl_log, offboard_log):
        kinds, stamps = _read(path)
        # Telemetry from the vehicle and setpoints/commands from the controller: both ways.
        assert kinds["ATTITUDE"] > 1000 and kinds["SET_ATTITUDE_TARGET"] > 1000, (path, kinds)
        assert kinds["COMMAND_LONG"] >= 2 and kinds["COMMAND_ACK"] >= 2, (path, kinds)
    # The SITL stamps on its own clock: a lockstep flight of ~7 s simulated spans ~7 s.
    _, stamps = _read(sitl_log)
    assert stamps == sorted(stamps)
    assert 5.0 < stamps[-1] - stamps[0] < 15.0


def test_bridge_records_the_mavlink_side(tmp_path: Path) -> None:
    log = tmp_path / "bridge.tlog"
    bridge = start_bridge("--tlog", str(log))
    vehicle = sitl_for(bridge)
    session = open_peer(bridge.endpoint)
    try:
        attitudes = Samples(session, "mavlink/1/1/ATTITUDE")
        Samples(session, "mavlink/1/1/HEARTBEAT").wait(lambda s: True, 15.0, "a heartbeat")
        # The bridge is on the GCS link: ATTITUDE at PX4 NORMAL's 15 Hz (docs/sitl.md).
        seen = iter(range(1, 31))
        attitudes.wait(lambda s: next(seen, 30) >= 30, 15.0, "30 ATTITUDE")
    finally:
        session.close()
        vehicle.stop()
        code, err = bridge.stop()
    assert code == 0, err
    kinds, _ = _read(log)
    assert kinds["HEARTBEAT"] >= 1 and kinds["ATTITUDE"] > 10


def test_unwritable_tlog_is_one_line() -> None:
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "offboard", "--url",
                           "udpin:127.0.0.1:9", "--tlog", "/nonexistent/dir/x.tlog"],
                          cwd=REPO, capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 2 and "cannot write" in proc.stderr
    assert "Traceback" not in proc.stderr
