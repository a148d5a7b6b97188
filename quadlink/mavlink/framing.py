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
_V1_OVERHEAD: int = mavlink2.HEADER_LEN_V1 + 2
_V2_OVERHEAD: int = mavlink2.HEADER_LEN_V2 + 2
_SIGNATURE: int = mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN


def frame_length(data: bytes | bytearray, i: int) -> int:
    """The length of the frame that starts at ``data[i]`` (header, payload, CRC and any
    signature), 0 while too few bytes are there to tell, -1 where no frame starts."""
    marker = data[i]
    if marker == _V2:
        if len(data) - i < 3:
            return 0
        length = data[i + 1] + _V2_OVERHEAD
        return length + _SIGNATURE if data[i + 2] & mavlink2.MAVLINK_IFLAG_SIGNED else length
    if marker == _V1:
        return data[i + 1] + _V1_OVERHEAD if len(data) - i >= 2 else 0
    return -1


def split_frames(data: bytes) -> list[bytes] | None:
    """The frames of ``data`` if it is whole frames back to back (a packing sender's
    datagram: ``quadlink sitl`` puts several in one), else None."""
    n, i = len(data), 0
    frames: list[bytes] = []
    while i < n:
        length = frame_length(data, i)
        if length <= 0 or n - i < length:
            return None
        frames.append(data[i : i + length])
        i += length
    return frames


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
            length = frame_length(buf, i)
            if length < 0:  # garbage up to the next marker
                j = i + 1
                while j < n and buf[j] not in (_V1, _V2):
                    j += 1
                out += buf[i:j]
                i = j
                continue
            if length == 0 or n - i < length:
                break
            out += buf[i : i + length]
            i += length
        del buf[:i]
        return bytes(out)

    @property
    def pending(self) -> int:
        """Bytes held back: the start of a frame not complete yet."""
        return len(self._buf)
