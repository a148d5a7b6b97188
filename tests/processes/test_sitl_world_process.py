"""``quadlink sitl --world/--wind/--seed/--attitude-controller`` as real processes over
loopback UDP, driven by a pymavlink client; every wait is on a READY line or on the
vehicle's simulated time (``time_boot_ms``), never on a sleep.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sitl_harness import REPO, command, connect, free_udp_port, start_sitl, wait_for

from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.mavlink.params import encode_param_value
from quadlink.model import PAPER_PARAMS
from sitl.autopilot.parameters import INT32

pytestmark = pytest.mark.timeout(180)
SPEEDUP = "4"


#: The rates these tests judge at (Hz), asked for on the GCS link as a GCS asks
#: (MAV_CMD_SET_MESSAGE_INTERVAL): PX4's NORMAL mode there streams LOCAL_POSITION_NED at
#: 1 Hz and ATTITUDE at 15; these are PX4 ONBOARD's (mavlink_main.cpp).
JUDGED_RATES_HZ = {M.MAVLINK_MSG_ID_ATTITUDE: 100.0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0}


def _take_off(conn) -> int:  # noqa: ANN001
    """Ask for the judged rates, arm, take off, wait for Hold; the vehicle time (ms) Hold
    began."""
    conn.wait_heartbeat(timeout=30)
    for msg_id, rate_hz in JUDGED_RATES_HZ.items():
        assert command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz) == (
            M.MAV_RESULT_ACCEPTED)  # fmt: skip
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert command(conn, M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    wait_for(conn, "HEARTBEAT", 60, lambda m: m.custom_mode == modes.AUTO_LOITER.custom_mode)
    return wait_for(conn, "ATTITUDE", 10).time_boot_ms


def _collect(conn, kinds: list[str], from_ms: int, to_ms: int) -> dict[str, list]:  # noqa: ANN001
    """Every message of ``kinds`` stamped in [from_ms, to_ms) of vehicle time."""
    got: dict[str, list] = {k: [] for k in kinds}
    wait_for(conn, kinds, 120, lambda m: m.time_boot_ms >= from_ms)
    while True:
        msg = wait_for(conn, kinds, 30)
        if msg.time_boot_ms >= to_ms:
            return got
        if msg.time_boot_ms >= from_ms:
            got[msg.get_type()].append(msg)


def test_a_world_file_with_a_wind_override_leans_into_the_wind_and_holds(tmp_path: Path) -> None:
    world_file = tmp_path / "breezy.toml"
    world_file.write_text('base = "calm"\n[wind]\nmean_ned_m_s = [0.0, 1.0, 0.0]\n')
    gcs = free_udp_port()
    proc = start_sitl(["--gcs", f"127.0.0.1:{gcs}", "--gcs-local-port", "0", "--api", "none",
                       "--speedup", SPEEDUP, "--world", str(world_file), "--wind", "0,4,0",
                       "--seed", "3"])  # fmt: skip
    try:
        for token in ("world=breezy", "wind=0,4,0", "seed=3", "controller=hosmc"):
            assert token in proc.ready_line.split()
        conn = connect(gcs)
        hold_ms = _take_off(conn)
        got = _collect(conn, ["ATTITUDE", "LOCAL_POSITION_NED"], hold_ms + 30_000,
                       hold_ms + 35_000)  # fmt: skip
    finally:
        proc.kill()
    # Air moving east at 4 m/s (the override, not the file's 1 m/s): drag k w east must be
    # cancelled by the thrust's east part T sin(roll), with T cos(roll) = m g.
    k, mg = PAPER_PARAMS.trans_drag_n_s_m[1], PAPER_PARAMS.mass_kg * PAPER_PARAMS.gravity_m_s2
    roll = np.mean([m.roll for m in got["ATTITUDE"]])
    assert roll == pytest.approx(math.atan2(-k * 4.0, mg), abs=3e-3)  # -16.9 deg: into the wind
    assert abs(np.mean([m.pitch for m in got["ATTITUDE"]])) < 3e-3
    positions = got["LOCAL_POSITION_NED"]
    assert len(positions) >= 100
    for axis in ("x", "y", "z", "vx", "vy"):
        values = [getattr(m, axis) for m in positions]
        assert max(values) - min(values) < 0.02, axis  # held, not drifting downwind
    assert np.mean([m.z for m in positions]) == pytest.approx(-2.5, abs=0.05)


def test_the_pid_inner_loop_flies_and_a_motor_failure_is_injected_as_px4_does() -> None:
    gcs = free_udp_port()
    proc = start_sitl(["--gcs", f"127.0.0.1:{gcs}", "--gcs-local-port", "0", "--api", "none",
                       "--speedup", SPEEDUP, "--attitude-controller", "pid"])  # fmt: skip
    try:
        assert "controller=pid" in proc.ready_line.split()
        assert "world=calm" in proc.ready_line.split()
        conn = connect(gcs)
        hold_ms = _take_off(conn)
        got = _collect(conn, ["LOCAL_POSITION_NED"], hold_ms + 5000, hold_ms + 8000)
        positions = got["LOCAL_POSITION_NED"]
        assert len(positions) >= 60
        assert np.mean([m.z for m in positions]) == pytest.approx(-2.5, abs=0.2)
        for axis in ("x", "y", "z"):
            values = [getattr(m, axis) for m in positions]
            assert max(values) - min(values) < 0.02, axis
        # MAV_CMD_INJECT_FAILURE: refused until SYS_FAILURE_EN = 1, as PX4.
        inject = (M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 2)
        assert command(conn, *inject) == M.MAV_RESULT_DENIED
        conn.mav.param_set_send(1, 1, b"SYS_FAILURE_EN", encode_param_value(1, INT32),
                                M.MAV_PARAM_TYPE_INT32)  # fmt: skip
        # The SITL loads the motor-fault kernels before it answers (compiles them on a
        # fresh numba cache: tens of seconds on a loaded machine).
        wait_for(conn, "PARAM_VALUE", 180, lambda m: m.param_id == "SYS_FAILURE_EN")
        assert command(conn, *inject) == M.MAV_RESULT_ACCEPTED
        at = wait_for(conn, "ATTITUDE", 10)
        # Rotor 2 (right, paper plus frame) gives no thrust: the right side drops, a
        # positive (right-wing-down) roll the PID cannot hold with three rotors.
        rolled = wait_for(conn, "ATTITUDE", 30, lambda m: m.time_boot_ms > at.time_boot_ms + 1000
                          or abs(m.roll) > 0.5)  # fmt: skip
        assert rolled.roll > 0.5 and rolled.time_boot_ms <= at.time_boot_ms + 1000
    finally:
        proc.kill()


BAD_WORLD_LINES = [
    ["--world", "stormy"], ["--world", "/no/such/world.toml"], ["--world", "BAD_TOML"],
    ["--world", "BAD_KEY"], ["--wind", "1,2"], ["--wind", "a,b,c"], ["--wind", "nan,0,0"],
    ["--seed", "x"], ["--seed", "-1"], ["--attitude-controller", "lqr"],
]  # fmt: skip


@pytest.mark.parametrize("args", BAD_WORLD_LINES, ids=lambda a: "_".join(a).strip("-"))
def test_bad_world_options_are_one_line_and_exit_2(args: list[str], tmp_path: Path) -> None:
    files = {"BAD_TOML": "wind = [\n", "BAD_KEY": '[wind]\nspeed = 3\n'}
    if args[-1] in files:
        path = tmp_path / "bad.toml"
        path.write_text(files[args[-1]])
        args = [args[0], str(path)]
    result = subprocess.run([sys.executable, "-m", "quadlink.cli", "sitl", *args], cwd=REPO,
                            capture_output=True, text=True, timeout=60)  # fmt: skip
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert lines[0].startswith("quadlink sitl: error: --")
