"""``quadlink bridge``: join a MAVLink link to a Zenoh session (see docs/zenoh.md).

``parse_args`` turns the command line into a frozen ``BridgeConfig``; ``run(config)``
does the rest, like zenoh-python's examples take a ready config. One ``READY ...`` line
on stdout once the link is bound and the session is open; a one-line summary on stderr
at exit. Bad input is one line on stderr and exit status 2; a link or session that
cannot be opened is one line and exit status 1.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from quadlink.bridge.config import DEFAULT_ENDPOINT, ZenohOptions, check_locator
from quadlink.bridge.keys import check_prefix
from quadlink.cliutil import (
    ArgumentParser,
    UsageError,
    add_signing_arguments,
    run_main,
    signing_key_from_args,
)
from quadlink.mavlink.endpoints import parse_endpoint

if TYPE_CHECKING:  # zenoh is imported only by the user who runs the bridge
    from quadlink.bridge.transport import BridgeConfig


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="quadlink bridge", description=(
        "Bridge a MAVLink link to Eclipse Zenoh: decoded JSON on PREFIX/out and "
        "PREFIX/<sysid>/<compid>/<NAME>, JSON in on PREFIX/in, raw frames on PREFIX/raw/out "
        "and PREFIX/raw/in, a liveliness token PREFIX/<sysid>/alive per vehicle. "
        "See docs/zenoh.md."))  # fmt: skip
    p.add_argument(
        "--url",
        default="udpin:0.0.0.0:14550",
        metavar="CONNECTION",
        help="MAVLink side (default udpin:0.0.0.0:14550, where a GCS listens)",
    )
    p.add_argument("--prefix", default="mavlink", help="Zenoh key prefix (default mavlink)")
    p.add_argument(
        "--mode",
        choices=("peer", "client"),
        default=None,
        help="Zenoh session mode (default peer, or the config file's)",
    )
    p.add_argument(
        "--zenoh-connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh endpoint to connect to, e.g. tcp/10.0.0.2:7447 (repeatable)",
    )
    p.add_argument(
        "--zenoh-listen",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help=f"Zenoh endpoint to listen on (repeatable; default {DEFAULT_ENDPOINT} "
        "for a peer without a config file)",
    )
    p.add_argument(
        "--zenoh-config",
        type=Path,
        default=None,
        metavar="FILE",
        help="Zenoh JSON5 config file; the options above override it",
    )
    p.add_argument(
        "--sysid",
        type=int,
        default=255,
        help="source system of frames built from JSON without a header (255)",
    )
    p.add_argument(
        "--compid",
        type=int,
        default=190,
        help="source component of frames built from JSON without a header (190)",
    )
    p.add_argument(
        "--alive-timeout",
        type=float,
        default=3.0,
        metavar="S",
        help="withdraw a vehicle's liveliness token after S s without heartbeat (3)",
    )
    p.add_argument(
        "--queue-size",
        type=int,
        default=1024,
        metavar="N",
        help="inbound samples waiting for the link; oldest dropped (1024)",
    )
    p.add_argument(
        "--tlog", type=Path, default=None, metavar="FILE",
        help="record every frame crossing the MAVLink side (both directions) as a .tlog",
    )  # fmt: skip
    add_signing_arguments(p)
    return p  # fmt: skip


def parse_args(argv: Sequence[str]) -> BridgeConfig:
    from quadlink.bridge.transport import BridgeConfig

    args = build_parser().parse_args(list(argv))
    try:
        if parse_endpoint(args.url).kind == "zenoh":
            raise ValueError("--url is the MAVLink side (UDP, TCP or serial), not zenoh:")
        prefix = check_prefix(args.prefix)
        connect = tuple(check_locator(e) for e in args.zenoh_connect)
        listen = None if args.zenoh_listen is None else tuple(
            check_locator(e) for e in args.zenoh_listen)  # fmt: skip
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise UsageError(f"--zenoh-config: no such file {str(args.zenoh_config)!r}")
    if listen is None and args.zenoh_config is None and args.mode != "client":
        listen = (DEFAULT_ENDPOINT,)
    if args.mode == "client" and not connect and args.zenoh_config is None:
        raise UsageError("--mode client needs --zenoh-connect (a router or peer to join)")
    if not (1 <= args.sysid <= 255 and 0 <= args.compid <= 255):
        raise UsageError("--sysid must be 1..255 and --compid 0..255")
    if not args.alive_timeout > 0:
        raise UsageError("--alive-timeout must be > 0")
    if args.queue_size < 1:
        raise UsageError("--queue-size must be >= 1")
    zenoh_options = ZenohOptions(
        mode=args.mode or ("peer" if args.zenoh_config is None else None),
        connect=connect,
        listen=listen,
        config_file=args.zenoh_config,
    )
    return BridgeConfig(
        url=args.url,
        prefix=prefix,
        zenoh=zenoh_options,
        source_system=args.sysid,
        source_component=args.compid,
        alive_timeout_s=args.alive_timeout,
        queue_size=args.queue_size,
        tlog=args.tlog,
        signing_key=signing_key_from_args(args),
    )


def run(config: BridgeConfig) -> int:
    """Bridge until SIGINT/SIGTERM; the exit status."""
    from quadlink.bridge.transport import Bridge, BridgeError

    try:
        bridge = Bridge(config)
    except BridgeError as exc:
        print(f"quadlink bridge: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        bridge.run(stop, on_ready=lambda line: print(line, flush=True))
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        print(bridge.summary(), file=sys.stderr, flush=True)
        bridge.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    return run_main("quadlink bridge", lambda: run(parse_args(args)))


if __name__ == "__main__":
    raise SystemExit(main())
