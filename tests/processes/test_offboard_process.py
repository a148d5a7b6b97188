"""``quadlink offboard`` flying a real ``quadlink sitl`` over loopback UDP."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from sitl_harness import (
    REPO,
    SitlProcess,
    connect,
    free_udp_port,
    start_sitl,
    wait_for,
    watch_mode,
)

from quadlink.mavlink.px4_modes import mode_from_custom_mode

LOCKSTEP_RATE_HZ = "250"  # the SITL's default 4 ms lockstep period


def _offboard_cmd(api_port: int, *args: str) -> list[str]:
    return [sys.executable, "-m", "quadlink.cli", "offboard", "--url",
            f"udpin:127.0.0.1:{api_port}", *args]  # fmt: skip


def _run_offboard(api_port: int, *args: str, timeout_s: float = 240) -> dict:  # type: ignore[type-arg]
    proc = subprocess.run(_offboard_cmd(api_port, *args, "--json"), cwd=REPO,
                          capture_output=True, text=True, timeout=timeout_s)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture
def vehicle(request: pytest.FixtureRequest) -> Iterator[tuple[SitlProcess, int, int]]:
    """A SITL on free loopback ports: (process, api port, gcs port). Extra CLI args come
    from ``@pytest.mark.parametrize('vehicle', [[...]], indirect=True)``."""
    api, gcs = free_udp_port(), free_udp_port()
    extra = list(getattr(request, "param", []))
    sitl = start_sitl(["--api", f"127.0.0.1:{api}", "--gcs", f"127.0.0.1:{gcs}",
                       "--api-local-port", "0", "--gcs-local-port", "0", "--bind", "127.0.0.1",
                       *extra])  # fmt: skip
    try:
        yield sitl, api, gcs
    finally:
        sitl.stop()


@pytest.mark.parametrize("vehicle", [["--lockstep"]], indirect=True)
def test_hover_holds_altitude_for_30_simulated_seconds(vehicle) -> None:  # type: ignore[no-untyped-def]
    _, api, gcs = vehicle
    flight = _run_offboard(api, "--scenario", "hover", "--altitude", "2.5", "--duration", "42",
                           "--lockstep", "--rate", LOCKSTEP_RATE_HZ)  # fmt: skip
    assert flight["altitude_error_last_30s_m"]["max"] < 0.05  # the stated band: +-5 cm
    assert flight["sim_s"] == pytest.approx(42.0, abs=0.1)
    assert flight["handback"] == "AUTO.LOITER"
    gcs_link = connect(gcs)
    hb = wait_for(gcs_link, "HEARTBEAT", 10.0, lambda m: m.get_srcComponent() == 1)
    assert mode_from_custom_mode(hb.custom_mode).name == "AUTO.LOITER"
    assert hb.base_mode & 128, "handed back armed in Hold, not dropped"


@pytest.mark.parametrize("vehicle", [["--lockstep"]], indirect=True)
def test_flies_to_waypoints_from_a_file(vehicle, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    _, api, _ = vehicle
    path = tmp_path / "square.json"
    path.write_text(json.dumps([
        {"north_m": 2.0, "east_m": 0.0, "altitude_m": 2.0, "hold_s": 3},
        {"north_m": 2.0, "east_m": 2.0, "altitude_m": 3.0, "yaw_deg": 90, "hold_s": 6},
    ]))  # fmt: skip
    flight = _run_offboard(api, "--scenario", "waypoints", "--waypoints", str(path),
                           "--lockstep", "--rate", LOCKSTEP_RATE_HZ)  # fmt: skip
    assert flight["final"]["z_m"] == pytest.approx(3.0, abs=0.05)
    assert abs(flight["final"]["psi_err_rad"]) < 0.02


def test_killing_the_offboard_program_trips_the_failsafe(vehicle) -> None:  # type: ignore[no-untyped-def]
    _, api, gcs = vehicle
    gcs_link = connect(gcs)
    proc = subprocess.Popen(
        _offboard_cmd(api, "--scenario", "hover", "--duration", "60"),
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        watch_mode(gcs_link, 20.0, lambda m: m == "OFFBOARD")
        wait_for(gcs_link, "LOCAL_POSITION_NED", 10.0, lambda m: m.z < -1.0)
        last = wait_for(gcs_link, "ATTITUDE", 2.0)
        proc.kill()
        killed_ms = last.time_boot_ms
    finally:
        proc.kill()
        proc.wait()
    mode, at_ms = watch_mode(gcs_link, 5.0, lambda m: m != "OFFBOARD")
    assert mode in ("AUTO.LOITER", "AUTO.LAND")
    # COM_OF_LOSS_T is 1 s; the heartbeat that shows the change comes at most 1 s later.
    assert (at_ms - killed_ms) / 1000.0 < 1.0 + 1.0 + 0.1


def test_ctrl_c_hands_the_vehicle_back_in_hold(vehicle) -> None:  # type: ignore[no-untyped-def]
    _, api, gcs = vehicle
    gcs_link = connect(gcs)
    proc = subprocess.Popen(_offboard_cmd(api, "--scenario", "hover", "--duration", "60"),
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    try:
        watch_mode(gcs_link, 20.0, lambda m: m == "OFFBOARD")
        wait_for(gcs_link, "LOCAL_POSITION_NED", 10.0, lambda m: m.z < -1.0)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=15)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 130, err
    assert "handed back in AUTO.LOITER" in err and "Traceback" not in err
    mode, _ = watch_mode(gcs_link, 5.0, lambda m: m != "OFFBOARD")
    assert mode == "AUTO.LOITER"


@pytest.mark.parametrize("args,code,needle", [
    (["--url", "udpin:localhost"], 2, "needs HOST:PORT"),
    (["--url", "bogus"], 2, "bad connection string"),
    (["--rate", "5000"], 2, "--rate"),
    (["--scenario", "waypoints"], 2, "--waypoints"),
    (["--url", "udpin:127.0.0.1:9", "--timeout", "1"], 1, "no heartbeat"),
])  # fmt: skip
def test_user_mistakes_get_one_line(args: list[str], code: int, needle: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "offboard", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == code
    assert needle in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) <= 2
