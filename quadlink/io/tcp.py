"""A thin asyncio TCP server endpoint: ArduPilot SITL's SERIALn ports (tcp 5760, ...).

The stream twin of ``quadlink.io.udp.UdpEndpoint``, with the same face to its owner:
bytes in through a callback, ``send`` to every connected client, ``destinations`` (the
clients; nobody connected means nothing to encode). It knows nothing of MAVLink: a
byte stream has no datagram boundaries, so the owner passes a ``framer`` factory, one
framer per connection, that turns the stream's chunks into whole frames.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
from collections.abc import Callable
from dataclasses import dataclass

from quadlink.io.peers import Address

__all__ = ["TcpServerEndpoint", "TcpServerSpec", "open_tcp_server"]

#: A client that reads slower than this many bytes behind is skipped (its frames
#: dropped, counted) rather than let the vehicle's memory grow: a radio drops too.
MAX_BUFFERED_BYTES = 1 << 20
#: Bytes read at a time.
READ_BYTES = 64 * 1024

Framer = Callable[[bytes], bytes]


@dataclass(frozen=True, slots=True)
class TcpServerSpec:
    """Where a TCP server listens (ArduPilot SITL: SERIAL0 on 5760)."""

    name: str
    bind_host: str = "0.0.0.0"
    bind_port: int = 0
    """0: any free port (read it back from ``local_port``)."""
    max_clients: int = 8
    """Connections beyond this are closed at once."""

    def describe(self, local_port: int) -> str:
        return f"{self.name}={local_port}"


class _Connection(asyncio.Protocol):
    """One client: its bytes through its framer to the endpoint's owner, in order, read by
    the event loop or by ``receive_waiting`` (a protocol, not a stream: no buffer between
    the socket and the owner, so a read outside the loop cannot overtake one inside)."""

    def __init__(self, endpoint: TcpServerEndpoint) -> None:
        self.endpoint = endpoint
        self.frame = endpoint._framer()
        self.transport: asyncio.Transport | None = None
        self.addr: Address = ("", 0)
        self.sock: socket.socket | None = None
        """A duplicate of the connection's socket (same file, non-blocking) for reads
        outside the loop: asyncio hands out only a wrapper that cannot ``recv``."""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        endpoint = self.endpoint
        self.transport = transport
        peer = transport.get_extra_info("peername")
        self.addr = (str(peer[0]), int(peer[1]))
        if len(endpoint._clients) >= endpoint.spec.max_clients:
            transport.close()
            return
        wrapped = transport.get_extra_info("socket")
        if wrapped is not None:  # telemetry is many small writes: no Nagle delay
            wrapped.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with contextlib.suppress(OSError):
                self.sock = socket.socket(fileno=os.dup(wrapped.fileno()))
        endpoint._clients[self.addr] = self

    def data_received(self, data: bytes) -> None:
        frames = self.frame(data)
        if frames:
            endpoint = self.endpoint
            endpoint._on_data(endpoint.spec.name, frames, self.addr)

    def receive_waiting(self) -> bool:
        """Read what the socket already holds, outside the loop; False if nothing was."""
        sock, transport = self.sock, self.transport
        if sock is None or transport is None or transport.is_closing():
            return False
        try:
            data = sock.recv(READ_BYTES)
        except (BlockingIOError, InterruptedError, OSError):
            return False  # nothing yet, or an error the loop's own read will report
        if not data:
            return False  # end of stream: the loop sees it too and closes the connection
        self.data_received(data)
        return True

    def connection_lost(self, exc: Exception | None) -> None:
        endpoint = self.endpoint
        if endpoint._clients.get(self.addr) is self:
            del endpoint._clients[self.addr]
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class TcpServerEndpoint:
    """One listening socket and its connected clients; ``on_data(name, frames, addr)``
    is called with each chunk's whole frames (per the connection's framer)."""

    def __init__(self, spec: TcpServerSpec, on_data: Callable[[str, bytes, Address], None],
                 framer: Callable[[], Framer]) -> None:  # fmt: skip
        self.spec = spec
        self._on_data = on_data
        self._framer = framer
        self._server: asyncio.Server | None = None
        self._clients: dict[Address, _Connection] = {}
        self.send_errors = 0
        """Writes dropped: a client gone or too far behind."""

    async def start(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((self.spec.bind_host, self.spec.bind_port))
        except OSError:
            sock.close()
            raise
        loop = asyncio.get_running_loop()
        self._server = await loop.create_server(lambda: _Connection(self), sock=sock)

    @property
    def local_port(self) -> int:
        assert self._server is not None
        port: int = self._server.sockets[0].getsockname()[1]
        return port

    def destinations(self) -> tuple[Address, ...]:
        return tuple(self._clients)

    def receive_waiting(self) -> bool:
        """Read what a client has already sent, outside the event loop, and hand it on as
        the loop would (the UDP endpoint's lockstep fast path); False if nothing was."""
        got = False
        for conn in list(self._clients.values()):
            got = conn.receive_waiting() or got
        return got

    def send(self, data: bytes) -> None:
        for conn in list(self._clients.values()):
            transport = conn.transport
            if transport is None or transport.is_closing() or (
                    transport.get_write_buffer_size() > MAX_BUFFERED_BYTES):  # fmt: skip
                self.send_errors += 1
                continue
            try:
                transport.write(data)
            except (ConnectionError, OSError, RuntimeError):
                self.send_errors += 1

    def close(self) -> None:
        for conn in list(self._clients.values()):
            if conn.transport is not None:
                conn.transport.close()
        self._clients.clear()
        if self._server is not None:
            self._server.close()


async def open_tcp_server(spec: TcpServerSpec, on_data: Callable[[str, bytes, Address], None],
                          framer: Callable[[], Framer]) -> TcpServerEndpoint:  # fmt: skip
    """Listen on ``spec`` on the running loop. OSError (e.g. port in use) propagates."""
    endpoint = TcpServerEndpoint(spec, on_data, framer)
    await endpoint.start()
    return endpoint
