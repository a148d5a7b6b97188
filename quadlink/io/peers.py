"""Peer learning for datagram links, written once: the SITL's asyncio endpoints and the
bridge's blocking UDP link both answer whoever sends to them.

A UDP MAVLink endpoint knows a few fixed remotes (``udpout``: where a GCS listens) and
learns the others from the source address of what arrives (``udpin``: MAVSDK, MAVProxy
and PX4 reply to that address, contract §1). Learned peers are kept up to a bound,
oldest forgotten first, so a stream of spoofed sources cannot grow the table.
"""

from __future__ import annotations

Address = tuple[str, int]


class PeerTable:
    """Fixed remotes first, then learned peers; ``all`` is one tuple, replaced whole on
    every change, so a thread that sends while another learns sees the old or the new
    table, never half of one."""

    def __init__(self, fixed: tuple[Address, ...] = (), *, max_learned: int = 8) -> None:
        if max_learned < 0:
            raise ValueError("max_learned must be >= 0")
        self.fixed = fixed
        self.max_learned = max_learned
        self.learned: tuple[Address, ...] = ()
        self.all: tuple[Address, ...] = fixed

    def learn(self, addr: Address) -> bool:
        """Note the source of a datagram; True if it was a new peer."""
        if addr in self.all:
            return False
        learned = (*self.learned, addr)
        self.learned = learned[len(learned) - self.max_learned:] if self.max_learned else ()
        self.all = self.fixed + self.learned
        return True
