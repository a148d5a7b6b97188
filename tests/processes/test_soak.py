"""The soak: ``quadlink soak`` flies 10 simulated minutes through a lossy link (5 % drop,
1 % duplicates, 1 % reordered, 1 ms jitter) at the SITL's full default telemetry rates,
and nothing may grow: memory, the proxy's queue, the vehicle's decode counters.

What only processes show is judged here, and the flight on the vehicle's own clock: the
offboard program runs on the wall clock, so a host stall of S wall seconds holds a
setpoint SPEEDUP x S simulated ones. The soak reads the vehicle's log (stamped on its
clock) and judges the altitude only in minutes where every setpoint the vehicle held was
fresh (quadlink/apps/soak.py: FRESH_SETPOINT_S); a starved host makes stale minutes, which
are reported, not failed. The band the hover keeps through the same faults is judged on
simulated time in tests/unit/test_soak_band.py."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from sitl_harness import REPO

#: A flight paced by the wall clock (the SITL's --speedup): one xdist worker runs every
#: such file in turn, so they never starve each other (scripts/test.sh: --dist loadgroup).
pytestmark = pytest.mark.xdist_group("wall-clock")

#: Bytes a FlightLog keeps per setpoint: ten float64 columns and one end-to-end latency
#: (quadlink/offboard/metrics.py: ``rows`` and ``end_to_end_s``).
FLIGHT_LOG_BYTES_PER_SETPOINT = 11 * 8
#: The log's two arrays grow by realloc in turn, so each can leave its previous block in
#: the heap behind the other (glibc moves a block it cannot extend in place): the process
#: may hold up to twice the log (8.6 MB for a 4.1 MB log once, 2026-12-17). A leak of one
#: message object a setpoint (hundreds of bytes) still exceeds that.
FLIGHT_LOG_HELD_FACTOR = 2
#: 10 simulated minutes in ~100 s of wall time. The soak's three processes do the same
#: work per simulated second at any speedup, so at 6x they need half the CPU per wall
#: second they needed at 12x, where a suite on four workers beside a busy core starved
#: them into a fall once (2026-12-17, 05:08 UTC).
SPEEDUP = 6
SIM_S = 600.0
#: Hover altitude, m (the soak's highest). A stale stretch of a starved host holds one
#: chattering thrust setpoint: at zero thrust the vehicle falls sqrt(2 h / g) s before the
#: ground, 4.5 s from 100 m (2.9 s from 40 m, 0.7 s from 2.5 m), i.e. a 750 ms wall stall
#: at SPEEDUP 6. The climb is over within the first minute, which is not judged.
ALTITUDE_M = 100.0
#: Allowed growth besides that: allocator slack, socket buffers filling, caches.
SLACK_KB = 4096
#: PX4 leaves OFFBOARD when setpoints come slower than 2 Hz (PX4 user guide, Offboard
#: mode): the vehicle must have decoded at least that stream for the whole flight.
PX4_OFFBOARD_MIN_HZ = 2.0
#: The offboard program asks for ATTITUDE and LOCAL_POSITION_NED at 100 Hz each
#: (``quadlink offboard --rate``'s default): at least that much telemetry went out.
REQUESTED_TELEMETRY_HZ = 2 * 100.0


def test_ten_simulated_minutes_through_a_lossy_link_grow_nothing() -> None:
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "soak", "--sim-minutes",
                           f"{SIM_S / 60:g}", "--speedup", str(SPEEDUP),
                           "--altitude", f"{ALTITUDE_M:g}"], cwd=REPO,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout)
    print(json.dumps({k: report[k] for k in ("wall_s", "memory")}, indent=1))
    print(json.dumps(report["flight"]))
    print(json.dumps(report["proxy"]))
    print(json.dumps(report["vehicle_clock"]))
    flight, memory, proxy = report["flight"], report["memory"], report["proxy"]

    # memory: the SITL and the proxy hold steady; the offboard grows by its flight log only
    for name in ("sitl", "lossy"):
        assert memory[name]["samples"] >= 30
        assert memory[name]["growth_kb"] < SLACK_KB / 2, memory[name]
    log_kb = flight["setpoints"] * FLIGHT_LOG_BYTES_PER_SETPOINT / 1024
    assert memory["offboard"]["growth_kb"] < FLIGHT_LOG_HELD_FACTOR * log_kb + SLACK_KB, (
        memory["offboard"], log_kb)

    # queues: the proxy's is bounded and never overflowed; the vehicle decoded everything
    for way in ("fwd", "back"):
        assert proxy[f"{way}_overflow"] == 0 and proxy[f"{way}_max_queued"] < 100, proxy
        assert 0.04 < proxy[f"{way}_dropped"] / proxy[f"{way}_rx"] < 0.06, proxy  # really lossy
    sitl = report["sitl"]
    assert sitl["dropped"] == 0 and sitl["bad_crc"] == 0 and sitl["handler_errors"] == 0, sitl
    assert sitl["rx_datagrams"] > PX4_OFFBOARD_MIN_HZ * SIM_S, sitl
    assert sitl["tx_messages"] > REQUESTED_TELEMETRY_HZ * SIM_S, sitl

    # the flight: 10 minutes flown and handed back holding; on the vehicle's clock, every
    # minute whose setpoints were fresh kept the hover within 2 m
    assert flight["sim_s"] >= SIM_S - 1.0 and flight["handback"] == "AUTO.LOITER"
    minutes = report["vehicle_clock"]["minutes"]
    assert len(minutes) >= 8, minutes  # the vehicle's log covers the flight
    fresh = [m for m in minutes if m["fresh"]]
    assert all(m["altitude_error_max_m"] < 2.0 for m in fresh), fresh
    if minutes[-1]["fresh"]:
        assert abs(flight["final"]["z_m"] - ALTITUDE_M) < 0.5
