"""``quadlink offboard`` with no timing flags against ``quadlink sitl --lockstep``.

The vehicle advertises its lockstep period as the read-only parameter QL_LOCKSTEP_US
(docs/sitl.md); the offboard program reads it and flies one setpoint per period. Real
processes on loopback; every wait is on a READY line or on the vehicle's simulated time.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator

import pytest
from sitl_harness import REPO, SitlProcess, connect, free_udp_port, start_sitl, wait_for

from quadlink.mavlink.params import decode_param_value

HOVER_M = 2.5
#: docs/offboard.md: the hover holds within +-5 cm.
BAND_M = 0.05


@pytest.fixture
def lockstep_vehicle(request: pytest.FixtureRequest) -> Iterator[tuple[SitlProcess, int, int]]:
    api, gcs = free_udp_port(), free_udp_port()
    sitl = start_sitl(["--lockstep", *getattr(request, "param", []),
                       "--api", f"127.0.0.1:{api}", "--gcs", f"127.0.0.1:{gcs}",
                       "--api-local-port", "0", "--gcs-local-port", "0", "--bind", "127.0.0.1",
                       "--param", "COM_DISARM_PRFLT=0"])  # fmt: skip
    try:
        yield sitl, api, gcs
    finally:
        sitl.stop()


def _offboard(api: int, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "quadlink.cli", "offboard", "--url",
                           f"udpin:127.0.0.1:{api}", *args],
                          cwd=REPO, capture_output=True, text=True, timeout=240)  # fmt: skip


def _read_param(port: int, name: str) -> tuple[float, int]:
    link = connect(port)
    try:
        wait_for(link, "HEARTBEAT", 10.0, lambda m: m.get_srcComponent() == 1)
        link.mav.param_request_read_send(1, 1, name.encode(), -1)
        msg = wait_for(link, "PARAM_VALUE", 5.0, lambda m: m.param_id == name)
        return decode_param_value(msg.param_value, msg.param_type), msg.param_type
    finally:
        link.close()


def test_hover_with_no_flags_flies_lockstep_and_holds_the_band(lockstep_vehicle) -> None:  # type: ignore[no-untyped-def]
    _, api, _ = lockstep_vehicle
    proc = _offboard(api, "--scenario", "hover", "--duration", "10", "--json")
    assert proc.returncode == 0, proc.stderr
    assert "vehicle runs lockstep (QL_LOCKSTEP_US=4000)" in proc.stderr, proc.stderr
    flight = json.loads(proc.stdout)
    assert flight["sim_s"] == pytest.approx(10.0, abs=0.01)
    # One setpoint per 4 ms step (the SITL's default period) over 10 s, plus the first.
    assert abs(flight["setpoints"] - 10.0 / 0.004) <= 2
    assert abs(flight["final"]["z_m"] - HOVER_M) < BAND_M
    assert flight["settle_band_s"]["z"] < 10.0  # in the 1 cm band before the end, and stayed
    assert flight["handback"] == "AUTO.LOITER"


@pytest.mark.parametrize("lockstep_vehicle", [["--lockstep-period-ms", "5"]], indirect=True)
def test_the_period_is_a_read_only_parameter_the_program_follows(lockstep_vehicle) -> None:  # type: ignore[no-untyped-def]
    _, api, gcs = lockstep_vehicle
    value, param_type = _read_param(gcs, "QL_LOCKSTEP_US")
    assert value == 5000.0 and param_type == 6  # MAV_PARAM_TYPE_INT32 (common.xml)
    link = connect(gcs)
    try:
        wait_for(link, "HEARTBEAT", 10.0, lambda m: m.get_srcComponent() == 1)
        link.mav.param_set_send(1, 1, b"QL_LOCKSTEP_US", 1.0, 9)  # REAL32
        echo = wait_for(link, "PARAM_VALUE", 5.0, lambda m: m.param_id == "QL_LOCKSTEP_US")
        assert decode_param_value(echo.param_value, echo.param_type) == 5000.0  # unchanged
        error = wait_for(link, "PARAM_ERROR", 5.0)
        assert error.error == 5  # MAV_PARAM_ERROR_READ_ONLY (common.xml)
    finally:
        link.close()
    proc = _offboard(api, "--scenario", "hover", "--duration", "4", "--json")
    assert proc.returncode == 0, proc.stderr
    flight = json.loads(proc.stdout)
    assert abs(flight["setpoints"] - 4.0 / 0.005) <= 2  # 200 Hz: one setpoint per 5 ms step


def test_a_rate_too_low_for_the_steps_is_one_line_and_exit_1(lockstep_vehicle) -> None:  # type: ignore[no-untyped-def]
    _, api, _ = lockstep_vehicle
    proc = _offboard(api, "--scenario", "hover", "--duration", "2", "--rate", "100")
    assert proc.returncode == 1
    last = proc.stderr.strip().splitlines()[-1]
    assert "below the vehicle's lockstep rate 250 Hz" in last, proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_free_running_vehicle_reads_zero(tmp_path) -> None:  # type: ignore[no-untyped-def]
    gcs = free_udp_port()
    sitl = start_sitl(["--speedup", "4", "--gcs", f"127.0.0.1:{gcs}", "--api", "none",
                       "--gcs-local-port", "0", "--bind", "127.0.0.1"])  # fmt: skip
    try:
        assert _read_param(gcs, "QL_LOCKSTEP_US")[0] == 0.0
    finally:
        sitl.stop()
