"""The GCS works through the bridge exactly as over UDP: it reaches the SITL only via Zenoh.

SITL ──UDP── bridge process ──Zenoh (tcp/127.0.0.1:PORT)── GCS app (Textual pilot, here).
The vehicle's own heartbeats, read on the bridge's JSON keys by a separate Zenoh peer,
confirm what the GCS shows and did.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable

import pytest
from test_bridge_process import Samples, open_peer, sitl_for, start_bridge

from gcs.app import GcsConfig, make_app
from gcs.widgets.dashboard import StatusPanel
from quadlink.mavlink.codec import mavlink2 as M


async def _until(pilot: object, cond: Callable[[], object], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        await pilot.pause(0.05)  # type: ignore[attr-defined]


@pytest.mark.timeout(60)
def test_gcs_arms_the_vehicle_through_the_bridge() -> None:
    bridge = start_bridge()
    vehicle = sitl_for(bridge)
    peer = open_peer(bridge.endpoint)
    try:
        hbs = Samples(peer, "mavlink/1/1/HEARTBEAT")
        app = make_app(GcsConfig(url=f"zenoh:mavlink?connect={bridge.endpoint}"))
        assert str(app.link_text).startswith("zenoh:mavlink")

        async def body() -> None:
            async with app.run_test(size=(80, 24)) as pilot:
                status = lambda: str(app.query_one(StatusPanel).render())  # noqa: E731
                await _until(pilot, lambda: "POSCTL" in status(), 15, "POSCTL shown")
                assert "DISARMED" in status()
                await pilot.press("a", "y")
                await _until(pilot, lambda: app.current_vehicle().armed, 10, "armed shown")
                arm = [c for c in app.current_vehicle().commands if c.label == "ARM"]
                assert [c.result for c in arm] == ["ACCEPTED"]

        asyncio.run(body())
        bits = lambda s: json.loads(s.payload.to_bytes())["message"]["base_mode"]["bits"]  # noqa: E731
        hbs.wait(lambda s: bits(s) & M.MAV_MODE_FLAG_SAFETY_ARMED, 5, "armed on the vehicle")
    finally:
        peer.close()
        vehicle.stop()
        bridge.stop()
