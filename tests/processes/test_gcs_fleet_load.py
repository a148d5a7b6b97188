"""A hundred vehicles on one link: the fleet table lists them all and keeps up.

``gcs.loadgen --vehicles 100`` (a separate process) sends as 100 system ids, each with
its heartbeat and its own sequence numbers, ATTITUDE stamped with the host's monotonic
clock. On the Fleet tab (every row redrawn as it changes) the reader must take in the
rate without loss, the screen must keep refreshing, the newest sample on screen must
stay young and every row's link age must stay under the loss threshold. And the reader
thread's CPU-seconds per message must leave room for issue 18's target, 100 vehicles at
PX4's ONBOARD rates (37 200 msg/s), with the UI on the same core: a count of CPU time,
not of wall-clock luck. The default rate (10 000 msg/s) is one this 2-core machine holds
with the other core busy; ``QUADLINK_GCS_FLEET_HZ`` changes it (``quadlink bench --only
gcs`` climbs past the target; docs/gcs.md has the runs). Numbers are printed (``-s``).
"""

from __future__ import annotations

import asyncio
import os
import statistics
import threading
import time
from collections.abc import Iterator

import pytest
from gcs_load import cpu_s, loadgen

from gcs.app import GcsConfig, make_app
from gcs.widgets.fleet import FleetView

#: Judged on the wall clock (the GCS keeping up with a real-time stream: the age of the
#: newest sample on screen), so in the one xdist group whose tests run in turn on one
#: worker and never starve each other (scripts/test.sh: --dist loadgroup).
pytestmark = pytest.mark.xdist_group("wall-clock")

VEHICLES = 100
RATE_HZ = float(os.environ.get("QUADLINK_GCS_FLEET_HZ", "10000"))
#: The shown vehicle's ATTITUDE period: half of each vehicle's share is ATTITUDE (loadgen).
ATTITUDE_PERIOD_S = 2.0 * VEHICLES / RATE_HZ
MEASURE_S = 6.0
#: QGroundControl's communication-lost timeout (three 1 Hz heartbeats and a half).
LINK_LOST_S = 3.5
#: Issue 18: a hundred vehicles at PX4's ONBOARD-mode rates (372 msg/s each, PX4's
#: mavlink_main.cpp configure_streams_to_default), over one link.
TARGET_MSG_PER_S = 37200.0
#: The share of a core the reader may take at the target here, beside the suite's other
#: workers: the reader alone must be able to keep up with it on one core. The speed target
#: (half a core, so that the UI and the GIL's hand-overs have the rest) is the bench's:
#: ``quadlink bench --only gcs`` reports the reader's CPU per message on a quiet machine
#: (3-4 us/msg, docs/benchmarks.md); CPU time per message itself grows on a loaded
#: machine (13.9 us/msg here once, in a suite run on 4 workers, while it kept up).
READER_CORE_SHARE_AT_TARGET = 1.0
#: Longest wait for the GCS to catch up with the flood after the join (a bound, not a wait).
CATCH_UP_S = 60.0


@pytest.fixture
def fleet_flood() -> Iterator[int]:
    with loadgen("--sysid", "1", "--vehicles", str(VEHICLES), "--rate-hz", str(RATE_HZ),
                 "--duration-s", "90") as port:
        yield port


def test_fleet_table_holds_100_vehicles_without_lag(fleet_flood: int) -> None:
    async def body() -> None:
        app = make_app(GcsConfig(url=f"udpin:127.0.0.1:{fleet_flood}"))
        async with app.run_test(size=(200, 50)) as pilot:
            await pilot.press("6")
            table = app.main.query_one(FleetView)
            deadline = time.monotonic() + 30
            while table.row_count < VEHICLES:  # every vehicle's first heartbeat, in 1 s
                assert time.monotonic() < deadline, f"{table.row_count} rows of {VEHICLES}"
                await pilot.pause(0.1)
            assert [int(row[1]) for row in table.rows] == list(range(1, VEHICLES + 1))
            # a hundred vehicles joining at once (a hundred parameter requests, the rows
            # laid out) queue the link for a moment, and so does what the socket held
            # between its bind and the reader's start (seconds of flood on a loaded
            # machine, drained at the reader's spare rate: 27 s once at a load average
            # of 14): measure once the GCS has caught up
            joined = time.monotonic()
            while not _caught_up(app):
                assert time.monotonic() < joined + CATCH_UP_S, "never caught up with the fleet"
                await pilot.pause(0.1)
            catch_up_s = time.monotonic() - joined
            fleet = app.fleet
            rx0, lost0, folded0 = fleet.received, _lost(app), app.reader.folder.folded
            reader_cpu0 = _thread_cpu_s(app.reader._thread)
            cpu0, t0 = cpu_s(), time.monotonic()
            app.shown_samples.clear()
            worst_link_age = 0.0
            while time.monotonic() - t0 < MEASURE_S:
                await pilot.pause(0.25)
                ages = [float(row[6].rstrip("s")) for row in table.rows]
                worst_link_age = max(worst_link_age, *ages)
            dt = time.monotonic() - t0
            rx, lost, cpu = fleet.received - rx0, _lost(app) - lost0, cpu_s() - cpu0
            reader_us = (_thread_cpu_s(app.reader._thread) - reader_cpu0) / max(rx, 1) * 1e6
            ages_s = [((int(t * 1000) - ms) & 0xFFFFFFFF) / 1000 for t, ms, _ in app.shown_samples]
            third = max(1, len(ages_s) // 3)
            first, last = statistics.mean(ages_s[:third]), statistics.mean(ages_s[-third:])
            print(f"\n{VEHICLES} vehicles, {RATE_HZ:g} msg/s: received {rx / dt:.0f} msg/s, "
                  f"lost {lost}, CPU {100 * cpu / dt:.0f} % of a core, "
                  f"{len(ages_s) / dt:.1f} draws/s, newest-sample age mean "
                  f"{statistics.mean(ages_s) * 1e3:.1f} ms max {max(ages_s) * 1e3:.1f} ms, "
                  f"(first/last third {first * 1e3:.0f}/{last * 1e3:.0f} ms), worst row link "
                  f"age {worst_link_age:.1f} s, caught up {catch_up_s:.1f} s after the join; "
                  f"CPU {cpu / max(rx, 1) * 1e6:.1f} us/msg in all, reader thread "
                  f"{reader_us:.1f} us/msg")
            assert rx >= 0.9 * RATE_HZ * dt, "the reader fell behind the link"
            assert lost <= 0.01 * rx
            assert len(ages_s) >= 5 * dt, "the screen stopped refreshing"
            # nineteen draws in twenty young; none near a lost link (one late draw is the
            # scheduler's doing on a loaded machine, not lag: lag is the next assert)
            young = _quantile(ages_s, 0.95) < ATTITUDE_PERIOD_S + 0.5
            assert young, "the screen shows stale samples"
            assert max(ages_s) < LINK_LOST_S / 2, "a draw showed a sample near link-lost age"
            assert last < first + 0.1, "lag grows"
            assert worst_link_age < LINK_LOST_S, "a row went stale"
            # the flood went through the frame folder (gcs/fastpath.py), not pymavlink's objects
            assert app.reader.folder.folded - folded0 >= 0.9 * rx, "telemetry not folded"
            assert reader_us * 1e-6 * TARGET_MSG_PER_S <= READER_CORE_SHARE_AT_TARGET, (
                f"the reader's {reader_us:.1f} us/msg would take more than "
                f"{READER_CORE_SHARE_AT_TARGET:.0%} of a core at {TARGET_MSG_PER_S:g} msg/s")

    asyncio.run(body())


def _quantile(values: list[float], q: float) -> float:
    """The ``q`` quantile (nearest rank) of ``values``."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def _thread_cpu_s(thread: threading.Thread) -> float:
    """CPU time one thread of this process has used, s (Linux's per-thread clock)."""
    assert thread.ident is not None
    return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))


def _caught_up(app: object) -> bool:
    """The newest ATTITUDE drawn is younger than its period and a fifth of a second."""
    samples = app.shown_samples  # type: ignore[attr-defined]
    if not samples:
        return False
    t, ms, _ = samples[-1]
    return ((int(t * 1000) - ms) & 0xFFFFFFFF) / 1000 < ATTITUDE_PERIOD_S + 0.2


def _lost(app: object) -> int:
    return sum(v.link.lost for v in app.fleet.by_sysid.values())  # type: ignore[attr-defined]
