"""MAVLink connection strings, parsed into a typed endpoint (pure: no sockets opened).

Accepts the forms users already know: mavutil/MAVProxy (``udpin:0.0.0.0:14540``,
``udpout:HOST:PORT``, ``udp:`` = udpin, ``tcp:HOST:PORT``, ``tcpin:HOST:PORT``,
``/dev/ttyUSB0,57600``), MAVSDK URLs (``udpin://0.0.0.0:14540``, ``udp://:14540``,
``serial:///dev/ttyACM0:57600``), and ``zenoh:`` for the Zenoh bridge's key space.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

EndpointKind = Literal["udpin", "udpout", "tcp", "tcpin", "serial", "zenoh"]

#: Serial default: what PX4 and ArduPilot use on USB and telemetry radios.
DEFAULT_BAUD = 57600
#: ArduPilot SITL's TCP ports (sim_vehicle.py / SITL_cmdline.cpp): SERIAL0 on 5760,
#: SERIAL1 on 5762, SERIAL2 on 5763, each plus 10 per instance (``-I N``).
ARDUPILOT_TCP_PORT = 5760
ARDUPILOT_SERIAL_OFFSETS = (0, 2, 3)
ARDUPILOT_INSTANCE_STRIDE = 10

_FORMS = (
    "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, "
    "a serial device like /dev/ttyUSB0[,BAUD], or zenoh:[PREFIX][?connect=tcp/HOST:PORT]"
)


@dataclass(frozen=True, slots=True)
class Endpoint:
    """One MAVLink link, as a connection string described it."""

    kind: EndpointKind
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD
    zenoh_prefix: str = "mavlink"
    """Key prefix for ``zenoh:`` endpoints (the bridge's ``--prefix``)."""
    zenoh_query: str = ""
    """Session options after ``?`` in ``zenoh:PREFIX?connect=tcp/HOST:7447&mode=client``,
    left unparsed here: ``quadlink.bridge.config.options_from_query`` owns their meaning."""

    def mavutil_string(self) -> str:
        """The same endpoint in pymavlink's ``mavlink_connection`` syntax."""
        if self.kind == "serial":
            return self.device
        if self.kind == "zenoh":
            raise ValueError("zenoh: endpoints are not opened through mavutil")
        return f"{self.kind}:{self.host}:{self.port}"

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"{self.device},{self.baud}"
        if self.kind == "zenoh":
            query = f"?{self.zenoh_query}" if self.zenoh_query else ""
            return f"zenoh:{self.zenoh_prefix}{query}"
        return f"{self.kind}:{self.host}:{self.port}"


def parse_host_port(
    text: str, *, default_host: str | None = "0.0.0.0", allow_port_zero: bool = True
) -> tuple[str, int]:
    """``HOST:PORT`` → (host, port), the one parser of it (connection strings, the SITL's
    and the lossy proxy's ports, replay's target). An empty host is ``default_host``
    (None: a host is required); port 0 ("any free port") only with ``allow_port_zero``.
    ValueError with a one-line message."""
    host, sep, port_text = text.strip().rpartition(":")
    if not sep or not port_text.isdigit():
        raise ValueError(f"expected HOST:PORT, got {text!r}")
    port = int(port_text)
    if not (0 if allow_port_zero else 1) <= port <= 65535:
        raise ValueError(f"port {port} is out of range in {text!r}")
    host = host.strip("[]")
    if not host:
        if default_host is None:
            raise ValueError(f"expected HOST:PORT, got {text!r} (no host)")
        host = default_host
    return host, port


def _host_port(kind: EndpointKind, rest: str, text: str) -> Endpoint:
    default = "0.0.0.0" if kind in ("udpin", "tcpin") else "127.0.0.1"
    try:
        host, port = parse_host_port(rest, default_host=default, allow_port_zero=False)
    except ValueError as exc:
        reason = f"{kind} needs HOST:PORT ({exc})"
        raise ValueError(f"bad connection string {text!r}: {reason}") from None
    return Endpoint(kind, host=host, port=port)


def _serial(spec: str, text: str) -> Endpoint:
    device, baud_text = spec, ""
    for sep in (",", ":"):
        head, found, tail = spec.rpartition(sep)
        if found and tail.isdigit():
            device, baud_text = head, tail
            break
    if not device.startswith("/") and not device.upper().startswith("COM"):
        raise ValueError(f"bad connection string {text!r}: expected {_FORMS}")
    baud = int(baud_text) if baud_text else DEFAULT_BAUD
    if baud <= 0:
        raise ValueError(f"bad connection string {text!r}: baud rate must be positive")
    return Endpoint("serial", device=device, baud=baud)


def parse_endpoint(text: str) -> Endpoint:
    """Parse a connection string; ValueError with one line naming the accepted forms."""
    raw = text.strip()
    if not raw:
        raise ValueError(f"empty connection string: expected {_FORMS}")
    scheme, sep, rest = raw.partition(":")
    scheme = scheme.lower()
    if sep and rest.startswith("//"):  # MAVSDK URL form
        rest = rest[2:]
    if scheme == "zenoh":
        prefix, _, query = rest.partition("?")
        return Endpoint("zenoh", zenoh_prefix=prefix.strip("/") or "mavlink", zenoh_query=query)
    if scheme in ("udpin", "udp"):
        return _host_port("udpin", rest, raw)
    if scheme in ("udpout", "tcp", "tcpin"):
        return _host_port(scheme, rest, raw)  # type: ignore[arg-type]
    if scheme == "serial":
        return _serial(rest, raw)
    if raw.startswith("/") or raw.upper().startswith("COM"):
        return _serial(raw, raw)
    raise ValueError(f"bad connection string {raw!r}: expected {_FORMS}")
