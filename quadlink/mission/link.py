"""Run a transfer machine over a blocking link (``quadlink.links.open_connection``).

For the CLI and scripts; the GCS feeds the machines from its reader thread instead.
The link needs ``send(msg)`` and ``recv(timeout_s)``; the clock is passed in (default:
``time.monotonic``) so a caller can put its own.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

from quadlink.mavlink.dialect import MavlinkMessage
from quadlink.mission.transfer import Transfer, TransferResult

#: Longest a receive waits before the machine is polled again, s.
POLL_PERIOD_S = 0.05


class BlockingLink(Protocol):
    def send(self, message: MavlinkMessage) -> None: ...
    def recv(self, timeout_s: float) -> MavlinkMessage | None: ...


def run_transfer(
    link: BlockingLink,
    machine: Transfer,
    *,
    clock: Callable[[], float] = time.monotonic,
    on_message: Callable[[MavlinkMessage], None] | None = None,
) -> TransferResult:
    """Drive ``machine`` to its end; every received message also goes to ``on_message``."""
    while True:
        now = clock()
        for message in machine.poll(now):
            link.send(message)
        if machine.result is not None:
            return machine.result
        wait = min(POLL_PERIOD_S, max(0.0, machine.next_deadline_s - now))
        msg = link.recv(wait)
        if msg is not None:
            machine.on_message(msg, clock())
            if on_message is not None:
                on_message(msg)
