"""``quadlink sitl`` as a real process over loopback UDP, driven by a pymavlink client.

Each test starts its own vehicle on free ports (never 14550/14540, so a developer's
running SITL or GCS is untouched), waits for its READY line and always stops it.
Simulated time runs faster than real time; rates are measured on the vehicle's own
``time_boot_ms`` stamps, plus a wall-clock cross-check scaled by the speedup.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest
from pymavlink import mavutil
from sitl_harness import (
    REPO,
    SitlProcess,
    command,
    connect,
    free_udp_port,
    start_sitl,
    wait_for,
)

from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.codec import mavlink2 as M

pytestmark = pytest.mark.timeout(120)
SPEEDUP = 4.0


@pytest.fixture
def gcs_port() -> int:
    return free_udp_port()


@pytest.fixture
def sitl(gcs_port: int) -> Iterator[SitlProcess]:
    proc = start_sitl(["--gcs", f"127.0.0.1:{gcs_port}", "--gcs-local-port", "0",
                       "--api", "none", "--speedup", str(SPEEDUP)])  # fmt: skip
    try:
        yield proc
    finally:
        proc.kill()


def set_mode(conn, mode: modes.Px4Mode) -> int:  # noqa: ANN001
    return command(conn, M.MAV_CMD_DO_SET_MODE, 1 | 128, mode.main, mode.sub)


def test_fly_a_takeoff_hold_and_landing(sitl: SitlProcess, gcs_port: int) -> None:
    conn = connect(gcs_port)
    hb = conn.wait_heartbeat(timeout=10)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert conn.flightmode == "POSCTL" and not conn.motors_armed()
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    wait_for(conn, "HEARTBEAT", 5, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert command(conn, M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    wait_for(conn, "HEARTBEAT", 10, lambda m: m.custom_mode == modes.AUTO_LOITER.custom_mode)
    pos = wait_for(conn, "GLOBAL_POSITION_INT", 5)
    assert pos.relative_alt / 1000 == pytest.approx(2.5, abs=0.2)  # MIS_TAKEOFF_ALT
    assert set_mode(conn, modes.POSCTL) == M.MAV_RESULT_ACCEPTED
    wait_for(conn, "HEARTBEAT", 5, lambda m: m.custom_mode == modes.POSCTL.custom_mode)
    assert command(conn, M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    wait_for(conn, "EXTENDED_SYS_STATE", 5,
             lambda m: m.landed_state == M.MAV_LANDED_STATE_LANDING)  # fmt: skip
    wait_for(conn, "HEARTBEAT", 20, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    ext = wait_for(conn, "EXTENDED_SYS_STATE", 5)
    assert ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    assert wait_for(conn, "GLOBAL_POSITION_INT", 5).relative_alt == pytest.approx(0, abs=20)


def test_parameters_set_read_back_and_list(sitl: SitlProcess, gcs_port: int) -> None:
    conn = connect(gcs_port)
    conn.wait_heartbeat(timeout=10)
    conn.mav.param_set_send(1, 1, b"QL_Z_LAM", 30.0, M.MAV_PARAM_TYPE_REAL32)
    echo = wait_for(conn, "PARAM_VALUE", 5, lambda m: m.param_id == "QL_Z_LAM")
    assert echo.param_value == pytest.approx(30.0)
    conn.mav.param_request_read_send(1, 1, b"QL_Z_LAM", -1)
    back = wait_for(conn, "PARAM_VALUE", 5, lambda m: m.param_id == "QL_Z_LAM")
    assert back.param_value == pytest.approx(30.0)
    conn.mav.param_request_list_send(1, 1)
    first = wait_for(conn, "PARAM_VALUE", 5)
    seen = {first.param_index}
    while len(seen) < first.param_count:
        seen.add(wait_for(conn, "PARAM_VALUE", 5).param_index)
    assert seen == set(range(first.param_count))


@pytest.mark.parametrize("rate_hz", [200.0, 250.0])
def test_attitude_stream_holds_the_requested_rate(sitl: SitlProcess, gcs_port: int,
                                                  rate_hz: float) -> None:  # fmt: skip
    conn = connect(gcs_port)
    conn.wait_heartbeat(timeout=10)
    assert command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE,
                   1e6 / rate_hz) == M.MAV_RESULT_ACCEPTED  # fmt: skip
    wait_for(conn, "ATTITUDE", 2)
    stamps, t0 = [], time.monotonic()
    while time.monotonic() - t0 < 1.5:
        msg = conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.5)
        if msg is not None:
            stamps.append(msg.time_boot_ms)
    span_s = (stamps[-1] - stamps[0]) / 1000.0
    assert (len(stamps) - 1) / span_s == pytest.approx(rate_hz, rel=0.02)  # simulated time
    assert len(stamps) - 1 >= 0.99 * round(span_s * rate_hz)  # none lost on the way
    # (That the free-running vehicle keeps to its speed-up is a property of its clock:
    # tests/unit/test_runner_clock.py, on a clock the test moves.)


def test_bad_datagrams_are_counted_and_dropped(gcs_port: int) -> None:
    proc = start_sitl(["--gcs", f"127.0.0.1:{gcs_port}", "--gcs-local-port", "0",
                       "--api", "none", "--speedup", str(SPEEDUP), "--no-mavlink1"])  # fmt: skip
    try:
        conn = connect(gcs_port)
        conn.wait_heartbeat(timeout=10)
        vehicle = ("127.0.0.1", proc.ports["gcs"])
        tx = MavlinkCodec(255, 190)
        good = tx.encode(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        bad_crc = bytearray(good)
        bad_crc[-2] ^= 0x55
        unknown = bytes([0xFD, 1, 0, 0, 0, 255, 190, 0x2A, 0x10, 0x00, 0, 0x12, 0x34])
        v1 = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(tx._mav, force_mavlink1=True)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for junk in (b"\x00" * 300, b"hello vehicle", bytes(bad_crc), unknown, v1,
                         good[:6], bytes(range(256)) * 4):  # fmt: skip
                s.sendto(junk, vehicle)
        # Still answering, on the same link:
        assert command(conn, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
        wait_for(conn, "AUTOPILOT_VERSION", 5)
        summary = proc.stop()
        assert proc.proc.returncode == 0
        line = next(ln for ln in summary.splitlines() if ln.startswith("STOPPED"))
        fields = dict(kv.split("=") for kv in line.split()[1:])
        assert int(fields["bad_crc"]) >= 1 and int(fields["unknown_id"]) >= 1
        assert int(fields["mavlink1_rejected"]) == 1 and int(fields["truncated"]) >= 1
        assert int(fields["bad_prefix"]) >= 1 and int(fields["encode_errors"]) == 0
    finally:
        proc.kill()


def test_offboard_over_udp_and_failsafe(gcs_port: int) -> None:
    """OFFBOARD over real UDP, then the offboard-loss failsafe on the vehicle's own clock:
    a lockstep vehicle steps once per setpoint while they stream, and by
    MAV_CMD_LOCKSTEP_STEP after they stop, so no host stall can cut the stream early."""
    proc = start_sitl(["--gcs", f"127.0.0.1:{gcs_port}", "--gcs-local-port", "0",
                       "--api", "none", "--lockstep"])  # fmt: skip
    try:
        conn = connect(gcs_port)
        conn.wait_heartbeat(timeout=10)
        assert set_mode(conn, modes.OFFBOARD) == M.MAV_RESULT_DENIED  # no setpoint yet
        hover = 4.905 / 11.78  # MPC_THR_HOVER of the paper's vehicle (mass g / max thrust)
        climb = [1, 0, 0, 0], 0, 0, 0, hover * 1.15
        conn.mav.set_attitude_target_send(0, 1, 1, 0b111, *climb)
        assert set_mode(conn, modes.OFFBOARD) == M.MAV_RESULT_ACCEPTED
        assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                       4000) == 0  # fmt: skip
        z = 0.0
        for _ in range(2000):  # 4 ms a setpoint: up to 8 simulated seconds
            conn.mav.set_attitude_target_send(0, 1, 1, 0b111, *climb)
            z = wait_for(conn, "LOCAL_POSITION_NED", 5).z
            if z < -0.3:  # climbing (NED up is -z)
                break
        assert z < -0.3, z
        last_ms = conn.messages["LOCAL_POSITION_NED"].time_boot_ms
        # setpoints stop: COM_OF_LOSS_T (1 s) later the vehicle holds. 2 s in steps of
        # 0.1 s (a long step's telemetry burst could overflow this client's socket buffer);
        # everything a step sent comes before its ACK.
        seen = []
        for _ in range(20):
            conn.mav.command_long_send(1, 1, M.MAV_CMD_USER_1, 0, 0.1, 0, 0, 0, 0, 0, 0)
            while True:
                msg = conn.recv_match(blocking=True, timeout=5)
                assert msg is not None, "a step was never acknowledged"
                seen.append(msg)
                if msg.get_type() == "COMMAND_ACK" and msg.command == M.MAV_CMD_USER_1:
                    break
        texts = [m.text for m in seen if m.get_type() == "STATUSTEXT" and "Failsafe" in m.text]
        assert texts and "Hold" in texts[0], texts
        holds = [m for m in seen if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                 and m.custom_mode == modes.AUTO_LOITER.custom_mode]  # fmt: skip
        assert holds and holds[0].system_status == M.MAV_STATE_CRITICAL
        assert conn.messages["LOCAL_POSITION_NED"].time_boot_ms - last_ms == 2000
    finally:
        proc.kill()


def test_lockstep_steps_only_on_setpoints(gcs_port: int) -> None:
    proc = start_sitl(["--gcs", f"127.0.0.1:{gcs_port}", "--gcs-local-port", "0",
                       "--api", "none", "--lockstep"])  # fmt: skip
    try:
        conn = connect(gcs_port)
        conn.wait_heartbeat(timeout=5)  # the wall-clock keep-alive heartbeat
        assert command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE,
                       4000) == 0  # fmt: skip
        stamps = []
        for _ in range(50):
            conn.mav.set_attitude_target_send(0, 1, 1, 0b111, [1, 0, 0, 0], 0, 0, 0, 0.0)
            stamps.append(wait_for(conn, "ATTITUDE", 5).time_boot_ms)
        assert {b - a for a, b in zip(stamps, stamps[1:], strict=False)} == {4}
        # The step command's ACK comes after the telemetry of the time it advanced. (A
        # small step: a long one is a burst of telemetry that can overflow the receive
        # buffer of a slow client.)
        assert command(conn, M.MAV_CMD_USER_1, 0.2) == M.MAV_RESULT_ACCEPTED
        assert conn.messages["ATTITUDE"].time_boot_ms == stamps[-1] + 200
        assert conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.5) is None  # clock stopped
    finally:
        proc.kill()


def test_param_option_sets_start_up_parameters(gcs_port: int) -> None:
    args = ["--param", "COM_DISARM_PRFLT=0", "--param", "QL_Z_LAM=30", "--api", "none"]
    proc = start_sitl(["--gcs", f"127.0.0.1:{gcs_port}", "--gcs-local-port", "0", *args])
    try:
        conn = connect(gcs_port)
        conn.wait_heartbeat(timeout=10)
        for name, value in (("COM_DISARM_PRFLT", 0.0), ("QL_Z_LAM", 30.0)):
            conn.mav.param_request_read_send(1, 1, name.encode(), -1)
            got = wait_for(conn, "PARAM_VALUE", 5, lambda m, n=name: m.param_id == n)
            assert got.param_value == pytest.approx(value)
    finally:
        proc.kill()


def test_instance_offsets_ports_and_sysid() -> None:
    proc = start_sitl(["--instance", "150", "--duration", "0.5", "--speedup", "5"])
    try:
        assert "sysid=151" in proc.ready_line
        assert proc.ports["gcs"] == 18570 + 150 and proc.ports["api"] == 14580 + 150
        assert "->127.0.0.1:14700" in proc.ready_line and "->127.0.0.1:14690" in proc.ready_line
        proc.proc.wait(timeout=20)
        assert proc.proc.returncode == 0
    finally:
        proc.kill()


def test_gcs_and_api_links_both_stream(gcs_port: int) -> None:
    api_port = free_udp_port()
    proc = start_sitl(["--gcs", f"127.0.0.1:{gcs_port}", "--gcs-local-port", "0",
                       "--api", f"127.0.0.1:{api_port}", "--api-local-port", "0",
                       "--speedup", str(SPEEDUP)])  # fmt: skip
    try:
        gcs, api = connect(gcs_port), connect(api_port)
        assert gcs.wait_heartbeat(timeout=10) and api.wait_heartbeat(timeout=10)
        assert command(api, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        wait_for(gcs, "HEARTBEAT", 5, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    finally:
        proc.kill()


BAD_COMMAND_LINES = [
    ["--speedup", "fast"], ["--instance", "-1"], ["--out", "tcp:1.2.3.4:5"], ["--gcs", "nohost"],
    ["--no-such-option"], ["--param", "NOPE=1"], ["--param", "MIS_TAKEOFF_ALT=1e9"],
    ["--param", "X"],
]  # fmt: skip


@pytest.mark.parametrize("args", BAD_COMMAND_LINES)
def test_bad_command_line_is_one_line_and_exit_2(args: list[str]) -> None:
    result = subprocess.run([sys.executable, "-m", "quadlink.cli", "sitl", *args], cwd=REPO,
                            capture_output=True, text=True, timeout=60)  # fmt: skip
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


def test_sigterm_exits_cleanly(sitl: SitlProcess) -> None:
    out = sitl.stop()
    assert sitl.proc.returncode == 0 and "STOPPED" in out


def test_initial_paper_starts_from_eq_3_17_and_holds_until_armed(gcs_port: int) -> None:
    proc = start_sitl(["--gcs", f"127.0.0.1:{gcs_port}", "--gcs-local-port", "0", "--api",
                       "none", "--speedup", str(SPEEDUP), "--initial", "paper"])  # fmt: skip
    try:
        conn = connect(gcs_port)
        conn.wait_heartbeat(timeout=10)
        first = wait_for(conn, "LOCAL_POSITION_NED", 5)
        later = wait_for(conn, "LOCAL_POSITION_NED", 5, lambda m: m.time_boot_ms > 2000)
        for m in (first, later):  # z = 6 m rising at 1 m/s, frozen until arming
            assert (m.z, m.vz) == pytest.approx((-6.0, -1.0))
        att = wait_for(conn, "ATTITUDE", 5)
        assert (att.roll, att.pitch, att.yaw) == pytest.approx((0.174, -0.174, -0.174))
        assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        wait_for(conn, "ATTITUDE", 10, lambda m: abs(m.roll) < 0.02 and abs(m.pitch) < 0.02)
    finally:
        proc.kill()


def test_extra_udpin_and_udpout_endpoints() -> None:
    listen, out = free_udp_port(), free_udp_port()
    proc = start_sitl(["--gcs", "none", "--api", "none", "--in", f"udpin:127.0.0.1:{listen}",
                       "--out", f"udpout:127.0.0.1:{out}", "--speedup", str(SPEEDUP)])  # fmt: skip
    try:
        assert proc.ports["in0"] == listen and f"->127.0.0.1:{out}" in proc.ready_line
        sink = connect(out)  # udpout: the vehicle talks first
        assert sink.wait_heartbeat(timeout=10)
        # udpin: silent until a client talks, then it answers that client.
        client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listen}", source_system=255,
                                            source_component=190, dialect="common")  # fmt: skip
        client.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert client.wait_heartbeat(timeout=10).autopilot == M.MAV_AUTOPILOT_PX4
        assert command(client, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(1, 1)) == 0
    finally:
        proc.kill()


def test_ctrl_c_exits_cleanly(sitl: SitlProcess) -> None:
    sitl.proc.send_signal(signal.SIGINT)
    out, err = sitl.proc.communicate(timeout=10)
    assert sitl.proc.returncode == 0 and "STOPPED" in out and "Traceback" not in err


def test_port_in_use_is_one_line_and_exit_1() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("0.0.0.0", 0))
        port = taken.getsockname()[1]
        result = subprocess.run(
            [sys.executable, "-m", "quadlink.cli", "sitl", "--gcs-local-port", str(port),
             "--api", "none"], cwd=REPO, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    assert result.returncode == 1 and "READY" not in result.stdout
    assert len(result.stderr.strip().splitlines()) == 1 and "cannot bind" in result.stderr
