"""Interoperability: MAVSDK's ``mission_raw`` against ``quadlink sitl`` (PX4 flavour).

MAVSDK uploads takeoff, waypoints and a landing (its client-side checks included: seq
= index, one current item), downloads them back unchanged, starts the mission (DO_SET_MODE
AUTO.MISSION after arming) and follows ``mission_progress`` to ``current == total``; then
``is_mission_finished`` must be true, which needs MISSION_CURRENT.mission_state COMPLETE
(shared/reference/missions.md §10).
"""

from __future__ import annotations

import asyncio
import math
import time

import pytest
from interop_peers import require
from sitl_harness import free_udp_port, start_sitl

from quadlink.geo import ned_to_latlon_deg

require("mavsdk.asyncio", "pip install 'mavsdk>=4.1' (the test extra has it)")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402

pytestmark = pytest.mark.timeout(180)

HOME = (47.397742, 8.545594)
FRAME_REL_INT = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF = 16, 21, 22


def mission() -> list[MissionItem]:
    """Takeoff to 5 m, a 12 m leg north and one east (1 m acceptance), land there."""
    items = [MissionItem(0, FRAME_REL_INT, NAV_TAKEOFF, 1, 1, 0, 0, 0, math.nan,
                         round(HOME[0] * 1e7), round(HOME[1] * 1e7), 5.0, 0)]  # fmt: skip
    for seq, (north, east) in enumerate([(12.0, 0.0), (12.0, 12.0)], 1):
        lat, lon = ned_to_latlon_deg(north, east, *HOME)
        items.append(MissionItem(seq, FRAME_REL_INT, NAV_WAYPOINT, 0, 1, 0, 1.0, 0, math.nan,
                                 round(lat * 1e7), round(lon * 1e7), 5.0, 0))  # fmt: skip
    lat, lon = ned_to_latlon_deg(12.0, 12.0, *HOME)
    items.append(MissionItem(3, FRAME_REL_INT, NAV_LAND, 0, 1, 0, 0, 0, math.nan,
                             round(lat * 1e7), round(lon * 1e7), 0.0, 0))  # fmt: skip
    return items


def fields(item: MissionItem) -> tuple[object, ...]:
    return (item.seq, item.frame, item.command, item.autocontinue, item.param1, item.param2,
            item.param3, "nan" if math.isnan(item.param4) else item.param4, item.x, item.y,
            item.z, item.mission_type)  # fmt: skip


async def fly(port: int) -> list[tuple[int, int]]:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=20.0)
        assert system is not None
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        raw = MissionRawAsync(system)
        deadline = time.monotonic() + 20
        while not (await telemetry.health()).is_armable:
            assert time.monotonic() < deadline, "never armable"
            await asyncio.sleep(0.1)
        sent = mission()
        await raw.upload_mission(sent)
        back = await raw.download_mission()
        assert [fields(i) for i in back] == [fields(i) for i in sent]
        progress: list[tuple[int, int]] = []
        await action.arm()
        await raw.start_mission()
        async for p in raw.subscribe_mission_progress():
            progress.append((p.current, p.total))
            if p.current == p.total:
                break
        # MAVSDK judges "finished" by the last MISSION_ITEM_REACHED, which may come in a
        # later datagram than the progress that ended the loop (the vehicle repeats it
        # with each 1 Hz MISSION_CURRENT): wait for that state, bounded.
        deadline = time.monotonic() + 15
        while not await raw.is_mission_finished():
            assert time.monotonic() < deadline, "MAVSDK never saw the mission finished"
            await asyncio.sleep(0.1)
        return progress


def test_mavsdk_mission_raw_upload_download_fly_to_the_end() -> None:
    port = free_udp_port()
    sitl = start_sitl(["--api", f"127.0.0.1:{port}", "--api-local-port", "0", "--gcs", "none",
                       "--speedup", "2"])  # fmt: skip
    try:
        progress = asyncio.run(asyncio.wait_for(fly(port), 150))
    finally:
        sitl.kill()
    currents = [c for c, _ in progress]
    assert all(t == 4 for _, t in progress)
    assert currents == sorted(currents) and currents[-1] == 4  # every item, in order
