"""Read a ``.tlog`` back through pymavlink (the reader MAVProxy and mavlogdump use).

Every tool here (plot, CSV, replay) wants the same thing: the log's messages in order,
each with its record stamp and its raw frame, or one line saying why there are none.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadlink.mavlink.dialect import mavutil


class TlogError(Exception):
    """A log that cannot be read; str() is one line for the user."""


@dataclass(frozen=True, slots=True)
class Record:
    """One message of a log: its record stamp (s since the epoch), frame and decoding."""

    stamp_s: float
    frame: bytes
    msg: Any


def read_tlog(path: Path) -> list[Record]:
    """All valid messages of ``path`` in file order (bad frames skipped, as pymavlink does)."""
    if not path.is_file():
        raise TlogError(f"{path}: no such file")
    try:
        log = mavutil.mavlink_connection(str(path), dialect="common", notimestamps=False)
    except OSError as exc:
        raise TlogError(f"{path}: {exc.strerror or exc}") from None
    records: list[Record] = []
    try:
        while True:
            msg = log.recv_msg()
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                continue
            records.append(Record(float(msg._timestamp), bytes(msg.get_msgbuf()), msg))
    except (OSError, ValueError) as exc:  # a torn last record ends the log, nothing else
        if not records:
            raise TlogError(f"{path}: {exc}") from None
    finally:
        log.close()
    if not records:
        raise TlogError(f"{path}: no MAVLink messages (not a .tlog?)")
    return records


def vehicle_time_s(msg: Any) -> float | None:
    """The sender's own clock in a message (time_boot_ms or time_usec), if it has one."""
    ms = getattr(msg, "time_boot_ms", None)
    if ms is not None:
        return ms / 1e3
    us = getattr(msg, "time_usec", None)
    if us is not None:
        return us / 1e6
    return None
