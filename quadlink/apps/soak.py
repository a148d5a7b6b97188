"""``quadlink soak``: a long headless flight through a lossy link, watched for growth.

A composition root like ``quadlink demo``: it starts ``quadlink lossy``, ``quadlink sitl
--speedup X`` (default telemetry rates, its offboard link through the proxy) and
``quadlink offboard --scenario hover`` for the given simulated minutes, samples each
child's resident memory (``VmRSS`` in ``/proc/PID/status``) twice a wall second, and
reports the flight's bands, the proxy's counts (its queue is bounded) and the memory
figures as JSON. The verdict is the caller's (``tests/processes/test_soak.py`` states the bounds).
Children run in their own process groups and are stopped in a ``finally``.

The offboard program runs on the wall clock, so a host stall of S wall seconds holds its
last setpoint for ``speedup`` x S simulated ones. The SITL records its link (``--tlog``,
stamped on the vehicle's clock); from it the report gives, per simulated minute, the age
of the setpoint the vehicle held (its arrival time minus the stamp of the telemetry it
was computed from, both on the vehicle's clock) and the altitude the vehicle reported:
a minute where every setpoint was fresh judges the controller, one with a stale setpoint
judges the host.
"""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadlink.apps.demo import DemoError
from quadlink.cliutil import ArgumentParser, run_main
from quadlink.io.process import Child, ChildError, counts, free_udp_port

#: Wall seconds between memory samples.
SAMPLE_PERIOD_S = 0.5
#: The baseline sample is taken this long (wall) after the offboard starts flying, once
#: imports, kernel compilation and socket buffers have settled.
WARMUP_S = 5.0
#: Memory samples left out at the end of a child's run (its summary, its shut-down).
TAIL_SAMPLES = 6
#: Oldest setpoint (simulated s) a minute may hold to count as fresh. Physics: the
#: super-twisting thrust chatters across its whole range (docs/sitl.md: a 0.3 s hold moved
#: the hover ~0.9 m, ~20 m/s^2), so a held setpoint accelerates the vehicle by up to
#: ~20 m/s^2 and a 0.25 s hold moves it at most 1/2 a t^2 ~ 0.6 m: inside the 2 m a fresh
#: minute is judged by. The offboard's nominal setpoint age is 10-130 ms (its 100 Hz
#: telemetry, the link's latency, the program's own at speed-up).
FRESH_SETPOINT_S = 0.25
#: Simulated seconds before a minute that must be fresh too: the hover's recovery from a
#: stale stretch (the super-twisting loop settles within ~10 s; docs/offboard.md).
RECOVERY_S = 20.0
#: PX4's offboard-loss timeout COM_OF_LOSS_T (default 1 s; its maximum 60 s), simulated s.
#: The soak scales it by the speed-up so the vehicle's watchdog allows the wall-clock
#: offboard program the same wall second it allows it at 1x: a host stall is then a stale
#: stretch (judged on the vehicle's clock), not a failsafe that ends the soak.
OFFBOARD_LOSS_S, OFFBOARD_LOSS_MAX_S = 1.0, 60.0

#: MAVLink message ids read from the vehicle's log (common.xml).
_SET_ATTITUDE_TARGET, _LOCAL_POSITION_NED = 82, 32
_STAMP = struct.Struct(">Q")


@dataclass(frozen=True, slots=True)
class SoakConfig:
    sim_minutes: float = 10.0
    speedup: float = 8.0
    """Simulated seconds per wall second of the SITL. The offboard program runs on the
    wall clock, so every wall millisecond of its latency is ``speedup`` simulated ones:
    at 12x on two cores its loop falls to ~60 Hz and the hover leaves its 5 cm band."""
    drop: float = 0.05
    duplicate: float = 0.01
    reorder: float = 0.01
    reorder_ms: float = 10.0
    """Simulated ms a reordered datagram is held back (scaled to wall time for the proxy)."""
    jitter_ms: float = 1.0
    """Simulated ms of uniform jitter (scaled to wall time for the proxy)."""
    seed: int = 1
    altitude_m: float = 2.5
    ready_timeout_s: float = 180.0


def rss_kb(pid: int) -> int | None:
    """Resident set size of a process, kB (None once it has gone)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _slope_kb_per_min(samples: list[tuple[float, int]]) -> float:
    """Least-squares slope of RSS over wall time, kB per wall minute."""
    if len(samples) < 3:
        return math.nan
    n = len(samples)
    mt = sum(t for t, _ in samples) / n
    mr = sum(r for _, r in samples) / n
    var = sum((t - mt) ** 2 for t, _ in samples)
    return 60.0 * sum((t - mt) * (r - mr) for t, r in samples) / var if var else math.nan


def _frames(data: bytes) -> Iterator[tuple[float, int, bytes]]:
    """(stamp s, message id, payload) of each record of a ``.tlog`` (quadlink/mavlink/tlog.py:
    an 8-byte big-endian microsecond stamp, then one MAVLink 1 or 2 frame)."""
    i, n = 0, len(data)
    while i + 8 + 8 <= n:
        stamp = _STAMP.unpack_from(data, i)[0] * 1e-6
        j = i + 8
        magic, length = data[j], data[j + 1]
        if magic == 0xFD:  # MAVLink 2: 10-byte header, CRC, 13-byte signature if flagged
            msgid = data[j + 7] | data[j + 8] << 8 | data[j + 9] << 16
            payload = data[j + 10 : j + 10 + length]
            size = 12 + length + (13 if data[j + 2] & 1 else 0)
        elif magic == 0xFE:  # MAVLink 1: 6-byte header, CRC
            msgid, payload, size = data[j + 5], data[j + 6 : j + 6 + length], 8 + length
        else:
            return  # not a frame: a torn or foreign file ends the scan
        yield stamp, msgid, payload
        i = j + size


def vehicle_clock_minutes(tlog: Path, altitude_m: float) -> dict[str, Any]:
    """Per simulated minute of the flight (after the first), from the vehicle's own log:
    the oldest setpoint it held and its worst altitude error; ``fresh`` when every
    setpoint of the minute and of the RECOVERY_S before it was at most FRESH_SETPOINT_S old.
    """
    data = tlog.read_bytes() if tlog.is_file() else b""
    offset = math.inf  # tlog stamp - vehicle time since boot (both on the vehicle's clock)
    arrivals: list[tuple[float, float]] = []  # (stamp, stamp of the setpoint's telemetry)
    altitude: list[tuple[float, float]] = []
    for stamp, msgid, payload in _frames(data):
        if msgid == _LOCAL_POSITION_NED:
            payload = payload.ljust(16, b"\0")  # MAVLink 2 trims trailing zeros
            boot_ms, z_down = struct.unpack_from("<I8xf", payload)
            offset = min(offset, stamp - boot_ms / 1000.0)
            altitude.append((stamp, -z_down))
        elif msgid == _SET_ATTITUDE_TARGET:
            arrivals.append((stamp, struct.unpack_from("<I", payload.ljust(4, b"\0"))[0] / 1000))
    if not arrivals or not math.isfinite(offset):
        return {"minutes": [], "fresh_minutes": 0}
    t0, t_end = arrivals[0][0], arrivals[-1][0]
    # Age of the setpoint in force just before the next one arrives (and at the end).
    ages = [(t_next, t_next - offset - made) for (_, made), (t_next, _) in
            zip(arrivals, arrivals[1:] + [(t_end, 0.0)], strict=True)]  # fmt: skip
    minutes: list[dict[str, Any]] = []
    for m in range(1, int((t_end - t0) // 60.0)):
        start, stop = t0 + 60.0 * m, t0 + 60.0 * (m + 1)
        held = [age for t, age in ages if start - RECOVERY_S <= t < stop]
        errors = [abs(alt - altitude_m) for t, alt in altitude if start <= t < stop]
        if held and errors:
            oldest = max(held)
            minutes.append({"minute": m, "oldest_setpoint_s": round(oldest, 3),
                            "fresh": oldest <= FRESH_SETPOINT_S,
                            "altitude_error_max_m": round(max(errors), 4)})  # fmt: skip
    return {"minutes": minutes, "fresh_minutes": sum(m["fresh"] for m in minutes),
            "fresh_setpoint_s": FRESH_SETPOINT_S, "recovery_s": RECOVERY_S}


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def run(config: SoakConfig, say: Callable[[str], None] = _stderr) -> dict[str, Any]:
    """Fly the soak; returns the report (DemoError if a child fails to start or finish)."""
    sim_s = config.sim_minutes * 60.0
    listen, offboard_port = free_udp_port(), free_udp_port()
    children: list[Child] = []
    flying = threading.Event()
    logs = tempfile.TemporaryDirectory(prefix="quadlink-soak-")
    tlog = Path(logs.name) / "vehicle.tlog"
    loss_s = min(OFFBOARD_LOSS_S * config.speedup, OFFBOARD_LOSS_MAX_S)

    def on_offboard_line(line: str) -> None:
        if line.startswith("OFFBOARD: flying"):
            flying.set()
        elif not line.startswith("vehicle: "):
            say(f"offboard: {line}")

    try:
        lossy = Child.start("lossy", ["lossy", "--listen", f"127.0.0.1:{listen}", "--to",
                                      f"127.0.0.1:{offboard_port}", "--drop", f"{config.drop}",
                                      "--duplicate", f"{config.duplicate}",
                                      "--reorder", f"{config.reorder}",
                                      "--reorder-ms", f"{config.reorder_ms / config.speedup:g}",
                                      "--jitter-ms", f"{config.jitter_ms / config.speedup:g}",
                                      "--seed", str(config.seed)])  # fmt: skip
        children.append(lossy)
        say(lossy.wait_ready(config.ready_timeout_s))
        sitl = Child.start("sitl", ["sitl", "--api", f"127.0.0.1:{listen}", "--gcs", "none",
                                    "--api-local-port", "0", "--bind", "127.0.0.1",
                                    "--speedup", f"{config.speedup:g}",
                                    "--param", f"COM_OF_LOSS_T={loss_s:g}",
                                    "--tlog", str(tlog)])  # fmt: skip
        children.append(sitl)
        say(sitl.wait_ready(config.ready_timeout_s))
        offboard = Child.start("offboard", ["offboard", "--url", f"udpin:127.0.0.1:{offboard_port}",
                                            "--scenario", "hover", "--altitude",
                                            f"{config.altitude_m}", "--duration", f"{sim_s:g}",
                                            "--json"], on_offboard_line)  # fmt: skip
        children.append(offboard)
        wall0 = time.monotonic()
        samples: dict[str, list[tuple[float, int]]] = {c.name: [] for c in children}
        baseline_at: float | None = None
        while offboard.proc.poll() is None:
            now = time.monotonic() - wall0
            if flying.is_set() and baseline_at is None:
                baseline_at = now + WARMUP_S
            for child in children:
                kb = rss_kb(child.proc.pid)
                if kb is not None and baseline_at is not None and now >= baseline_at:
                    samples[child.name].append((now, kb))
            if now > sim_s / config.speedup * 3 + 120:
                raise DemoError("the soak flight did not finish in three times its wall time")
            try:
                offboard.proc.wait(timeout=SAMPLE_PERIOD_S)
            except subprocess.TimeoutExpired:
                pass
        wall_s = time.monotonic() - wall0
        for thread in offboard.threads:
            thread.join(timeout=5.0)
        if offboard.proc.returncode != 0:
            err = "".join(offboard.stderr).strip().splitlines()
            raise DemoError(f"offboard failed: {err[-1] if err else offboard.proc.returncode}")
        flight = json.loads("".join(offboard.stdout))
    finally:
        for child in reversed(children):
            child.stop()
    try:
        vehicle_clock = vehicle_clock_minutes(tlog, config.altitude_m)
    finally:
        logs.cleanup()
    stopped = {c.name: next((line for line in c.stdout if line.startswith("STOPPED ")), "")
               for c in children if c.name != "offboard"}  # fmt: skip
    memory = {}
    for name, series in samples.items():
        # The offboard's last seconds are its summary and hand-back (numpy copies of the
        # whole flight log): not the flight's growth, so the end sample is taken before.
        series = series[:-TAIL_SAMPLES] if len(series) > 2 * TAIL_SAMPLES else series
        if series:
            memory[name] = {"start_kb": series[0][1], "end_kb": series[-1][1],
                            "growth_kb": series[-1][1] - series[0][1],
                            "max_kb": max(kb for _, kb in series),
                            "slope_kb_per_wall_min": round(_slope_kb_per_min(series), 1),
                            "samples": len(series),
                            "every_10s_kb": [kb for _, kb in series[::10]]}  # fmt: skip
    return {
        "config": {"sim_minutes": config.sim_minutes, "speedup": config.speedup,
                   "drop": config.drop, "duplicate": config.duplicate,
                   "reorder": config.reorder, "reorder_ms": config.reorder_ms,
                   "jitter_ms": config.jitter_ms},  # fmt: skip
        "wall_s": round(wall_s, 1),
        "memory": memory,
        "proxy": counts(stopped.get("lossy", "")),
        "sitl": counts(stopped.get("sitl", "")),
        "vehicle_clock": vehicle_clock,
        "flight": {k: flight.get(k) for k in ("sim_s", "setpoints", "settle_2pct_s",
                                               "settle_band_s", "altitude_error_last_30s_m",
                                               "altitude_error_per_minute_m",
                                               "altitude_in_band_fraction",
                                               "final", "handback", "link")},  # fmt: skip
    }


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("quadlink soak", lambda: _main(argv),
                    exit_statuses={DemoError: 1, ChildError: 1})  # fmt: skip


def _main(argv: Sequence[str] | None) -> int:
    p = ArgumentParser(prog="quadlink soak", description=(
        "Fly the offboard hover through a lossy link for many simulated minutes at full "
        "telemetry rates and report memory, queues and bands as JSON."))  # fmt: skip
    p.add_argument("--sim-minutes", type=float, default=10.0, metavar="MIN",
                   help="simulated minutes to fly (default 10)")  # fmt: skip
    p.add_argument("--speedup", type=float, default=8.0, metavar="X",
                   help="SITL speed-up (default 8)")  # fmt: skip
    p.add_argument("--drop", type=float, default=0.05, metavar="P")
    p.add_argument("--duplicate", type=float, default=0.01, metavar="P")
    p.add_argument("--reorder", type=float, default=0.01, metavar="P")
    p.add_argument("--reorder-ms", type=float, default=10.0, metavar="MS",
                   help="simulated ms a reordered datagram is held back (default 10)")
    p.add_argument("--jitter-ms", type=float, default=1.0, metavar="MS",
                   help="simulated ms of uniform jitter (default 1; the proxy gets MS/X)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--altitude", type=float, default=2.5, metavar="M",
                   help="hover altitude, m (default 2.5; higher leaves a starved host's "
                        "stale stretches room above the ground)")  # fmt: skip
    args = p.parse_args(argv)
    if not (math.isfinite(args.sim_minutes) and 0.5 <= args.sim_minutes <= 1440):
        p.error("--sim-minutes must be 0.5..1440")
    if not (math.isfinite(args.speedup) and 1.0 <= args.speedup <= 100.0):
        p.error("--speedup must be 1..100")
    for name in ("drop", "duplicate", "reorder"):
        if not 0.0 <= getattr(args, name) <= 0.5:
            p.error(f"--{name} must be 0..0.5 for a flight to be judged")
    if not (math.isfinite(args.altitude) and 1.0 <= args.altitude <= 100.0):
        p.error("--altitude must be 1..100")
    for name in ("jitter_ms", "reorder_ms"):
        if not 0.0 <= getattr(args, name) <= 1000.0:
            p.error(f"--{name.replace('_', '-')} must be 0..1000")
    config = SoakConfig(sim_minutes=args.sim_minutes, speedup=args.speedup, drop=args.drop,
                        duplicate=args.duplicate, reorder=args.reorder,
                        reorder_ms=args.reorder_ms, jitter_ms=args.jitter_ms,
                        seed=args.seed, altitude_m=args.altitude)  # fmt: skip
    print(json.dumps(run(config), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
