"""A lossy link as a pure object: what a datagram suffers, and when it comes out.

``LinkFaults`` says what the link does (drop, duplicate, reorder, delay, jitter, outages);
``FaultyChannel`` applies it to one direction: ``push(datagram, now_s)`` in,
``pop_due(now_s)`` out. No sockets, threads or clocks: time comes in as an argument, so a
test steps it, and ``quadlink lossy`` (``quadlink/io/proxy.py``) puts two channels
between UDP sockets.

The pattern is seeded and does not depend on timing: the k-th datagram pushed always
draws the same four random numbers (drop, duplicate, reorder, jitter), whatever happened
to the ones before it, so the same seed loses the same datagrams on every run.
"""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class LinkFaults:
    """What one direction of a link does to datagrams. Probabilities are per datagram."""

    drop: float = 0.0
    """Probability a datagram is lost (1.0: nothing gets through)."""
    duplicate: float = 0.0
    """Probability a datagram is delivered twice (the copy right after the original)."""
    reorder: float = 0.0
    """Probability a datagram is held back ``reorder_hold_s`` longer than the others, so
    the ones sent just after it overtake it."""
    delay_s: float = 0.0
    """Fixed one-way delay, seconds."""
    jitter_s: float = 0.0
    """Extra delay drawn uniformly from [0, jitter_s] per datagram, seconds. Independent
    delays reorder too, as on a real network (netem does the same)."""
    reorder_hold_s: float = 0.02
    """How much longer a reordered datagram is held, seconds (two 100 Hz periods)."""
    outages: tuple[tuple[float, float], ...] = ()
    """Total outages as [start, end) intervals on the channel's clock, seconds."""
    max_queued: int = 10_000
    """Datagrams held at most (delays of a fast stream); beyond, new ones are dropped
    and counted as overflow, so the shim never grows without bound."""

    def __post_init__(self) -> None:
        for name in ("drop", "duplicate", "reorder"):
            p = getattr(self, name)
            if not (math.isfinite(p) and 0.0 <= p <= 1.0):
                raise ValueError(f"{name} must be a probability in [0, 1], got {p!r}")
        for name in ("delay_s", "jitter_s", "reorder_hold_s"):
            s = getattr(self, name)
            if not (math.isfinite(s) and 0.0 <= s <= 3600.0):
                raise ValueError(f"{name} must be 0..3600 seconds, got {s!r}")
        for start, end in self.outages:
            if not (math.isfinite(start) and math.isfinite(end) and 0.0 <= start < end):
                raise ValueError(f"outage {start:g}:{end:g} must have 0 <= START < END")
        if self.max_queued < 1:
            raise ValueError("max_queued must be at least 1")

    def in_outage(self, now_s: float) -> bool:
        return any(start <= now_s < end for start, end in self.outages)

    @property
    def is_perfect(self) -> bool:
        return self == LinkFaults(reorder_hold_s=self.reorder_hold_s, max_queued=self.max_queued)


@dataclass(slots=True)
class FaultCounters:
    received: int = 0
    delivered: int = 0
    dropped: int = 0
    """Lost to the drop probability."""
    outage: int = 0
    """Lost to an outage (scheduled or forced)."""
    duplicated: int = 0
    reordered: int = 0
    overflow: int = 0
    max_queued: int = 0
    """Most datagrams held at once."""


class FaultyChannel:
    """One direction of a lossy link: datagrams in with their arrival time, out when due."""

    def __init__(self, faults: LinkFaults, seed: int | str = 1) -> None:
        self.faults = faults
        self._rng = random.Random(seed)
        self._heap: list[tuple[float, int, bytes]] = []
        self._order = 0
        """Tie-break in the heap: equal release times leave in the order they came."""
        self.forced_outage = False
        """A total outage switched on from outside (``quadlink lossy``'s ``outage on``)."""
        self.counters = FaultCounters()

    def __len__(self) -> int:
        return len(self._heap)

    def in_outage(self, now_s: float) -> bool:
        return self.forced_outage or self.faults.in_outage(now_s)

    def push(self, datagram: bytes, now_s: float) -> None:
        """A datagram arrived at ``now_s``: decide its fate and hold it until it is due."""
        f, c = self.faults, self.counters
        c.received += 1
        rng = self._rng
        # Always four draws per datagram: its fate depends on the seed and its index only.
        r_drop, r_dup, r_reorder, r_jitter = rng.random(), rng.random(), rng.random(), rng.random()
        if self.in_outage(now_s):
            c.outage += 1
            return
        if r_drop < f.drop:
            c.dropped += 1
            return
        release = now_s + f.delay_s + r_jitter * f.jitter_s
        if r_reorder < f.reorder:
            release += f.reorder_hold_s
            c.reordered += 1
        self._hold(release, datagram)
        if r_dup < f.duplicate:
            c.duplicated += 1
            self._hold(release, datagram)

    def _hold(self, release_s: float, datagram: bytes) -> None:
        c = self.counters
        if len(self._heap) >= self.faults.max_queued:
            c.overflow += 1
            return
        heapq.heappush(self._heap, (release_s, self._order, datagram))
        self._order += 1
        c.max_queued = max(c.max_queued, len(self._heap))

    def pop_due(self, now_s: float) -> list[bytes]:
        """Every datagram due by ``now_s``, in release order. A datagram held when an
        outage starts is lost with it (the outage is the link being gone)."""
        heap = self._heap
        if not heap or heap[0][0] > now_s:
            return []  # the common case (polled far more often than a datagram falls due)
        out = []
        outage = self.in_outage(now_s)
        while heap and heap[0][0] <= now_s:
            _, _, datagram = heapq.heappop(heap)
            if outage:
                self.counters.outage += 1
            else:
                out.append(datagram)
        self.counters.delivered += len(out)
        return out

    @property
    def next_due_s(self) -> float | None:
        """When the next held datagram is due (None: nothing held)."""
        return self._heap[0][0] if self._heap else None
