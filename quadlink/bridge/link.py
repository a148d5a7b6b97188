"""``zenoh:`` client links: MAVLink through a bridge's raw keys, as if over UDP.

``quadlink.links.open_connection("zenoh:mavlink?connect=tcp/HOST:7447")`` returns a
``ZenohConnection``: a ``quadlink.io.link.Link`` like the UDP ``MavConnection`` (both on
``LinkBase``), so the GCS and the offboard controller run unchanged. Frames the
bridge heard arrive on ``<prefix>/raw/out``; what we send goes to ``<prefix>/raw/in``
byte for byte (our own system id, sequence numbers and signing, exactly as on a UDP
link).
"""

from __future__ import annotations

import collections
from typing import Any

from quadlink.bridge.config import options_from_query
from quadlink.bridge.keys import KeySpace
from quadlink.bridge.transport import BridgeError, DropOldestQueue, open_session
from quadlink.io.link import LinkBase, LinkError
from quadlink.mavlink.dialect import mavlink2
from quadlink.mavlink.endpoints import Endpoint

#: Raw samples waiting for ``recv``: about 4 s of a 1000 msg/s vehicle; oldest dropped.
_QUEUE_SIZE = 4096


class _ZenohWriter:
    """The ``file`` pymavlink's codec writes frames to: one put on ``<prefix>/raw/in`` each."""

    def __init__(self, publisher: Any) -> None:
        self._publisher = publisher

    def write(self, data: bytes | bytearray) -> None:
        self._publisher.put(bytes(data))


class ZenohConnection(LinkBase):
    """A MAVLink link carried by Zenoh to and from a ``quadlink bridge``.

    The transport is a Zenoh session (opened here, closed by ``close``); the hand-shake,
    recording, signing and counts are ``LinkBase``'s. The subscriber callback only
    enqueues (never calls Zenoh).
    """

    def __init__(self, endpoint: Endpoint, *, source_system: int, source_component: int) -> None:
        try:
            options = options_from_query(endpoint.zenoh_query)
            self.keys = KeySpace(endpoint.zenoh_prefix)
        except ValueError as exc:
            raise LinkError(f"{endpoint}: {exc}") from None
        try:
            self._session = open_session(options)
        except BridgeError as exc:
            raise LinkError(f"{endpoint}: {exc}") from None
        self._queue: DropOldestQueue[Any] = DropOldestQueue(_QUEUE_SIZE)
        self._publisher = self._session.declare_publisher(self.keys.raw_in)
        self._subscriber = self._session.declare_subscriber(self.keys.raw_out, self._queue.put)
        # The codec: ``mav.<message>_send(...)`` publishes on ``<prefix>/raw/in``.
        super().__init__(endpoint, mavlink2.MAVLink(
            _ZenohWriter(self._publisher), srcSystem=source_system, srcComponent=source_component
        ))  # fmt: skip
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        self._pending: collections.deque[mavlink2.MAVLink_message] = collections.deque()
        self._bad = 0
        self._closed = False

    @property
    def dropped(self) -> int:
        """Raw samples dropped because ``recv`` was not called often enough."""
        return self._queue.dropped

    def _recv(self, timeout_s: float) -> mavlink2.MAVLink_message | None:
        """The next valid message from the bridge, or None after ``timeout_s`` seconds
        (``LinkBase.recv`` wraps it, counts it and records it when asked to)."""
        if self._pending:
            return self._pending.popleft()
        sample = self._queue.get(timeout_s)
        while sample is not None:
            for msg in self._parser.parse_buffer(sample.payload.to_bytes()) or []:
                if msg.get_type() == "BAD_DATA":
                    self._bad += 1
                elif not self._refused_v1(msg):
                    self._pending.append(msg)
            if self._pending:
                return self._pending.popleft()
            sample = self._queue.get(0.0)
        return None

    def _dropped(self) -> int:
        return self._queue.dropped + self._bad

    def _signing_codecs(self) -> list[mavlink2.MAVLink]:
        """The receive parser is a codec of its own, so it verifies too."""
        return [self._parser]

    def _close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._subscriber.undeclare()
        self._publisher.undeclare()
        self._session.close()
