"""The reader's fast path: telemetry frames folded into the model without message objects.

A hundred vehicles' default telemetry is 37 200 msg/s (PX4's ONBOARD rates, 372 msg/s a
vehicle). Through pymavlink objects (decode every field, build the object, dispatch on
its type name) the reader spent about 9 us a message, a third of a core before anything
was drawn. Almost all of it is high-rate telemetry of which the screen uses a few
fields, so ``TelemetryFolder.feed`` walks a datagram's frames itself (the SITL, PX4 and
ArduPilot pack several into one): it reads the message id from the header and

- for a type in ``gcs.model.TELEMETRY_FIELDS`` unpacks the payload with the class's own
  ``struct`` and hands the handler only the fields it takes (the same handler the object
  path calls, so both give the same model);
- for any other type the model only counts (``HIGHRES_IMU``, ``ODOMETRY``, ...), checks
  the CRC and counts it, undecoded (the Link tab's inspector decodes the kept frame when
  shown);
- hands everything else to ``slow`` in order, as bytes: heartbeats, command ACKs,
  parameters, missions, text, a signed or MAVLink 1 frame, a bad CRC, an unknown id, a
  system not heard from yet. The reader decodes those the general way (the client core,
  signing, the error counts see them as before).

Every frame's sequence number is counted where the frame is handled, in arrival order,
so the loss count is the object path's. Pure: no sockets, no clock (``now_s`` comes in).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from operator import itemgetter
from typing import Any

from gcs.model import TELEMETRY_FIELDS, Fleet, TelemetryHandler
from quadlink.mavlink.codec import mavlink2

#: MAVLink 2: marker, len, incompat, compat, seq, sysid, compid, msgid (3 bytes): 10 bytes
#: before the payload, 2 CRC bytes after it (unsigned frames; the spec's frame layout).
HEADER_LEN = 10
CRC_LEN = 2
MARKER_V2 = mavlink2.PROTOCOL_MARKER_V2
#: Zeros enough to complete any trimmed payload (a MAVLink 2 payload is at most 255 bytes).
_ZEROS = bytes(255)

#: Types that must reach the reader as objects: the client core (heartbeats, ACKs,
#: parameters), the mission transfers, the model's own object handlers (text, home,
#: named values), whatever answers a request.
SLOW_PREFIXES = ("MISSION_", "PARAM_", "COMMAND_", "FILE_TRANSFER", "LOG_")
SLOW_TYPES = frozenset({"HEARTBEAT", "STATUSTEXT", "HOME_POSITION", "NAMED_VALUE_FLOAT",
                        "NAMED_VALUE_INT", "DEBUG_VECT", "AUTOPILOT_VERSION", "PROTOCOL_VERSION",
                        "TIMESYNC", "PING", "SETUP_SIGNING", "MESSAGE_INTERVAL"})  # fmt: skip

Extract = Callable[[tuple[Any, ...]], tuple[Any, ...]]
#: (type name, CRC_EXTRA as a byte, payload struct, payload size, handler, field extractor)
Plan = tuple[str, bytes, struct.Struct, int, TelemetryHandler | None, Extract | None]


def _extractor(cls: Any, fields: tuple[str, ...]) -> Extract:
    """From the wire-order tuple ``cls.unpacker`` gives, the named fields in order (arrays
    as lists, as pymavlink makes them)."""
    spans = []
    for name in fields:
        i = cls.fieldnames.index(name)
        order = cls.orders[i]
        spans.append((sum(cls.lengths[:order]), cls.lengths[order]))
    if all(count == 1 for _, count in spans):
        starts = [start for start, _ in spans]
        if len(starts) == 1:
            only = starts[0]
            return lambda t: (t[only],)
        getter: Extract = itemgetter(*starts)
        return getter
    return lambda t: tuple(t[s] if c == 1 else list(t[s : s + c]) for s, c in spans)


def plans(dialect: Any) -> dict[int, Plan]:
    """A plan for every message id of ``dialect`` the fast path may take."""
    out: dict[int, Plan] = {}
    for msg_id, cls in dialect.mavlink_map.items():
        kind = cls.msgname
        if kind in SLOW_TYPES or kind.startswith(SLOW_PREFIXES):
            continue
        spec = TELEMETRY_FIELDS.get(kind)
        handler, extract = (spec[1], _extractor(cls, spec[0])) if spec else (None, None)
        out[msg_id] = (kind, bytes((cls.crc_extra,)), cls.unpacker, cls.unpacker.size,
                       handler, extract)  # fmt: skip
    return out


class TelemetryFolder:
    """Folds datagrams' telemetry frames into ``fleet``; the rest goes to ``slow``."""

    def __init__(self, fleet: Fleet, dialect: Any = mavlink2) -> None:
        self.fleet = fleet
        self._plans = plans(dialect)
        self._crc: Any = getattr(dialect, "mcrf4xx", None)
        self.enabled = self._crc is not None
        """pymavlink's C CRC is there (without it this is no faster than decoding)."""
        self.folded = 0
        """Frames taken here (the rest went to ``slow``)."""

    def feed(self, data: bytes, now_s: float, slow: Callable[[bytes], None]) -> None:
        """Every frame of ``data``: telemetry into the model, anything else to ``slow``
        (bytes: one frame, or the datagram's undecodable rest), in arrival order. Call
        under the model's lock."""
        n, i = len(data), 0
        plans_ = self._plans
        by_sysid = self.fleet.by_sysid
        crc = self._crc
        folded = 0
        while i < n:
            if n - i < HEADER_LEN + CRC_LEN or data[i] != MARKER_V2 or data[i + 2]:
                slow(data[i:])  # MAVLink 1, signed, garbage: the general parser's
                break
            end = i + data[i + 1] + HEADER_LEN + CRC_LEN
            if end > n:
                slow(data[i:])
                break
            msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            plan = plans_.get(msg_id)
            vehicle = by_sysid.get(data[i + 5]) if plan is not None else None
            if vehicle is None or not vehicle.is_vehicle:
                slow(data[i:end])
                i = end
                continue
            kind, crc_extra, unpacker, size, handler, extract = plan  # type: ignore[misc]
            crc_at = end - CRC_LEN
            if crc(crc_extra, crc(data[i + 1 : crc_at])) != data[crc_at] | data[crc_at + 1] << 8:
                slow(data[i:end])  # counted as pymavlink counts a bad CRC
                i = end
                continue
            stats = vehicle.types_by_id.get(msg_id)
            if stats is None:
                stats = vehicle.type_stats(msg_id, kind)
            stats.count += 1
            stats.last_s = now_s
            stats.last = None
            stats.last_frame = data[i:end]
            vehicle.last_rx_s = now_s
            vehicle.link.observe_seq(data[i + 6], data[i + 4])
            folded += 1
            if handler is not None:
                length = data[i + 1]
                if length == size:
                    values = unpacker.unpack_from(data, i + HEADER_LEN)
                else:  # MAVLink 2 trims trailing zero bytes (put back); longer: extensions
                    values = unpacker.unpack_from(data[i + HEADER_LEN : crc_at] + _ZEROS)
                handler(vehicle, now_s, *extract(values))  # type: ignore[misc]
            i = end
        self.folded += folded
        self.fleet.received += folded
