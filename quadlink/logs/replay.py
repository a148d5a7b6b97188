"""A log's frames sent out again with their recorded timing: the pacing of ``quadlink replay``.

Timing keeps each frame's record stamp relative to the first, divided by the speed; a
seek or a pause moves the log position, never the order of frames. The command itself
(``quadlink.apps.replay``) sends onto UDP or into the GCS's replay app (``gcs.replay``).
"""

from __future__ import annotations

import bisect
import math
import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from quadlink.logs.tlogfile import read_tlog

#: Speeds the GCS's +/- keys step through.
SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)
SEEK_STEP_S = 10.0


@dataclass(frozen=True, slots=True)
class ReplayConfig:
    speed: float = 1.0
    start_s: float = 0.0
    """Log seconds (from its first record) to begin at."""
    loop: bool = False


class Replayer:
    """Paces ``frames`` (log seconds, bytes) onto ``send``; thread-safe pause/seek/speed.

    The position in the log is ``anchor_log + (now - anchor_wall) * speed`` while playing;
    every control re-anchors it, so changes take effect at the next frame.
    """

    def __init__(
        self,
        frames: Sequence[tuple[float, bytes]],
        send: Callable[[bytes], None],
        config: ReplayConfig,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._times = [t for t, _ in frames]
        self._frames = [f for _, f in frames]
        self._send = send
        self._clock = clock
        self._config = config
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.duration_s = self._times[-1] if self._times else 0.0
        self.speed = config.speed
        self.paused = False
        self.sent = 0
        self._anchor_log = min(max(config.start_s, 0.0), self.duration_s)
        self._anchor_wall = clock()
        self._next = bisect.bisect_left(self._times, self._anchor_log)
        self.finished = threading.Event()
        self._thread = threading.Thread(target=self.run, name="replay", daemon=True)

    def position_s(self) -> float:
        with self._lock:
            return self._position_locked()

    def _position_locked(self) -> float:
        if self.paused:
            return self._anchor_log
        return self._anchor_log + (self._clock() - self._anchor_wall) * self.speed

    def _reanchor(self, log_s: float) -> None:
        self._anchor_log = min(max(log_s, 0.0), self.duration_s)
        self._anchor_wall = self._clock()
        self._wake.set()

    def toggle_pause(self) -> bool:
        with self._lock:
            self._reanchor(self._position_locked())
            self.paused = not self.paused
            return self.paused

    def seek(self, delta_s: float) -> float:
        with self._lock:
            self._reanchor(self._position_locked() + delta_s)
            self._next = bisect.bisect_left(self._times, self._anchor_log)
            return self._anchor_log

    def set_speed(self, speed: float) -> None:
        with self._lock:
            self._reanchor(self._position_locked())
            self.speed = speed

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def run(self) -> None:
        """Send every frame whose time has come, then wait for the next (or a control)."""
        while not self._stop.is_set():
            with self._lock:
                pos = self._position_locked()
                due = bisect.bisect_right(self._times, pos)
                batch = self._frames[self._next : due] if due > self._next else []
                self._next = max(self._next, due)
                at_end = self._next >= len(self._frames)
                wait = None
                if not at_end and not self.paused:
                    wait = (self._times[self._next] - pos) / self.speed
            for frame in batch:
                self._send(frame)
            self.sent += len(batch)
            if at_end:
                if not self._config.loop:
                    self.finished.set()
                    return
                self.seek(-math.inf)
                continue
            self._wake.wait(timeout=None if wait is None else min(max(wait, 0.0), 0.5))
            self._wake.clear()


def load_frames(path: Path) -> list[tuple[float, bytes]]:
    """(seconds from the first record, frame) of a log; TlogError if it has none."""
    records = read_tlog(path)
    t0 = records[0].stamp_s
    return [(rec.stamp_s - t0, rec.frame) for rec in records]


def udp_sender(host: str, port: int) -> tuple[socket.socket, Callable[[bytes], None]]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target = (host, port)

    def send(frame: bytes) -> None:
        try:
            sock.sendto(frame, target)
        except OSError:
            pass  # nobody listening yet (ICMP unreachable): a replay goes on regardless

    return sock, send
