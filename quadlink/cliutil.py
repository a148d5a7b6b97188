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
