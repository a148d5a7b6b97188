"""Command-line pieces every quadlink program shares."""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn


class OneLineArgumentParser(argparse.ArgumentParser):
    """argparse that reports a user mistake in one line (no usage block), exit status 2."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message} (see --help)", file=sys.stderr)
        raise SystemExit(2)


class UsageError(Exception):
    """A bad command line found after parsing: the program prints it in one line, exit 2."""


class RaisingArgumentParser(argparse.ArgumentParser):
    """argparse that raises ``UsageError`` instead of exiting, for programs whose ``main``
    reports parse errors and their own validation errors the same way."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def add_signing_arguments(parser: argparse.ArgumentParser) -> None:
    """``--signing-key`` / ``--signing-key-file``, the same on every quadlink program."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--signing-key", default=None, metavar="PASSPHRASE",
        help="sign MAVLink 2 with SHA-256(PASSPHRASE), as MAVProxy's 'signing setup', and "
        "accept only signed frames (visible in ps: prefer --signing-key-file)",
    )  # fmt: skip
    group.add_argument(
        "--signing-key-file", default=None, metavar="FILE",
        help="like --signing-key, the passphrase (or 64 hex digits: the key) on its first line",
    )  # fmt: skip


def signing_key_from_args(args: argparse.Namespace):  # noqa: ANN201 - SigningKey | None
    """The key ``add_signing_arguments`` asked for, or None; ``UsageError`` if unusable."""
    from pathlib import Path

    from quadlink.mavlink.signing import SigningKey

    try:
        if args.signing_key is not None:
            return SigningKey.from_passphrase(args.signing_key)
        if args.signing_key_file is not None:
            return SigningKey.from_file(Path(args.signing_key_file))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return None
