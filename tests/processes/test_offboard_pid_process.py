"""``quadlink offboard --controller pid`` flying a real ``quadlink sitl`` over loopback UDP."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator

import pytest
from sitl_harness import REPO, SitlProcess, free_udp_port, start_sitl

from quadlink.model import PAPER_PARAMS

LOCKSTEP_RATE_HZ = "250"  # the SITL's default 4 ms lockstep period


@pytest.fixture
def vehicle() -> Iterator[tuple[SitlProcess, int]]:
    api, gcs = free_udp_port(), free_udp_port()
    sitl = start_sitl(["--api", f"127.0.0.1:{api}", "--gcs", f"127.0.0.1:{gcs}",
                       "--api-local-port", "0", "--gcs-local-port", "0", "--bind", "127.0.0.1",
                       "--lockstep"])  # fmt: skip
    try:
        yield sitl, api
    finally:
        sitl.stop()


def test_pid_altitude_loop_holds_hover_over_mavlink(vehicle) -> None:  # type: ignore[no-untyped-def]
    _, api = vehicle
    proc = subprocess.run(
        [sys.executable, "-m", "quadlink.cli", "offboard", "--url", f"udpin:127.0.0.1:{api}",
         "--controller", "pid", "--scenario", "hover", "--altitude", "2.5", "--duration", "42",
         "--lockstep", "--rate", LOCKSTEP_RATE_HZ, "--json"],
        cwd=REPO, capture_output=True, text=True, timeout=240,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    flight = json.loads(proc.stdout)
    # PX4's vertical loop settles a 2.5 m climb in a few seconds (slowest pole -0.53 /s);
    # the last 30 s start at 12 s, inside the +-2 cm band.
    assert flight["altitude_error_last_30s_m"]["max"] < 0.02
    # Normalised thrust never exceeds MPC_THR_MAX = 1, i.e. the vehicle's 4 b w_max^2.
    assert flight["peak_abs"]["U1"] <= PAPER_PARAMS.max_thrust_n * (1 + 1e-9)
    assert flight["handback"] == "AUTO.LOITER"


def test_bad_controller_is_one_line_and_exit_2() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "quadlink.cli", "offboard", "--controller", "lqr"],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--controller" in lines[0] and "Traceback" not in proc.stderr
