"""A sans-I/O MAVLink 2 codec over pymavlink's generated ``common`` dialect.

pymavlink does framing, CRC_EXTRA checks and packing; this wrapper adds what a UDP
endpoint needs on top: one datagram in, the valid messages out, and a count of what was
dropped and why (garbage, bad CRC, unknown ids, truncation, MAVLink 1 by policy), so a
noisy link can be inspected but never stops the owner. No sockets, no clocks.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from quadlink.mavlink.dialect import MavlinkMessage as MavlinkMessage  # re-exported
from quadlink.mavlink.dialect import mavlink2 as mavlink2  # re-exported
from quadlink.mavlink.fastpack import FramePacker, Packed, frame_payload
from quadlink.mavlink.fastunpack import FrameUnpacker, checked_values
from quadlink.mavlink.framing import frame_length
from quadlink.mavlink.signing import SigningSession

#: Distinct drop reasons kept in ``CodecCounters.reasons`` (the rest count as "other").
MAX_REASONS = 16
#: Where a pymavlink error text turns into values: a number, a hex value, a quote.
_REASON_DETAIL = re.compile(r"""[\s:]*(?:0x|\d|'|")""")

#: First byte of a MAVLink 1 frame (the v2 marker is 0xFD).
MAVLINK1_MARKER = 0xFE
#: Header + CRC bytes around a MAVLink 2 payload (unsigned).
_V2_OVERHEAD = mavlink2.HEADER_LEN_V2 + 2


def decode_single_frame(mav: mavlink2.MAVLink, datagram: bytes) -> MavlinkMessage | None:
    """The message of a datagram that is exactly one unsigned MAVLink 2 frame, else None.

    The common case on UDP, decoded in one ``mav.decode`` call instead of pymavlink's
    parser state machine (about half the cost of ``parse_buffer``). None means "not
    that simple case": the caller parses the datagram the general way, so a bad CRC, a
    signed frame or a partial frame is handled and counted exactly as before. Only for a
    parser with nothing buffered: the parser state is left as it is.
    """
    n = len(datagram)
    if (
        n < _V2_OVERHEAD
        or datagram[0] != mavlink2.PROTOCOL_MARKER_V2
        or datagram[1] + _V2_OVERHEAD != n
        or datagram[2] != 0  # incompat_flags: signed or unknown, for the full parser
        or mav.signing.secret_key is not None
        or mav.callback is not None
    ):
        return None
    try:
        msg = mav.decode(bytearray(datagram))
    except Exception:  # noqa: BLE001 - MAVError, struct.error: leave it to the full parser
        return None
    mav.total_packets_received += 1
    mav.total_bytes_received += n
    return msg


def decode_whole_frames(
    mav: mavlink2.MAVLink, datagram: bytes, unpacker: FrameUnpacker | None = None
) -> list[MavlinkMessage] | None:
    """The messages of a datagram that is one or more whole unsigned MAVLink 2 frames back
    to back (what a packing sender such as ``quadlink sitl`` sends), else None.

    ``decode_single_frame`` frame by frame: each frame's length is in its header, so the
    datagram is cut at the frame boundaries and every frame decoded in one ``mav.decode``
    call. None, as there, means "not that simple case" (a bad CRC, a signed or partial
    frame, garbage, an unknown id): the caller parses the whole datagram the general way,
    and nothing has been counted yet. ``unpacker`` (the caller's, one per parser): decode
    each frame with it, and with ``mav.decode`` only where it declines.
    """
    if mav.signing.secret_key is not None or mav.callback is not None:
        return None
    n, i = len(datagram), 0
    out: list[MavlinkMessage] = []
    while i < n:
        if n - i < _V2_OVERHEAD or datagram[i] != mavlink2.PROTOCOL_MARKER_V2 or datagram[i + 2]:
            return None
        end = i + datagram[i + 1] + _V2_OVERHEAD
        if end > n:
            return None
        frame = datagram[i:end]
        msg = None if unpacker is None else unpacker.decode(mav, frame)
        if msg is None:
            try:
                msg = mav.decode(bytearray(frame))
            except Exception:  # noqa: BLE001 - MAVError, struct.error: for the full parser
                return None
        if msg.get_type().startswith("UNKNOWN_"):
            return None
        out.append(msg)
        i = end
    if not out:
        return None
    mav.total_packets_received += len(out)
    mav.total_bytes_received += n
    return out


class SingleFrameFields:
    """The payload values of a datagram that is exactly one unsigned MAVLink 2 frame of
    one message id, in wire order, with no message object: for a receiver whose hot path
    is one message (a lockstep vehicle's SET_ATTITUDE_TARGET, one per step).

    The checks ``mav.decode`` makes on that frame: marker, length, no incompat flags, the
    id, the CRC with CRC_EXTRA (pymavlink's C CRC), a payload no longer than the message
    (a trimmed one zero-filled, as pymavlink does), unpacked with the class's own
    ``struct.Struct``. ``values`` returns None for anything else (another id, a bad CRC,
    a signed frame, several frames): the caller then decodes the general way, which
    finds and counts every error exactly as before.
    """

    def __init__(self, cls: Any) -> None:
        self.cls = cls
        self._unpacker = cls.unpacker
        self._size = int(cls.unpacker.size)
        self._crc_extra = bytes((cls.crc_extra,))
        self._id = (cls.id & 0xFF, (cls.id >> 8) & 0xFF, cls.id >> 16)
        self._crc: Any = getattr(mavlink2, "mcrf4xx", None)
        self.enabled = self._crc is not None
        """pymavlink's C CRC is there; without it the general path is as fast."""

    def values(self, datagram: bytes) -> tuple[int, int, tuple[Any, ...]] | None:
        """(source system, source component, the payload's values in wire order), or None."""
        n = len(datagram)
        if (
            n < _V2_OVERHEAD
            or datagram[0] != mavlink2.PROTOCOL_MARKER_V2
            or datagram[1] + _V2_OVERHEAD != n
            or datagram[2] != 0
            or (datagram[7], datagram[8], datagram[9]) != self._id
            or datagram[1] > self._size
            or not self.enabled
        ):
            return None
        values = checked_values(self._crc, self._unpacker, self._size, self._crc_extra,
                                datagram, 0, n)  # fmt: skip
        return None if values is None else (datagram[5], datagram[6], values)


def count_frames(datagram: bytes) -> int:
    """How many MAVLink frames a datagram holds, from their headers' length fields alone
    (no CRC check: for counting a sender's messages, e.g. a benchmark's listener, now that
    datagrams carry several). Stops at the first byte that does not start a frame."""
    n, i, count = len(datagram), 0, 0
    while i < n:
        length = frame_length(datagram, i)
        if length <= 0 or i + length > n:  # no frame starts here, or a torn one
            break
        i += length
        count += 1
    return count


@dataclass(slots=True)
class CodecCounters:
    """What came in and what was dropped, by reason (a mutable tally, not a value)."""

    datagrams: int = 0
    messages: int = 0
    bad_prefix: int = 0
    """Bytes runs that did not start with a MAVLink marker (garbage between frames)."""
    bad_crc: int = 0
    """Frames whose checksum (with CRC_EXTRA) or length did not match."""
    unknown_id: int = 0
    """Well-framed messages with an id outside the common dialect (unverifiable: dropped)."""
    truncated: int = 0
    """Datagrams that ended inside a frame."""
    mavlink1_rejected: int = 0
    """MAVLink 1 frames dropped because the policy does not accept them (always, once
    signing is on: a MAVLink 1 frame cannot carry a signature)."""
    signature_rejected: int = 0
    """Frames refused by signing: unsigned, wrongly signed or replayed (the reasons are
    in the ``SigningSession``'s counters)."""
    sent: int = 0
    reasons: dict[str, int] = field(default_factory=dict)

    @property
    def dropped(self) -> int:
        return (
            self.bad_prefix + self.bad_crc + self.unknown_id + self.truncated
            + self.mavlink1_rejected + self.signature_rejected
        )  # fmt: skip


class MavlinkCodec:
    """Encode messages from one (system, component) and decode whole datagrams.

    Keep one codec per link: MAVLink sequence numbers count per link, and a receiver
    measures loss from their gaps. Datagram boundaries are frame boundaries on UDP, so
    the parser is reset after each datagram and a frame split across two is dropped.
    """

    def __init__(self, system_id: int, component_id: int, *, accept_mavlink1: bool = True):
        if not (1 <= system_id <= 255 and 0 <= component_id <= 255):
            raise ValueError(f"bad MAVLink ids {system_id}/{component_id}")
        self._mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._mav.robust_parsing = True
        self._packer = FramePacker(mavlink2)
        self._unpacker = FrameUnpacker(mavlink2)
        self.accept_mavlink1 = accept_mavlink1
        self.counters = CodecCounters()
        self.signing: SigningSession | None = None

    def set_signing(self, session: SigningSession | None) -> None:
        """Sign and verify with ``session`` (shared by the component's links), or stop."""
        if session is None:
            SigningSession.detach(self._mav)
        else:
            session.attach(self._mav)
        self.signing = session

    @property
    def system_id(self) -> int:
        return int(self._mav.srcSystem)

    @property
    def component_id(self) -> int:
        return int(self._mav.srcComponent)

    @property
    def dialect(self) -> Any:  # the generated module, untyped
        """The pymavlink dialect module (constants, message classes)."""
        return mavlink2

    def encode(self, message: MavlinkMessage, *, framed_elsewhere: bool = False) -> bytes:
        """Frame ``message`` as MAVLink 2 from our ids with the next sequence number.
        ``framed_elsewhere``: another codec has just framed this very message, unchanged
        since (a vehicle sending one message on every link), so its payload is reused."""
        mav = self._mav
        data = None
        if not mav.signing.sign_outgoing:
            packer = self._packer
            if framed_elsewhere:
                data = packer.reframe(message, mav)
            if data is None:
                data = packer.frame(message, mav)
        if data is None:
            data = message.pack(mav)
        self._mav.seq = (self._mav.seq + 1) % 256
        self.counters.sent += 1
        return data

    def encode_packed(self, packed: Packed) -> bytes:
        """``encode`` for a payload packed without a message object (``fastpack.Packed``):
        framed with our ids and the next sequence number; signed through pymavlink's
        path (its message decoded from the payload)."""
        mav = self._mav
        if mav.signing.sign_outgoing:
            return self.encode(packed.message())
        cls = packed.cls
        data = frame_payload(cls.id, cls.crc_extra, packed.payload, mav.seq, mav.srcSystem,
                             mav.srcComponent)  # fmt: skip
        mav.seq = (mav.seq + 1) % 256
        self.counters.sent += 1
        return data

    def decode_values(
        self, datagram: bytes, fields: SingleFrameFields
    ) -> tuple[int, int, tuple[Any, ...]] | None:
        """``decode`` for a datagram that is one frame of ``fields``' message: its values
        (``SingleFrameFields.values``), counted as ``decode`` counts that message; None
        (nothing counted) when it is not that case or the link signs: then ``decode``."""
        mav = self._mav
        if mav.signing.secret_key is not None or mav.callback is not None:
            return None
        found = fields.values(datagram)
        if found is None:
            return None
        c = self.counters
        c.datagrams += 1
        c.messages += 1
        mav.total_packets_received += 1
        mav.total_bytes_received += len(datagram)
        return found

    def decode_frames_values(
        self, datagram: bytes, fields: Mapping[int, SingleFrameFields]
    ) -> list[tuple[int, int, int, int, tuple[Any, ...]]] | None:
        """``decode_values`` for a datagram of one or more whole unsigned frames (a
        packing sender's), each of an id in ``fields``: per frame (message id, source
        system, source component, sequence, the payload's values in wire order), counted
        as ``decode`` counts those messages. None (nothing counted) for anything else: a
        frame of another id, a bad or partial frame, a signing link; then ``decode``."""
        mav = self._mav
        if mav.signing.secret_key is not None or mav.callback is not None or not datagram:
            return None
        n, i = len(datagram), 0
        out: list[tuple[int, int, int, int, tuple[Any, ...]]] = []
        while i < n:
            if n - i < _V2_OVERHEAD:
                return None
            msg_id = datagram[i + 7] | datagram[i + 8] << 8 | datagram[i + 9] << 16
            frame_fields = fields.get(msg_id)
            if frame_fields is None:
                return None
            end = i + datagram[i + 1] + _V2_OVERHEAD
            # values() checks the marker, flags, length (a short tail fails it), id, CRC
            found = frame_fields.values(datagram if i == 0 and end == n else datagram[i:end])
            if found is None:
                return None
            out.append((msg_id, found[0], found[1], datagram[i + 4], found[2]))
            i = end
        c = self.counters
        c.datagrams += 1
        c.messages += len(out)
        mav.total_packets_received += len(out)
        mav.total_bytes_received += n
        return out

    def decode(self, datagram: bytes) -> list[MavlinkMessage]:
        """The valid messages in one datagram; everything else is counted and dropped."""
        c = self.counters
        c.datagrams += 1
        mav = self._mav
        out: list[MavlinkMessage] = []
        whole = decode_whole_frames(mav, datagram, self._unpacker)
        if whole is not None:
            c.messages += len(whole)
            return whole
        try:
            parsed = mav.parse_buffer(datagram) or []
        except Exception as exc:  # noqa: BLE001 - a parser bug must not stop the vehicle
            parsed = []
            self._count(f"parser: {type(exc).__name__}")
            c.bad_crc += 1
        for msg in parsed:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                reason = str(getattr(msg, "reason", ""))
                if reason == "Invalid signature":
                    c.signature_rejected += 1
                elif reason == "Bad prefix":
                    c.bad_prefix += 1
                else:
                    c.bad_crc += 1
                self._count(reason.split(" in msgID")[0])
            elif kind.startswith("UNKNOWN_"):
                c.unknown_id += 1
                self._count("unknown id")
            elif msg.get_msgbuf()[0] == MAVLINK1_MARKER and (
                not self.accept_mavlink1 or self.signing is not None
            ):
                c.mavlink1_rejected += 1
                self._count("mavlink1")
            else:
                c.messages += 1
                out.append(msg)
        if mav.buf_len() > 0:
            c.truncated += 1
            self._count("truncated")
        # Forget any partial frame: the next datagram starts a frame of its own.
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        return out

    def _count(self, reason: str) -> None:
        """Tally by the reason's words only (pymavlink puts flag values and lengths in its
        texts), in at most ``MAX_REASONS`` entries, so hostile input cannot grow the dict."""
        reason = _REASON_DETAIL.split(reason, maxsplit=1)[0].strip() or "other"
        reasons = self.counters.reasons
        if reason not in reasons and len(reasons) >= MAX_REASONS:
            reason = "other"
        reasons[reason] = reasons.get(reason, 0) + 1
