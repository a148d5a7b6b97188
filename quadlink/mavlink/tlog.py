"""Session recording as a ``.tlog``: what MAVProxy writes and ``mavlogdump.py`` reads.

The format is a bare concatenation of records, each an 8-byte big-endian count of
microseconds since the Unix epoch followed by one raw MAVLink frame (pymavlink
``mavutil.mavtlog``/``mavfile.post_message``). Both directions are recorded, as MAVProxy does.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any, BinaryIO

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Appends frames to one file; one thread (the GCS reader, a recorder) is its user."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file: BinaryIO = open(path, "wb")  # noqa: SIM115 - closed by close()
        self.frames = 0

    def write(self, msg: Any, wall_time_s: float) -> None:
        """Record one message (received, or sent after packing) stamped ``wall_time_s``."""
        buf = msg.get_msgbuf()
        if not buf:
            return
        self._file.write(_STAMP.pack(int(wall_time_s * 1e6)) + bytes(buf))
        self.frames += 1

    def close(self) -> None:
        self._file.close()
