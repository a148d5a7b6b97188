"""How a ``quadlink sitl --count N`` fleet scales: CPU, real-time factor, memory, datagrams.

One fleet child at real time with PX4's default links (every GCS link to one GCS port,
the API links to 14540 + i, 14549 from i = 10), here on loopback ports this process
holds open: the GCS port is read and every frame counted by (system id, message id)
without decoding, the API ports are drained. Over a wall-clock window after a settling
second: the child's CPU (user + system, from /proc), its RSS, the datagrams that
arrived, and each vehicle's streams against their nominal rates on the wall clock.
``python -m quadlink.apps.fleet_bench 1 10 100`` prints the scaling table of
docs/benchmarks.md; ``quadlink bench --only fleet`` runs a short N = 100 point.
"""

from __future__ import annotations

import os
import re
import select
import socket
import struct
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from quadlink.io.process import die_with_parent
from quadlink.measure import Figure, figure

REPO = Path(__file__).resolve().parents[2]
#: MAVLink 2 framing (mavlink.io/en/guide/serialization.html): STX 0xFD, then len,
#: incompat_flags, compat_flags, seq, sysid, compid, msgid (3 bytes LE); a 10-byte
#: header, the payload, a 2-byte CRC and, with incompat flag 0x01, a 13-byte signature.
STX2 = 0xFD
HEADER_BYTES = 10
CRC_BYTES = 2
SIGNATURE_BYTES = 13
ATTITUDE_ID = 30
#: Streams fast enough to judge on a few wall seconds (one message more or less at
#: the window's edges is under 3 % of their count).
JUDGED_MIN_RATE_HZ = 10.0
SETTLE_S = 2.0
#: API remotes the fleet uses: 14540 + i up to i = 9 (sitl/fleet.py).
API_PORTS = 10


@dataclass(frozen=True, slots=True)
class FleetPoint:
    count: int
    wall_s: float
    cpu_percent: float
    """Of one core (100 = one core busy), the child's user + system time."""
    real_time_factor: float
    """The slowest vehicle's simulated seconds (ATTITUDE stamps) per wall second."""
    rss_mb: float
    datagrams_per_s: float
    """Arriving at the GCS and API ports together."""
    worst_stream_fraction: float
    """Lowest received/nominal over every vehicle and every stream >= 10 Hz."""
    worst_vehicle_fraction: float
    """Lowest received/nominal over vehicles, all their default streams together."""


def _bind_block(n: int) -> list[socket.socket]:
    """``n`` UDP sockets on consecutive loopback ports (retried until a block is free)."""
    for _ in range(200):
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind(("127.0.0.1", 0))
        base = probe.getsockname()[1]
        socks = [probe]
        try:
            for k in range(1, n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + k))
            return socks
        except OSError:
            for s in socks:
                s.close()
    raise RuntimeError(f"no block of {n} free UDP ports")


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _rss_mb(pid: int) -> float:
    match = re.search(r"VmRSS:\s+(\d+) kB", Path(f"/proc/{pid}/status").read_text())
    return int(match.group(1)) / 1024.0 if match else float("nan")


def _count_frames(data: bytes, vehicle: int, counts: Counter[tuple[int, int]],
                  stamps: dict[int, int]) -> None:  # fmt: skip
    """Count the MAVLink 2 frames of one datagram by (vehicle, msgid); note ATTITUDE
    stamps. A vehicle is its GCS link's source port: past 254 vehicles ids repeat."""
    i, end = 0, len(data)
    while i + HEADER_BYTES <= end and data[i] == STX2:
        length = data[i + 1]
        msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        counts[(vehicle, msgid)] += 1
        if msgid == ATTITUDE_ID and length >= 4:
            stamps[vehicle] = struct.unpack_from("<I", data, i + HEADER_BYTES)[0]
        i += HEADER_BYTES + length + CRC_BYTES + (SIGNATURE_BYTES if data[i + 2] & 1 else 0)


def measure_fleet(count: int, wall_s: float = 5.0, extra_args: Sequence[str] = ()) -> FleetPoint:
    """Run an N-vehicle fleet child at real time and measure it (see the module doc)."""
    # What the GCS port gets: each vehicle's GCS link streams PX4's NORMAL-mode rates.
    from sitl.autopilot.telemetry import PX4_NORMAL_RATES_HZ as GCS_RATES_HZ

    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    gcs.bind(("127.0.0.1", 0))
    api = _bind_block(API_PORTS)
    for s in api:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    socks = [gcs, *api]
    for s in socks:
        s.setblocking(False)
    args = [sys.executable, "-m", "quadlink.cli", "sitl", "--count", str(count),
            "--gcs", f"127.0.0.1:{gcs.getsockname()[1]}", "--gcs-local-port", "0",
            "--api", f"127.0.0.1:{api[0].getsockname()[1]}", "--api-local-port", "0",
            *extra_args]  # fmt: skip
    proc = subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=die_with_parent)  # fmt: skip
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 300.0
        while True:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f"fleet of {count} not READY: {proc.stderr.read()[-300:]}")  # type: ignore[union-attr]
            ready, _, _ = select.select([proc.stdout], [], [], 0.5)
            if ready and proc.stdout.readline().startswith("READY"):
                break
        counts: Counter[tuple[int, int]] = Counter()
        stamps: dict[int, int] = {}
        datagrams = 0
        t_settled = time.monotonic() + SETTLE_S
        t_end = t_settled + wall_s
        measuring = False
        cpu0 = stamps0 = None
        while True:
            now = time.monotonic()
            if not measuring and now >= t_settled:
                measuring, counts, datagrams = True, Counter(), 0
                cpu0, stamps0 = _cpu_s(proc.pid), dict(stamps)
                t_start = now
            if now >= t_end:
                break
            readable, _, _ = select.select(socks, [], [], 0.05)
            for s in readable:
                while True:
                    try:
                        data, addr = s.recvfrom(65536)
                    except BlockingIOError:
                        break
                    datagrams += 1
                    if s is gcs:
                        _count_frames(data, addr[1], counts, stamps)
        wall = time.monotonic() - t_start
        cpu = _cpu_s(proc.pid) - (cpu0 or 0.0)
        rss = _rss_mb(proc.pid)
    finally:
        proc.terminate()
        try:
            proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
        for s in socks:
            s.close()
    sysids = sorted({sysid for sysid, _ in counts})
    stream_fractions = [counts[(sysid, msg)] / (rate * wall)
                        for sysid in sysids for msg, rate in GCS_RATES_HZ.items()
                        if rate >= JUDGED_MIN_RATE_HZ]  # fmt: skip
    nominal = sum(GCS_RATES_HZ.values()) * wall
    per_vehicle = Counter[int]()
    for (sysid, _), n in counts.items():
        per_vehicle[sysid] += n
    expected_ids = count
    vehicle_fractions = [per_vehicle[s] / nominal for s in sysids] + [0.0] * (
        expected_ids - len(sysids))
    assert stamps0 is not None
    rtf = min(((stamps.get(s, 0) - stamps0.get(s, 0)) / 1000.0 / wall for s in sysids),
              default=0.0)  # fmt: skip
    return FleetPoint(count, wall, 100.0 * cpu / wall, rtf, rss, datagrams / wall,
                      min(stream_fractions, default=0.0), min(vehicle_fractions, default=0.0))


def bench_fleet(quick: bool) -> dict[str, Figure]:
    """``quadlink bench --only fleet``: N = 100 at real time, judged against issue 18's
    target (every stream at >= 95 % of its nominal rate on the wall clock)."""
    point = measure_fleet(100, 3.0 if quick else 6.0)
    note = (f"100 vehicles in one process at real time, default links; CPU "
            f"{point.cpu_percent:.0f} % of a core, {point.datagrams_per_s:,.0f} datagrams/s, "
            f"RSS {point.rss_mb:.0f} MB; baseline: issue 18's 95 %")  # fmt: skip
    return {
        "fleet100_worst_stream_rate": figure(100.0 * point.worst_stream_fraction, "% nominal",
                                             95.0, note),
        "fleet100_real_time_factor": figure(point.real_time_factor, "x", 1.0, note),
    }


def main(argv: Sequence[str] | None = None) -> int:
    counts = [int(a) for a in (sys.argv[1:] if argv is None else argv)] or [1, 10, 100]
    print("| N | CPU % of a core | real-time factor | RSS MB | MB/vehicle | datagrams/s "
          "| worst stream | worst vehicle |")
    print("|---|---|---|---|---|---|---|---|")
    for n in counts:
        p = measure_fleet(n)
        print(f"| {n} | {p.cpu_percent:.0f} | {p.real_time_factor:.3f} | {p.rss_mb:.0f} | "
              f"{p.rss_mb / n:.2f} | {p.datagrams_per_s:,.0f} | "
              f"{100 * p.worst_stream_fraction:.1f} % | {100 * p.worst_vehicle_fraction:.1f} % |",
              flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
