"""Read a ``.tlog`` back as pymavlink reads it (the reader MAVProxy and mavlogdump use).

Every tool here (plot, CSV, replay, the demo's report) wants the same thing: the log's
messages in order, each with its record stamp and its raw frame, or one line saying why
there are none.

``mavutil`` parses a log a byte at a time in Python: about 45 µs a message, 6 CPU-s for
the demo's two logs. A log whose every record is whole (the 8-byte big-endian
microsecond stamp, then one frame: the format MAVProxy writes) is cut by its lengths
instead and each frame decoded once (``FrameUnpacker``, or pymavlink's own ``decode``
for signed and MAVLink 1 frames): the demo's flight.tlog in 0.93 s against 3.71 s. Anything else (a
frame that fails its CRC, an unknown id, a torn or corrupt stretch, where ``mavutil``
resynchronises byte by byte) is read by ``mavutil`` from the start, so the answer is
always what ``mavutil`` gives.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadlink.mavlink.dialect import mavlink2, mavutil
from quadlink.mavlink.fastunpack import FrameUnpacker
from quadlink.mavlink.framing import frame_length

#: A record's stamp: microseconds since the epoch, big-endian (MAVProxy's .tlog format).
_STAMP = struct.Struct(">Q")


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
        data = path.read_bytes()
    except OSError as exc:
        raise TlogError(f"{path}: {exc.strerror or exc}") from None
    records = whole_records(data)
    if records is None:
        records = _read_with_mavutil(path)
    if not records:
        raise TlogError(f"{path}: no MAVLink messages (not a .tlog?)")
    return records


def record_bounds(data: bytes) -> Iterator[tuple[int, int]]:
    """Where each record's frame starts and ends in a log's bytes, in order (its 8-byte
    stamp lies just before it: ``record_stamp_s``). Stops at a torn tail or a byte that
    starts no MAVLink frame: a caller that must know compares the last end with
    ``len(data)``."""
    n, i = len(data), 0
    while i + _STAMP.size + 3 <= n:
        j = i + _STAMP.size
        length = frame_length(data, j)  # never 0 here: three header bytes are there
        if length < 0 or j + length > n:
            return
        yield j, j + length
        i = j + length


def record_stamp_s(data: bytes, frame_start: int) -> float:
    """The stamp of the record whose frame starts at ``frame_start``, in seconds since
    the epoch, as mavutil's mavlogfile computes it."""
    return float(_STAMP.unpack_from(data, frame_start - _STAMP.size)[0] * 1.0e-6)


def whole_records(data: bytes) -> list[Record] | None:
    """The records of a log whose every record is one whole frame that decodes cleanly
    to a message pymavlink knows, as ``mavutil`` reads them; None for any other log."""
    mav = mavlink2.MAVLink(None)
    unpacker = FrameUnpacker(mavlink2)
    records: list[Record] = []
    covered = 0
    for start, covered in record_bounds(data):
        frame = data[start:covered]
        unsigned_v2 = (frame[0] == mavlink2.PROTOCOL_MARKER_V2
                       and not frame[2] & mavlink2.MAVLINK_IFLAG_SIGNED)  # fmt: skip
        msg = unpacker.decode(mav, frame) if unsigned_v2 else None  # what FrameUnpacker takes
        if msg is None:
            try:
                msg = mav.decode(bytearray(frame))
            except Exception:  # noqa: BLE001 - MAVError, struct.error: mavutil skips it
                return None
            if msg.get_type().startswith("UNKNOWN_"):
                return None
        stamp_s = record_stamp_s(data, start)
        msg._timestamp = stamp_s
        records.append(Record(stamp_s, frame, msg))
    return records if covered == len(data) else None  # else torn or corrupt: mavutil's


def _read_with_mavutil(path: Path) -> list[Record]:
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
