"""A lossy UDP proxy: two sockets and two ``FaultyChannel``s, on asyncio.

Whoever sends to the ``listen`` socket is the client (the latest sender is remembered,
as a UDP proxy must, to send the replies back); its datagrams go through the forward
channel and out of an ephemeral ``upstream`` socket to ``to``. Whatever comes back to
the upstream socket goes through the back channel to the client. The fault model lives
in ``quadlink/io/faults.py``; this module only moves bytes and keeps the timer.
"""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Callable

from quadlink.io.faults import FaultyChannel, LinkFaults
from quadlink.io.udp import Address

#: Receive/send buffers asked for (telemetry bursts at speed-up; the kernel may cap them).
SOCKET_BUFFER_BYTES = 1 << 20


class _Socket(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: Callable[[bytes, Address], None]) -> None:
        self.on_datagram = on_datagram
        self.transport: asyncio.DatagramTransport | None = None
        self.send_errors = 0

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self.on_datagram(data, (addr[0], addr[1]))

    def error_received(self, exc: Exception) -> None:
        self.send_errors += 1  # nobody listening at the far end yet: a datagram link's normal

    def sendto(self, data: bytes, addr: Address) -> None:
        if self.transport is None or self.transport.is_closing():
            return
        try:
            self.transport.sendto(data, addr)
        except OSError:
            self.send_errors += 1


async def _bind(host: str, port: int, on_datagram: Callable[[bytes, Address], None]) -> _Socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, SOCKET_BUFFER_BYTES)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SOCKET_BUFFER_BYTES)
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    sock.setblocking(False)
    loop = asyncio.get_running_loop()
    _, protocol = await loop.create_datagram_endpoint(lambda: _Socket(on_datagram), sock=sock)
    return protocol


class LossyProxy:
    """``listen`` <-> ``to`` through a fault model in each direction."""

    def __init__(
        self,
        listen: Address,
        to: Address,
        forward: LinkFaults,
        back: LinkFaults,
        seed: int = 1,
    ) -> None:
        self.listen_addr = listen
        self.to = to
        # Two independent, reproducible streams of random numbers from one seed.
        self.forward = FaultyChannel(forward, f"{seed}:forward")
        self.back = FaultyChannel(back, f"{seed}:back")
        self.client: Address | None = None
        self.no_client = 0
        """Datagrams from upstream before any client had spoken: nowhere to send them."""
        self._listen: _Socket | None = None
        self._upstream: _Socket | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._t0 = 0.0
        self._timer: asyncio.TimerHandle | None = None
        self._timer_at = 0.0

    async def open(self) -> None:
        """Bind both sockets; OSError if the listen address cannot be bound."""
        self._loop = asyncio.get_running_loop()
        self._t0 = self._loop.time()
        self._listen = await _bind(*self.listen_addr, self._from_client)
        try:
            self._upstream = await _bind("0.0.0.0", 0, self._from_upstream)
        except OSError:
            self.close()
            raise

    @property
    def listen_port(self) -> int:
        assert self._listen is not None and self._listen.transport is not None
        port: int = self._listen.transport.get_extra_info("sockname")[1]
        return port

    @property
    def upstream_port(self) -> int:
        assert self._upstream is not None and self._upstream.transport is not None
        port: int = self._upstream.transport.get_extra_info("sockname")[1]
        return port

    def now_s(self) -> float:
        """Seconds since ``open`` on the event loop's monotonic clock (outage schedules)."""
        assert self._loop is not None
        return self._loop.time() - self._t0

    def set_outage(self, on: bool) -> None:
        """Cut (or restore) both directions at once, now."""
        self.forward.forced_outage = self.back.forced_outage = on

    # --- moving bytes ---

    def _from_client(self, data: bytes, addr: Address) -> None:
        self.client = addr
        self.forward.push(data, self.now_s())
        self._release()

    def _from_upstream(self, data: bytes, addr: Address) -> None:
        self.back.push(data, self.now_s())
        self._release()

    def _release(self) -> None:
        now = self.now_s()
        up, listen = self._upstream, self._listen
        if up is not None:
            for data in self.forward.pop_due(now):
                up.sendto(data, self.to)
        for data in self.back.pop_due(now):
            if self.client is None or listen is None:
                self.no_client += 1
            else:
                listen.sendto(data, self.client)
        self._arm_timer()

    def _arm_timer(self) -> None:
        dues = [d for d in (self.forward.next_due_s, self.back.next_due_s) if d is not None]
        if not dues:
            return
        due = min(dues)
        if self._timer is not None:
            if self._timer_at <= due:
                return  # an earlier wake-up is set; it re-arms for the rest
            self._timer.cancel()
        assert self._loop is not None
        self._timer_at = due
        self._timer = self._loop.call_at(self._t0 + due, self._on_timer)

    def _on_timer(self) -> None:
        self._timer = None
        self._release()

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        for s in (self._listen, self._upstream):
            if s is not None and s.transport is not None:
                s.transport.close()

    def counters_text(self) -> str:
        parts = []
        for name, ch in (("fwd", self.forward), ("back", self.back)):
            c = ch.counters
            parts += [f"{name}_rx={c.received}", f"{name}_tx={c.delivered}",
                      f"{name}_dropped={c.dropped}", f"{name}_outage={c.outage}",
                      f"{name}_dup={c.duplicated}", f"{name}_reordered={c.reordered}",
                      f"{name}_overflow={c.overflow}", f"{name}_max_queued={c.max_queued}"]
        parts.append(f"no_client={self.no_client}")
        return " ".join(parts)
