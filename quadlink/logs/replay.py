"""``quadlink replay FILE.tlog``: send a log's frames out again with their recorded timing.

Onto a UDP port (``--udp HOST:PORT``, default where a GCS listens, 14550) or into the
terminal GCS (``--gcs``, keys: space pause, left/right seek 10 s, +/- speed). Timing
keeps each frame's record stamp relative to the first, divided by ``--speed``; a seek
or a pause moves the log position, never the order of frames.
"""

from __future__ import annotations

import bisect
import math
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadlink.cliutil import OneLineArgumentParser
from quadlink.logs.tlogfile import TlogError, read_tlog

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


def _udp_sender(host: str, port: int) -> tuple[socket.socket, Callable[[bytes], None]]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target = (host, port)

    def send(frame: bytes) -> None:
        try:
            sock.sendto(frame, target)
        except OSError:
            pass  # nobody listening yet (ICMP unreachable): a replay goes on regardless

    return sock, send


def _host_port(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--udp expects HOST:PORT, got {text!r}")
    return host, int(port)


def make_replay_app(replayer: Replayer, port: int) -> Any:
    """The GCS listening on ``port`` (where ``replayer`` sends), plus the replay keys; the
    replay starts when the app mounts; a status line shows where it is."""
    from textual.app import ComposeResult
    from textual.binding import Binding
    from textual.css.query import NoMatches
    from textual.widgets import Footer, Static

    import gcs.app
    from gcs.app import GcsApp, GcsConfig, MainScreen
    from quadlink.io.connection import open_connection

    class ReplayScreen(MainScreen):
        """The GCS's screen with one more line above the footer: where the replay is."""

        def compose(self) -> ComposeResult:
            for widget in super().compose():
                if isinstance(widget, Footer):
                    bar = Static(id="replay-bar")
                    bar.styles.height = 1
                    bar.styles.background = "darkblue"
                    yield bar
                yield widget

    class ReplayApp(GcsApp):
        def __init__(self, config: GcsConfig, connection: Any) -> None:
            super().__init__(config, connection)
            self.main = ReplayScreen()

        CSS_PATH = str(Path(gcs.app.__file__).with_name(GcsApp.CSS_PATH))  # beside gcs.app
        BINDINGS = [
            *GcsApp.BINDINGS,
            Binding("space", "replay_pause", "Pause", priority=True),
            Binding("left", "replay_seek(-1)", "-10 s", priority=True),
            Binding("right", "replay_seek(1)", "+10 s", priority=True),
            Binding("plus,equals_sign", "replay_speed(1)", "Faster", priority=True),
            Binding("minus", "replay_speed(-1)", "Slower", priority=True),
        ]

        # Textual runs every class's on_mount/on_unmount in the MRO: no super() calls.
        def on_mount(self) -> None:
            replayer.start()
            self.set_interval(0.25, self.show_position)

        def on_unmount(self) -> None:
            replayer.stop()

        def show_position(self) -> None:
            state = "paused" if replayer.paused else f"{replayer.speed:g}x"
            self.sub_title = (f"replay {replayer.position_s():.1f} / "
                              f"{replayer.duration_s:.1f} s, {state}")  # fmt: skip
            try:
                self.main.query_one("#replay-bar", Static).update(
                    f" {self.sub_title}   (space pause, \u2190/\u2192 seek 10 s, +/- speed)"
                )
            except NoMatches:
                pass  # not mounted yet, or torn down

        def action_replay_pause(self) -> None:
            replayer.toggle_pause()
            self.show_position()

        def action_replay_seek(self, direction: int) -> None:
            replayer.seek(direction * SEEK_STEP_S)
            self.show_position()

        def action_replay_speed(self, step: int) -> None:
            i = min(range(len(SPEEDS)), key=lambda k: abs(SPEEDS[k] - replayer.speed))
            replayer.set_speed(SPEEDS[min(max(i + step, 0), len(SPEEDS) - 1)])
            self.show_position()

    config = GcsConfig(url=f"udpin:127.0.0.1:{port}")
    conn = open_connection(config.url, source_system=config.own_system_id,
                           source_component=config.own_component_id)  # fmt: skip
    app = ReplayApp(config, conn)
    app.title = "quadlink replay"
    return app


def _run_gcs(replayer: Replayer, sock: socket.socket, port: int) -> int:
    from quadlink.io.connection import LinkError

    try:
        app = make_replay_app(replayer, port)
    except LinkError as exc:
        print(f"quadlink replay: {exc}", file=sys.stderr)
        return 1
    try:
        app.run()
    finally:
        replayer.stop()
        sock.close()
    return 1 if app.return_code else 0


def main(argv: Sequence[str] | None = None) -> int:
    p = OneLineArgumentParser(prog="quadlink replay", description=(
        "Send a .tlog's frames onto a UDP port with their recorded timing (any GCS "
        "listening there sees the flight again), or open the terminal GCS on it (--gcs; "
        "space pause, left/right seek 10 s, +/- speed)."))  # fmt: skip
    p.add_argument("tlog", type=Path, metavar="FILE.tlog")
    p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="X",
        help="log seconds per wall second (default 1)",
    )
    p.add_argument(
        "--start", type=float, default=0.0, metavar="S", help="begin S seconds into the log"
    )
    p.add_argument(
        "--udp",
        default="127.0.0.1:14550",
        metavar="HOST:PORT",
        help="where to send (default 127.0.0.1:14550, a GCS's port)",
    )
    p.add_argument("--gcs", action="store_true", help="show the replay in the terminal GCS")
    p.add_argument("--loop", action="store_true", help="start again at the end")
    args = p.parse_args(argv)
    if not (math.isfinite(args.speed) and 0.01 <= args.speed <= 1000):
        p.error("--speed must be between 0.01 and 1000")
    if not (math.isfinite(args.start) and args.start >= 0):
        p.error("--start must be >= 0 seconds")
    try:
        host, port = _host_port(args.udp)
    except ValueError as exc:
        p.error(str(exc))
    try:
        frames = load_frames(args.tlog)
    except TlogError as exc:
        print(f"quadlink replay: {exc}", file=sys.stderr)
        return 2
    config = ReplayConfig(speed=args.speed, start_s=args.start, loop=args.loop)
    if args.gcs:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
        sock, send = _udp_sender("127.0.0.1", port)
        return _run_gcs(Replayer(frames, send, config), sock, port)
    sock, send = _udp_sender(host, port)
    replayer = Replayer(frames, send, config)
    print(f"replaying {len(frames)} frames, {replayer.duration_s:.1f} s of log from "
          f"{config.start_s:g} s at {config.speed:g}x to {host}:{port}", flush=True)  # fmt: skip
    replayer.start()
    try:
        while not replayer.finished.wait(timeout=1.0):
            pass
    except KeyboardInterrupt:
        return 130
    finally:
        replayer.stop()
        sock.close()
    print(f"sent {replayer.sent} frames")
    return 0
