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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadlink.mavlink.dialect import mavlink2, mavutil
from quadlink.mavlink.fastunpack import FrameUnpacker

#: A record's stamp: microseconds since the epoch, big-endian (MAVProxy's .tlog format).
_STAMP = struct.Struct(">Q")
#: Header + CRC bytes around a payload: MAVLink 2 (marker, 9 header bytes, CRC) and 1.
_V2_OVERHEAD = 12
_V1_OVERHEAD = 8
#: A signed MAVLink 2 frame's signature (link id, 6-byte timestamp, 6-byte signature).
_SIGNATURE_LEN = 13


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


def whole_records(data: bytes) -> list[Record] | None:
    """The records of a log whose every record is one whole frame that decodes cleanly
    to a message pymavlink knows, as ``mavutil`` reads them; None for any other log."""
    mav = mavlink2.MAVLink(None)
    unpacker = FrameUnpacker(mavlink2)
    records: list[Record] = []
    unpack_stamp, n, i = _STAMP.unpack_from, len(data), 0
    while i < n:
        j = i + _STAMP.size
        if j + 3 > n:
            return None  # a torn stamp or header: mavutil's resync decides
        marker, length = data[j], data[j + 1]
        if marker == mavlink2.PROTOCOL_MARKER_V2:
            signed = bool(data[j + 2] & mavlink2.MAVLINK_IFLAG_SIGNED)
            end = j + length + _V2_OVERHEAD + (_SIGNATURE_LEN if signed else 0)
            unsigned_v2 = not signed
        elif marker == mavlink2.PROTOCOL_MARKER_V1:
            end, unsigned_v2 = j + length + _V1_OVERHEAD, False
        else:
            return None
        if end > n:
            return None
        frame = data[j:end]
        msg = unpacker.decode(mav, frame) if unsigned_v2 else None  # what FrameUnpacker takes
        if msg is None:
            try:
                msg = mav.decode(bytearray(frame))
            except Exception:  # noqa: BLE001 - MAVError, struct.error: mavutil skips it
                return None
            if msg.get_type().startswith("UNKNOWN_"):
                return None
        stamp_s = unpack_stamp(data, i)[0] * 1.0e-6  # as mavutil's mavlogfile computes it
        msg._timestamp = stamp_s
        records.append(Record(stamp_s, frame, msg))
        i = end
    return records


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
