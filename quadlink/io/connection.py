"""Client-side MAVLink links (offboard program, GCS, bridge) over pymavlink's mavutil.

mavutil already speaks UDP in/out, TCP and serial with robust parsing; this wrapper only
fixes the process-wide choices once (MAVLink 2, the common dialect), turns its errors
into one-line ``LinkError``s, and adds the "wait for the vehicle" handshake that every
client starts with. Blocking calls take a timeout; nothing here sleeps.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import sys
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from quadlink.mavlink.codec import decode_whole_frames
from quadlink.mavlink.dialect import mavlink2, mavutil
from quadlink.mavlink.fastpack import FramePacker
from quadlink.mavlink.fastunpack import FrameUnpacker
from quadlink.mavlink.endpoints import Endpoint
from quadlink.mavlink.signing import SigningKey, SigningSession, frame_is_signed
from quadlink.mavlink.tlog import TlogWriter

#: MAV_TYPEs that are not vehicles (a heartbeat from one of these is not "the vehicle").
_NOT_VEHICLES = frozenset({
    mavlink2.MAV_TYPE_GCS, mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_TYPE_GIMBAL,
    mavlink2.MAV_TYPE_ADSB, mavlink2.MAV_TYPE_CAMERA,
})  # fmt: skip


#: Receive buffer asked for on UDP links (the kernel may cap it at net.core.rmem_max).
UDP_RCVBUF_BYTES = 4 << 20


class LinkError(Exception):
    """A link that cannot be opened or a peer that never answered; str() is one line."""


class ConnectionStringError(LinkError):
    """A connection string that does not parse: the user's input, not the link, is wrong
    (programs exit 2 for it, 1 for other link errors)."""


class MavConnection:
    """One MAVLink link from this program's (system, component) to whatever is on the far side."""

    _tlog: TlogWriter | None = None
    """Set by ``record``; a class default so subclasses with their own __init__ have it."""

    signing: SigningSession | None = None
    """Set by ``enable_signing``: every frame sent is signed, only signed ones are read."""
    vehicle_signs: bool = False
    """The heartbeat ``wait_vehicle`` found was signed: without a key of our own, the
    vehicle will refuse our commands (programs warn about it)."""

    busy_wait_s: float = 0.0
    """UDP: how long ``recv`` polls the socket before it sleeps in ``select``. 0 (the
    default): sleep at once. A lockstep client sets it: its peer answers within a
    fraction of a millisecond, and on a virtual machine waking a sleeping CPU costs
    more than the answer (see docs/offboard.md)."""

    def __init__(self, endpoint: Endpoint, *, source_system: int, source_component: int) -> None:
        if endpoint.kind == "zenoh":
            raise LinkError("zenoh: links are opened by quadlink.bridge, not mavutil")
        self.endpoint = endpoint
        try:
            self._conn: Any = mavutil.mavlink_connection(
                endpoint.mavutil_string(),
                baud=endpoint.baud,
                source_system=source_system,
                source_component=source_component,
                dialect="common",
                autoreconnect=endpoint.kind == "tcp",
            )
        except ImportError as exc:
            raise LinkError(f"{endpoint}: needs {exc.name} (pip install pyserial)") from None
        except OSError as exc:
            raise LinkError(f"cannot open {endpoint}: {exc.strerror or exc}") from None
        self.mav: mavlink2.MAVLink = self._conn.mav
        """The codec: use ``mav.<message>_send(...)`` to send, ``mav.srcSystem`` for our id."""
        self.target_system = 0
        self.target_component = 0
        self._datagrams = isinstance(self._conn, mavutil.mavudp)
        if self._datagrams:
            # Ride out telemetry bursts (a lockstep step, a GCS at thousands of msg/s):
            # the kernel's default buffer drops datagrams above ~6000 msg/s.
            with contextlib.suppress(OSError):
                self._conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
        """UDP: read whole datagrams off the socket ourselves (see ``_recv_datagram``)."""
        self._pending: deque[mavlink2.MAVLink_message] = deque()
        self._unpacker = FrameUnpacker(mavlink2)
        self._packer = FramePacker(mavlink2)
        self._pymavlink_send = self.mav.send
        dialect = sys.modules[type(self.mav).__module__]
        self._v2 = float(getattr(dialect, "WIRE_PROTOCOL_VERSION", "1.0")) == 2.0
        self.mav.send = self._send_fast

    def _send_fast(self, mavmsg: mavlink2.MAVLink_message, force_mavlink1: bool = False) -> None:
        """``MAVLink.send`` with the frame built by ``FramePacker`` (the same bytes, in half
        the time) when it can: unsigned MAVLink 2. Every ``mav.*_send`` comes here."""
        mav = self.mav
        buf = None
        if self._v2 and not force_mavlink1 and not mav.signing.sign_outgoing:
            buf = self._packer.frame(mavmsg, mav)
        if buf is None:
            self._pymavlink_send(mavmsg, force_mavlink1=force_mavlink1)
            return
        mav.file.write(buf)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
        if mav.send_callback is not None and mav.send_callback_args is not None and (
                mav.send_callback_kwargs is not None):  # fmt: skip
            mav.send_callback(mavmsg, *mav.send_callback_args, **mav.send_callback_kwargs)

    def enable_signing(self, key: SigningKey, *, link_id: int = 0) -> None:
        """Sign from now on and accept only signed frames (PX4's unsigned allowlist aside);
        MAVLink 1 is refused and mavutil's switch to it on a MAVLink 1 peer is turned off,
        so nobody can talk the link down to unsigned frames."""
        self.signing = SigningSession(key, now_unix_s=time.time(), link_id=link_id)
        self.signing.attach(self.mav)
        conn = getattr(self, "_conn", None)
        if conn is not None:
            conn.first_byte = False

    def recv(self, timeout_s: float) -> mavlink2.MAVLink_message | None:
        """The next valid message, or None after ``timeout_s`` seconds without one."""
        msg = self._recv(timeout_s)
        if msg is not None and self._tlog is not None:
            self._tlog.write(msg, time.time())
        return msg

    def _recv(self, timeout_s: float) -> mavlink2.MAVLink_message | None:
        if self._datagrams:
            return self._recv_datagram(timeout_s)
        msg = self._conn.recv_match(blocking=True, timeout=timeout_s)
        if msg is None or msg.get_type() == "BAD_DATA" or self._refused_v1(msg):
            return None
        return msg

    def _refused_v1(self, msg: mavlink2.MAVLink_message) -> bool:
        """A MAVLink 1 frame on a signed link (it cannot carry a signature)."""
        return self.signing is not None and msg.get_msgbuf()[0] == mavlink2.PROTOCOL_MARKER_V1

    def _recv_datagram(self, timeout_s: float) -> mavlink2.MAVLink_message | None:
        """UDP's receive path without ``recv_match``: one non-blocking read per datagram,
        a ``select`` only when nothing is waiting, and a one-frame datagram decoded in one
        go. mavutil's receive loop (a select and a time check per message, the parser fed
        byte runs) cost most of a lockstep client's time. What mavutil does per datagram is
        still done through its own methods (peer learning, version switch); per message
        only what a reader of the message sees (``_posted``, ``_timestamp``): mavutil's
        ``post_message`` tables (latest message per type, loss counts, a parameter cache)
        cost as much as decoding and nothing reads them here. recv(0) reads what is
        already waiting instead of returning at once."""
        conn = self._conn
        pending = self._pending
        deadline = spin_until = 0.0
        first = True
        while not pending:
            data = conn.recv()
            if data:
                self._parse_datagram(data)
                continue
            now = time.monotonic()
            if first:
                first = False
                deadline = now + timeout_s
                spin_until = now + min(self.busy_wait_s, timeout_s)
            if now >= deadline:
                return None
            if now < spin_until:
                os.sched_yield()  # the peer may share this CPU: let it run
                continue
            select.select([conn.port], [], [], deadline - now)
        return pending.popleft()

    def _parse_datagram(self, data: bytes) -> None:
        """The messages of one datagram onto ``_pending``."""
        conn = self._conn
        conn.pre_message()
        if conn.first_byte:
            conn.auto_mavlink_version(data)
        mav = conn.mav
        whole = decode_whole_frames(mav, data, self._unpacker) if mav.buf_len() == 0 else None
        messages = whole if whole is not None else (mav.parse_buffer(data) or [])
        now = time.time()
        pending = self._pending
        signing = self.signing
        for msg in messages:
            msg._posted = True
            msg._timestamp = now
            if msg.get_type() != "BAD_DATA" and (signing is None or not self._refused_v1(msg)):
                pending.append(msg)

    def send(self, message: mavlink2.MAVLink_message) -> None:
        self._conn.mav.send(message)

    def record(self, path: Path) -> None:
        """From now on write every message received and sent to a ``.tlog`` (wall-clock
        stamps), as MAVProxy does; sends made through ``mav.*_send`` are caught by
        pymavlink's send callback. OSError if the file cannot be created."""
        tlog = TlogWriter(path)
        self._tlog = tlog
        self.mav.set_send_callback(lambda msg: tlog.write(msg, time.time()))

    def wait_vehicle(
        self,
        timeout_s: float,
        *,
        system_id: int | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> mavlink2.MAVLink_heartbeat_message:
        """Block until an autopilot's heartbeat arrives; remember it as the target.

        Only compid 1 (MAV_COMP_ID_AUTOPILOT1) counts, as in MAVSDK and QGC; ``system_id``
        picks one vehicle among several. A signing link takes only a signed heartbeat.
        """
        deadline = clock() + timeout_s
        unsigned_from: int | None = None
        while (left := deadline - clock()) > 0:
            msg = self.recv(min(left, 0.5))
            if msg is None or msg.get_type() != "HEARTBEAT":
                continue
            if msg.get_srcComponent() != mavlink2.MAV_COMP_ID_AUTOPILOT1:
                continue
            if msg.type in _NOT_VEHICLES or msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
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
        self._conn.close()
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None

    def __enter__(self) -> MavConnection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
