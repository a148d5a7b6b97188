"""The bridge bench's receiving end, as a process of its own (as users run a GCS or a
Zenoh client): ``python -m quadlink.bridge.bench_peer udp PORT`` or
``... zenoh ENDPOINT PREFIX``.

It prints a ``READY`` line once it listens (UDP bound; Zenoh subscribed to
``<prefix>/raw/out``, ``<prefix>/1/1/TIMESYNC`` and ``<prefix>/out``), records the
arrival time (``perf_counter_ns``: CLOCK_MONOTONIC, the sender's clock too) of everything
that comes, and answers lines on stdin: ``reset`` forgets what came (and prints
``reset``), ``count`` prints how many came on each stream, ``wait raw|json N TIMEOUT_S``
waits for N on one (or a quiet half second) and prints ``waited``, ``report`` prints one
JSON line ``{"raw": [[arrival_ns, index, sent_ns], ...], "json": [...]}`` (the TIMESYNC
stamps: ``tc1`` the index, ``ts1`` the send time), ``quit`` ends it. The UDP receiver
decodes every datagram as it comes, as a GCS does; the stamps are read only for the
report.
"""

from __future__ import annotations

import json
import socket
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.dialect import mavlink2

Arrival = tuple[int, bytes]


def raw_stamp(payload: bytes) -> tuple[int, int]:
    """(index, send ns) of a TIMESYNC frame."""
    (msg,) = mavlink2.MAVLink(None).parse_buffer(payload)
    return int(msg.tc1), int(msg.ts1)


def json_stamp(payload: bytes) -> tuple[int, int]:
    """(index, send ns) of a TIMESYNC in the bridge's JSON."""
    body = json.loads(payload)["message"]
    return int(body["tc1"]), int(body["ts1"])


class _Log:
    """Arrivals on one stream; appended by one receiving thread, swapped whole by ``take``."""

    def __init__(self) -> None:
        self.items: list[Arrival] = []

    def add(self, payload: bytes) -> None:
        self.items.append((time.perf_counter_ns(), payload))

    def wait(self, expect: int, timeout_s: float, idle_s: float = 0.5,
             settle_s: float = 0.1) -> None:  # fmt: skip
        """Until ``expect`` arrivals (then ``settle_s`` of quiet, for stragglers), nothing
        new for ``idle_s``, or the timeout. Polling: a bench's quiet periods end the
        count, not synchronisation."""
        deadline = time.monotonic() + timeout_s
        count, quiet_since = -1, time.monotonic()
        while time.monotonic() < deadline and len(self.items) < expect:
            if len(self.items) != count:
                count, quiet_since = len(self.items), time.monotonic()
            elif time.monotonic() - quiet_since >= idle_s:
                return
            time.sleep(0.005)
        count = -1
        while time.monotonic() < deadline and count != len(self.items):
            count = len(self.items)
            time.sleep(settle_s)

    def take(self, stamp: Callable[[bytes], tuple[int, int]]) -> list[list[int]]:
        items, self.items = self.items, []
        return [[t, *stamp(p)] for t, p in items]


def _serve_udp(port: int, raw: _Log, stop: threading.Event) -> Callable[[], None]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)  # as the bridge's
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.2)
    codec = MavlinkCodec(255, 190)

    def receive() -> None:
        while not stop.is_set():
            try:
                data = sock.recv(65535)
            except TimeoutError:
                continue
            codec.decode(data)  # a GCS decodes what it receives; so does the bridge
            raw.add(data)

    threading.Thread(target=receive, name="bench-peer-udp", daemon=True).start()
    return sock.close


def _serve_zenoh(endpoint: str, prefix: str, raw: _Log, js: _Log) -> Callable[[], None]:
    import zenoh

    from quadlink.bridge.config import ZenohOptions
    from quadlink.bridge.keys import KeySpace
    from quadlink.bridge.transport import open_session

    keys = KeySpace(prefix)
    session = open_session(ZenohOptions(mode="peer", connect=(endpoint,), listen=()))
    subs: list[Any] = [
        # On <prefix>/out too, so the bridge makes both JSON publications; into a ring of
        # one that nobody reads (Zenoh drops them without calling Python).
        session.declare_subscriber(keys.out, zenoh.handlers.RingChannel(1)),
        session.declare_subscriber(keys.raw_out, lambda s: raw.add(s.payload.to_bytes())),
        session.declare_subscriber(keys.message(1, 1, "TIMESYNC"),
                                   lambda s: js.add(s.payload.to_bytes())),
    ]  # fmt: skip

    def close() -> None:
        for sub in subs:
            sub.undeclare()
        session.close()

    return close


def main(argv: list[str]) -> int:
    raw, js = _Log(), _Log()
    stop = threading.Event()
    if argv[:1] == ["udp"] and len(argv) == 2:
        close = _serve_udp(int(argv[1]), raw, stop)
    elif argv[:1] == ["zenoh"] and len(argv) == 3:
        close = _serve_zenoh(argv[1], argv[2], raw, js)
    else:
        print("usage: bench_peer udp PORT | zenoh ENDPOINT PREFIX", file=sys.stderr)
        return 2
    print(f"READY bench_peer {argv[0]}", flush=True)
    try:
        for line in sys.stdin:
            command = line.strip()
            if command == "reset":
                raw.take(lambda p: (0, 0))
                js.take(lambda p: (0, 0))
                print("reset", flush=True)
            elif command.startswith("wait "):  # wait raw|json N TIMEOUT_S
                _, stream, expect, timeout_s = command.split()
                (raw if stream == "raw" else js).wait(int(expect), float(timeout_s))
                print("waited", flush=True)
            elif command == "count":
                print(f"{len(raw.items)} {len(js.items)}", flush=True)
            elif command == "report":
                print(json.dumps({"raw": raw.take(raw_stamp), "json": js.take(json_stamp)}),
                      flush=True)  # fmt: skip
            elif command == "quit":
                break
    finally:
        stop.set()
        close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
