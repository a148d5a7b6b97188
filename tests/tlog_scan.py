"""A ``.tlog`` read for what a test asks, decoded by pymavlink, without the rest.

``quadlink.logs.tlogfile.read_tlog`` decodes every record (about 2 CPU-seconds for the
demo's two logs). A test that needs the message kinds, the span and one message type
splits the records with ``tlogfile.record_bounds`` and has pymavlink decode, CRC
checked, only the frames it reads: one of each kind, the first and the last, and every
frame of the types it wants.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quadlink.logs.tlogfile import record_bounds, record_stamp_s
from quadlink.mavlink.dialect import mavlink2


def records(data: bytes) -> Iterator[tuple[float, int, bytes]]:
    """(stamp s, message id, whole frame) of each record; a torn tail or a byte that
    starts no frame ends the scan (``record_bounds``)."""
    for start, end in record_bounds(data):
        if data[start] == mavlink2.PROTOCOL_MARKER_V2:
            msgid = data[start + 7] | data[start + 8] << 8 | data[start + 9] << 16
        else:  # MAVLink 1: a one-byte id after the 6-byte header's sequence and ids
            msgid = data[start + 5]
        yield record_stamp_s(data, start), msgid, data[start:end]


@dataclass
class TlogScan:
    """What a test reads of a log: kinds, first and last stamps, chosen messages."""

    kinds: set[str] = field(default_factory=set)
    first_s: float = 0.0
    last_s: float = 0.0
    messages: dict[str, list[Any]] = field(default_factory=dict)


def scan(path: Path, wanted: Iterable[str] = ()) -> TlogScan:
    """Decode (pymavlink, CRC checked) one frame of each message id, the first and last
    record and every frame of the ``wanted`` types; a frame pymavlink rejects counts as
    absent (as ``read_tlog`` skips it)."""
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = False
    wanted_ids = {mavlink2.__dict__[f"MAVLINK_MSG_ID_{name}"] for name in wanted}
    out = TlogScan(messages={name: [] for name in wanted})
    decoded_kinds: set[int] = set()
    last: tuple[float, bytes] | None = None

    def decode(frame: bytes) -> Any:
        try:
            return mav.decode(bytearray(frame))
        except mavlink2.MAVError:
            return None

    for stamp, msgid, frame in records(path.read_bytes()):
        if msgid in wanted_ids or msgid not in decoded_kinds or not out.kinds:
            msg = decode(frame)
            if msg is None:
                continue
            if not out.kinds:
                out.first_s = stamp
            decoded_kinds.add(msgid)
            out.kinds.add(msg.get_type())
            if msgid in wanted_ids:
                out.messages[msg.get_type()].append(msg)
        last = (stamp, frame)
    if last is not None and decode(last[1]) is not None:  # else 0: a span check fails
        out.last_s = last[0]
    return out
