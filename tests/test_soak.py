"""The soak: ``quadlink soak`` flies 10 simulated minutes at 4x through a lossy link (5 %
drop, 1 % duplicates, 1 % reordered, 1 ms jitter) at the SITL's full default telemetry
rates, and nothing may grow: memory, the proxy's queue, the flight's error."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys

from sitl_harness import REPO

#: Bytes a FlightLog keeps per setpoint: ten float64 columns (quadlink/offboard/metrics.py).
FLIGHT_LOG_BYTES_PER_SETPOINT = 10 * 8
#: 10 simulated minutes in ~150 s of wall time. Faster, the wall-clock latency of the
#: offboard program (x the speed-up in simulated time) makes the super-twisting thrust
#: chatter: per-minute worst errors of 4-7 cm at 5x, 0.4 m at 12x (docs/sitl.md).
SPEEDUP = 4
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

    # the flight: 10 minutes flown, in its band, handed back holding. A wall-clock stall
    # of the shared machine lasts SPEEDUP times longer in simulated time (measured at 5x:
    # a 60 ms stall held the last, chattering thrust for 0.3 s and cost 0.9 m; a CI run
    # at 4x had two minutes above 10 cm), so the band is judged on the share of the
    # flight inside it, the typical minute, and never near the ground (2.5 m).
    assert flight["sim_s"] >= 599.0 and flight["handback"] == "AUTO.LOITER"
    per_minute = flight["altitude_error_per_minute_m"]
    assert len(per_minute) >= 8
    assert statistics.median(per_minute) < 0.05, per_minute
    assert flight["altitude_in_band_fraction"] >= 0.98, (flight["altitude_in_band_fraction"],
                                                        per_minute)  # fmt: skip
    assert max(per_minute) < 2.0, per_minute
    assert abs(flight["final"]["z_m"] - 2.5) < 0.05
