"""Command-line pieces every quadlink program shares: one parser style, one runner.

Every subcommand's ``main(argv)`` is ``return run_main(PROG, lambda: _main(argv))``: the
body parses with ``ArgumentParser`` (which raises ``UsageError``), raises a ``CliError``
(or an exception type it maps to an exit status) for what goes wrong, and returns its
status, or a coroutine that ``run_main`` runs with ``asyncio.run``. The runner prints
each failure as one line on stderr, never a traceback: a usage error is exit status 2,
``--help`` exit 0, Ctrl-C ``interrupted`` (130 unless the program says otherwise).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Coroutine, Mapping
from typing import TYPE_CHECKING, Any, NoReturn

if TYPE_CHECKING:
    from quadlink.mavlink.signing import SigningKey

#: Exit status of a program stopped by Ctrl-C (128 + SIGINT), as a shell reports it.
INTERRUPTED_STATUS = 130


class CliError(Exception):
    """A failure a program reports as one line on stderr; ``exit_status`` says which kind."""

    exit_status = 1


class UsageError(CliError):
    """A bad command line, found by the parser or by the program's own checks: exit 2."""

    exit_status = 2


class InputError(CliError):
    """Bad input other than the command line's shape (a file that cannot be read or
    written, a log without frames): exit 2, without the "see --help"."""

    exit_status = 2


class ArgumentParser(argparse.ArgumentParser):
    """argparse that raises ``UsageError`` instead of printing its usage block and
    exiting, so ``run_main`` reports parse errors and the program's own checks alike."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


#: The names the programs used before the runner, kept for modules still spelling them.
OneLineArgumentParser = ArgumentParser
RaisingArgumentParser = ArgumentParser

Body = Callable[[], int | Coroutine[Any, Any, int]]
"""A program's work after ``main`` got its argv: a status, or a coroutine giving one."""


def run_main(
    prog: str,
    body: Body,
    *,
    exit_statuses: Mapping[type[BaseException], int] | None = None,
    interrupted: int = INTERRUPTED_STATUS,
) -> int:
    """Run a program's ``body`` and turn how it ends into an exit status.

    ``exit_statuses`` maps further exception types (a library's, such as ``LinkError``)
    to statuses; the most specific class listed wins, then a ``CliError``'s own
    ``exit_status``. Any other exception is a bug and keeps its traceback.
    """
    try:
        result = body()
        if isinstance(result, Coroutine):
            import asyncio  # here, not at the top: a program that never awaits skips its 0.1 s

            return asyncio.run(result)
        return int(result)
    except SystemExit as exc:  # argparse's --help (0)
        if isinstance(exc.code, str):
            print(exc.code, file=sys.stderr)
            return 1
        return exc.code or 0
    except KeyboardInterrupt:
        return interrupted
    except UsageError as exc:
        print(f"{prog}: error: {exc} (see --help)", file=sys.stderr)
        return exc.exit_status
    except Exception as exc:
        mapped = _status_for(exc, exit_statuses or {})
        if mapped is None:
            raise
        print(f"{prog}: {exc}", file=sys.stderr)
        return mapped


def _status_for(exc: Exception, statuses: Mapping[type[BaseException], int]) -> int | None:
    for cls in type(exc).__mro__:
        if cls in statuses:
            return statuses[cls]
    return exc.exit_status if isinstance(exc, CliError) else None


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


def signing_key_from_args(args: argparse.Namespace) -> SigningKey | None:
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
