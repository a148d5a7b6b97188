"""Interoperability: MAVSDK (the C++ library behind ``pip install mavsdk``) flies the SITL.

MAVSDK discovers the vehicle on the offboard/API link, waits for the health flags its
examples wait for, sets the takeoff altitude (a PARAM_SET it checks the echo of), arms,
takes off, flies offboard attitude setpoints, stops offboard (Hold), lands and sees the
auto-disarm, which exercises most of what contract §2 lists.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable

import pytest
from interop_peers import require
from sitl_harness import free_udp_port, start_sitl

require("mavsdk.asyncio", "pip install 'mavsdk>=4.1' (the test extra has it)")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState  # noqa: E402

pytestmark = pytest.mark.timeout(120)


async def until(read: Callable[[], Awaitable[object]], ok: Callable[[object], bool],
                timeout_s: float = 20.0) -> object:  # fmt: skip
    """Poll ``read()`` until ``ok(value)``; AssertionError with the last value on timeout."""
    deadline = time.monotonic() + timeout_s
    value = None
    while time.monotonic() < deadline:
        value = await read()
        if ok(value):
            return value
        await asyncio.sleep(0.1)
    raise AssertionError(f"timed out; last value {value!r}")


async def fly(port: int) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=20.0)
        assert system is not None
        telemetry, action, offboard = (
            TelemetryAsync(system),
            ActionAsync(system),
            OffboardAsync(system),
        )
        await until(telemetry.health, lambda h: h.is_global_position_ok and h.is_home_position_ok
                    and h.is_local_position_ok and h.is_armable)  # fmt: skip
        await until(telemetry.flight_mode, lambda m: m == FlightMode.POSCTL)
        await action.set_takeoff_altitude(3.0)
        assert await action.get_takeoff_altitude() == pytest.approx(3.0)
        await action.arm()
        await until(telemetry.armed, bool)
        await action.takeoff()
        await until(telemetry.flight_mode, lambda m: m == FlightMode.HOLD)
        position = await until(telemetry.position, lambda p: p.relative_altitude_m > 2.8)
        assert position.relative_altitude_m == pytest.approx(3.0, abs=0.3)
        assert await telemetry.in_air()
        # Offboard attitude, as MAVSDK's offboard_attitude example: hover thrust, then a roll.
        await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.42))
        await offboard.start()
        await until(telemetry.flight_mode, lambda m: m == FlightMode.OFFBOARD)
        await offboard.set_attitude(Attitude(10.0, 0.0, 0.0, 0.42))
        euler = await until(telemetry.attitude_euler, lambda e: abs(e.roll_deg - 10.0) < 1.0)
        assert abs(euler.pitch_deg) < 1.0
        await offboard.stop()  # MAVSDK asks for Hold
        await until(telemetry.flight_mode, lambda m: m == FlightMode.HOLD)
        await action.land()
        await until(telemetry.landed_state, lambda s: s == LandedState.LANDING)
        await until(telemetry.armed, lambda armed: not armed, 40.0)
        assert await telemetry.landed_state() == LandedState.ON_GROUND


def test_mavsdk_connects_takes_off_flies_offboard_and_lands() -> None:
    port = free_udp_port()
    sitl = start_sitl(["--api", f"127.0.0.1:{port}", "--api-local-port", "0", "--gcs", "none",
                       "--speedup", "2"])  # fmt: skip
    try:
        asyncio.run(fly(port))
    finally:
        sitl.kill()
