"""The Textual GCS flying ``quadlink sitl --autopilot ardupilot`` over TCP (SERIAL0),
driven by Textual's pilot: its picker lists and switches ArduCopter's own modes, it arms,
takes off (GUIDED, NAV_TAKEOFF with param7), holds (LOITER) and lands.

An independent pymavlink observer on SERIAL1 checks what the vehicle did; it names the
modes from pymavlink's ArduCopter map (``mode_mapping_acm``), not from quadlink.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterator

import pytest
from gcs_pilot import ARDUCOPTER_PICKABLE, pick_mode, press, text_of, until
from pymavlink import mavutil
from sitl_harness import SitlProcess, start_sitl, wait_for

from gcs.app import GcsConfig, make_app
from gcs.widgets.dashboard import StatusPanel


@pytest.fixture
def copter() -> Iterator[tuple[SitlProcess, mavutil.mavfile]]:
    sitl = start_sitl(["--autopilot", "ardupilot", "--tcp-port", "0", "--gcs", "none",
                       "--bind", "127.0.0.1", "--speedup", "2"])  # fmt: skip
    observer = mavutil.mavlink_connection(f"tcp:127.0.0.1:{sitl.ports['serial1']}",
                                          source_system=254, dialect="common")  # fmt: skip
    try:
        yield sitl, observer
    finally:
        observer.close()
        sitl.stop()


def observed_mode(observer: mavutil.mavfile, wanted: str) -> None:
    """Until the vehicle's own heartbeat, decoded by pymavlink, shows ``wanted``."""
    wait_for(observer, "HEARTBEAT", 15, lambda m: m.get_srcComponent() == 1
             and mavutil.mode_string_v10(m) == wanted)  # fmt: skip


def test_gcs_switches_arducopter_modes_takes_off_and_lands(copter) -> None:  # noqa: ANN001
    sitl, observer = copter

    async def body() -> None:
        app = make_app(GcsConfig(url=f"tcp:127.0.0.1:{sitl.ports['serial0']}"))
        async with app.run_test(size=(80, 24)) as pilot:
            await until(pilot, lambda: "STABILIZE" in text_of(app, StatusPanel), 10, "STABILIZE")
            names = await pick_mode(pilot, app, "ALT_HOLD")
            assert set(ARDUCOPTER_PICKABLE) <= set(names), names
            await until(pilot, lambda: app.current_vehicle().mode == "ALT_HOLD", 5, "ALT_HOLD")
            observed_mode(observer, "ALT_HOLD")
            await press(pilot, "t", "y")  # take-off: GUIDED, arm, NAV_TAKEOFF(param7)
            await until(pilot, lambda: app.current_vehicle().alt_m > 2.0, 20, "climbing")
            observed_mode(observer, "GUIDED")
            await press(pilot, "h")  # Hold is LOITER on ArduCopter
            await until(pilot, lambda: app.current_vehicle().mode == "LOITER", 5, "LOITER")
            observed_mode(observer, "LOITER")
            await press(pilot, "l")
            await until(pilot, lambda: app.current_vehicle().mode == "LAND", 5, "LAND")
            observed_mode(observer, "LAND")
            await until(pilot, lambda: not app.current_vehicle().armed, 30, "landed, disarmed")
            await press(pilot, "q")

    asyncio.run(body())
