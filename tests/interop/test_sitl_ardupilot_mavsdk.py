"""Interoperability: MAVSDK flies ``quadlink sitl --autopilot ardupilot`` as it flies an
ArduCopter: it finds the vehicle on ArduPilot SITL's UDP output (14550's role), reads
its flavour from the heartbeat, waits for health, arms, takes off (MAVSDK switches an
ArduCopter to GUIDED and sends NAV_TAKEOFF with the altitude in param7) and lands.

Expected values are MAVSDK's and ArduCopter's, not the vehicle's: MAVSDK shows GUIDED
as Offboard and LAND as Land (contract §1.3), the takeoff climbs to the altitude MAVSDK
was given, LAND disarms on the ground.
"""

from __future__ import annotations

import asyncio

import pytest
from interop_peers import require
from sitl_harness import free_udp_port, start_sitl
from test_sitl_mavsdk import until

require("mavsdk.asyncio", "pip install 'mavsdk>=4.1' (the test extra has it)")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState  # noqa: E402

pytestmark = pytest.mark.timeout(120)

TAKEOFF_ALTITUDE_M = 3.0


async def fly(port: int) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=20.0)
        assert system is not None
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        await until(telemetry.health, lambda h: h.is_global_position_ok and h.is_home_position_ok
                    and h.is_local_position_ok and h.is_armable)  # fmt: skip
        await until(telemetry.flight_mode, lambda m: m == FlightMode.STABILIZED)  # STABILIZE
        await action.set_takeoff_altitude(TAKEOFF_ALTITUDE_M)
        await action.arm()
        await until(telemetry.armed, bool)
        await action.takeoff()
        await until(telemetry.flight_mode, lambda m: m == FlightMode.OFFBOARD)  # GUIDED
        position = await until(telemetry.position,
                               lambda p: p.relative_altitude_m > TAKEOFF_ALTITUDE_M - 0.2)
        assert position.relative_altitude_m == pytest.approx(TAKEOFF_ALTITUDE_M, abs=0.3)
        assert await telemetry.in_air()
        await action.land()
        await until(telemetry.flight_mode, lambda m: m == FlightMode.LAND)
        await until(telemetry.armed, lambda armed: not armed, 40.0)
        assert await telemetry.landed_state() == LandedState.ON_GROUND


def test_mavsdk_connects_arms_takes_off_and_lands_an_ardupilot_flavour() -> None:
    port = free_udp_port()
    sitl = start_sitl(["--autopilot", "ardupilot", "--tcp-port", "0", "--gcs",
                       f"127.0.0.1:{port}", "--gcs-local-port", "0", "--speedup", "2"])  # fmt: skip
    try:
        asyncio.run(fly(port))
    finally:
        sitl.kill()
