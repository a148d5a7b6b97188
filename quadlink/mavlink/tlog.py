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
            self.write_frame(bytes(buf), wall_time_s)

    def write_frame(self, frame: bytes, wall_time_s: float) -> None:
        """Record one raw MAVLink frame (what a bridge forwards without decoding)."""
        if carries_signing_key(frame):
            return
        record = _STAMP.pack(int(wall_time_s * 1e6)) + frame
        with self._lock:
            if not self._file.closed:
                self._file.write(record)
                self.frames += 1

    def close(self) -> None:
        with self._lock:
            self._file.close()
