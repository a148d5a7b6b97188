"""The GCS keeps up with 1000 messages/s: the newest sample on screen stays young.

A synthetic vehicle (``gcs.loadgen``, a separate process) stamps ATTITUDE with the host's
monotonic clock; each screen refresh records the stamp of the newest ATTITUDE it drew,
so ``draw time - stamp`` is the age of what the user sees, socket-buffer queueing
included. A GCS that falls behind shows a growing age; one that drops shows loss.
Numbers are printed (``-s``) for the record; ``QUADLINK_GCS_LOAD_HZ`` changes the rate.
"""

from __future__ import annotations

import asyncio
import os
import statistics
import time
from collections.abc import Iterator

import pytest
from gcs_load import cpu_s, loadgen

from gcs.app import GcsConfig, make_app

#: Judged on the wall clock (the GCS keeping up with a real-time stream: the age of the
#: newest sample on screen), so in the one xdist group whose tests run in turn on one
#: worker and never starve each other (scripts/test.sh: --dist loadgroup).
pytestmark = pytest.mark.xdist_group("wall-clock")

RATE_HZ = float(os.environ.get("QUADLINK_GCS_LOAD_HZ", "1000"))
MEASURE_S = 6.0


@pytest.fixture
def flood() -> Iterator[int]:
    with loadgen("--rate-hz", str(RATE_HZ), "--duration-s", "60") as port:
        yield port


def test_keeps_up_with_1000_messages_per_second(flood: int) -> None:
    async def body() -> None:
        app = make_app(GcsConfig(url=f"udpin:127.0.0.1:{flood}"))
        async with app.run_test(size=(200, 50)) as pilot:
            deadline = time.monotonic() + 10
            while not (app.current_vehicle() and app.current_vehicle().attitude_stamp_ms > 0):
                assert time.monotonic() < deadline, "no telemetry from the load generator"
                await pilot.pause(0.05)
            await pilot.press("2")  # the plots are the costliest view to draw
            vehicle = app.current_vehicle()
            rx0, lost0, cpu0, t0 = (
                vehicle.link.received,
                vehicle.link.lost,
                cpu_s(),
                time.monotonic(),
            )
            app.shown_samples.clear()
            while time.monotonic() - t0 < MEASURE_S:
                await pilot.pause(0.1)
            dt = time.monotonic() - t0
            rx, lost, cpu = vehicle.link.received - rx0, vehicle.link.lost - lost0, cpu_s() - cpu0
            ages_s = [((int(t * 1000) - ms) & 0xFFFFFFFF) / 1000 for t, ms, _ in app.shown_samples]
            third = max(1, len(ages_s) // 3)
            first, last = statistics.mean(ages_s[:third]), statistics.mean(ages_s[-third:])
            mean_ms, max_ms = statistics.mean(ages_s) * 1e3, max(ages_s) * 1e3
            print(
                f"\nrate {RATE_HZ:g}/s: received {rx / dt:.0f} msg/s, lost {lost}, "
                f"CPU {100 * cpu / dt:.0f} % of a core, {len(ages_s) / dt:.1f} draws/s, "
                f"newest-sample age mean {mean_ms:.1f} ms max {max_ms:.1f} ms, "
                f"first third {first * 1e3:.1f} ms, last third {last * 1e3:.1f} ms"
            )
            assert rx >= 0.9 * RATE_HZ * dt, "the reader fell behind the link"
            assert lost <= 0.01 * rx
            assert len(ages_s) >= 5 * dt, "the screen stopped refreshing"
            assert max(ages_s) < 0.5, "the screen shows stale samples"
            assert last < first + 0.1, "lag grows"

    asyncio.run(body())


def test_bench_rung_keeps_up_only_without_loss_or_growing_lag() -> None:
    """``quadlink bench --only gcs`` climbs rates until a rung fails these checks."""
    from gcs.bench import _rung

    steady = [(100.0 + i / 10, int((100.0 + i / 10) * 1000) - 3, 0.0) for i in range(40)]
    ageing = [(t, ms - 30 * i, rx) for i, (t, ms, rx) in enumerate(steady)]
    assert _rung(1000.0, 4000, 0, 1.0, 4.0, steady).kept_up
    assert not _rung(1000.0, 4000, 40, 1.0, 4.0, steady).kept_up  # 1 % lost
    assert not _rung(1000.0, 3000, 0, 1.0, 4.0, steady).kept_up  # 75 % received
    assert not _rung(1000.0, 4000, 0, 1.0, 4.0, ageing).kept_up  # lag grows to 1.2 s
    assert not _rung(1000.0, 4000, 0, 1.0, 4.0, []).kept_up  # the screen never refreshed
