"""``quadlink bench --only gcs``: the highest telemetry rate the GCS keeps up with.

The GCS runs headless (Textual's test driver, 200x50, the Plots tab: the costliest view
to draw) in this process; ``gcs.loadgen``, a separate process, floods it at a ladder of
rates, a few seconds each, stopping at the first rate it does not keep up with. Keeping
up is what tests/processes/test_gcs_load.py asserts at 1000 msg/s, applied at every rung: it
receives what is sent, loses (almost) nothing, the screen refreshes, and the newest
sample on screen stays young and does not age over the window.

The same ladder runs again with the rate spread over a hundred system ids
(``gcs.loadgen --vehicles 100``) on the Fleet tab, whose hundred rows are redrawn as they
change: issue 18's "a hundred vehicles at full telemetry", against the baseline of a
hundred vehicles' default telemetry.
"""

from __future__ import annotations

import asyncio
import math
import re
import resource
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs import loadgen
from gcs.app import GcsConfig, make_app
from gcs.model import Fleet
from gcs.reader import Reader
from quadlink.io.process import die_with_parent, free_udp_port
from quadlink.io.udp import pack_datagrams
from quadlink.links import open_connection
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.dialect import mavlink2
from quadlink.measure import Figure, figure

REPO = Path(__file__).resolve().parent.parent
#: Offered rates, msg/s (half of them ATTITUDE, see gcs.loadgen); the ladder stops at the
#: first rung the GCS fails, and the figure is the rung below (a lower bound if it
#: passes them all).
#: gcs.loadgen's own ceiling is measured in the same run (``loadgen_max_rate``).
RATES_HZ = (1000.0, 3000.0, 6000.0, 10000.0, 15000.0, 20000.0, 30000.0, 40000.0, 50000.0)
QUICK_RATES_HZ = (1000.0, 3000.0, 6000.0, 10000.0, 15000.0, 20000.0)
#: The fleet ladder: a hundred vehicles, per-vehicle rates x 100. Issue 18's target is
#: 37 200 msg/s, a hundred vehicles at PX4's ONBOARD-mode telemetry (372 msg/s each);
#: the ladder goes past it (40 000 and more) to show the margin.
FLEET_VEHICLES = 100
FLEET_TARGET_MSG_PER_S = 37200.0
FLEET_RATES_HZ = (3000.0, 10000.0, 20000.0, 30000.0, 37200.0, 44000.0, 52000.0, 60000.0)
QUICK_FLEET_RATES_HZ = (3000.0, 10000.0, 20000.0, 30000.0, 37200.0, 44000.0)
#: Keeping up: received at least this share of what was offered (the window's edges
#: cut bursts of the sender's 1 ms pacing) ...
MIN_RECEIVED_SHARE = 0.95
#: ... with at most this share lost (sequence gaps; 0.1 %: a rare kernel-buffer drop) ...
MAX_LOST_SHARE = 0.001
#: ... the newest sample on screen never older than this (s) ...
MAX_AGE_S = 0.5
#: ... and not ageing from the first third of the window to the last by more than this.
MAX_AGE_GROWTH_S = 0.1
#: Screen refreshes per second at least (the app refreshes at 10 Hz).
MIN_DRAWS_PER_S = 5.0


@dataclass(frozen=True, slots=True)
class Rung:
    """One offered rate and what the GCS made of it."""

    offered_hz: float
    received_hz: float
    lost: int
    received: int
    cpu_pct: float
    draws_per_s: float
    age_mean_ms: float
    age_max_ms: float
    age_growth_ms: float

    @property
    def cpu_us_per_msg(self) -> float:
        return self.cpu_pct * 1e4 / self.received_hz if self.received_hz > 0 else math.nan

    @property
    def kept_up(self) -> bool:
        return (
            self.received_hz >= MIN_RECEIVED_SHARE * self.offered_hz
            and self.lost <= MAX_LOST_SHARE * max(1, self.received)
            and self.draws_per_s >= MIN_DRAWS_PER_S
            and self.age_max_ms < MAX_AGE_S * 1e3
            and self.age_growth_ms < MAX_AGE_GROWTH_S * 1e3
        )


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _loadgen(port: int, rate_hz: float, duration_s: float,
             vehicles: int = 1) -> subprocess.Popen[str]:  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-m", "gcs.loadgen", "--to",
                             f"udpout:127.0.0.1:{port}", "--rate-hz", str(rate_hz),
                             "--duration-s", str(duration_s), "--vehicles", str(vehicles)],
                            cwd=REPO, stdout=subprocess.PIPE, text=True,
                            preexec_fn=die_with_parent)  # fmt: skip
    assert proc.stdout is not None
    if not proc.stdout.readline().startswith("READY"):
        proc.kill()
        raise RuntimeError("gcs.loadgen did not start")
    return proc


def loadgen_max_rate(duration_s: float = 1.0, vehicles: int = 1) -> float:
    """Messages per second ``gcs.loadgen`` sends flat out (``--rate-hz inf``) to a bound
    socket nobody reads: its own ceiling, to compare with the GCS's figure."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    try:
        out = subprocess.run([sys.executable, "-m", "gcs.loadgen", "--to",
                              f"udpout:127.0.0.1:{sink.getsockname()[1]}", "--rate-hz", "inf",
                              "--duration-s", str(duration_s), "--vehicles", str(vehicles)],
                             cwd=REPO, capture_output=True, text=True, timeout=60,
                             preexec_fn=die_with_parent).stdout  # fmt: skip
    finally:
        sink.close()
    match = re.search(r"SENT (\d+) in ([\d.]+) s", out)
    if match is None:
        raise RuntimeError(f"gcs.loadgen did not report: {out[-200:]!r}")
    return int(match.group(1)) / float(match.group(2))


def reader_us_per_msg(vehicles: int, messages: int = 100_000, fast: bool = True) -> float:
    """CPU-seconds per message of the reader's work on ``gcs.loadgen``'s datagrams (37 200
    msg/s' 1 ms slices over ``vehicles`` ids), in this process, no socket: the model
    update of ``Reader._run`` (fast path, or with ``fast=False`` every frame through
    pymavlink objects) plus its 10 ms housekeeping, clocked by CPU time, so a busy
    machine moves it little."""
    codecs = [MavlinkCodec(1 + i, 1) for i in range(vehicles)]
    heartbeat = mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4,
        mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0x00030000, mavlink2.MAV_STATE_STANDBY, 3)
    datagrams = pack_datagrams([c.encode(heartbeat) for c in codecs])
    per_slice, t0, sent = int(FLEET_TARGET_MSG_PER_S * 1e-3), 1000.0, 0
    while sent < messages:
        frames = []
        for _ in range(per_slice):
            index, k = divmod(sent, 4)
            vehicle = index % vehicles
            t = t0 + sent / FLEET_TARGET_MSG_PER_S
            frames.append(codecs[vehicle].encode(loadgen._message(k, t, t0, vehicle)))
            sent += 1
        datagrams += pack_datagrams(frames)
    connection: Any = open_connection(f"udpin:127.0.0.1:{free_udp_port()}",
                                      source_system=255, source_component=190)  # fmt: skip
    try:
        reader = Reader(connection, Fleet(255), _NoLock())
        reader._send = lambda msg: None  # type: ignore[method-assign]  # nobody to send to
        folder = reader.folder if fast else None
        start = time.process_time()
        next_housekeeping_s = -math.inf
        for data in datagrams:
            now_s = reader.clock()
            if now_s >= next_housekeeping_s:
                next_housekeeping_s = now_s + 0.01
                reader._housekeeping(now_s)
            if folder is not None:
                with reader.lock:
                    folder.feed(data, now_s, reader._receive_frames)
            else:
                for msg in connection.messages_of(data):
                    reader._receive(msg)
        cpu_s = time.process_time() - start
    finally:
        connection.close()
    return cpu_s / sent * 1e6


class _NoLock:
    """The reader's lock, uncontended (no UI in this measurement)."""

    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None


def _rung(rate: float, rx: int, lost: int, cpu_s: float, dt: float,
          samples: Sequence[tuple[float, int, float]]) -> Rung:  # fmt: skip
    """A rung from a window's counters and screen samples (refresh time, ATTITUDE stamp)."""
    ages = [((int(t * 1000) - ms) & 0xFFFFFFFF) / 1000 for t, ms, _ in samples] or [math.inf]
    third = max(1, len(ages) // 3)
    growth = statistics.mean(ages[-third:]) - statistics.mean(ages[:third])
    return Rung(rate, rx / dt, lost, rx, 100.0 * cpu_s / dt, len(samples) / dt,
                statistics.mean(ages) * 1e3, max(ages) * 1e3, growth * 1e3)  # fmt: skip


async def _ladder(rates_hz: Sequence[float], settle_s: float, measure_s: float,
                  vehicles: int = 1, tab: str = "2") -> list[Rung]:  # fmt: skip
    """The ladder, its counters over every vehicle (one, or a fleet on ``tab``)."""
    port = free_udp_port()
    app = make_app(GcsConfig(url=f"udpin:127.0.0.1:{port}"))
    rungs: list[Rung] = []
    async with app.run_test(size=(200, 50)) as pilot:
        for rate in rates_hz:
            gen = _loadgen(port, rate, 600.0, vehicles)  # stopped when the rung is done
            try:
                deadline = time.monotonic() + 10.0
                while not ((v := app.current_vehicle()) and v.attitude_stamp_ms > 0
                           and len(app.fleet.vehicles()) >= vehicles):  # fmt: skip
                    if time.monotonic() > deadline:
                        raise RuntimeError("no telemetry from gcs.loadgen")
                    await pilot.pause(0.05)
                if not rungs:
                    await pilot.press(tab)  # the Plots tab (one vehicle), Fleet (many)
                    await pilot.pause(settle_s)  # its first draws
                await pilot.pause(settle_s)  # past the new sender's sequence restart
                rx0, lost0, cpu0, t0 = _received(app), _lost(app), _cpu_s(), time.monotonic()
                app.shown_samples.clear()
                while time.monotonic() - t0 < measure_s:
                    await pilot.pause(0.1)
                dt = time.monotonic() - t0
                rx, lost, cpu = _received(app) - rx0, _lost(app) - lost0, _cpu_s() - cpu0
                samples = list(app.shown_samples)
            finally:
                gen.terminate()
                gen.communicate(timeout=10)
            rungs.append(_rung(rate, rx, lost, cpu, dt, samples))
            rung = rungs[-1]
            print(f"gcs bench: {vehicles} id(s) at {rate:g} msg/s: {rung}", file=sys.stderr)
            if not rung.kept_up:
                break
    return rungs


def _received(app: Any) -> int:
    return sum(v.link.received for v in app.fleet.by_sysid.values())


def _lost(app: Any) -> int:
    return sum(v.link.lost for v in app.fleet.by_sysid.values())


def bench_gcs(quick: bool, vehicle_rate_msg_per_s: float = math.nan) -> dict[str, Figure]:
    """Figures of the ladder; ``vehicle_rate_msg_per_s`` (one SITL vehicle's default
    telemetry) is the baseline of the top rate, so its ratio counts vehicles."""
    rates = QUICK_RATES_HZ if quick else RATES_HZ
    generator_max = loadgen_max_rate()
    rungs = asyncio.run(_ladder(rates, 1.0, 2.0 if quick else 4.0))
    kept = [r for r in rungs if r.kept_up]
    if not kept:
        raise RuntimeError(f"the GCS did not keep up with {rates[0]:g} msg/s: {rungs[0]}")
    top = kept[-1]
    failed = rungs[-1] if not rungs[-1].kept_up else None
    beyond = ("the whole ladder (a lower bound)" if failed is None else
              f"not {failed.offered_hz:g} (lost {failed.lost}, received "
              f"{failed.received_hz:.0f}/s, age max {failed.age_max_ms:.0f} ms)")  # fmt: skip
    return {
        "gcs_max_rate_kept_up_msg_per_s": figure(
            top.offered_hz, "msg/s", vehicle_rate_msg_per_s,
            f"highest offered rate with no lag and <= 0.1 % loss, headless Plots tab; {beyond}; "
            "baseline: one vehicle's default telemetry"),
        "gcs_received_at_max_msg_per_s": figure(
            top.received_hz, "msg/s", top.offered_hz, "received / offered at that rate"),
        "gcs_cpu_at_max_percent": figure(
            top.cpu_pct, "% of a core", math.nan, "GCS process (reader thread + UI)"),
        "gcs_loadgen_max_msg_per_s": figure(
            generator_max, "msg/s", top.offered_hz,
            "gcs.loadgen flat out (frames packed as quadlink sitl packs them) to a socket "
            "nobody reads, same run; ratio > 1: the generator was not the GCS figure's limit"),
        "gcs_sample_age_at_max_ms": figure(
            top.age_mean_ms, "ms", math.nan,
            f"newest sample on screen, mean (max {top.age_max_ms:.0f} ms)"),
        "gcs_reader_us_per_msg": figure(
            reader_us_per_msg(1), "us/msg", reader_us_per_msg(1, fast=False),
            "the reader's model update per message, one id, in process on gcs.loadgen's "
            "datagrams (CPU time); baseline: every frame through pymavlink objects"),
        "gcs_cpu_us_per_msg_at_max": figure(
            top.cpu_us_per_msg, "us/msg", math.nan,
            "GCS process CPU-seconds per message received (reader + UI; the UI's share is "
            "per refresh, so it falls as the rate rises): the figure a busy machine moves least"),
        **_bench_fleet(quick, vehicle_rate_msg_per_s),
    }  # fmt: skip


def _bench_fleet(quick: bool, vehicle_rate_msg_per_s: float) -> dict[str, Figure]:
    rates = QUICK_FLEET_RATES_HZ if quick else FLEET_RATES_HZ
    generator_max = loadgen_max_rate(vehicles=FLEET_VEHICLES)
    rungs = asyncio.run(_ladder(rates, 2.0, 2.0 if quick else 4.0, FLEET_VEHICLES, "6"))
    kept = [r for r in rungs if r.kept_up]
    top = kept[-1] if kept else None
    failed = rungs[-1] if not rungs[-1].kept_up else None
    beyond = ("the whole ladder" if failed is None else
              f"not {failed.offered_hz:g} (lost {failed.lost}, received "
              f"{failed.received_hz:.0f}/s, age max {failed.age_max_ms:.0f} ms)")  # fmt: skip
    n = FLEET_VEHICLES
    return {
        f"gcs_fleet{n}_max_rate_kept_up_msg_per_s": figure(
            top.offered_hz if top else 0.0, "msg/s", n * vehicle_rate_msg_per_s,
            f"{n} vehicles on one link, headless Fleet tab, same criteria; {beyond}; "
            f"baseline: {n} vehicles' default telemetry"),
        f"gcs_fleet{n}_cpu_at_max_percent": figure(
            top.cpu_pct if top else math.nan, "% of a core", math.nan,
            "GCS process (reader thread + UI)"),
        f"gcs_fleet{n}_reader_us_per_msg": figure(
            reader_us_per_msg(n), "us/msg", reader_us_per_msg(n, fast=False),
            f"as gcs_reader_us_per_msg over {n} ids"),
        f"gcs_fleet{n}_cpu_us_per_msg_at_max": figure(
            top.cpu_us_per_msg if top else math.nan, "us/msg", math.nan,
            "GCS process CPU-seconds per message received, at that rate"),
        f"gcs_fleet{n}_sample_age_at_max_ms": figure(
            top.age_mean_ms if top else math.nan, "ms", math.nan,
            f"newest sample on screen, mean (max {top.age_max_ms if top else math.nan:.0f} ms)"),
        f"gcs_fleet{n}_vs_target": figure(
            top.offered_hz if top else 0.0, "msg/s", FLEET_TARGET_MSG_PER_S,
            f"kept up over {n} ids / issue 18's {FLEET_TARGET_MSG_PER_S:g} msg/s ({n} vehicles "
            "at PX4's ONBOARD rates); >= 1: the target is held"),
        f"gcs_fleet{n}_loadgen_max_msg_per_s": figure(
            generator_max, "msg/s", top.offered_hz if top else math.nan,
            f"gcs.loadgen --vehicles {n} flat out, same run; ratio > 1: not the limit"),
    }  # fmt: skip
