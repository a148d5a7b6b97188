"""The GCS shows a lost vehicle heartbeat, and its return: the model with explicit time, then
the app (Textual pilot) on a real ``quadlink sitl`` whose link goes through ``quadlink lossy``."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator

import pytest
from gcs_frames import _codec, _heartbeat
from sitl_harness import LossyProcess, free_udp_port, start_lossy, start_sitl
from test_gcs_app import text_of, until

from gcs.app import GcsApp, GcsConfig, make_app
from gcs.model import Fleet
from gcs.widgets.dashboard import StatusPanel

#: QGroundControl's communication-lost timeout (three 1 Hz heartbeats missed and a half),
#: which the GCS follows; and how long it says "regained" afterwards (docs/gcs.md).
LINK_LOST_S = 3.5
LINK_REGAINED_SHOW_S = 5.0


def test_model_declares_loss_after_three_and_a_half_seconds_and_the_return() -> None:
    fleet = Fleet(255)
    mav = _codec(1)
    for t in range(5):
        fleet.apply(_heartbeat(mav), float(t))
        fleet.tick(t + 0.5)
    (v,) = fleet.vehicles()
    fleet.tick(4.0 + LINK_LOST_S - 0.01)
    assert v.link_state(4.0 + LINK_LOST_S - 0.01) == "ok" and not v.link_lost
    fleet.tick(4.0 + LINK_LOST_S + 0.01)
    assert v.link_lost and v.link_state(8.0) == "lost" and v.link_losses == 1
    assert "heartbeat lost" in v.status_log[-1].text
    fleet.tick(20.0)
    assert v.link_losses == 1, "one loss, announced once"
    fleet.apply(_heartbeat(mav), 20.0)
    assert not v.link_lost and v.last_outage_s == pytest.approx(16.0)
    assert v.status_log[-1].text == "GCS: vehicle heartbeat regained after 16.0 s"
    for t in range(21, 26):
        fleet.apply(_heartbeat(mav), float(t))
    assert v.link_state(20.0 + LINK_REGAINED_SHOW_S - 0.1) == "regained"
    assert v.link_state(20.0 + LINK_REGAINED_SHOW_S + 0.1) == "ok"


def test_a_gap_between_two_heartbeats_counts_even_unchecked() -> None:
    fleet = Fleet(255)
    mav = _codec(1)
    fleet.apply(_heartbeat(mav), 0.0)
    fleet.apply(_heartbeat(mav), 10.0)  # no tick in between
    (v,) = fleet.vehicles()
    assert v.link_losses == 1 and v.link_state(10.0) == "regained"


@pytest.fixture
def lossy_gcs() -> Iterator[tuple[LossyProcess, int]]:
    gcs_port, listen = free_udp_port(), free_udp_port()
    proxy = start_lossy(["--listen", f"127.0.0.1:{listen}", "--to", f"127.0.0.1:{gcs_port}"])
    sitl = start_sitl(["--gcs", f"127.0.0.1:{listen}", "--api", "none", "--gcs-local-port", "0",
                       "--bind", "127.0.0.1"])  # fmt: skip
    try:
        yield proxy, gcs_port
    finally:
        sitl.stop()
        proxy.stop()


def topbar(app: GcsApp) -> str:
    return str(app.main.query_one("#topbar").render())


def test_app_shows_link_lost_and_regained(lossy_gcs: tuple[LossyProcess, int]) -> None:
    proxy, port = lossy_gcs

    async def body() -> None:
        app = make_app(GcsConfig(url=f"udpin:127.0.0.1:{port}"))
        async with app.run_test(size=(100, 30)) as pilot:
            await until(pilot, lambda: "POSCTL" in text_of(app, StatusPanel), 10, "vehicle")
            assert "LINK" not in topbar(app)
            proxy.outage(True)
            await until(pilot, lambda: "LINK LOST" in topbar(app), LINK_LOST_S + 3, "LINK LOST")
            assert "LINK LOST" in text_of(app, StatusPanel)
            proxy.outage(False)
            await until(pilot, lambda: "link regained" in topbar(app), 5, "link regained")
            assert "LINK LOST" not in text_of(app, StatusPanel)
            texts = [line.text for line in app.current_vehicle().status_log]
            assert any("heartbeat lost" in t for t in texts)
            assert any("heartbeat regained after" in t for t in texts)

    asyncio.run(body())
