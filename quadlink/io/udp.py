"""A thin asyncio UDP endpoint: bind, send to a default remote and to whoever talks.

This is the whole socket layer of the SITL (and of any other quadlink program that
wants it): bytes in through a callback, bytes out through ``send``. It knows nothing of
MAVLink. The PX4 SITL convention is an endpoint on a fixed local port that sends first
to a known remote (the GCS on 14550) and also answers every peer that sends to it.
"""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from quadlink.io.peers import Address, PeerTable
from quadlink.mavlink.endpoints import parse_host_port

__all__ = ["Address", "UdpEndpoint", "UdpEndpointSpec", "open_endpoint", "pack_datagrams",
           "parse_host_port"]  # fmt: skip

#: Bytes asyncio may hold back when the socket buffer is full before sends are dropped:
#: a datagram link drops under overload instead of queueing without bound.
MAX_BUFFERED_BYTES = 1 << 20
#: Largest datagram read (asyncio's own limit for datagram transports).
MAX_DATAGRAM_BYTES = 256 * 1024


@dataclass(frozen=True, slots=True)
class UdpEndpointSpec:
    """Where an endpoint listens and whom it talks to unprompted."""

    name: str
    bind_host: str = "0.0.0.0"
    bind_port: int = 0
    """0: any free port (the kernel picks; read it back from ``local_port``)."""
    remote: Address | None = None
    """Send here from the start (``udpout``); None: only answer peers (``udpin``)."""
    max_peers: int = 8
    """Peers learned from incoming datagrams, oldest forgotten first."""

    def describe(self, local_port: int) -> str:
        target = f"->{self.remote[0]}:{self.remote[1]}" if self.remote else ""
        return f"{self.name}={local_port}{target}"


#: Largest datagram ``pack_datagrams`` builds by default: under Ethernet's 1500-byte MTU
#: less the IPv4 (20, RFC 791) and UDP (8, RFC 768) headers, with room for IP options or
#: a tunnel, so a packed datagram is never fragmented on a real network.
PACKED_DATAGRAM_BYTES = 1400


def pack_datagrams(frames: Iterable[bytes], max_bytes: int = PACKED_DATAGRAM_BYTES) -> list[bytes]:
    """Concatenate frames, in order, into datagrams of at most ``max_bytes`` (a frame
    longer than that goes alone, never split). Several self-delimiting MAVLink frames in
    one datagram are what autopilots send and every client's byte-stream parser reads,
    and one send per datagram instead of per frame is most of a fast sender's cost."""
    out: list[bytes] = []
    current = bytearray()
    for frame in frames:
        if current and len(current) + len(frame) > max_bytes:
            out.append(bytes(current))
            current.clear()
        current += frame
    if current:
        out.append(bytes(current))
    return out


class UdpEndpoint(asyncio.DatagramProtocol):
    """One bound UDP socket; ``on_datagram(name, data, addr)`` is called per datagram."""

    def __init__(
        self,
        spec: UdpEndpointSpec,
        on_datagram: Callable[[str, bytes, Address], None],
        sock: socket.socket | None = None,
    ) -> None:
        self.spec = spec
        self._on_datagram = on_datagram
        self._sock = sock
        """The bound (non-blocking) socket, for ``receive_waiting``."""
        self._transport: asyncio.DatagramTransport | None = None
        self._peers = PeerTable((spec.remote,) if spec.remote else (), max_learned=spec.max_peers)
        self.datagrams_sent = 0
        """Datagrams handed to the kernel (each destination counts), for a sender's stats."""
        self.send_errors = 0
        """ICMP errors (nobody listening at a remote yet) and full socket buffers: normal
        for a vehicle that talks first, so counted and otherwise ignored."""

    # asyncio callbacks
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: Address) -> None:
        addr = (addr[0], addr[1])
        self._peers.learn(addr)
        self._on_datagram(self.spec.name, data, addr)

    def error_received(self, exc: Exception) -> None:
        self.send_errors += 1

    def receive_waiting(self) -> bool:
        """Read one datagram if one is already waiting and hand it on exactly as the event
        loop would; False if none was. For an owner that polls for a moment instead of
        going back to the loop (a lockstep SITL expecting the next setpoint)."""
        transport = self._transport
        if self._sock is None or transport is None or transport.is_closing():
            return False
        try:
            data, addr = self._sock.recvfrom(MAX_DATAGRAM_BYTES)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError as exc:
            self.error_received(exc)
            return False
        self.datagram_received(data, addr)
        return True

    # our side
    @property
    def local_port(self) -> int:
        assert self._transport is not None
        port: int = self._transport.get_extra_info("sockname")[1]
        return port

    @property
    def peers(self) -> tuple[Address, ...]:
        """Peers learned from what arrived (the fixed remote not among them)."""
        return self._peers.learned

    def destinations(self) -> tuple[Address, ...]:
        return self._peers.all

    def send(self, data: bytes) -> None:
        transport = self._transport
        if transport is None or transport.is_closing():
            return
        # asyncio's datagram transports have it (typeshed's DatagramTransport omits it).
        if transport.get_write_buffer_size() > MAX_BUFFERED_BYTES:  # type: ignore[attr-defined]
            self.send_errors += 1  # the kernel is not taking more: drop, as a radio would
            return
        remote = self.spec.remote
        for addr in (self.peers if remote is None else (remote, *self.peers)):
            try:
                transport.sendto(data, addr)
                self.datagrams_sent += 1
            except OSError:
                self.send_errors += 1

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


async def open_endpoint(
    spec: UdpEndpointSpec, on_datagram: Callable[[str, bytes, Address], None]
) -> UdpEndpoint:
    """Bind ``spec`` on the running loop. OSError (e.g. port in use) propagates."""
    loop = asyncio.get_running_loop()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        sock.bind((spec.bind_host, spec.bind_port))
    except OSError:
        sock.close()
        raise
    sock.setblocking(False)
    _, protocol = await loop.create_datagram_endpoint(
        lambda: UdpEndpoint(spec, on_datagram, sock), sock=sock
    )
    return protocol
