"""How fast and how late the bridge forwards: figures for ``quadlink bench``.

All loopback: a sender stamps each TIMESYNC with ``perf_counter_ns`` and sends it over
UDP, either straight to a UDP receiver that decodes it (the baseline: what a GCS on the
same link would see) or to a bridge, whose JSON (``<prefix>/1/1/TIMESYNC``) and raw
(``<prefix>/raw/out``) samples a Zenoh peer receives over ``tcp/127.0.0.1``. The peer
subscribes to ``<prefix>/out`` as well, so the bridge does all its work (it skips JSON
nobody subscribes to). Latency is arrival time minus the stamp; "added" is bridged minus
direct. Throughput is a burst sent as fast as the sender can, counted at the receiver.

The bridge runs as users run it, a ``quadlink bridge`` process of its own, with the
sender and the receiver (direct or Zenoh) in this process both times
(``bridge_process=False``: a bridge thread in this process, every part on one GIL, which
measured that GIL more than the bridge).
"""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from quadlink.bridge.config import ZenohOptions
from quadlink.bridge.keys import KeySpace, mavlink2
from quadlink.bridge.transport import Bridge, BridgeConfig, open_session
from quadlink.io.process import Child
from quadlink.mavlink.codec import MavlinkCodec

#: The issue's budget for the bridge's added latency (p50, loopback).
TARGET_ADDED_P50_MS = 1.0


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Sender:
    """TIMESYNC frames from sysid 1/comp 1, each stamped with the send time (ns)."""

    def __init__(self, port: int) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._addr = ("127.0.0.1", port)
        self._codec = MavlinkCodec(1, 1)

    def send(self, n: int, rate_hz: float | None, first: int = 0) -> float:
        """Send ``n`` frames numbered from ``first`` in ``tc1`` (paced at ``rate_hz``, or
        flat out) with the send time in ``ts1``; the elapsed seconds."""
        period = 1.0 / rate_hz if rate_hz else 0.0
        start = time.perf_counter()
        for i in range(n):
            if period:
                delay = start + i * period - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            msg = mavlink2.MAVLink_timesync_message(first + i, time.perf_counter_ns())
            self._sock.sendto(self._codec.encode(msg), self._addr)
        return time.perf_counter() - start

    def close(self) -> None:
        self._sock.close()


class _Arrivals:
    """(arrival ns, payload) per sample; the callback only appends (bounded by ``limit``)."""

    def __init__(self, limit: int) -> None:
        self.items: list[tuple[int, bytes]] = []
        self._limit = limit
        self.done = threading.Event()
        self.expect = limit

    def add(self, payload: bytes) -> None:
        if len(self.items) < self._limit:
            self.items.append((time.perf_counter_ns(), payload))
        if len(self.items) >= self.expect:
            self.done.set()

    def wait(self, timeout_s: float, idle_s: float = 0.5, settle_s: float = 0.1) -> None:
        """Until ``expect`` samples came (then ``settle_s`` more of quiet, for stragglers),
        nothing new came for ``idle_s``, or the timeout."""
        deadline = time.monotonic() + timeout_s
        count = -1
        while time.monotonic() < deadline and count != len(self.items):
            count = len(self.items)
            if self.done.wait(idle_s):
                break
        while time.monotonic() < deadline and count != len(self.items):
            count = len(self.items)
            time.sleep(settle_s)  # not synchronisation: a quiet period that ends the count

    def reset(self, expect: int) -> None:
        self.items = []
        self.expect = expect
        self.done.clear()


def _latencies_ms(
    arrivals: list[tuple[int, bytes]], stamp: Callable[[bytes], tuple[int, int]]
) -> list[float]:
    """Latency of each benchmark frame (probes, numbered -1, left out), first copy only."""
    seen: set[int] = set()
    out = []
    for t, payload in arrivals:
        index, sent_ns = stamp(payload)
        if index >= 0 and index not in seen:
            seen.add(index)
            out.append((t - sent_ns) / 1e6)
    return out


def _raw_stamp(payload: bytes) -> tuple[int, int]:
    (msg,) = mavlink2.MAVLink(None).parse_buffer(payload)
    return msg.tc1, msg.ts1


def _json_stamp(payload: bytes) -> tuple[int, int]:
    body = json.loads(payload)["message"]
    return int(body["tc1"]), int(body["ts1"])


def _pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def _run_direct(n_paced: int, rate_hz: float, n_burst: int) -> dict[str, Any]:
    port = _free_port(socket.SOCK_DGRAM)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)  # as the bridge's
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.2)
    codec = MavlinkCodec(255, 190)
    arrivals = _Arrivals(max(n_paced, n_burst))
    stop = threading.Event()

    def receive() -> None:
        while not stop.is_set():
            try:
                data = sock.recv(65535)
            except TimeoutError:
                continue
            codec.decode(data)  # a GCS decodes what it receives; so does the bridge
            arrivals.add(data)

    thread = threading.Thread(target=receive, daemon=True)
    thread.start()
    sender = _Sender(port)
    try:
        arrivals.reset(n_paced)
        sender.send(n_paced, rate_hz)
        arrivals.wait(2.0)
        paced = list(arrivals.items)
        arrivals.reset(n_burst)
        t0 = time.perf_counter_ns()
        sender.send(n_burst, None)
        arrivals.wait(5.0)
        burst = list(arrivals.items)
    finally:
        stop.set()
        thread.join(1.0)
        sender.close()
        sock.close()
    lat = _latencies_ms(paced, _raw_stamp)
    return {"paced": lat, "paced_n": len(lat), "burst_n": len(_latencies_ms(burst, _raw_stamp)),
            "burst_s": _span_s(t0, burst)}  # fmt: skip


def _span_s(t0_ns: int, arrivals: list[tuple[int, bytes]]) -> float:
    return (arrivals[-1][0] - t0_ns) / 1e9 if arrivals else float("nan")


class _BridgeThread:
    """A ``Bridge`` on a thread of this process."""

    def __init__(self, udp: int, endpoint: str, prefix: str) -> None:
        self._bridge = Bridge(
            BridgeConfig(url=f"udpin:127.0.0.1:{udp}", prefix=prefix,
                         zenoh=ZenohOptions(mode="peer", listen=(endpoint,))),
            log=lambda line: None,
        )  # fmt: skip
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._bridge.run,
                                        args=(self._stop, lambda _: self._ready.set()),
                                        daemon=True)  # fmt: skip
        self._thread.start()

    def wait_ready(self) -> None:
        self._ready.wait(10.0)

    def stop(self) -> int | None:
        """Stop it; the inbound samples it dropped."""
        self._stop.set()
        self._thread.join(2.0)
        self._bridge.close()
        return self._bridge.inbound_dropped


class _BridgeProcess:
    """``quadlink bridge`` as a child process (dies with us)."""

    def __init__(self, udp: int, endpoint: str, prefix: str) -> None:
        self._child = Child.start("bridge", ["bridge", "--url", f"udpin:127.0.0.1:{udp}",
                                             "--prefix", prefix, "--mode", "peer",
                                             "--zenoh-listen", endpoint])  # fmt: skip

    def wait_ready(self) -> None:
        self._child.wait_ready(30.0)

    def stop(self) -> int | None:
        self._child.stop()
        return None  # in its summary line on stderr, not read here


def _run_bridged(n_paced: int, rate_hz: float, n_burst: int, process: bool) -> dict[str, Any]:
    udp, tcp = _free_port(socket.SOCK_DGRAM), _free_port(socket.SOCK_STREAM)
    endpoint = f"tcp/127.0.0.1:{tcp}"
    keys = KeySpace("bench")
    bridge = (_BridgeProcess if process else _BridgeThread)(udp, endpoint, keys.prefix)
    try:
        bridge.wait_ready()  # listening: the peer below connects to it
        session = open_session(ZenohOptions(mode="peer", connect=(endpoint,), listen=()))
    except BaseException:
        bridge.stop()
        raise
    raw = _Arrivals(max(n_paced, n_burst))
    js = _Arrivals(max(n_paced, n_burst))
    subs: list[Any] = [
        # On <prefix>/out too, so both JSON publications are made; into a ring of one that
        # nobody reads: Zenoh drops them without calling Python (a callback here would
        # take this process's GIL from the sender once per message).
        session.declare_subscriber(keys.out, zenoh.handlers.RingChannel(1)),
        session.declare_subscriber(keys.raw_out, lambda s: raw.add(s.payload.to_bytes())),
        session.declare_subscriber(keys.message(1, 1, "TIMESYNC"),
                                   lambda s: js.add(s.payload.to_bytes())),
    ]  # fmt: skip
    sender = _Sender(udp)
    inbound_dropped = None
    try:
        _wait_routes(sender, raw, js)
        raw.reset(n_paced)
        js.reset(n_paced)
        sender.send(n_paced, rate_hz)
        js.wait(2.0)
        raw.wait(0.5)
        paced_raw, paced_json = list(raw.items), list(js.items)
        raw.reset(n_burst)
        js.reset(n_burst)
        t0 = time.perf_counter_ns()
        sender.send(n_burst, None)
        js.wait(10.0)
        raw.wait(1.0)
        burst_raw, burst_json = list(raw.items), list(js.items)
    finally:
        for sub in subs:
            sub.undeclare()
        session.close()
        inbound_dropped = bridge.stop()
        sender.close()
    paced_json_ms = _latencies_ms(paced_json, _json_stamp)
    return {
        "paced_raw": _latencies_ms(paced_raw, _raw_stamp),
        "paced_json": paced_json_ms,
        "paced_n": len(paced_json_ms),
        "burst_raw_n": len(_latencies_ms(burst_raw, _raw_stamp)),
        "burst_raw_s": _span_s(t0, burst_raw),
        "burst_json_n": len(_latencies_ms(burst_json, _json_stamp)),
        "burst_json_s": _span_s(t0, burst_json),
        "inbound_dropped": inbound_dropped,
    }  # fmt: skip


def _wait_routes(sender: _Sender, *arrivals: _Arrivals, timeout_s: float = 10.0) -> None:
    """Send probes until one comes back on every key: the peer and the bridge have met."""
    for a in arrivals:
        a.reset(1)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        sender.send(1, None, first=-1)
        if all(a.done.wait(0.05) for a in arrivals):
            return
    raise RuntimeError("the bench's Zenoh peer never received from the bridge")


def _figure(value: float, unit: str, baseline: float) -> dict[str, float | str]:
    ratio = value / baseline if baseline and baseline == baseline else float("nan")
    return {"value": round(value, 4), "unit": unit, "baseline": round(baseline, 4),
            "ratio": round(ratio, 3)}  # fmt: skip


def bench_bridge(
    *, rate_hz: float = 1000.0, duration_s: float = 2.0, burst: int = 4000,
    bridge_process: bool = True,
) -> dict[str, Any]:
    """Throughput and latency of the bridge against a direct UDP link, on loopback.

    Returns ``{"figures": {name: {"value", "unit", "baseline", "ratio"}}, "notes": ...}``.
    For ``*_latency_*`` and ``*_throughput`` the baseline is the direct UDP link; for
    ``added_latency_p50`` it is the issue's 1 ms budget (ratio < 1 means within it); for
    ``delivered_at_rate`` it is the number of frames sent at ``rate_hz``.
    """
    n_paced = int(rate_hz * duration_s)
    direct = _run_direct(n_paced, rate_hz, burst)
    bridged = _run_bridged(n_paced, rate_hz, burst, bridge_process)
    d50, d99 = _pct(direct["paced"], 0.5), _pct(direct["paced"], 0.99)
    j50, j99 = _pct(bridged["paced_json"], 0.5), _pct(bridged["paced_json"], 0.99)
    r50, r99 = _pct(bridged["paced_raw"], 0.5), _pct(bridged["paced_raw"], 0.99)
    direct_tput = direct["burst_n"] / direct["burst_s"]
    figures = {
        "bridge_json_latency_p50": _figure(j50, "ms", d50),
        "bridge_json_latency_p99": _figure(j99, "ms", d99),
        "bridge_raw_latency_p50": _figure(r50, "ms", d50),
        "bridge_raw_latency_p99": _figure(r99, "ms", d99),
        "bridge_added_latency_p50": _figure(j50 - d50, "ms", TARGET_ADDED_P50_MS),
        "bridge_delivered_at_rate": _figure(bridged["paced_n"], "msg", n_paced),
        "bridge_json_throughput": _figure(
            bridged["burst_json_n"] / bridged["burst_json_s"], "msg/s", direct_tput),
        "bridge_raw_throughput": _figure(
            bridged["burst_raw_n"] / bridged["burst_raw_s"], "msg/s", direct_tput),
    }  # fmt: skip
    notes = {
        "rate_hz": rate_hz,
        "paced_sent": n_paced,
        "burst_sent": burst,
        "burst_delivered_json": bridged["burst_json_n"],
        "burst_delivered_raw": bridged["burst_raw_n"],
        "burst_delivered_direct": direct["burst_n"],
        "direct_latency_p50_ms": round(d50, 4),
        "setup": "loopback: UDP sender -> " + ("a quadlink bridge process" if bridge_process
                                               else "a bridge thread") +
                 " -> Zenoh peer over TCP (sender and peer in one process)",
    }
    return {"figures": figures, "notes": notes}


if __name__ == "__main__":
    print(json.dumps(bench_bridge(), indent=2))
