"""Whole MAVLink frames out of a byte stream (TCP, serial), sans-I/O.

A datagram link hands the codec whole frames; a stream cuts them anywhere. ``StreamFramer``
keeps the tail of an unfinished frame until the rest arrives, so the codec, which drops
a partial frame as truncated (``MavlinkCodec.decode``), sees whole frames only. Lengths
come from the headers (MAVLink 1: 8 bytes around the payload; MAVLink 2: 12, plus the
13-byte signature when incompat_flags says signed; mavlink-devguide serialization.md).
Bytes that start no frame are passed on as they are, so the codec counts them as garbage.
"""

from __future__ import annotations

from quadlink.mavlink.dialect import mavlink2

_V1, _V2 = 0xFE, mavlink2.PROTOCOL_MARKER_V2
_V1_OVERHEAD = mavlink2.HEADER_LEN_V1 + 2
_V2_OVERHEAD = mavlink2.HEADER_LEN_V2 + 2
_SIGNATURE = mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN


class StreamFramer:
    """``feed(chunk)`` -> the whole frames completed so far, concatenated in order."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> bytes:
        buf = self._buf
        buf += data
        n, i = len(buf), 0
        out = bytearray()
        while i < n:
            marker = buf[i]
            if marker == _V2:
                if n - i < 3:
                    break
                length = buf[i + 1] + _V2_OVERHEAD
                if buf[i + 2] & mavlink2.MAVLINK_IFLAG_SIGNED:
                    length += _SIGNATURE
            elif marker == _V1:
                if n - i < 2:
                    break
                length = buf[i + 1] + _V1_OVERHEAD
            else:  # garbage up to the next marker
                j = i + 1
                while j < n and buf[j] not in (_V1, _V2):
                    j += 1
                out += buf[i:j]
                i = j
                continue
            if n - i < length:
                break
            out += buf[i : i + length]
            i += length
        del buf[:i]
        return bytes(out)

    @property
    def pending(self) -> int:
        """Bytes held back: the start of a frame not complete yet."""
        return len(self._buf)
