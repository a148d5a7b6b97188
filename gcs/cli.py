"""``quadlink gcs``: argument parsing and one-line errors around the Textual app."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from quadlink.cliutil import (
    ArgumentParser,
    InputError,
    UsageError,
    add_signing_arguments,
    run_main,
    signing_key_from_args,
)
from quadlink.io.connection import LinkError


def _parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog="quadlink gcs",
        description="Terminal ground station for PX4 and ArduCopter (the flavour from the "
        "heartbeat): telemetry, plots, link health, commands, parameters, fleet table, map, "
        "missions. Keys: a arm, d disarm, t takeoff, l land, h hold, m mode, r rate, "
        "v next vehicle, R record, 1-8 tabs (6 Fleet, 7 Map, 8 Mission), ctrl+p command "
        "palette, q quit.",
    )
    p.add_argument(
        "--url",
        default="udpin:0.0.0.0:14550",
        help="MAVLink connection string (default udpin:0.0.0.0:14550, as QGC); "
        "udpout:HOST:PORT, tcp:HOST:PORT (ArduPilot SITL: tcp:127.0.0.1:5760), "
        "/dev/ttyUSB0,57600, zenoh:[PREFIX]",
    )
    p.add_argument(
        "--sysid",
        type=int,
        default=None,
        help="vehicle system id to show first (default: the first heard)",
    )
    p.add_argument("--tlog", type=Path, default=None, help="record the session to this .tlog")
    p.add_argument(
        "--refresh-hz",
        type=float,
        default=10.0,
        help="screen refresh rate, independent of telemetry (default 10)",
    )
    p.add_argument(
        "--serve",
        metavar="[HOST:]PORT",
        default=None,
        help="serve the GCS to a web browser (textual-serve) on HOST:PORT instead of this "
        "terminal; HOST defaults to 127.0.0.1 (no login: see docs/gcs.md before exposing it)",
    )
    p.add_argument(
        "--public-url",
        default=None,
        help="with --serve: the URL browsers use, when behind a reverse proxy or a tunnel "
        "on another port (e.g. https://gcs.example.org)",
    )
    add_signing_arguments(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    # A link that cannot be opened is bad input here (the --url), exit 2.
    return run_main("quadlink gcs", lambda: _main(argv), exit_statuses={LinkError: 2})


def _main(argv: Sequence[str] | None) -> int:
    args = _parser().parse_args(argv)
    if args.sysid is not None and not 1 <= args.sysid <= 255:
        raise UsageError(f"--sysid must be 1..255, got {args.sysid}")
    if not 0.5 <= args.refresh_hz <= 60:
        raise UsageError("--refresh-hz must be between 0.5 and 60")
    if args.tlog is not None:
        try:
            args.tlog.open("ab").close()
        except OSError as exc:
            raise InputError(f"cannot write {args.tlog}: {exc.strerror}") from None
    signing_key = signing_key_from_args(args)
    if args.public_url is not None and args.serve is None:
        raise UsageError("--public-url only goes with --serve")
    if args.serve is not None:
        from gcs.serve import app_argv, parse_serve_address, serve

        address = parse_serve_address(args.serve)
        return serve(address, app_argv(sys.argv[1:] if argv is None else argv), args.public_url)
    from gcs.app import GcsConfig, make_app  # textual only for those who run the GCS

    config = GcsConfig(
        url=args.url, system_id=args.sysid, tlog_path=args.tlog, refresh_hz=args.refresh_hz,
        signing_key=signing_key,
    )
    app = make_app(config)
    app.run()
    if app.reader.error:
        print(f"quadlink gcs: {app.reader.error}", file=sys.stderr)
        return 1
    return 0
