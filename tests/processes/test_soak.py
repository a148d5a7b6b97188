"""The soak: ``quadlink soak`` flies 10 simulated minutes at its default 8x through a lossy
link (5 % drop, 1 % duplicates, 1 % reordered, 1 ms jitter) at the SITL's full default
telemetry rates, and nothing may grow: memory, the proxy's queue.

What only processes show is judged here. The band the hover keeps through the same
faults is judged on simulated time in tests/unit/test_soak_band.py: here the offboard
program's wall-clock latency times the speed-up moves it (a 60 ms host stall at 8x is
half a simulated second of stale thrust), so only "never near the ground" is asked."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from sitl_harness import REPO

#: Long flights on the wall clock: one xdist worker runs every such file in turn, so they
#: never starve each other (scripts/test.sh: --dist loadgroup; docs/testing.md).
pytestmark = pytest.mark.xdist_group("wall-clock")

#: Bytes a FlightLog keeps per setpoint: ten float64 columns (quadlink/offboard/metrics.py).
FLIGHT_LOG_BYTES_PER_SETPOINT = 10 * 8
#: 10 simulated minutes in ~75 s of wall time: ``quadlink soak``'s default.
SPEEDUP = 8
#: Allowed growth besides that: allocator slack, socket buffers filling, caches.
SLACK_KB = 4096


def test_ten_simulated_minutes_through_a_lossy_link_grow_nothing() -> None:
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "soak", "--sim-minutes", "10",
                           "--speedup", str(SPEEDUP)], cwd=REPO, capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout)
    print(json.dumps({k: report[k] for k in ("wall_s", "memory")}, indent=1))
    print(json.dumps(report["flight"]))
    print(json.dumps(report["proxy"]))
    flight, memory, proxy = report["flight"], report["memory"], report["proxy"]

    # memory: the SITL and the proxy hold steady; the offboard grows by its flight log only
    for name in ("sitl", "lossy"):
        assert memory[name]["samples"] > 60
        assert memory[name]["growth_kb"] < SLACK_KB / 2, memory[name]
    log_kb = flight["setpoints"] * FLIGHT_LOG_BYTES_PER_SETPOINT / 1024
    assert memory["offboard"]["growth_kb"] < log_kb + SLACK_KB, (memory["offboard"], log_kb)

    # queues: the proxy's is bounded and never overflowed; the vehicle decoded everything
    for way in ("fwd", "back"):
        assert proxy[f"{way}_overflow"] == 0 and proxy[f"{way}_max_queued"] < 100, proxy
        assert 0.04 < proxy[f"{way}_dropped"] / proxy[f"{way}_rx"] < 0.06, proxy  # really lossy
    assert report["sitl"]["dropped"] == 0 and report["sitl"]["rx_datagrams"] > 20_000

    # the flight: 10 minutes flown, handed back holding, never near the ground (2.5 m)
    assert flight["sim_s"] >= 599.0 and flight["handback"] == "AUTO.LOITER"
    per_minute = flight["altitude_error_per_minute_m"]
    assert len(per_minute) >= 8
    assert max(per_minute) < 2.0, per_minute
    assert abs(flight["final"]["z_m"] - 2.5) < 0.5
