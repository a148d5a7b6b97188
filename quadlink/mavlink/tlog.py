"""Session recording as a ``.tlog``: what MAVProxy writes and ``mavlogdump.py`` reads.

The format is a bare concatenation of records, each an 8-byte big-endian count of
microseconds since the Unix epoch followed by one raw MAVLink frame (pymavlink
``mavutil.mavtlog``/``mavfile.post_message``). Both directions are recorded, as MAVProxy does,
except SETUP_SIGNING: it carries the secret key, and the signing spec says to keep it
out of logs.
"""

from __future__ import annotations

import struct
import threading
from pathlib import Path
from typing import Any, BinaryIO

from quadlink.mavlink.framing import split_frames
from quadlink.mavlink.signing import carries_signing_key

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Appends frames to one file; safe to share between threads (the bridge's two)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file: BinaryIO = open(path, "wb")  # noqa: SIM115 - closed by close()
        self._lock = threading.Lock()
        self.frames = 0

    def write(self, msg: Any, wall_time_s: float) -> None:
        """Record one message (received, or sent after packing) stamped ``wall_time_s``."""
        buf = msg.get_msgbuf()
        if buf:
            self._write_records([bytes(buf)], wall_time_s)  # one message: one frame

    def write_frame(self, frame: bytes, wall_time_s: float) -> None:
        """Record raw MAVLink bytes as they crossed a link (what a bridge forwards without
        decoding): a record a frame, so a packing sender's datagram of several frames
        becomes several records, as mavutil reads a log. Bytes that are not whole frames
        stay one record (mavutil skips what it cannot parse)."""
        self._write_records(split_frames(frame) or [frame], wall_time_s)

    def _write_records(self, frames: list[bytes], wall_time_s: float) -> None:
        stamp = _STAMP.pack(int(wall_time_s * 1e6))
        records = [stamp + f for f in frames if not carries_signing_key(f)]
        if not records:
            return
        with self._lock:
            if not self._file.closed:
                self._file.write(b"".join(records))
                self.frames += len(records)

    def close(self) -> None:
        with self._lock:
            self._file.close()
