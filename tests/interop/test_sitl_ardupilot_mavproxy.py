"""Interoperability: MAVProxy flies ``quadlink sitl --autopilot ardupilot`` as ArduPilot
users fly ArduPilot SITL: over TCP (SERIAL0), modes by name, ``arm throttle``,
``takeoff 5`` in GUIDED, LOITER, RTL, LAND to the ground and disarmed, parameters.

Expected values come from ArduCopter's documented behaviour, not from the vehicle:
MAVProxy names the modes from pymavlink's ArduCopter map (``mode_mapping_acm``), RTL
climbs to RTL_ALT (cm, set here through MAVProxy) before it comes home, LAND disarms on
the ground. The TCP port is a free one (``--tcp-port 0``, as several runs may share the
machine); the default 5760 is checked in tests/unit/test_ardupilot_links.py.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from interop_peers import require
from sitl_harness import SitlProcess, start_sitl
from test_sitl_mavproxy import Console, mavproxy

from sitl.autopilot.config import VehicleConfig
from sitl.autopilot.vehicle import Vehicle

require("MAVProxy", "pip install --no-deps MAVProxy==1.8.75")

pytestmark = pytest.mark.timeout(300)


@pytest.fixture
def copter_and_mavproxy(tmp_path: Path) -> Iterator[tuple[SitlProcess, Console]]:
    sitl = start_sitl(["--autopilot", "ardupilot", "--tcp-port", "0", "--gcs", "none",
                       "--speedup", "1"])  # fmt: skip
    port = sitl.ports["serial0"]
    try:
        with mavproxy(f"tcp:127.0.0.1:{port}", tmp_path) as console:
            yield sitl, console
    finally:
        sitl.kill()


def relative_alt_m(mp: Console) -> float:
    """GLOBAL_POSITION_INT.relative_alt as MAVProxy's ``status`` prints it, metres."""
    mp.send("status GLOBAL_POSITION_INT")
    mp.expect("relative_alt : ")
    return int(mp.text.split(",", 1)[0]) / 1000.0


def wait_alt(mp: Console, wanted, tries: int = 90) -> float:  # noqa: ANN001 - predicate
    """Poll the altitude once a (wall) second until ``wanted(alt)``."""
    alt = float("nan")
    for _ in range(tries):
        alt = relative_alt_m(mp)
        if wanted(alt):
            return alt
        try:
            mp.expect("\x00never", 1.0)
        except AssertionError:
            pass
    raise AssertionError(f"altitude never satisfied the condition; last {alt} m")


def test_mavproxy_flies_the_ardupilot_flavour_over_tcp(copter_and_mavproxy) -> None:  # noqa: ANN001
    _, mp = copter_and_mavproxy
    mp.expect("Detected vehicle 1:1")
    mp.expect("STABILIZE")  # ArduCopter boots in STABILIZE; named by pymavlink's ACM map
    count = len(Vehicle(VehicleConfig(autopilot="ardupilot")).params)
    mp.expect(f"Received {count} parameters", 90)

    # Parameters: ArduCopter names, C-cast integers, the echo MAVProxy waits for.
    # ``param show`` prints "%-16.16s %s" (mavproxy_param.py): name, then the value.
    mp.send("param set RTL_ALT 800")
    mp.poll("param show RTL_ALT", f"{'RTL_ALT':<16} 800")
    mp.send("param set WPNAV_SPEED_UP 200")
    mp.poll("param show WPNAV_SPEED_UP", f"{'WPNAV_SPEED_UP':<16} 200")

    mp.send("mode GUIDED")
    mp.expect_all(["DO_SET_MODE: ACCEPTED", "GUIDED"])
    mp.send("arm throttle")
    mp.expect_all(["COMPONENT_ARM_DISARM: ACCEPTED", "ARMED"])
    mp.send("takeoff 5")
    mp.expect("NAV_TAKEOFF: ACCEPTED")
    alt = wait_alt(mp, lambda a: a > 4.8)
    assert alt == pytest.approx(5.0, abs=0.25)  # param7 is metres above home
    mp.send("mode LOITER")
    mp.expect("LOITER")
    assert relative_alt_m(mp) == pytest.approx(5.0, abs=0.3)  # LOITER holds where it is
    mp.send("mode RTL")
    mp.expect("RTL")
    # RTL climbs to RTL_ALT (800 cm, set above) first.
    assert wait_alt(mp, lambda a: a > 7.5) == pytest.approx(8.0, abs=0.4)
    mp.send("mode LAND")
    mp.expect("LAND")
    mp.expect("DISARMED", 120)  # LAND disarms once on the ground
    assert relative_alt_m(mp) == pytest.approx(0.0, abs=0.1)
