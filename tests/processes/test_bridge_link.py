"""The bridge's hand-off queue, and ``zenoh:`` links that cannot open: one-line errors."""

from __future__ import annotations

import threading

import pytest
from test_bridge_process import free_tcp_port

from quadlink.bridge.transport import DropOldestQueue
from quadlink.links import LinkError, open_connection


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
