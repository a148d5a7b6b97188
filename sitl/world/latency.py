"""The telemetry half of ``Latency``: a FIFO that releases items ``delay_s`` of simulated
time after they were pushed. Plain object, no clock: the caller passes ``now_s``.

The setpoint half lives in the compiled plant step (``sitl.world.plant.actuate``), in
whole physics steps; telemetry leaves the vehicle as messages, so it is delayed here,
per message, in the SITL's transport layer.
"""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class DelayLine(Generic[T]):
    """Items out in the order they went in, each ``delay_s`` after its push."""

    __slots__ = ("delay_s", "_queue")

    def __init__(self, delay_s: float) -> None:
        if not delay_s >= 0.0:
            raise ValueError(f"delay_s must be >= 0, got {delay_s}")
        self.delay_s = delay_s
        self._queue: deque[tuple[float, T]] = deque()

    def push(self, now_s: float, item: T) -> None:
        self._queue.append((now_s + self.delay_s, item))

    def pop_due(self, now_s: float) -> list[T]:
        """Every item due at or before ``now_s``, oldest first."""
        due: list[T] = []
        queue = self._queue
        while queue and queue[0][0] <= now_s:
            due.append(queue.popleft()[1])
        return due

    def __len__(self) -> int:
        return len(self._queue)
