"""Ten simulated minutes of hover through a lossy link, judged on simulated time.

The same faults as ``quadlink soak`` (5 % drop, 1 % duplicates, 1 % reordered by 10 ms,
1 ms jitter, both ways) and the SITL's default telemetry, through the in-process rig
(tests/sim_rig.py): the band the flight keeps is the controller's and the protocol's,
not the host's. tests/processes/test_soak.py keeps what only processes show (memory,
the proxy's queue, sockets).
"""

from __future__ import annotations

import statistics

from sim_rig import SimLink, make_vehicle

from quadlink.io.faults import LinkFaults
from quadlink.offboard import scenarios
from quadlink.offboard.program import OffboardProgram, ProgramConfig

SOAK = LinkFaults(drop=0.05, duplicate=0.01, reorder=0.01, reorder_hold_s=0.010, jitter_s=0.001)


def test_ten_simulated_minutes_hold_the_band_through_a_lossy_link() -> None:
    link = SimLink(make_vehicle(), up=SOAK, down=SOAK, seed=1)
    said: list[str] = []
    program = OffboardProgram(link, ProgramConfig(scenario=scenarios.hover(2.5),  # type: ignore[arg-type]
                                                  duration_s=600.0),
                              log=said.append, clock=link.now)  # fmt: skip
    program.connect()
    flight = program.fly()
    for channel in (link.up, link.down):
        c = channel.counters
        assert 0.04 < c.dropped / c.received < 0.06, c  # really lossy
        assert c.duplicated > 0 and c.reordered > 0 and c.overflow == 0, c
    assert flight["sim_s"] >= 599.0 and flight["handback"] == "AUTO.LOITER", said
    per_minute = flight["altitude_error_per_minute_m"]
    assert len(per_minute) >= 8
    assert statistics.median(per_minute) < 0.05, per_minute
    assert flight["altitude_in_band_fraction"] >= 0.98, flight["altitude_in_band_fraction"]
    assert max(per_minute) < 0.10, per_minute  # no host stalls here: every minute in band
    assert abs(flight["final"]["z_m"] - 2.5) < 0.05
    assert flight["link"]["losses"] == [], said
