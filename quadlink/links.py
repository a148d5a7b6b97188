"""``open_connection(text)``: any connection string to a client link, ``zenoh:`` included.

The one entry point for clients (offboard program, GCS, tests). It sits above both link
implementations, ``quadlink.io.connection`` (mavutil: UDP, TCP, serial) and
``quadlink.bridge.link`` (Zenoh, which builds on the first), so neither imports the other
to dispatch.
"""

from __future__ import annotations

from quadlink.io.connection import ConnectionStringError, LinkError, MavConnection
from quadlink.mavlink.endpoints import parse_endpoint
from quadlink.mavlink.signing import SigningKey

__all__ = ["ConnectionStringError", "LinkError", "MavConnection", "open_connection"]


def open_connection(
    text: str,
    *,
    source_system: int = 245,
    source_component: int = 191,
    signing_key: SigningKey | None = None,
) -> MavConnection:
    """Open any connection string, ``zenoh:`` included; the one entry point for clients.

    ``zenoh:`` links come from the Zenoh bridge package (same interface as
    ``MavConnection``: ``recv``, ``send``, ``mav``, ``wait_vehicle``, ``close``).
    With ``signing_key`` the link signs and verifies from the first frame.
    """
    conn = _open(text, source_system, source_component)
    if signing_key is not None:
        conn.enable_signing(signing_key)
    return conn


def _open(text: str, source_system: int, source_component: int) -> MavConnection:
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
