"""How fast and how late the bridge forwards: figures for ``quadlink bench``.

All loopback: a sender stamps each TIMESYNC with ``perf_counter_ns`` and sends it over
UDP, either straight to a UDP receiver that decodes it (the baseline: what a GCS on the
same link would see) or to a bridge, whose JSON (``<prefix>/1/1/TIMESYNC``) and raw
(``<prefix>/raw/out``) samples a Zenoh peer receives over ``tcp/127.0.0.1``. The peer
subscribes to ``<prefix>/out`` as well, so the bridge does all its work (it skips JSON
nobody subscribes to). Latency is arrival time minus the stamp; "added" is bridged minus
direct. Throughput is a burst sent as fast as the sender can, counted at the receiver.

The bridge runs as users run it, a ``quadlink bridge`` process of its own, and so does
each receiver, direct or Zenoh (``quadlink.bridge.bench_peer``: a GCS or a Zenoh client
is a process of its own); the sender is this process. A receiver thread beside the sender
measured the sender's GIL more than the link: the direct baseline swung between 12 000
and 46 000 msg/s. ``bridge_process=False``: a bridge thread in this process.
"""

from __future__ import annotations

import json
import socket
import subprocess
import threading
import time
from typing import Any

from quadlink.bridge.config import ZenohOptions
from quadlink.bridge.keys import KeySpace, mavlink2
from quadlink.bridge.transport import Bridge, BridgeConfig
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


class _Peer:
    """A receiving end in a process of its own (``bench_peer``), asked over its stdin."""

    def __init__(self, *args: str) -> None:
        self._child = Child.start("bench-peer", list(args), module="quadlink.bridge.bench_peer",
                                  stdin=True)  # fmt: skip
        try:
            self._child.wait_ready(30.0)
        except BaseException:
            self._child.stop()
            raise

    def _ask(self, command: str, answer: str, timeout_s: float = 30.0) -> str:
        self._child.stdout.clear()  # only answers come on stdout, and none is pending
        self._child.send_line(command)
        return self._child.wait_line(answer, timeout_s)

    def reset(self) -> None:
        self._ask("reset", "reset")

    def counts(self) -> tuple[int, int]:
        raw, js = self._ask("count", "").split()
        return int(raw), int(js)

    def wait(self, stream: str, expect: int, timeout_s: float) -> None:
        self._ask(f"wait {stream} {expect} {timeout_s:g}", "waited", timeout_s + 30.0)

    def report(self) -> dict[str, list[list[int]]]:
        report: dict[str, list[list[int]]] = json.loads(self._ask("report", "{"))
        return report

    def stop(self) -> None:
        try:
            self._child.send_line("quit")
            self._child.proc.wait(timeout=5.0)
        except (OSError, ValueError, subprocess.TimeoutExpired):
            pass
        self._child.stop()


def _latencies_ms(arrivals: list[list[int]]) -> list[float]:
    """Latency of each benchmark frame (probes, numbered -1, left out), first copy only."""
    seen: set[int] = set()
    out = []
    for t, index, sent_ns in arrivals:
        if index >= 0 and index not in seen:
            seen.add(index)
            out.append((t - sent_ns) / 1e6)
    return out


def _pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def _run_direct(n_paced: int, rate_hz: float, n_burst: int) -> dict[str, Any]:
    port = _free_port(socket.SOCK_DGRAM)
    peer = _Peer("udp", str(port))
    sender = _Sender(port)
    try:
        sender.send(n_paced, rate_hz)
        peer.wait("raw", n_paced, 2.0)
        paced = peer.report()["raw"]
        t0 = time.perf_counter_ns()
        sender.send(n_burst, None)
        peer.wait("raw", n_burst, 5.0)
        burst = peer.report()["raw"]
    finally:
        peer.stop()
        sender.close()
    lat = _latencies_ms(paced)
    return {"paced": lat, "paced_n": len(lat), "burst_n": len(_latencies_ms(burst)),
            "burst_s": _span_s(t0, burst)}  # fmt: skip


def _span_s(t0_ns: int, arrivals: list[list[int]]) -> float:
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
        peer = _Peer("zenoh", endpoint, keys.prefix)
    except BaseException:
        bridge.stop()
        raise
    sender = _Sender(udp)
    inbound_dropped = None
    try:
        _wait_routes(sender, peer)
        peer.reset()
        sender.send(n_paced, rate_hz)
        peer.wait("json", n_paced, 2.0)
        peer.wait("raw", n_paced, 0.5)
        paced = peer.report()
        t0 = time.perf_counter_ns()
        sender.send(n_burst, None)
        peer.wait("json", n_burst, 10.0)
        peer.wait("raw", n_burst, 1.0)
        burst = peer.report()
    finally:
        peer.stop()
        inbound_dropped = bridge.stop()
        sender.close()
    paced_json_ms = _latencies_ms(paced["json"])
    return {
        "paced_raw": _latencies_ms(paced["raw"]),
        "paced_json": paced_json_ms,
        "paced_n": len(paced_json_ms),
        "burst_raw_n": len(_latencies_ms(burst["raw"])),
        "burst_raw_s": _span_s(t0, burst["raw"]),
        "burst_json_n": len(_latencies_ms(burst["json"])),
        "burst_json_s": _span_s(t0, burst["json"]),
        "inbound_dropped": inbound_dropped,
    }  # fmt: skip


def _wait_routes(sender: _Sender, peer: _Peer, timeout_s: float = 10.0) -> None:
    """Send probes until one comes back on both keys: the peer and the bridge have met."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        sender.send(1, None, first=-1)
        time.sleep(0.05)  # a probe's round; the counts below decide
        if min(peer.counts()) > 0:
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
                 " -> Zenoh peer over TCP; each receiver (direct or Zenoh) a process of its own",
    }
    return {"figures": figures, "notes": notes}


if __name__ == "__main__":
    print(json.dumps(bench_bridge(), indent=2))
