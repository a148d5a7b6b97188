"""Client-side MAVLink links (offboard program, GCS, bridge) over pymavlink's mavutil.

mavutil already speaks UDP in/out, TCP (``tcp:HOST:PORT``, e.g. ArduPilot SITL's 5760)
and serial with robust parsing; this wrapper only fixes the process-wide choices once
(MAVLink 2, the common dialect), turns its errors into one-line ``LinkError``s and reads
UDP datagrams whole. The hand-shake, counting, recording and signing are
``quadlink.io.link.LinkBase``'s. Blocking calls take a timeout; nothing here sleeps.
"""

from __future__ import annotations

import contextlib
import io
import os
import select
import socket
import struct
import sys
import time
from collections import deque
from typing import Any

from quadlink.io.link import ConnectionStringError, LinkBase, LinkError
from quadlink.mavlink.dialect import mavlink2, mavutil
from quadlink.mavlink.endpoints import Endpoint
from quadlink.mavlink.fastpack import FramePacker, PayloadPacker
from quadlink.mavlink.framing import StreamFramer
from quadlink.mavlink.signing import SigningKey

__all__ = ["UDP_RCVBUF_BYTES", "ConnectionStringError", "LinkError", "MavConnection"]

#: Receive buffer asked for on UDP links (the kernel may cap it at net.core.rmem_max).
UDP_RCVBUF_BYTES = 4 << 20
#: Largest UDP payload (IPv4): a datagram is always read whole.
UDP_MAX_DATAGRAM = 65535
#: Bytes read off a TCP link at a time: a lockstep step's telemetry in one read.
TCP_READ_BYTES = 65536
#: ``struct timeval`` for SO_RCVTIMEO / SO_SNDTIMEO (seconds, microseconds; native longs).
_TIMEVAL = struct.Struct("@ll")
#: How much longer than asked a kept SO_RCVTIMEO may be (``_wait_datagram``): under a
#: jiffy (1 ms at HZ=1000, the finest Linux offers), so a wait ends no later than the
#: kernel's own rounding would have ended it anyway.
RCVTIMEO_SLACK_S = 0.001
#: Longest a UDP send may wait for room in the socket's send buffer before the datagram
#: is dropped: a 250 Hz lockstep step is 4 ms, so a stall stays below one step.
SEND_TIMEOUT_S = 0.002


class MavConnection(LinkBase):
    """One MAVLink link (UDP, TCP or serial) from this program's (system, component) to
    whatever is on the far side: the ``Link`` of quadlink.io.link over mavutil.

    ``busy_wait_s`` (UDP, TCP): how long ``recv`` polls the socket before it sleeps in
    the kernel. 0 (the default): sleep at once. A lockstep client sets it: its peer
    answers within a fraction of a millisecond, and on a virtual machine waking a
    sleeping CPU costs more than the answer (see docs/offboard.md)."""

    def __init__(self, endpoint: Endpoint, *, source_system: int, source_component: int) -> None:
        if endpoint.kind == "zenoh":
            raise LinkError("zenoh: links are opened by quadlink.bridge, not mavutil")
        try:
            # mavutil prints each refused TCP try ("... Connection refused sleeping") on
            # stdout; the failure is reported once, as a LinkError, instead.
            with contextlib.redirect_stdout(io.StringIO()):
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
        super().__init__(endpoint, self._conn.mav)
        self._datagrams = isinstance(self._conn, mavutil.mavudp)
        if self._datagrams:
            # Ride out telemetry bursts (a lockstep step, a GCS at thousands of msg/s):
            # the kernel's default buffer drops datagrams above ~6000 msg/s.
            with contextlib.suppress(OSError):
                self._conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
            # Blocking, so a wait is one recvfrom with a kernel timeout (see _recv_datagram).
            # A send waits at most SEND_TIMEOUT_S for a full send buffer (a congested real
            # network), then fails and is dropped, as on the non-blocking socket before:
            # mavutil's write swallows the socket.error.
            self._conn.port.setblocking(True)
            with contextlib.suppress(OSError):
                self._conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO,
                                           _TIMEVAL.pack(0, int(SEND_TIMEOUT_S * 1e6)))
        """UDP: read whole datagrams off the socket ourselves (see ``_recv_datagram``)."""
        self._rcvtimeo_s = -1.0
        """The SO_RCVTIMEO last set (s): set again only when a wait's length changes."""
        self._framer = StreamFramer() if isinstance(self._conn, mavutil.mavtcp) else None
        """TCP: whole frames cut out of the byte stream ourselves (see ``_recv_stream``)."""
        self._pending: deque[mavlink2.MAVLink_message] = deque()
        self._packer = FramePacker(mavlink2)
        self._value_packer = PayloadPacker()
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

    def send_fields(self, cls: type[mavlink2.MAVLink_message], *values: Any) -> None:
        """``send(cls(*values))`` framed from the values by fastpack's ``PayloadPacker`` (the same
        bytes; no message object) when it can: unsigned MAVLink 2, and nobody but this
        link watching sends (a foreign send callback wants the object)."""
        mav = self.mav
        buf = None
        if self._v2 and not mav.signing.sign_outgoing and mav.send_callback == self._on_sent:
            buf = self._value_packer.frame(cls, values, mav)
        if buf is None:
            self.send(cls(*values))
            return
        self._write(buf)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
        self._sent += 1
        if self._tlog is not None:
            self._tlog.write_frame(buf, time.time())

    def _write(self, buf: bytes) -> None:
        """``mav.file.write(buf)``; a ``udpin`` link with its one peer sends straight to it
        (mavutil's write does the same, after a clock read and a set of peers to expire,
        which it never expires while it has one), errors dropped as mavutil drops them."""
        conn = self._conn
        if self._datagrams and conn.udp_server and len(conn.clients) == 1:
            for address in conn.clients:
                try:
                    conn.port.sendto(buf, address)
                except OSError:
                    pass
            return
        conn.write(buf)

    def enable_signing(self, key: SigningKey, *, link_id: int = 0) -> None:
        """As every link; and mavutil's switch to MAVLink 1 on a MAVLink 1 peer is off."""
        super().enable_signing(key, link_id=link_id)
        self._conn.first_byte = False

    def _recv(self, timeout_s: float) -> mavlink2.MAVLink_message | None:
        if self._datagrams:
            return self._recv_datagram(timeout_s)
        if self._framer is not None:
            return self._recv_stream(timeout_s)
        msg = self._conn.recv_match(blocking=True, timeout=timeout_s)
        if msg is None or msg.get_type() == "BAD_DATA" or self._refused_v1(msg):
            return None
        return msg

    def recv_batch(self, timeout_s: float) -> list[mavlink2.MAVLink_message]:
        """UDP: the messages of one datagram (those parsed earlier first), counted and
        recorded as ``recv`` does; other links: ``LinkBase.recv_batch``."""
        if not self._datagrams:
            return super().recv_batch(timeout_s)
        pending = self._pending
        if not pending and not self._read_datagram(timeout_s):
            return []
        out = list(pending)
        pending.clear()
        self._received += len(out)
        if self._tlog is not None:
            for msg in out:
                self._tlog.write(msg, time.time())
        return out

    def _recv_datagram(self, timeout_s: float) -> mavlink2.MAVLink_message | None:
        """UDP's receive path without ``recv_match``: one read per datagram, a one-frame
        or packed datagram decoded in one go. mavutil's receive loop (a select and a time
        check per message, the parser fed byte runs) cost most of a lockstep client's
        time. The socket blocks in the kernel for the wait (``SO_RCVTIMEO``: one system
        call, as a bare ping-pong waits), what is already there is read without waiting
        (``MSG_DONTWAIT``). What mavutil does per datagram is still done through its own
        methods and tables (peer learning, version switch); per message only what a
        reader of the message sees (``_posted``, ``_timestamp``): mavutil's
        ``post_message`` tables cost as much as decoding and nothing reads them here.
        recv(0) reads what is already waiting instead of returning at once."""
        pending = self._pending
        if pending or self._read_datagram(timeout_s):
            return pending.popleft()
        return None

    def _read_datagram(self, timeout_s: float) -> bool:
        """Read datagrams (waiting up to ``timeout_s`` in all) until one brings a message
        for ``_pending``; False if none did in time."""
        pending = self._pending
        port = self._conn.port
        deadline = spin_until = -1.0
        while not pending:
            data = None
            if timeout_s <= 0.0 or self.busy_wait_s > 0.0:
                try:
                    data, addr = port.recvfrom(UDP_MAX_DATAGRAM, socket.MSG_DONTWAIT)
                except (BlockingIOError, ConnectionRefusedError):  # refused: an ICMP (udpout)
                    if timeout_s <= 0.0:
                        return False
            if data is None:
                now = time.monotonic()
                if deadline < 0.0:
                    deadline = now + timeout_s
                    spin_until = now + min(self.busy_wait_s, timeout_s)
                if now >= deadline:
                    return False
                if now < spin_until:
                    os.sched_yield()  # the peer may share this CPU: let it run
                    continue
                # Returns at once with a datagram already waiting: no poll first.
                data, addr = self._wait_datagram(port, deadline - now)
                if data is None:
                    continue  # the timeout (or a signal): the deadline decides
            self._learn_peer(addr)
            self._parse_datagram(data)
        return True

    def _wait_datagram(self, port: socket.socket, wait_s: float) -> tuple[bytes | None, Any]:
        """Block in ``recvfrom`` for up to ``wait_s`` (kernel timeout, whole jiffies). The
        timeout set last is kept while it is at most ``RCVTIMEO_SLACK_S`` longer: a wait's
        remainder differs every call, and a system call each time to tell the kernel a
        timeout it rounds to the same jiffies anyway is a lockstep step's third."""
        if not wait_s <= self._rcvtimeo_s <= wait_s + RCVTIMEO_SLACK_S:
            self._rcvtimeo_s = wait_s
            whole = int(wait_s)
            port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO,
                            _TIMEVAL.pack(whole, max(1, int((wait_s - whole) * 1e6))))
        try:
            return port.recvfrom(UDP_MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return None, None

    def _learn_peer(self, addr: Any) -> None:
        """What ``mavudp.recv`` notes of each datagram's sender (a udpin link answers all)."""
        conn = self._conn
        if conn.udp_server:
            conn.clients.add(addr)
            conn.clients_last_alive[addr] = time.time()
        elif conn.broadcast:
            conn.last_address = addr

    def _recv_stream(self, timeout_s: float) -> mavlink2.MAVLink_message | None:
        """TCP's receive path without ``recv_match`` (which reads the few bytes the parser
        asks for at a time, with a select and a time check each): read what the socket
        has, cut it into whole frames (``StreamFramer``) and decode them as a packed
        datagram is. mavutil's own ``recv`` still reads (reconnects, end of stream)."""
        pending = self._pending
        if pending:
            return pending.popleft()
        conn = self._conn
        framer = self._framer
        assert framer is not None
        deadline = spin_until = -1.0
        while not pending:
            data = conn.recv(TCP_READ_BYTES) if conn.port is not None else b""
            if data:
                frames = framer.feed(data)
                if frames:
                    self._parse_datagram(frames)
                continue
            if timeout_s <= 0.0:
                return None
            now = time.monotonic()
            if deadline < 0.0:
                deadline = now + timeout_s
                spin_until = now + min(self.busy_wait_s, timeout_s)
            if now >= deadline or conn.port is None:
                return None
            if now < spin_until:
                os.sched_yield()  # as on UDP: the peer may share this CPU
                continue
            select.select([conn.port], [], [], deadline - now)
        return pending.popleft()

    def _parse_datagram(self, data: bytes) -> None:
        """The messages of one datagram (or of whole frames off a stream) onto ``_pending``."""
        conn = self._conn
        if conn.first_byte:
            conn.auto_mavlink_version(data)
        mav = conn.mav
        whole = self._whole_frames(data)
        messages = whole if whole is not None else (mav.parse_buffer(data) or [])
        now = -1.0
        pending = self._pending
        signing = self.signing
        for msg in messages:
            if isinstance(msg, tuple):  # a light one: nothing to mark, never BAD_DATA
                pending.append(msg)
                continue
            if now < 0.0:
                now = time.time()
            msg._posted = True
            msg._timestamp = now
            if msg.get_type() != "BAD_DATA" and (signing is None or not self._refused_v1(msg)):
                pending.append(msg)

    # -- raw datagrams, for a reader that decodes part of them itself (the GCS) -------------

    @property
    def reads_datagrams(self) -> bool:
        """UDP: ``recv_datagram`` and ``messages_of`` work (not on TCP or serial)."""
        return self._datagrams

    def recv_datagram(self, timeout_s: float) -> bytes | None:
        """The next UDP datagram as it arrived (peers learnt as ``recv`` learns them), or
        None after ``timeout_s``, or at once while messages an earlier ``recv`` parsed are
        still waiting (``recv`` returns them). Hand what the caller does not decode itself
        to ``messages_of``. Unsigned links only: a signing link verifies in ``recv``.
        Reads with MSG_DONTWAIT and waits in ``select``, whatever the socket's blocking
        mode, so a quiet link never holds the caller past ``timeout_s``."""
        if not self._datagrams or self._pending or self.signing is not None:
            return None
        port = self._conn.port
        try:
            data, addr = port.recvfrom(mavutil.UDP_MAX_PACKET_LEN, socket.MSG_DONTWAIT)
        except (BlockingIOError, ConnectionRefusedError):  # refused: an ICMP (udpout)
            select.select([port], [], [], timeout_s)
            try:
                data, addr = port.recvfrom(mavutil.UDP_MAX_PACKET_LEN, socket.MSG_DONTWAIT)
            except (BlockingIOError, ConnectionRefusedError):
                return None
        self._learn_peer(addr)
        return data or None

    def messages_of(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        """The valid messages of (part of) a datagram from ``recv_datagram``, counted and
        recorded as ``recv`` counts and records them."""
        self._parse_datagram(data)
        out = list(self._pending)
        self._pending.clear()
        self._received += len(out)
        if self._tlog is not None:
            for msg in out:
                self._tlog.write(msg, time.time())
        return out

    def _dropped(self) -> int:
        return int(getattr(self.mav, "total_receive_errors", 0))

    def _close(self) -> None:
        self._conn.close()
