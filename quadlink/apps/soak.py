"""``quadlink soak``: a long headless flight through a lossy link, watched for growth.

A composition root like ``quadlink demo``: it starts ``quadlink lossy``, ``quadlink sitl
--speedup X`` (default telemetry rates, its offboard link through the proxy) and
``quadlink offboard --scenario hover`` for the given simulated minutes, samples each
child's resident memory (``VmRSS`` in ``/proc/PID/status``) once a wall second, and
reports the flight's bands, the proxy's counts (its queue is bounded) and the memory
figures as JSON. The verdict is the caller's (``tests/processes/test_soak.py`` states the bounds).
Children run in their own process groups and are stopped in a ``finally``.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from quadlink.apps.demo import DemoError
from quadlink.cliutil import ArgumentParser, run_main
from quadlink.io.process import Child, ChildError, counts, free_udp_port

#: Wall seconds between memory samples.
SAMPLE_PERIOD_S = 1.0
#: The baseline sample is taken this long (wall) after the offboard starts flying, once
#: imports, kernel compilation and socket buffers have settled.
WARMUP_S = 5.0
#: Memory samples left out at the end of a child's run (its summary, its shut-down).
TAIL_SAMPLES = 3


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


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def run(config: SoakConfig, say: Callable[[str], None] = _stderr) -> dict[str, Any]:
    """Fly the soak; returns the report (DemoError if a child fails to start or finish)."""
    sim_s = config.sim_minutes * 60.0
    listen, offboard_port = free_udp_port(), free_udp_port()
    children: list[Child] = []
    flying = threading.Event()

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
                                    "--speedup", f"{config.speedup:g}"])  # fmt: skip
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
    args = p.parse_args(argv)
    if not (math.isfinite(args.sim_minutes) and 0.5 <= args.sim_minutes <= 1440):
        p.error("--sim-minutes must be 0.5..1440")
    if not (math.isfinite(args.speedup) and 1.0 <= args.speedup <= 100.0):
        p.error("--speedup must be 1..100")
    for name in ("drop", "duplicate", "reorder"):
        if not 0.0 <= getattr(args, name) <= 0.5:
            p.error(f"--{name} must be 0..0.5 for a flight to be judged")
    for name in ("jitter_ms", "reorder_ms"):
        if not 0.0 <= getattr(args, name) <= 1000.0:
            p.error(f"--{name.replace('_', '-')} must be 0..1000")
    config = SoakConfig(sim_minutes=args.sim_minutes, speedup=args.speedup, drop=args.drop,
                        duplicate=args.duplicate, reorder=args.reorder,
                        reorder_ms=args.reorder_ms, jitter_ms=args.jitter_ms,
                        seed=args.seed)  # fmt: skip
    print(json.dumps(run(config), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
