"""A thin asyncio TCP server endpoint: ArduPilot SITL's SERIALn ports (tcp 5760, ...).

The stream twin of ``quadlink.io.udp.UdpEndpoint``, with the same face to its owner:
bytes in through a callback, ``send`` to every connected client, ``destinations`` (the
clients; nobody connected means nothing to encode). It knows nothing of MAVLink: a
byte stream has no datagram boundaries, so the owner passes a ``framer`` factory, one
framer per connection, that turns the stream's chunks into whole frames.
"""

from __future__ import annotations

import asyncio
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


class TcpServerEndpoint:
    """One listening socket and its connected clients; ``on_data(name, frames, addr)``
    is called with each chunk's whole frames (per the connection's framer)."""

    def __init__(self, spec: TcpServerSpec, on_data: Callable[[str, bytes, Address], None],
                 framer: Callable[[], Framer]) -> None:  # fmt: skip
        self.spec = spec
        self._on_data = on_data
        self._framer = framer
        self._server: asyncio.Server | None = None
        self._clients: dict[Address, asyncio.StreamWriter] = {}
        self._tasks: set[asyncio.Task[None]] = set()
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
        self._server = await asyncio.start_server(self._serve, sock=sock)

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        peer = writer.get_extra_info("peername")
        addr: Address = (str(peer[0]), int(peer[1]))
        if len(self._clients) >= self.spec.max_clients:
            writer.close()
            return
        sock = writer.get_extra_info("socket")
        if sock is not None:  # telemetry is many small writes: no Nagle delay
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._clients[addr] = writer
        frame = self._framer()
        task = asyncio.current_task()
        if task is not None:
            self._tasks.add(task)
        try:
            while True:
                data = await reader.read(READ_BYTES)
                if not data:
                    break
                frames = frame(data)
                if frames:
                    self._on_data(self.spec.name, frames, addr)
        except (ConnectionError, OSError):
            pass
        finally:
            self._clients.pop(addr, None)
            if task is not None:
                self._tasks.discard(task)
            writer.close()

    @property
    def local_port(self) -> int:
        assert self._server is not None
        port: int = self._server.sockets[0].getsockname()[1]
        return port

    def destinations(self) -> tuple[Address, ...]:
        return tuple(self._clients)

    def receive_waiting(self) -> bool:
        """Nothing to poll outside the event loop (the UDP endpoint's lockstep fast path)."""
        return False

    def send(self, data: bytes) -> None:
        for writer in list(self._clients.values()):
            transport = writer.transport
            if transport.is_closing() or transport.get_write_buffer_size() > MAX_BUFFERED_BYTES:
                self.send_errors += 1
                continue
            try:
                writer.write(data)
            except (ConnectionError, OSError, RuntimeError):
                self.send_errors += 1

    def close(self) -> None:
        for writer in self._clients.values():
            writer.close()
        self._clients.clear()
        for task in self._tasks:
            task.cancel()
        if self._server is not None:
            self._server.close()


async def open_tcp_server(spec: TcpServerSpec, on_data: Callable[[str, bytes, Address], None],
                          framer: Callable[[], Framer]) -> TcpServerEndpoint:  # fmt: skip
    """Listen on ``spec`` on the running loop. OSError (e.g. port in use) propagates."""
    endpoint = TcpServerEndpoint(spec, on_data, framer)
    await endpoint.start()
    return endpoint
