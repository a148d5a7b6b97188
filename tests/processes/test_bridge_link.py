"""The bridge's hand-off queue, and ``zenoh:`` links that cannot open: one-line errors."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import zenoh
from test_bridge_process import free_tcp_port

from quadlink.bridge.transport import (
    BRIDGE_SESSION_DEFAULTS,
    DropOldestQueue,
    UdpLink,
    apply_defaults,
)
from quadlink.io.process import die_with_parent, free_udp_port
from quadlink.links import LinkError, open_connection
from quadlink.mavlink.dialect import mavlink2
from quadlink.mavlink.endpoints import parse_endpoint


def test_drop_oldest_queue_is_bounded_and_counts_what_it_drops() -> None:
    q: DropOldestQueue[int] = DropOldestQueue(3)
    for i in range(5):
        q.put(i)  # never blocks, as a Zenoh callback needs
    assert len(q) == 3 and q.dropped == 2
    assert [q.get(0.0), q.get(0.0), q.get(0.0)] == [2, 3, 4]  # the newest survive, in order
    assert q.get(0.01) is None
    threading.Timer(0.05, q.put, args=(9,)).start()
    assert q.get(5.0) == 9  # a waiting consumer wakes on put
    with pytest.raises(ValueError):
        DropOldestQueue(0)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("zenoh:?colour=red", "unknown option 'colour'"),
        ("zenoh:?mode=router", "mode must be peer or client"),
        ("zenoh:?connect=localhost", "bad Zenoh endpoint"),
        ("zenoh:a*b", "bad key prefix"),
        ("zenoh:?config=/nonexistent/zenoh.json5", "Zenoh"),
    ],
)
def test_bad_zenoh_connection_strings_are_one_line_link_errors(text: str, match: str) -> None:
    with pytest.raises(LinkError, match=match) as info:
        open_connection(text)
    assert "\n" not in str(info.value)


@pytest.mark.timeout(30)
def test_client_mode_without_anyone_to_join_fails_fast_in_one_line() -> None:
    port = free_tcp_port()  # nobody listens here
    with pytest.raises(LinkError, match="cannot open the Zenoh session") as info:
        open_connection(f"zenoh:?mode=client&connect=tcp/127.0.0.1:{port}")
    assert "\n" not in str(info.value) and ".rs" not in str(info.value)


def test_udp_link_read_many_takes_only_what_is_queued_in_order() -> None:
    link = UdpLink(parse_endpoint(f"udpin:127.0.0.1:{free_udp_port()}"))
    mav = mavlink2.MAVLink(None, srcSystem=7, srcComponent=1)  # pymavlink packs the frames
    frames = [mav.timesync_encode(i, 1000 + i).pack(mav) for i in range(5)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:
        try:
            for frame in frames:  # loopback: queued at the link once sendto returns
                vehicle.sendto(frame, ("127.0.0.1", link.local_port))
            first = link.read_many(5.0, 3)
            rest = link.read_many(5.0, 10)
            assert link.read_many(0.01, 10) == []  # nothing queued: the wait ends empty
        finally:
            link.close()
    assert [raw for raw, _ in first + rest] == [[f] for f in frames]  # each datagram once
    assert [[m.tc1 for m in msgs] for _, msgs in first + rest] == [[0], [1], [2], [3], [4]]
    assert len(first) == 3  # the limit holds


def test_bridge_session_defaults_yield_to_what_a_config_file_sets(tmp_path: Path) -> None:
    ((key, value),) = BRIDGE_SESSION_DEFAULTS
    stock = zenoh.Config()
    apply_defaults(stock, BRIDGE_SESSION_DEFAULTS)
    assert stock.get_json(key) == value  # Zenoh's own default (2 batches) replaced
    conf_file = tmp_path / "zenoh.json5"
    conf_file.write_text("{transport: {link: {tx: {queue: {size: {data: 4}}}}}}")
    own = zenoh.Config.from_file(str(conf_file))
    apply_defaults(own, BRIDGE_SESSION_DEFAULTS)
    assert own.get_json(key) == "4"


_NICE_CHILD = """
import json, os, sys, time, zenoh
from quadlink.bridge.transport import nice_transmit_threads
def tx_nices():
    out = {}
    for tid in os.listdir("/proc/self/task"):
        with open(f"/proc/self/task/{tid}/comm") as f:
            if f.read().strip().startswith("tx-"):
                out[tid] = os.getpriority(os.PRIO_PROCESS, int(tid))
    return out
def session(key, value):
    conf = zenoh.Config()
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5(key, json.dumps([sys.argv[1]]))
    return zenoh.open(conf)
a = session("listen/endpoints", None)
b = session("connect/endpoints", None)
deadline = time.monotonic() + 10.0
while not tx_nices() and time.monotonic() < deadline:
    b.put("t/x", b"1")  # a link and a put: Zenoh runs its transmit thread
    time.sleep(0.01)
before = tx_nices()
done = set()
nice_transmit_threads(done, 3)
nice_transmit_threads(done, 3)  # once per thread, however often it is called
print(json.dumps({"before": before, "after": tx_nices()}))
"""


@pytest.mark.timeout(60)
def test_zenoh_transmit_threads_are_niced_once_each() -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    proc = subprocess.run([sys.executable, "-c", _NICE_CHILD, endpoint], capture_output=True,
                          text=True, timeout=50, preexec_fn=die_with_parent)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-500:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["before"], "no tx- thread: Zenoh named its threads differently"
    assert got["after"] == {tid: min(19, n + 3) for tid, n in got["before"].items()}
