"""The free-running runner keeps simulated time at ``speedup`` x its clock, on a clock the
test moves (no sockets are opened: no links are given)."""

from __future__ import annotations

import pytest

from sitl.autopilot.vehicle import Vehicle
from sitl.runner import Runner, RunnerConfig


@pytest.mark.parametrize("speedup", [1.0, 4.0, 50.0])
def test_simulated_time_follows_the_clock_times_the_speedup(speedup: float) -> None:
    wall = [100.0]
    runner = Runner(Vehicle(), [], RunnerConfig(speedup=speedup), clock=lambda: wall[0])
    runner._wall0, runner._sim0 = wall[0], 0.0  # what run() does on entry
    vehicle = runner.vehicle
    for wall_s in (0.25, 1.0, 2.5):
        wall[0] = 100.0 + wall_s
        before = -1.0
        while vehicle.now_s != before:  # each call runs a bounded batch: call until caught up
            before = vehicle.now_s
            runner._catch_up()
        assert vehicle.now_s == pytest.approx(wall_s * speedup, abs=vehicle.dt_s)


def test_duration_caps_simulated_time() -> None:
    wall = [0.0]
    runner = Runner(Vehicle(), [], RunnerConfig(speedup=10.0, duration_s=3.0),
                    clock=lambda: wall[0])  # fmt: skip
    runner._wall0, runner._sim0 = 0.0, 0.0
    wall[0] = 10.0  # 100 simulated seconds' worth
    for _ in range(1000):
        runner._catch_up()
    assert runner.vehicle.now_s == pytest.approx(3.0, abs=runner.vehicle.dt_s)


def test_achieved_speedup_is_simulated_over_wall_time() -> None:
    wall = [100.0]
    runner = Runner(Vehicle(), [], RunnerConfig(speedup=4.0), clock=lambda: wall[0])
    runner._wall0, runner._sim0 = wall[0], 0.0
    wall[0] = 102.5
    before = -1.0
    while runner.vehicle.now_s != before:
        before = runner.vehicle.now_s
        runner._catch_up()
    assert runner.achieved_speedup() == pytest.approx(4.0, abs=runner.vehicle.dt_s / 2.5)
    assert "speedup_achieved=4.00" in runner.summary_line()


def test_falling_behind_is_said_once() -> None:
    wall = [0.0]
    said: list[str] = []
    runner = Runner(Vehicle(), [], RunnerConfig(speedup=50.0), clock=lambda: wall[0],
                    warn=said.append)  # fmt: skip
    runner._wall0, runner._sim0 = 0.0, 0.0
    wall[0] = 0.4  # 20 simulated seconds due, none run: 0.4 s behind, under the threshold
    runner._check_pace()
    assert said == []
    wall[0] = 1.0  # 50 s due, none run (a machine that cannot keep up): 1 s behind
    runner._check_pace()
    runner._check_pace()
    assert len(said) == 1 and "--speedup 50 falls behind" in said[0], said


def test_a_runner_that_keeps_up_says_nothing() -> None:
    wall = [0.0]
    said: list[str] = []
    runner = Runner(Vehicle(), [], RunnerConfig(speedup=4.0), clock=lambda: wall[0],
                    warn=said.append)  # fmt: skip
    runner._wall0, runner._sim0 = 0.0, 0.0
    for step in range(1, 40):
        wall[0] = step * 0.05
        before = -1.0
        while runner.vehicle.now_s != before:  # the run loop does not sleep while behind
            before = runner.vehicle.now_s
            runner._catch_up()
            runner._check_pace()
    assert said == []


class _Capture:
    """Stands in for a bound UdpEndpoint: one listener, every datagram kept."""

    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def destinations(self) -> list[tuple[str, int]]:
        return [("127.0.0.1", 9)]

    def send(self, data: bytes) -> None:
        self.sent.append(data)


def test_free_running_holds_telemetry_until_8_datagrams_are_full_or_2_ms_pass() -> None:
    from quadlink.io.udp import UdpEndpointSpec
    from sitl.runner import HOLD_DATAGRAMS, HOLD_WALL_S

    wall = [0.0]
    runner = Runner(Vehicle(), [UdpEndpointSpec("gcs")], RunnerConfig(speedup=float("inf")),
                    clock=lambda: wall[0])  # fmt: skip
    capture = _Capture()
    runner.links[0].endpoint = capture  # type: ignore[assignment]
    vehicle = runner.vehicle
    vehicle.advance_to(0.004)  # a few messages: far less than 1400 B
    runner.flush(hold=True)
    assert capture.sent == []
    wall[0] = HOLD_WALL_S  # the wall-time bound
    runner.flush(hold=True)
    assert len(capture.sent) == 1
    first = capture.sent[0]
    t = 0.004
    while len(capture.sent) == 1:  # simulated time only: sent once a datagram is full
        t += 0.001
        vehicle.advance_to(t)
        runner.flush(hold=True)
    # A burst of full datagrams (no room for one more frame of up to 280 B, the MAVLink 2
    # maximum, signed), sent back to back, and the rest.
    burst = capture.sent[1:]
    assert len(burst) in (HOLD_DATAGRAMS, HOLD_DATAGRAMS + 1)
    assert all(1400 - 280 < len(d) <= 1400 for d in burst[:HOLD_DATAGRAMS - 1])
    assert len(first) < 1400
    from pymavlink.dialects.v20 import common as mavlink2

    parser = mavlink2.MAVLink(None)
    seqs = [m.get_seq() for d in capture.sent for m in parser.parse_buffer(d) or []]
    assert seqs == [i % 256 for i in range(len(seqs))]  # every frame, in order, none split
