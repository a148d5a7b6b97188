"""The client link: one typed ``Protocol`` and the parts every implementation shares.

A client (offboard program, GCS, tests) needs five things of a MAVLink link: the codec
to build frames (``mav``), ``send``, ``recv`` with a timeout, ``wait_vehicle`` and
``close``, plus ``stats``. UDP, TCP and serial (``quadlink.io.connection``, over
mavutil) and Zenoh (``quadlink.bridge.link``) implement it on ``LinkBase``, which holds
what does not depend on the transport: counting, ``.tlog`` recording, signing and the
vehicle hand-shake. Test doubles (tests/sim_rig.SimLink) implement the Protocol alone.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from quadlink.mavlink.client import is_vehicle_heartbeat
from quadlink.mavlink.dialect import mavlink2
from quadlink.mavlink.fastunpack import FrameUnpacker
from quadlink.mavlink.signing import SigningKey, SigningSession, frame_is_signed
from quadlink.mavlink.tlog import TlogWriter


class LinkError(Exception):
    """A link that cannot be opened or a peer that never answered; str() is one line."""


class ConnectionStringError(LinkError):
    """A connection string that does not parse: the user's input, not the link, is wrong
    (programs exit 2 for it, 1 for other link errors)."""


@dataclass(frozen=True, slots=True)
class LinkStats:
    """Counts since the link opened."""

    received: int
    """Valid messages handed to the client."""
    sent: int
    """Messages sent (``send`` and ``mav.*_send`` alike)."""
    dropped: int
    """Lost before the client saw them: undecodable bytes, refused frames, full queues."""


class Link(Protocol):
    """A client's MAVLink link to one vehicle (and whatever else shares the medium)."""

    mav: mavlink2.MAVLink
    target_system: int
    target_component: int
    signing: SigningSession | None
    vehicle_signs: bool
    busy_wait_s: float

    def send(self, message: mavlink2.MAVLink_message) -> None: ...

    def recv(self, timeout_s: float) -> mavlink2.MAVLink_message | None: ...

    def wait_vehicle(
        self, timeout_s: float, *, system_id: int | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> Any: ...  # fmt: skip

    def stats(self) -> LinkStats: ...

    def close(self) -> None: ...


def recv_all(link: Link, timeout_s: float) -> list[Any]:
    """``link.recv`` waiting up to ``timeout_s`` for the first message, then every message
    already waiting (``recv(0)`` until None); [] if none came."""
    msg = link.recv(timeout_s)
    if msg is None:
        return []
    out = [msg]
    while (msg := link.recv(0.0)) is not None:
        out.append(msg)
    return out


class LinkBase:
    """What every real client link does the same way above its transport. A subclass
    sets up its transport, calls ``super().__init__`` with its codec, and implements
    ``_recv``, ``_close`` (and ``_dropped`` if it can lose frames)."""

    busy_wait_s: float = 0.0
    """How long ``recv`` may poll before it sleeps (UDP uses it for lockstep; see
    ``quadlink.io.connection``). 0: sleep at once."""
    wanted: frozenset[int] | None = None
    """Set by ``read_only``: the message ids the client reads (None: all)."""
    light: frozenset[int] = frozenset()
    """Set by ``read_light``: ids the client reads as numbers only."""

    def __init__(self, endpoint: Any, mav: mavlink2.MAVLink) -> None:
        self.endpoint = endpoint
        self.mav = mav
        """The codec: use ``mav.<message>_send(...)`` to send, ``mav.srcSystem`` for our id."""
        self.target_system = 0
        self.target_component = 0
        self.signing: SigningSession | None = None
        """Set by ``enable_signing``: every frame sent is signed, only signed ones are read."""
        self.vehicle_signs = False
        """The heartbeat ``wait_vehicle`` found was signed: without a key of our own, the
        vehicle will refuse our commands (programs warn about it)."""
        self._tlog: TlogWriter | None = None
        self._unpacker = FrameUnpacker(mavlink2)
        self._received = 0
        self._sent = 0
        self._refused = 0
        mav.set_send_callback(self._on_sent)

    # -- the transport's part ---------------------------------------------------------------

    def _recv(self, timeout_s: float) -> mavlink2.MAVLink_message | None:
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError

    def _dropped(self) -> int:
        return 0

    def _signing_codecs(self) -> list[mavlink2.MAVLink]:
        """Codecs besides ``mav`` that must verify signatures (a separate parser)."""
        return []

    # -- shared -------------------------------------------------------------------------------

    def _on_sent(self, msg: mavlink2.MAVLink_message) -> None:
        self._sent += 1
        if self._tlog is not None:
            self._tlog.write(msg, time.time())

    def _refused_v1(self, msg: mavlink2.MAVLink_message) -> bool:
        """A MAVLink 1 frame on a signed link (it cannot carry a signature)."""
        refused = self.signing is not None and msg.get_msgbuf()[0] == mavlink2.PROTOCOL_MARKER_V1
        self._refused += refused
        return refused

    def _whole_frames(self, data: bytes) -> list[Any] | None:
        """The messages of a datagram of whole unsigned MAVLink 2 frames, decoded as the
        client asked (``read_only``, ``read_light``), or None: then the transport gives
        ``data`` to pymavlink's parser. A recording keeps every message, and light tuples
        go only where nothing needs the frame (a recording, signing checks)."""
        mav = self.mav
        if mav.buf_len():
            return None  # a frame split across datagrams is still being parsed
        if self._tlog is not None:
            return self._unpacker.decode_frames(mav, data, None)
        light = self.light if self.signing is None else frozenset()
        return self._unpacker.decode_frames(mav, data, self.wanted, light)

    def send(self, message: mavlink2.MAVLink_message) -> None:
        self.mav.send(message)

    def send_fields(self, cls: type[mavlink2.MAVLink_message], *values: Any) -> None:
        """``send(cls(*values))``; a link may frame the values without the object
        (``MavConnection`` does, for a message sent every lockstep step)."""
        self.send(cls(*values))

    def recv(self, timeout_s: float) -> mavlink2.MAVLink_message | None:
        """The next valid message, or None after ``timeout_s`` seconds without one."""
        msg = self._recv(timeout_s)
        if msg is not None:
            self._received += 1
            if self._tlog is not None:
                self._tlog.write(msg, time.time())
        return msg

    def recv_batch(self, timeout_s: float) -> list[mavlink2.MAVLink_message]:
        """What ``recv`` would return, waiting up to ``timeout_s`` for the first, followed
        by every message already waiting (``recv(0)`` until None); [] if none came. A
        datagram link returns the messages of one datagram instead (the rest wait for the
        next call): a lockstep client reads its step's telemetry with one system call."""
        return recv_all(self, timeout_s)

    def read_only(self, message_ids: frozenset[int] | None) -> None:
        """A hint: the client reads only these message ids (None: all), so a link may
        leave the others undecoded and unreturned (and uncounted); a link need not. A
        recording (``record``) still gets every message."""
        self.wanted = message_ids

    def read_light(self, message_ids: frozenset[int]) -> None:
        """A hint: the client reads only the fields, the type and the sender of these
        (``get_type``, ``get_srcSystem``, ``get_srcComponent``), so a link may return
        them as ``quadlink.mavlink.fastunpack.light_class`` tuples instead of message
        objects (an unsigned, unrecorded UDP link does); a link need not."""
        self.light = message_ids

    def stats(self) -> LinkStats:
        return LinkStats(self._received, self._sent, self._dropped() + self._refused)

    def enable_signing(self, key: SigningKey, *, link_id: int = 0) -> None:
        """Sign from now on and accept only signed frames (PX4's unsigned allowlist aside);
        MAVLink 1 is refused, so nobody can talk the link down to unsigned frames."""
        self.signing = SigningSession(key, now_unix_s=time.time(), link_id=link_id)
        for codec in (self.mav, *self._signing_codecs()):
            self.signing.attach(codec)

    def record(self, path: Path) -> None:
        """From now on write every message received and sent to a ``.tlog`` (wall-clock
        stamps), as MAVProxy does. OSError if the file cannot be created."""
        self._tlog = TlogWriter(path)

    def wait_vehicle(
        self,
        timeout_s: float,
        *,
        system_id: int | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> mavlink2.MAVLink_heartbeat_message:
        """Block until an autopilot's heartbeat arrives; remember it as the target.

        Only an autopilot counts (``quadlink.mavlink.client.is_vehicle_heartbeat``: compid
        1, as in MAVSDK and QGC); ``system_id`` picks one vehicle among several. A signing
        link takes only a signed heartbeat.
        """
        deadline = clock() + timeout_s
        unsigned_from: int | None = None
        while (left := deadline - clock()) > 0:
            msg = self.recv(min(left, 0.5))
            if msg is None or not is_vehicle_heartbeat(msg):
                continue
            if system_id is not None and msg.get_srcSystem() != system_id:
                continue
            signed = frame_is_signed(msg.get_msgbuf())
            if self.signing is not None and not signed:
                unsigned_from = msg.get_srcSystem()  # not ours: wait for a signed one
                continue
            self.vehicle_signs = signed
            self.target_system = msg.get_srcSystem()
            self.target_component = msg.get_srcComponent()
            return msg
        if unsigned_from is not None:
            raise LinkError(
                f"vehicle {unsigned_from} does not sign its messages, so with a signing key "
                "none of its telemetry is accepted: set the key on the vehicle "
                "(SETUP_SIGNING, e.g. MAVProxy 'signing setup') or drop it here"
            )
        which = f"vehicle {system_id}" if system_id is not None else "a vehicle"
        raise LinkError(f"no heartbeat from {which} on {self.endpoint} within {timeout_s:g} s")

    def close(self) -> None:
        self._close()
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None

    def __enter__(self) -> LinkBase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
