"""The lossy-link fault model (pure) and ``quadlink lossy`` over real loopback UDP."""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import pytest
from sitl_harness import (
    REPO,
    LossyProcess,
    SitlProcess,
    connect,
    counts,
    free_udp_port,
    start_lossy,
    start_sitl,
    wait_for,
)

from quadlink.io.faults import FaultyChannel, LinkFaults
from quadlink.mavlink.client import Command, MavClient, ParamRequest, RetryPolicy
from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mavlink.px4_modes import ALTCTL, mode_from_custom_mode

# --- the pure model ---------------------------------------------------------------------


def _run(channel: FaultyChannel, n: int, period_s: float = 0.01) -> list[tuple[float, bytes]]:
    """Push n numbered datagrams every ``period_s``; return (release time, datagram)."""
    out: list[tuple[float, bytes]] = []
    t = 0.0
    for i in range(n):
        t = i * period_s
        out += [(t, d) for d in channel.pop_due(t)]
        channel.push(i.to_bytes(4, "big"), t)
    while channel.next_due_s is not None:
        t = channel.next_due_s
        out += [(t, d) for d in channel.pop_due(t)]
    return out


def _ids(released: list[tuple[float, bytes]]) -> list[int]:
    return [int.from_bytes(d, "big") for _, d in released]


def test_drop_rate_matches_the_probability_and_the_seed_fixes_the_pattern() -> None:
    n, p = 20_000, 0.1
    a = _ids(_run(FaultyChannel(LinkFaults(drop=p), seed=7), n))
    lost = n - len(a)
    sigma = math.sqrt(n * p * (1 - p))
    assert abs(lost - n * p) < 5 * sigma, lost
    assert a == _ids(_run(FaultyChannel(LinkFaults(drop=p), seed=7), n)), "same seed, same loss"
    assert a != _ids(_run(FaultyChannel(LinkFaults(drop=p), seed=8), n))


def test_the_pattern_does_not_depend_on_timing() -> None:
    """The k-th datagram's fate is its own: other timing, same datagrams lost."""
    fast = _ids(_run(FaultyChannel(LinkFaults(drop=0.3), seed=3), 2000, period_s=0.001))
    slow = _ids(_run(FaultyChannel(LinkFaults(drop=0.3), seed=3), 2000, period_s=0.5))
    assert fast == slow


def test_total_loss_and_no_loss() -> None:
    assert _run(FaultyChannel(LinkFaults(drop=1.0)), 500) == []
    assert _ids(_run(FaultyChannel(LinkFaults()), 500)) == list(range(500))


def test_delay_and_jitter_bound_the_release_time() -> None:
    channel = FaultyChannel(LinkFaults(delay_s=0.05, jitter_s=0.02), seed=1)
    channel.push(b"x", 1.0)
    assert channel.pop_due(1.0499) == []
    due = channel.next_due_s
    assert due is not None and 1.05 <= due <= 1.07
    assert channel.pop_due(1.07) == [b"x"]


def test_duplicates_come_right_after_the_original() -> None:
    channel = FaultyChannel(LinkFaults(duplicate=0.2), seed=2)
    ids = _ids(_run(channel, 5000))
    extra = len(ids) - 5000
    assert extra == channel.counters.duplicated and 800 < extra < 1200
    assert ids == sorted(ids), "a copy leaves with its original"


def test_reordered_datagrams_are_overtaken_by_the_next_ones() -> None:
    channel = FaultyChannel(LinkFaults(reorder=0.1, reorder_hold_s=0.025), seed=4)
    ids = _ids(_run(channel, 2000, period_s=0.01))
    assert sorted(ids) == list(range(2000)), "nothing lost, nothing added"
    highest, late = -1, 0
    for k in ids:  # a datagram that comes out after a later one was overtaken
        late += k < highest
        highest = max(highest, k)
    reordered = channel.counters.reordered
    assert 150 < reordered < 250  # 10 % of 2000
    assert 0.9 * reordered <= late <= reordered


def test_scheduled_outage_loses_everything_inside_it_and_what_was_in_flight() -> None:
    channel = FaultyChannel(LinkFaults(delay_s=0.05, outages=((1.0, 2.0),)), seed=1)
    released = _run(channel, 300, period_s=0.01)  # 0 .. 3 s
    times = [t for t, _ in released]
    assert all(not 1.0 <= t < 2.0 for t in times)
    ids = _ids(released)
    # those sent in [0.95, 1.0) fall due inside the outage: lost in flight
    assert 90 in ids and 97 not in ids and 150 not in ids and 210 in ids
    assert channel.counters.outage == 300 - len(ids)


def test_forced_outage_switches_at_once() -> None:
    channel = FaultyChannel(LinkFaults(), seed=1)
    channel.forced_outage = True
    channel.push(b"a", 0.0)
    channel.forced_outage = False
    channel.push(b"b", 0.1)
    assert channel.pop_due(0.1) == [b"b"]


def test_the_queue_is_bounded() -> None:
    channel = FaultyChannel(LinkFaults(delay_s=10.0, max_queued=100), seed=1)
    for i in range(1000):
        channel.push(b"x", i * 0.001)
    assert len(channel) == 100 and channel.counters.overflow == 900
    assert channel.counters.max_queued == 100


@pytest.mark.parametrize("kwargs", [
    {"drop": 1.5}, {"duplicate": -0.1}, {"reorder": math.nan}, {"delay_s": -1.0},
    {"jitter_s": math.inf}, {"outages": ((2.0, 1.0),)}, {"max_queued": 0},
])  # fmt: skip
def test_bad_fault_plans_are_refused(kwargs: dict) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError):
        LinkFaults(**kwargs)


# --- the proxy, a real process ----------------------------------------------------------


class Echo:
    """A UDP echo server on loopback, in a thread (the far side of the proxy)."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.received = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            self.received += 1
            self.sock.sendto(data, addr)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.sock.close()


def _exchange(port: int, n: int, period_s: float = 0.002) -> int:
    """Send n datagrams to the proxy; count the echoes that come back (read as they come:
    a socket buffer holds only a few hundred small datagrams)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client:
        client.bind(("127.0.0.1", 0))
        got = 0
        for i in range(n):
            client.sendto(i.to_bytes(4, "big"), ("127.0.0.1", port))
            client.settimeout(period_s)
            try:
                while True:
                    client.recvfrom(2048)
                    got += 1
            except TimeoutError:
                pass
        client.settimeout(0.3)
        try:
            while True:
                client.recvfrom(2048)
                got += 1
        except TimeoutError:
            return got


@pytest.fixture
def echo() -> Iterator[Echo]:
    e = Echo()
    yield e
    e.close()


def test_proxy_carries_both_ways_and_loses_what_it_is_told(echo: Echo) -> None:
    proxy = start_lossy(["--listen", "127.0.0.1:0", "--to", f"127.0.0.1:{echo.port}",
                         "--drop", "0.2", "--seed", "5"])  # fmt: skip
    try:
        got = _exchange(proxy.listen_port, 1000)
        stats = proxy.stats()
    finally:
        stopped = proxy.stop()
    # 0.8 each way: 640 expected; 5 sigma of the binomial either side
    assert 560 < got < 720, got
    assert stats["fwd_rx"] == 1000 and stats["fwd_tx"] == echo.received
    assert stats["back_tx"] == got and stats["fwd_dropped"] + stats["fwd_tx"] == 1000
    assert stopped.startswith("STOPPED ") and counts(stopped)["back_tx"] == got


def test_proxy_outage_on_and_off_at_run_time(echo: Echo) -> None:
    proxy = start_lossy(["--listen", "127.0.0.1:0", "--to", f"127.0.0.1:{echo.port}"])
    try:
        assert _exchange(proxy.listen_port, 50) == 50
        assert proxy.outage(True).startswith("OUTAGE on")
        assert _exchange(proxy.listen_port, 50) == 0
        proxy.outage(False)
        assert _exchange(proxy.listen_port, 50) == 50
    finally:
        stopped = proxy.stop()
    assert counts(stopped)["fwd_outage"] == 50


def test_proxy_delay_is_applied(echo: Echo) -> None:
    proxy = start_lossy(["--listen", "127.0.0.1:0", "--to", f"127.0.0.1:{echo.port}",
                         "--delay-ms", "40"])  # fmt: skip
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client:
            client.settimeout(2.0)
            t0 = time.perf_counter()
            client.sendto(b"ping", ("127.0.0.1", proxy.listen_port))
            client.recvfrom(64)
            rtt = time.perf_counter() - t0
    finally:
        proxy.stop()
    assert 0.08 <= rtt < 0.5, rtt  # 40 ms each way


@pytest.mark.parametrize(("args", "needle"), [
    (["--listen", "127.0.0.1:0"], "--to"),
    (["--listen", "127.0.0.1:0", "--to", "127.0.0.1:9", "--drop", "1.5"], "drop"),
    (["--listen", "127.0.0.1:0", "--to", "127.0.0.1:9", "--outage", "3"], "--outage"),
    (["--listen", "nonsense", "--to", "127.0.0.1:9"], "HOST:PORT"),
    (["--listen", "127.0.0.1:0", "--to", "127.0.0.1:9", "--jitter-ms", "-5"], "--jitter-ms"),
])  # fmt: skip
def test_lossy_user_mistakes_get_one_line(args: list[str], needle: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "lossy", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 2
    assert needle in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_lossy_port_in_use_is_exit_1() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "lossy", "--listen",
                               f"127.0.0.1:{port}", "--to", "127.0.0.1:9"], cwd=REPO,
                              capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 1 and "cannot bind" in proc.stderr


# --- commands through a lossy link -----------------------------------------------------

RETRY_S = 0.3
TRIES = 15  # at 30 % loss each way a round trip fails with p = 0.51: 0.51**15 = 4e-5


def _client(conn) -> MavClient:  # type: ignore[no-untyped-def]
    """The client core with RETRY_S x TRIES, knowing the vehicle from its heartbeat."""
    client = MavClient(own_system=conn.mav.srcSystem, policy=RetryPolicy(RETRY_S, TRIES - 1))
    client.on_message(wait_for(conn, "HEARTBEAT", 10.0, lambda m: m.get_srcComponent() == 1),
                      time.monotonic())  # fmt: skip
    return client


def _converse(conn, client: MavClient, item: Command | ParamRequest) -> None:  # type: ignore[no-untyped-def]
    """Run one conversation of the core over the pymavlink link until it ends: its
    sends and resends (confirmation counting up, as the spec asks) and the answers."""
    while not item.done:
        for msg in client.poll(time.monotonic()):
            conn.mav.send(msg)
        msg = conn.recv_match(blocking=True, timeout=0.02)
        if msg is not None:
            client.on_message(msg, time.monotonic())


def _command_with_retries(conn, client: MavClient, cmd: int, *params: float) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    """COMMAND_LONG through the client core until an ACK arrives; (result, tries)."""
    command = client.command(cmd, *params)
    _converse(conn, client, command)
    if command.result is None:
        raise AssertionError(f"no ACK for {cmd} in {TRIES} tries")
    return command.result, command.tries


def _param_set_with_retries(conn, client: MavClient, name: str, value: float) -> tuple[float, int]:  # type: ignore[no-untyped-def]
    request = client.set_param(name, value, M.MAV_PARAM_TYPE_REAL32)
    _converse(conn, client, request)
    if request.value is None:
        raise AssertionError(f"no PARAM_VALUE for {name} in {TRIES} tries")
    return request.value.value, request.tries


@pytest.fixture
def lossy_vehicle() -> Iterator[tuple[SitlProcess, LossyProcess, object]]:
    """SITL gcs link -> lossy (30 % each way) -> a pymavlink client."""
    client_port, listen = free_udp_port(), free_udp_port()
    proxy = start_lossy(["--listen", f"127.0.0.1:{listen}", "--to", f"127.0.0.1:{client_port}",
                         "--drop", "0.3", "--seed", "11"])  # fmt: skip
    sitl = start_sitl(["--gcs", f"127.0.0.1:{listen}", "--api", "none", "--gcs-local-port", "0",
                       "--bind", "127.0.0.1", "--param", "COM_DISARM_PRFLT=0"])  # fmt: skip
    conn = connect(client_port)
    try:
        yield sitl, proxy, conn
    finally:
        conn.close()
        sitl.stop()
        proxy.stop()


def test_commands_complete_through_retries_at_30_percent_loss(lossy_vehicle) -> None:  # type: ignore[no-untyped-def]
    _, proxy, conn = lossy_vehicle
    client = _client(conn)
    tries = []
    value, n = _param_set_with_retries(conn, client, "MIS_TAKEOFF_ALT", 3.5)
    assert value == pytest.approx(3.5)
    tries.append(n)
    result, n = _command_with_retries(conn, client, 176, 1, ALTCTL.main, ALTCTL.sub)
    assert result == 0
    tries.append(n)
    result, n = _command_with_retries(conn, client, 400, 1)
    assert result == 0
    tries.append(n)
    hb = wait_for(conn, "HEARTBEAT", 10.0,
                  lambda m: m.get_srcComponent() == 1 and m.base_mode & 128)  # fmt: skip
    assert mode_from_custom_mode(hb.custom_mode) == ALTCTL
    result, n = _command_with_retries(conn, client, 400, 0)  # disarm on the ground
    assert result == 0
    tries.append(n)
    wait_for(conn, "HEARTBEAT", 10.0, lambda m: m.get_srcComponent() == 1 and not m.base_mode & 128)
    stats = proxy.stats()
    # the link really was lossy: 30 % of the vehicle's datagrams lost (within 4 binomial
    # standard deviations of 0.3 over the datagrams this short exchange saw); ours (one per
    # try) went through the same 30 % the other way
    # Enough datagrams that the band excludes a loss-free link: 0.3 > 4 sqrt(0.3 0.7 / n)
    # needs n > 16 * 0.7 / 0.3, about 37.
    rx = stats["fwd_rx"]
    assert rx > 16 * 0.7 / 0.3 and stats["fwd_dropped"] > 0, stats
    assert abs(stats["fwd_dropped"] / rx - 0.3) < 4 * math.sqrt(0.3 * 0.7 / rx), stats
    assert stats["back_rx"] == sum(tries), stats
    print("tries per command:", tries)
