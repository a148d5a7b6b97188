"""Peer learning (quadlink/io/peers.py), as the SITL's endpoints and the bridge use it:
fixed remotes kept, learned ones bounded with the oldest forgotten, repeats not re-added."""

from __future__ import annotations

from quadlink.io.peers import PeerTable

GCS = ("127.0.0.1", 14550)


def test_fixed_first_then_learned_oldest_forgotten() -> None:
    table = PeerTable((GCS,), max_learned=2)
    assert table.learn(GCS) is False  # a fixed remote is not learned again
    assert table.learn(("10.0.0.1", 1)) and table.learn(("10.0.0.2", 2))
    assert table.learn(("10.0.0.1", 1)) is False
    assert table.learn(("10.0.0.3", 3))
    assert table.all == (GCS, ("10.0.0.2", 2), ("10.0.0.3", 3))
    assert table.learned == (("10.0.0.2", 2), ("10.0.0.3", 3))


def test_a_table_that_learns_nothing() -> None:
    table = PeerTable((GCS,), max_learned=0)
    table.learn(("10.0.0.1", 1))
    assert table.all == (GCS,)
