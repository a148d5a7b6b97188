"""``open_connection(text)``: any connection string to a client ``Link``, ``zenoh:`` included.

The one entry point for clients (offboard program, GCS, tests). It sits above both link
implementations, ``quadlink.io.connection`` (mavutil: UDP, TCP such as ArduPilot SITL's
``tcp:127.0.0.1:5760``, serial) and ``quadlink.bridge.link`` (Zenoh), so neither imports
the other to dispatch. Both implement the typed ``Link`` protocol of
``quadlink.io.link`` on its ``LinkBase``.
"""

from __future__ import annotations

from quadlink.io.connection import MavConnection
from quadlink.io.link import ConnectionStringError, Link, LinkBase, LinkError, LinkStats
from quadlink.mavlink.endpoints import parse_endpoint
from quadlink.mavlink.signing import SigningKey

__all__ = [
    "ConnectionStringError", "Link", "LinkBase", "LinkError", "LinkStats", "MavConnection",
    "open_connection",
]  # fmt: skip


def open_connection(
    text: str,
    *,
    source_system: int = 245,
    source_component: int = 191,
    signing_key: SigningKey | None = None,
) -> LinkBase:
    """Open any connection string, ``zenoh:`` included; the one entry point for clients.

    With ``signing_key`` the link signs and verifies from the first frame.
    ``ConnectionStringError`` for a string that does not parse, ``LinkError`` for a link
    that cannot be opened.
    """
    conn = _open(text, source_system, source_component)
    if signing_key is not None:
        conn.enable_signing(signing_key)
    return conn


def _open(text: str, source_system: int, source_component: int) -> LinkBase:
    try:
        endpoint = parse_endpoint(text)
    except ValueError as exc:
        raise ConnectionStringError(str(exc)) from None
    if endpoint.kind == "zenoh":
        try:
            from quadlink.bridge.link import ZenohConnection
        except ImportError:
            raise LinkError("zenoh: links need the Zenoh bridge, which is not installed") from None
        return ZenohConnection(
            endpoint, source_system=source_system, source_component=source_component
        )
    return MavConnection(endpoint, source_system=source_system, source_component=source_component)
