"""Zenoh session settings for the bridge and for ``zenoh:`` client links (pure).

Defaults are chosen so nothing leaks off the host unless asked: the bridge is a peer
listening on ``tcp/127.0.0.1:7447`` only, clients connect there and open no port, and
multicast scouting is off (it would advertise the host on the LAN). A Zenoh JSON5 config
file, when given, is the base; explicit options are applied on top of it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal
from urllib.parse import parse_qsl

ZenohMode = Literal["peer", "client"]

#: Where the bridge listens and clients connect by default (Zenoh's well-known port).
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"

_LOCATOR_PROTOCOLS = ("tcp/", "udp/", "tls/", "quic/", "ws/", "unixsock-stream/")


@dataclass(frozen=True, slots=True)
class ZenohOptions:
    """How to open a Zenoh session; ``None``/empty means "leave the config's value"."""

    mode: ZenohMode | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] | None = None
    """``None``: keep the config file's (or Zenoh's) listen endpoints; ``()``: none."""
    config_file: Path | None = None
    multicast_scouting: bool | None = None


def check_locator(text: str) -> str:
    """A Zenoh endpoint like ``tcp/127.0.0.1:7447``; ValueError (one line) otherwise."""
    t = text.strip()
    if not t:
        raise ValueError("empty Zenoh endpoint: expected e.g. tcp/127.0.0.1:7447")
    if not t.startswith(_LOCATOR_PROTOCOLS) or ":" not in t.split("/", 1)[1]:
        raise ValueError(f"bad Zenoh endpoint {text!r}: expected e.g. tcp/127.0.0.1:7447")
    return t


def zenoh_settings(options: ZenohOptions) -> list[tuple[str, str]]:
    """(key, JSON5 value) pairs for ``zenoh.Config.insert_json5``, in order.

    Without a config file the session is a loopback-only peer: mode ``peer``, no
    multicast scouting, and no listen endpoint a caller did not ask for (a Zenoh peer
    would otherwise listen on every interface).
    """
    base = options.config_file is None
    out: list[tuple[str, str]] = []
    mode = options.mode or ("peer" if base else None)
    if mode is not None:
        out.append(("mode", json.dumps(mode)))
    if options.connect:
        out.append(("connect/endpoints", json.dumps(list(options.connect))))
    listen = options.listen if options.listen is not None else (() if base else None)
    if listen is not None:
        out.append(("listen/endpoints", json.dumps(list(listen))))
    scouting = options.multicast_scouting
    if scouting is None and base:
        scouting = False
    if scouting is not None:
        out.append(("scouting/multicast/enabled", json.dumps(scouting)))
    return out


def options_from_query(query: str) -> ZenohOptions:
    """Zenoh options from a ``zenoh:PREFIX?connect=...&mode=...`` connection string.

    Keys: ``connect`` and ``listen`` (repeatable), ``mode`` (peer|client), ``config``
    (a Zenoh JSON5 file), ``scouting`` (multicast on|off). With no ``connect`` and no
    config file the link connects to the default local bridge, ``tcp/127.0.0.1:7447``.
    """
    connect: list[str] = []
    listen: list[str] | None = None
    mode: ZenohMode | None = None
    config: Path | None = None
    scouting: bool | None = None
    for key, value in parse_qsl(query, keep_blank_values=True, strict_parsing=False):
        if key == "connect":
            connect.append(check_locator(value))
        elif key == "listen":
            listen = [*(listen or []), check_locator(value)]
        elif key == "mode":
            if value not in ("peer", "client"):
                raise ValueError(f"zenoh: mode must be peer or client, got {value!r}")
            mode = value  # type: ignore[assignment]
        elif key == "config":
            if not value:
                raise ValueError("zenoh: config= needs a file name")
            config = Path(value)
        elif key == "scouting":
            if value not in ("on", "off"):
                raise ValueError(f"zenoh: scouting must be on or off, got {value!r}")
            scouting = value == "on"
        else:
            raise ValueError(
                f"zenoh: unknown option {key!r} (use connect, listen, mode, config, scouting)"
            )
    if not connect and config is None:
        connect = [DEFAULT_ENDPOINT]
    return ZenohOptions(
        mode=mode,
        connect=tuple(connect),
        listen=tuple(listen) if listen is not None else None,
        config_file=config,
        multicast_scouting=scouting,
    )
