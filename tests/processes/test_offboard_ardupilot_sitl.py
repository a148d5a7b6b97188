"""``quadlink offboard`` flying ``quadlink sitl --autopilot ardupilot`` over TCP, as it
flies an ArduCopter: GUIDED_NOGPS with GUID_OPTIONS bit 3 (thrust as thrust) set for the
flight and restored after it, handed back in LOITER (LAND once on the ground).

What is checked comes from outside the offboard program: the vehicle's own heartbeat
and parameter, read over a second TCP port (SERIAL1) with pymavlink, which names the
mode from its ArduCopter map (``mode_mapping_acm``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator

import pytest
from pymavlink import mavutil
from sitl_harness import REPO, SitlProcess, free_udp_port, start_sitl, wait_for

from studies.paper.paper import VARIANTS, run_variant

LOCKSTEP_RATE_HZ = "250"  # the SITL's default 4 ms lockstep period


def _run_offboard(url: str, *args: str, timeout_s: float = 240) -> dict:  # type: ignore[type-arg]
    proc = subprocess.run(
        [sys.executable, "-m", "quadlink.cli", "offboard", "--url", url,
         *args, "--lockstep", "--rate", LOCKSTEP_RATE_HZ, "--json"],
        cwd=REPO, capture_output=True, text=True, timeout=timeout_s,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture
def copter() -> Iterator[SitlProcess]:
    sitl = start_sitl(["--autopilot", "ardupilot", "--tcp-port", "0", "--gcs", "none",
                       "--bind", "127.0.0.1", "--lockstep"])  # fmt: skip
    try:
        yield sitl
    finally:
        sitl.stop()


def _observe(sitl: SitlProcess) -> tuple[str, float]:
    """(mode name, GUID_OPTIONS) as a second GCS on SERIAL1 sees them."""
    link = mavutil.mavlink_connection(f"tcp:127.0.0.1:{sitl.ports['serial1']}",
                                      source_system=254, dialect="common")  # fmt: skip
    try:
        hb = wait_for(link, "HEARTBEAT", 10.0, lambda m: m.get_srcComponent() == 1)
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        link.mav.param_request_read_send(1, 1, b"GUID_OPTIONS", -1)
        value = wait_for(link, "PARAM_VALUE", 10.0, lambda m: m.param_id == "GUID_OPTIONS")
        return mavutil.mode_string_v10(hb), value.param_value
    finally:
        link.close()


def test_offboard_hover_holds_within_5_cm_and_hands_back_in_loiter(copter) -> None:  # type: ignore[no-untyped-def]
    flight = _run_offboard(f"tcp:127.0.0.1:{copter.ports['serial0']}", "--scenario", "hover",
                           "--altitude", "2.5", "--duration", "42")  # fmt: skip
    assert flight["altitude_error_last_30s_m"]["max"] < 0.05  # the stated band: +-5 cm
    assert flight["final"]["z_m"] == pytest.approx(2.5, abs=0.05)
    assert flight["handback"] == "LOITER"
    assert _observe(copter) == ("LOITER", 0.0)  # GUID_OPTIONS restored


@pytest.fixture
def paper_copter() -> Iterator[tuple[SitlProcess, int]]:
    """From the paper's initial state, with the UDP link (ArduPilot SITL's 14550 role)
    to a free port: (process, that port)."""
    port = free_udp_port()
    sitl = start_sitl(["--autopilot", "ardupilot", "--tcp-port", "0", "--bind", "127.0.0.1",
                       "--lockstep", "--initial", "paper", "--gcs", f"127.0.0.1:{port}",
                       "--gcs-local-port", "0"])  # fmt: skip
    try:
        yield sitl, port
    finally:
        sitl.stop()


def test_the_paper_scenario_flies_an_ardupilot_flavour_as_it_flies_px4(paper_copter) -> None:  # type: ignore[no-untyped-def]
    # Over UDP: 200 simulated seconds in lockstep take a fifth of the time they take over
    # TCP (docs/sitl.md, Measured).
    copter, port = paper_copter
    flight = _run_offboard(f"udpin:127.0.0.1:{port}", "--scenario", "paper")
    in_process = run_variant(VARIANTS["paper-realizable"]).metrics
    # Same plant, same inner loop: the face changes nothing the paper's reading sees.
    assert flight["settle_2pct_s"]["z"] == pytest.approx(in_process["settle_2pct_s"]["z"], rel=0.02)
    assert flight["peak_abs"]["U1"] < 12.0
    assert flight["handback"] == "LAND"
    assert flight["final"]["z_m"] < 0.01
    mode, guid_options = _observe(copter)
    assert (mode, guid_options) == ("LAND", 0.0)
