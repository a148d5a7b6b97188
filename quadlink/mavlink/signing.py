"""MAVLink 2 message signing: the key, the accept policy, and a stricter signature check.

pymavlink signs and verifies frames (``MAVLink.signing``); this module fixes the choices
around it, the same for every quadlink component (SITL, offboard, GCS, bridge):

- the 32-byte key is the SHA-256 of a passphrase, as MAVProxy's ``signing setup``
  derives it, so a key set up from MAVProxy works here and the other way round;
- timestamps count 10 µs since 2015-01-01 UTC (devguide ``message_signing.md``);
- what may arrive unsigned is PX4's allowlist (``mavlink_sign_control.cpp``): HEARTBEAT,
  RADIO_STATUS, ADSB_VEHICLE, COLLISION, nothing that commands;
- one ``SigningSession`` is shared by all links of a component, so a frame captured on
  one link and replayed on another meets the same per-stream timestamps;
- the check itself is ours: pymavlink's ``check_signature`` stores a stream's timestamp
  *before* it compares the signature, so one forged frame with a far-future timestamp
  locks the real sender out (the spec: never update a timestamp from a badly signed
  frame). ``SigningSession.check`` compares first.

No sockets, no clocks: the caller passes the wall time in.
"""

from __future__ import annotations

import functools
import hashlib
import hmac
import struct
from dataclasses import dataclass, field
from pathlib import Path

from quadlink.mavlink.dialect import mavlink2

#: Signing timestamps count from 2015-01-01 00:00 UTC (devguide message_signing.md).
SIGNING_EPOCH_UNIX_S = 1_420_070_400
#: ... in units of 10 µs.
SIGNING_TICKS_PER_S = 100_000
#: A new stream's first timestamp may lag ours by at most one minute (devguide; the C
#: library's MAVLINK_SIGNING_TIMESTAMP_LIMIT).
NEW_STREAM_LAG_TICKS = 60 * SIGNING_TICKS_PER_S
#: Message ids accepted unsigned while signing is on (PX4 mavlink_sign_control.cpp).
ALLOWED_UNSIGNED_IDS = frozenset({
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT, mavlink2.MAVLINK_MSG_ID_RADIO_STATUS,
    mavlink2.MAVLINK_MSG_ID_ADSB_VEHICLE, mavlink2.MAVLINK_MSG_ID_COLLISION,
})  # fmt: skip
KEY_BYTES = 32
_SIGNATURE_BYTES = 6
_TIMESTAMP = struct.Struct("<IH")  # 48-bit little-endian, as pymavlink unpacks it


@dataclass(frozen=True, slots=True)
class SigningKey:
    """A 32-byte secret; ``repr`` and ``fingerprint`` never show it."""

    secret: bytes = field(repr=False)

    def __post_init__(self) -> None:
        if len(self.secret) != KEY_BYTES:
            raise ValueError(f"a signing key is {KEY_BYTES} bytes, got {len(self.secret)}")

    @classmethod
    def from_passphrase(cls, passphrase: str) -> SigningKey:
        """SHA-256 of the passphrase (UTF-8; MAVProxy encodes ASCII, the same bytes)."""
        if not passphrase:
            raise ValueError("the signing passphrase is empty")
        return cls(hashlib.sha256(passphrase.encode()).digest())

    @classmethod
    def from_file(cls, path: Path) -> SigningKey:
        """The first line of a text file: 64 hex digits are the key itself, anything else
        is a passphrase. ValueError with a one-line message if it cannot be read."""
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"cannot read signing key file {path}: {exc.strerror}") from None
        except UnicodeDecodeError:
            raise ValueError(f"signing key file {path} is not text") from None
        line = text.strip().splitlines()[0].strip() if text.strip() else ""
        if not line:
            raise ValueError(f"signing key file {path} is empty")
        if len(line) == 2 * KEY_BYTES:
            try:
                return cls(bytes.fromhex(line))
            except ValueError:
                pass
        return cls.from_passphrase(line)

    @property
    def fingerprint(self) -> str:
        """Eight hex digits that tell keys apart in logs without revealing them."""
        return hashlib.sha256(b"quadlink-key-id" + self.secret).hexdigest()[:8]

    @property
    def is_disable(self) -> bool:
        """All zeros: SETUP_SIGNING's "turn signing off"."""
        return not any(self.secret)


def signing_timestamp(unix_s: float) -> int:
    """Wall time as a signing timestamp (10 µs ticks since 2015)."""
    return int((max(unix_s, SIGNING_EPOCH_UNIX_S) - SIGNING_EPOCH_UNIX_S) * SIGNING_TICKS_PER_S)


@dataclass(slots=True)
class SigningCounters:
    """Why frames were refused (a mutable tally)."""

    good: int = 0
    bad_signature: int = 0
    """Signed, but not with our key (or altered)."""
    replayed: int = 0
    """Well signed, but not newer than the stream's last frame, or a new stream more than
    a minute behind our clock: a replay."""
    unsigned_rejected: int = 0
    """Unsigned (or MAVLink 1) and not on the allowlist."""
    unsigned_accepted: int = 0

    @property
    def rejected(self) -> int:
        return self.bad_signature + self.replayed + self.unsigned_rejected


class SigningSession:
    """One component's signing state, shared by all its links (see the module docstring).

    ``state`` is pymavlink's ``MAVLinkSigning``: outgoing frames are signed with its key,
    link id and timestamp (one tick more per frame), so the timestamp stays strictly
    increasing across every link of the component.
    """

    def __init__(
        self,
        key: SigningKey,
        *,
        now_unix_s: float,
        link_id: int = 0,
        initial_timestamp: int = 0,
        allowed_unsigned: frozenset[int] = ALLOWED_UNSIGNED_IDS,
    ) -> None:
        if not 0 <= link_id <= 255:
            raise ValueError(f"signing link id must be 0..255, got {link_id}")
        self.key = key
        self.allowed_unsigned = allowed_unsigned
        self.counters = SigningCounters()
        state = mavlink2.MAVLinkSigning()
        state.secret_key = key.secret
        state.link_id = link_id
        state.sign_outgoing = True
        state.timestamp = max(signing_timestamp(now_unix_s), initial_timestamp)
        state.allow_unsigned_callback = self._allow_unsigned
        self.state = state

    def attach(self, mav: mavlink2.MAVLink) -> None:
        """Sign everything ``mav`` sends from now on and verify everything it receives."""
        mav.signing = self.state
        mav.check_signature = functools.partial(self._check, mav)

    @staticmethod
    def detach(mav: mavlink2.MAVLink) -> None:
        """Back to unsigned MAVLink 2 (SETUP_SIGNING with the all-zero key)."""
        mav.signing = mavlink2.MAVLinkSigning()
        mav.__dict__.pop("check_signature", None)

    def _allow_unsigned(self, mav: mavlink2.MAVLink, msg_id: int) -> bool:
        if msg_id in self.allowed_unsigned:
            self.counters.unsigned_accepted += 1
            return True
        self.counters.unsigned_rejected += 1
        return False

    def _check(self, mav: mavlink2.MAVLink, msgbuf: bytearray, src_system: int,
               src_component: int) -> bool:  # fmt: skip
        """pymavlink's ``check_signature`` with the signature compared before any state
        changes. A refused frame then goes to ``_allow_unsigned`` (pymavlink's order)."""
        state = self.state
        expected = hashlib.sha256(state.secret_key + bytes(msgbuf[:-_SIGNATURE_BYTES])).digest()
        if not hmac.compare_digest(expected[:_SIGNATURE_BYTES], bytes(msgbuf[-_SIGNATURE_BYTES:])):
            self.counters.bad_signature += 1
            return False
        low, high = _TIMESTAMP.unpack(bytes(msgbuf[-12:-6]))
        timestamp = low | (high << 32)
        stream = (msgbuf[-13], src_system, src_component)
        last = state.stream_timestamps.get(stream)
        stale = (timestamp <= last) if last is not None else (
            timestamp + NEW_STREAM_LAG_TICKS < state.timestamp
        )  # fmt: skip
        if stale:
            self.counters.replayed += 1
            return False
        state.stream_timestamps[stream] = timestamp
        state.timestamp = max(state.timestamp, timestamp)
        self.counters.good += 1
        return True


def frame_is_signed(frame: bytes | bytearray) -> bool:
    """A MAVLink 2 frame with the signed flag (incompat_flags bit 0)."""
    return len(frame) > 2 and frame[0] == mavlink2.PROTOCOL_MARKER_V2 and bool(frame[2] & 1)


def carries_signing_key(frame: bytes | bytearray) -> bool:
    """A SETUP_SIGNING frame: never to be logged or forwarded (devguide message_signing)."""
    return (
        len(frame) >= 10
        and frame[0] == mavlink2.PROTOCOL_MARKER_V2
        and int.from_bytes(frame[7:10], "little") == mavlink2.MAVLINK_MSG_ID_SETUP_SIGNING
    )


__all__ = [
    "ALLOWED_UNSIGNED_IDS", "SigningCounters", "SigningKey", "SigningSession",
    "carries_signing_key", "frame_is_signed", "signing_timestamp",
]  # fmt: skip
