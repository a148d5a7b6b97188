"""``quadlink replay FILE.tlog``: send a log's frames out again with their recorded timing.

Onto a UDP port (``--udp HOST:PORT``, default where a GCS listens, 14550) or into the
terminal GCS (``--gcs``, keys: space pause, left/right seek 10 s, +/- speed). The pacing
is ``quadlink.logs.replay``'s; the GCS app with the replay keys is ``gcs.replay``'s.
"""

from __future__ import annotations

import math
import socket
import sys
from collections.abc import Sequence
from pathlib import Path

from quadlink.cliutil import ArgumentParser, run_main
from quadlink.logs.replay import ReplayConfig, Replayer, load_frames, udp_sender
from quadlink.logs.tlogfile import TlogError
from quadlink.mavlink.endpoints import parse_host_port


def _run_gcs(replayer: Replayer, sock: socket.socket, port: int) -> int:
    from gcs.replay import make_replay_app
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
    return run_main("quadlink replay", lambda: _main(argv), exit_statuses={TlogError: 2})


def _main(argv: Sequence[str] | None) -> int:
    p = ArgumentParser(prog="quadlink replay", description=(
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
        host, port = parse_host_port(args.udp, default_host=None, allow_port_zero=False)
    except ValueError as exc:
        p.error(str(exc))
    frames = load_frames(args.tlog)
    config = ReplayConfig(speed=args.speed, start_s=args.start, loop=args.loop)
    if args.gcs:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
        sock, send = udp_sender("127.0.0.1", port)
        return _run_gcs(Replayer(frames, send, config), sock, port)
    sock, send = udp_sender(host, port)
    replayer = Replayer(frames, send, config)
    print(f"replaying {len(frames)} frames, {replayer.duration_s:.1f} s of log from "
          f"{config.start_s:g} s at {config.speed:g}x to {host}:{port}", flush=True)  # fmt: skip
    replayer.start()
    try:
        while not replayer.finished.wait(timeout=1.0):
            pass
    finally:
        replayer.stop()
        sock.close()
    print(f"sent {replayer.sent} frames")
    return 0
