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

import contextlib
import json
import os
import socket
import statistics
import subprocess
import threading
import time
from collections.abc import Callable, Mapping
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

    @property
    def pid(self) -> int:
        return self._child.proc.pid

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


def _span_s(t0_ns: int, arrivals: list[list[int]]) -> float:
    return (arrivals[-1][0] - t0_ns) / 1e9 if arrivals else float("nan")


def _pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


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

    pid = None  # the bench's own process: its CPU is not the bridge's alone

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

    @property
    def pid(self) -> int:
        return self._child.proc.pid

    def wait_ready(self) -> None:
        self._child.wait_ready(30.0)

    def stop(self) -> int | None:
        self._child.stop()
        return None  # in its summary line on stderr, not read here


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


def _thread_cpu_ns(pid: int) -> dict[str, int]:
    """CPU time so far of the threads of ``pid`` by name (``/proc/PID/task/*``: ns from
    ``schedstat``, else clock ticks from ``stat``): Python's threads are ``python``,
    Zenoh's its own (``tx-0``, ``rx-0``, ``net-0``, ...)."""
    out: dict[str, int] = {}
    tick_ns = 1_000_000_000 // os.sysconf("SC_CLK_TCK")
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out  # no /proc (or the process is gone): the CPU figures come out as nan
    for tid in tids:
        task = f"/proc/{pid}/task/{tid}"
        try:
            with open(f"{task}/comm") as f:
                name = f.read().strip()
            try:
                with open(f"{task}/schedstat") as f:
                    ns = int(f.read().split()[0])
            except OSError:
                with open(f"{task}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
                ns = (int(fields[11]) + int(fields[12])) * tick_ns
        except (OSError, ValueError, IndexError):
            continue  # a thread that ended meanwhile
        out[name] = out.get(name, 0) + ns
    return out


class _Burst:
    """One path's bursts: the rates, and the CPU its processes spent on them."""

    def __init__(self, pids: Mapping[str, int | None]) -> None:
        self.rates: list[float] = []
        self.delivered: list[int] = []
        self.sent = 0
        self._pids = pids
        self.cpu_ns: dict[str, dict[str, int]] = {k: {} for k in [*pids, "sender"]}
        """Per process, per thread name: CPU spent during the bursts."""

    def run(self, sender: _Sender, n: int, first: int, wait: Callable[[int], None],
            report: Callable[[int], list[list[int]]]) -> None:  # fmt: skip
        """Send ``n`` flat out; ``wait`` until the receiver has them (CPU read then,
        before the ``report`` of the arrivals, given the start time: parsing them is
        not the path's work)."""
        before = {k: _thread_cpu_ns(p) for k, p in self._pids.items() if p}
        sender_before = time.thread_time_ns()
        t0 = time.perf_counter_ns()
        sender.send(n, None, first)
        spent = self.cpu_ns["sender"]
        spent["python"] = spent.get("python", 0) + time.thread_time_ns() - sender_before
        wait(n)
        for k, p in self._pids.items():
            if p:
                spent = self.cpu_ns[k]
                for name, ns in _thread_cpu_ns(p).items():
                    spent[name] = spent.get(name, 0) + ns - before[k].get(name, 0)
        arrivals = report(t0)
        got = len(_latencies_ms(arrivals))
        self.sent += n
        self.delivered.append(got)
        self.rates.append(got / _span_s(t0, arrivals))

    def cpu_us_per_msg(self, name: str) -> float:
        spent = self.cpu_ns.get(name)
        return sum(spent.values()) / 1e3 / self.sent if spent and self.sent else float("nan")

    def threads_us_per_msg(self, name: str) -> dict[str, float]:
        return {thread: round(ns / 1e3 / self.sent, 2) for thread, ns in
                sorted(self.cpu_ns.get(name, {}).items()) if self.sent and ns > 0}  # fmt: skip


def bench_bridge(
    *,
    rate_hz: float = 1000.0,
    duration_s: float = 2.0,
    burst: int = 5000,
    rounds: int = 5,
    bridge_process: bool = True,
) -> dict[str, Any]:
    """Throughput and latency of the bridge against a direct UDP link, on loopback.

    Both paths are set up once and measured in the same run: latency at ``rate_hz`` for
    ``duration_s`` on each, then ``rounds`` rounds of one burst of ``burst`` frames on
    each (which goes first alternates), after a warm-up burst on each. Throughput is the
    median burst rate of each path (a burst lasts 0.1-0.3 s: one alone can be a
    scheduling accident on a shared machine, in either path).

    Returns ``{"figures": {name: {"value", "unit", "baseline", "ratio"}}, "notes": ...}``.
    For ``*_latency_*`` and ``*_throughput`` the baseline is the direct UDP link; for
    ``added_latency_p50`` it is the issue's 1 ms budget (ratio < 1 means within it); for
    ``delivered_at_rate`` it is the number of frames sent at ``rate_hz``; for
    ``bridge_cpu_per_msg`` (the bridge process's CPU, every thread, over the bursts) it
    is the direct receiver's.
    """
    n_paced = int(rate_hz * duration_s)
    udp_direct, udp_bridge = _free_port(socket.SOCK_DGRAM), _free_port(socket.SOCK_DGRAM)
    endpoint = f"tcp/127.0.0.1:{_free_port(socket.SOCK_STREAM)}"
    keys = KeySpace("bench")
    stack = contextlib.ExitStack()
    bridge_dropped: list[int | None] = []
    with stack:
        direct_peer = _Peer("udp", str(udp_direct))
        stack.callback(direct_peer.stop)
        bridge = (_BridgeProcess if bridge_process else _BridgeThread)(
            udp_bridge, endpoint, keys.prefix)  # fmt: skip
        stack.callback(lambda: bridge_dropped.append(bridge.stop()))
        bridge.wait_ready()  # listening: the peer below connects to it
        zenoh_peer = _Peer("zenoh", endpoint, keys.prefix)
        stack.callback(zenoh_peer.stop)
        to_direct, to_bridge = _Sender(udp_direct), _Sender(udp_bridge)
        stack.callback(to_direct.close)
        stack.callback(to_bridge.close)

        to_direct.send(n_paced, rate_hz)
        direct_peer.wait("raw", n_paced, 2.0)
        direct_paced = _latencies_ms(direct_peer.report()["raw"])
        _wait_routes(to_bridge, zenoh_peer)
        zenoh_peer.reset()
        to_bridge.send(n_paced, rate_hz)
        zenoh_peer.wait("json", n_paced, 2.0)
        zenoh_peer.wait("raw", n_paced, 0.5)
        paced = zenoh_peer.report()

        def wait_direct(n: int) -> None:
            direct_peer.wait("raw", n, 5.0)

        def wait_bridged(n: int) -> None:
            zenoh_peer.wait("json", n, 10.0)
            zenoh_peer.wait("raw", n, 1.0)

        bridged_raw: list[float] = []

        def report_direct(t0: int) -> list[list[int]]:
            return direct_peer.report()["raw"]

        def report_bridged(t0: int) -> list[list[int]]:
            got = zenoh_peer.report()
            bridged_raw.append(len(_latencies_ms(got["raw"])) / _span_s(t0, got["raw"]))
            return got["json"]

        direct_pids = {"receiver": direct_peer.pid}
        bridge_pids = {"bridge": bridge.pid, "receiver": zenoh_peer.pid}
        warm_d, warm_b = _Burst(direct_pids), _Burst(bridge_pids)
        direct, bridged = _Burst(direct_pids), _Burst(bridge_pids)
        first = 0
        for i in range(rounds + 1):
            d, b = (warm_d, warm_b) if i == 0 else (direct, bridged)
            n = max(1, burst // 4) if i == 0 else burst
            order = ("direct", "bridged") if i % 2 else ("bridged", "direct")
            for path in order:
                if path == "direct":
                    d.run(to_direct, n, first, wait_direct, report_direct)
                else:
                    b.run(to_bridge, n, first, wait_bridged, report_bridged)
                first += n
    del bridged_raw[0]  # the warm-up's

    d50, d99 = _pct(direct_paced, 0.5), _pct(direct_paced, 0.99)
    paced_json, paced_raw = _latencies_ms(paced["json"]), _latencies_ms(paced["raw"])
    j50, j99 = _pct(paced_json, 0.5), _pct(paced_json, 0.99)
    r50, r99 = _pct(paced_raw, 0.5), _pct(paced_raw, 0.99)
    direct_tput = statistics.median(direct.rates)
    figures = {
        "bridge_json_latency_p50": _figure(j50, "ms", d50),
        "bridge_json_latency_p99": _figure(j99, "ms", d99),
        "bridge_raw_latency_p50": _figure(r50, "ms", d50),
        "bridge_raw_latency_p99": _figure(r99, "ms", d99),
        "bridge_added_latency_p50": _figure(j50 - d50, "ms", TARGET_ADDED_P50_MS),
        "bridge_delivered_at_rate": _figure(len(paced_json), "msg", n_paced),
        "bridge_json_throughput": _figure(statistics.median(bridged.rates), "msg/s",
                                          direct_tput),
        "bridge_raw_throughput": _figure(statistics.median(bridged_raw), "msg/s", direct_tput),
        "bridge_cpu_per_msg": _figure(bridged.cpu_us_per_msg("bridge"), "us",
                                      direct.cpu_us_per_msg("receiver")),
    }  # fmt: skip
    notes = {
        "rate_hz": rate_hz,
        "paced_sent": n_paced,
        "burst_sent": burst,
        "burst_rounds": rounds,
        "burst_delivered_json": min(bridged.delivered),
        "burst_delivered_direct": min(direct.delivered),
        "burst_rates_json": [round(r) for r in bridged.rates],
        "burst_rates_raw": [round(r) for r in bridged_raw],
        "burst_rates_direct": [round(r) for r in direct.rates],
        "burst_ratio_per_round": [
            round(b / d, 3) for b, d in zip(bridged.rates, direct.rates, strict=True)
        ],
        "cpu_us_per_msg": {
            "bridge": round(bridged.cpu_us_per_msg("bridge"), 2),
            "zenoh_receiver": round(bridged.cpu_us_per_msg("receiver"), 2),
            "direct_receiver": round(direct.cpu_us_per_msg("receiver"), 2),
            "sender_to_bridge": round(bridged.cpu_us_per_msg("sender"), 2),
            "sender_direct": round(direct.cpu_us_per_msg("sender"), 2),
        },
        "bridge_threads_us_per_msg": bridged.threads_us_per_msg("bridge"),
        "zenoh_receiver_threads_us_per_msg": bridged.threads_us_per_msg("receiver"),
        "inbound_dropped": bridge_dropped[0] if bridge_dropped else None,
        "direct_latency_p50_ms": round(d50, 4),
        "load_average": os.getloadavg()[0],
        "setup": "loopback: UDP sender -> "
        + ("a quadlink bridge process" if bridge_process else "a bridge thread")
        + " -> Zenoh peer over TCP; each receiver (direct or Zenoh) a process of its own;"
        f" throughput: median of {rounds} bursts of {burst} per path, alternated,"
        " after a warm-up burst",
    }
    return {"figures": figures, "notes": notes}


if __name__ == "__main__":
    print(json.dumps(bench_bridge(), indent=2))
