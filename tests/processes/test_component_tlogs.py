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


def _sources(path: Path) -> tuple[set[int], list[float]]:
    """The system ids that sent HEARTBEATs into a log, and the log's stamps."""
    log = mavutil.mavlink_connection(str(path), dialect="common")
    systems: set[int] = set()
    stamps: list[float] = []
    while (msg := log.recv_match()) is not None:
        stamps.append(msg._timestamp)
        if msg.get_type() == "HEARTBEAT":
            systems.add(msg.get_srcSystem())
    return systems, stamps


def test_a_fleet_records_one_tlog_per_vehicle_on_its_clock(tmp_path: Path) -> None:
    folder = tmp_path / "fleet"
    gcs, api = free_udp_port(), free_udp_port()
    sitl = start_sitl(["--count", "3", "--gcs", f"127.0.0.1:{gcs}", "--gcs-local-port", "0",
                       "--api", f"127.0.0.1:{api}", "--api-local-port", "0",
                       "--duration", "3", "--speedup", "4", "--tlog", str(folder)])  # fmt: skip
    sitl.proc.wait(timeout=120)
    assert sitl.proc.returncode == 0, sitl.proc.stderr.read() if sitl.proc.stderr else ""
    # One file per PX4 instance, named by instance and system id (ids 1..3 by default).
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["instance0-sysid1.tlog", "instance1-sysid2.tlog", "instance2-sysid3.tlog"]
    for instance in range(3):
        systems, stamps = _sources(folder / f"instance{instance}-sysid{instance + 1}.tlog")
        assert systems == {instance + 1}  # each vehicle's own frames only
        # Stamped on the vehicle's clock: 3 simulated seconds whatever the wall took.
        assert 2.0 < stamps[-1] - stamps[0] <= 3.0 + 1e-3, (stamps[0], stamps[-1])


def test_a_fleet_refuses_a_tlog_file_in_one_line(tmp_path: Path) -> None:
    file = tmp_path / "one.tlog"
    file.write_bytes(b"")
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "sitl", "--count", "2",
                           "--tlog", str(file)], cwd=REPO, capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert proc.returncode == 2 and "folder" in proc.stderr and "Traceback" not in proc.stderr
    assert file.read_bytes() == b""  # nothing lost
