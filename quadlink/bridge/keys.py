"""The bridge's key space and its JSON payloads: pure functions, no Zenoh, no sockets.

The layout follows BlueOS's mavlink-server so tools written for it can read quadlink
(assumptions in docs/zenoh.md): every decoded message is published as JSON on
``<prefix>/out`` and ``<prefix>/<sysid>/<compid>/<MESSAGE_NAME>``, messages to send
arrive on ``<prefix>/in`` in the same JSON, raw MAVLink bytes travel on
``<prefix>/raw/out`` and ``<prefix>/raw/in``, and each vehicle holds a liveliness token
``<prefix>/<sysid>/alive``.

JSON shape (rust-mavlink serde, as mavlink-server emits it)::

    {"header": {"system_id": 1, "component_id": 1, "sequence": 42},
     "message": {"type": "HEARTBEAT", "mavtype": {"type": "MAV_TYPE_QUADROTOR"},
                 "base_mode": {"bits": 81}, "custom_mode": 0, ...}}

Out: enum fields as ``{"type": NAME}`` (a number if the value has no name), bitmask
fields as ``{"bits": N}``, a field called ``type`` as ``mavtype`` (the message's own
``type`` is its name), char arrays as strings, NaN and infinities as ``null``. In: plain
numbers, those objects, enum names as strings and ``null`` for NaN are all accepted.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from quadlink.bridge.json_out import Unwritable, Writer, build_writer
from quadlink.mavlink.dialect import MavlinkMessage, mavlink2
from quadlink.mavlink.signing import SigningSession

#: Characters Zenoh reserves in key expressions (wildcards, selectors, verbatim chunks).
_KEY_RESERVED = frozenset("*$?#")

#: Integer ranges by MAVLink wire type, for one-line errors instead of struct.error.
_INT_RANGES: dict[str, tuple[int, int]] = {
    "int8_t": (-(2**7), 2**7 - 1), "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1), "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1), "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1), "uint64_t": (0, 2**64 - 1),
}  # fmt: skip
_FLOAT_TYPES = frozenset({"float", "double"})
_NON_FINITE_TEXT = {"nan": math.nan, "inf": math.inf, "infinity": math.inf,
                    "-inf": -math.inf, "-infinity": -math.inf}  # fmt: skip


class PayloadError(ValueError):
    """JSON on ``<prefix>/in`` that does not describe one MAVLink message; str() is one line."""


def check_prefix(prefix: str) -> str:
    """The prefix without surrounding slashes; ValueError if Zenoh could not use it as keys."""
    p = prefix.strip("/")
    if not p or "//" in p or any(ch in _KEY_RESERVED for ch in p) or p != p.strip():
        raise ValueError(f"bad key prefix {prefix!r}: use chunks like 'mavlink' or 'site/a'")
    return p


@dataclass(frozen=True, slots=True)
class KeySpace:
    """Every key the bridge uses, derived from one prefix (BlueOS's default is ``mavlink``)."""

    prefix: str = "mavlink"

    def __post_init__(self) -> None:
        object.__setattr__(self, "prefix", check_prefix(self.prefix))

    @property
    def out(self) -> str:
        return f"{self.prefix}/out"

    @property
    def inbound(self) -> str:
        return f"{self.prefix}/in"

    @property
    def raw_out(self) -> str:
        return f"{self.prefix}/raw/out"

    @property
    def raw_in(self) -> str:
        return f"{self.prefix}/raw/in"

    def message(self, system_id: int, component_id: int, name: str) -> str:
        return f"{self.prefix}/{system_id}/{component_id}/{name}"

    def alive(self, system_id: int) -> str:
        return f"{self.prefix}/{system_id}/alive"

    @property
    def all_alive(self) -> str:
        """Liveliness key expression matching every vehicle's token."""
        return f"{self.prefix}/*/alive"

    def system_of_alive(self, key: str) -> int | None:
        """The sysid in an ``<prefix>/<sysid>/alive`` key, None for any other key."""
        head, sep, tail = str(key).rpartition("/")
        if tail != "alive" or not sep:
            return None
        pre, _, sysid = head.rpartition("/")
        return int(sysid) if pre == self.prefix and sysid.isdigit() else None


@dataclass(frozen=True, slots=True)
class Header:
    """The MAVLink header as mavlink-server's JSON carries it."""

    system_id: int
    component_id: int
    sequence: int = 0


@dataclass(frozen=True, slots=True)
class _Field:
    name: str
    json_name: str
    wire_type: str
    length: int  # 0: scalar; N: array (char[N] is a string)
    enum: str | None
    bitmask: bool


class JsonMapper:
    """Converts pymavlink messages to mavlink-server JSON and back, for the common dialect.

    Field tables are built once per mapper from pymavlink's generated metadata (an
    instance, not a module global, so tests and other dialects can build their own).
    """

    def __init__(self, dialect: Any = mavlink2) -> None:
        self._dialect = dialect
        self._encoder = json.JSONEncoder(separators=(",", ":"), allow_nan=False)
        """One encoder for every ``dumps`` (``json.dumps`` with options builds one a call)."""
        self._fields: dict[type[Any], tuple[_Field, ...]] = {}
        self._writers: dict[type[Any], Writer] = {}
        """``dumps``'s writer per class, built on first use."""
        self._by_name: dict[str, type[Any]] = {}
        for cls in dialect.mavlink_map.values():
            self._by_name[cls.msgname] = cls
            lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
            self._fields[cls] = tuple(
                _Field(
                    name=name,
                    json_name="mavtype" if name == "type" else name,
                    wire_type=wire,
                    length=lengths[name],
                    enum=cls.fieldenums_by_name.get(name),
                    bitmask=cls.fielddisplays_by_name.get(name) == "bitmask",
                )
                for name, wire in zip(cls.fieldnames, cls.fieldtypes, strict=True)
            )
        self._enum_names: dict[str, dict[int, str]] = {
            enum: {value: entry.name for value, entry in entries.items()}
            for enum, entries in dialect.enums.items()
        }
        self._enum_values: dict[str, int] = {}
        for entries in dialect.enums.values():
            for value, entry in entries.items():
                self._enum_values.setdefault(entry.name, value)

    def message_class(self, name: str) -> type[Any] | None:
        return self._by_name.get(name.upper())

    @property
    def message_names(self) -> tuple[str, ...]:
        return tuple(self._by_name)

    def field_specs(self, cls: type[Any]) -> tuple[_Field, ...] | None:
        """``to_json``'s fields of ``cls`` in its order, None for a class of another dialect."""
        return self._fields.get(cls)

    @property
    def enum_names(self) -> Mapping[str, Mapping[int, str]]:
        """Enum name -> {value: entry name}, as ``to_json`` names enum values."""
        return self._enum_names

    # -- out: message -> JSON ------------------------------------------------------------

    def to_json(self, msg: MavlinkMessage) -> dict[str, Any]:
        """The mavlink-server JSON object for a decoded (or constructed) message."""
        body: dict[str, Any] = {"type": msg.get_type()}
        for f in self._fields[type(msg)]:
            body[f.json_name] = self._out_value(f, msg)
        return {
            "header": {
                "system_id": msg.get_srcSystem(),
                "component_id": msg.get_srcComponent(),
                "sequence": msg.get_seq(),
            },
            "message": body,
        }

    def dumps(self, msg: MavlinkMessage) -> bytes:
        """``to_json`` as compact UTF-8 bytes (strict JSON: no NaN literals), by the
        class's writer (``quadlink.bridge.json_out``) where it can write every value."""
        cls = type(msg)
        writer = self._writers.get(cls)
        if writer is None and cls in self._fields:
            writer = self._writers[cls] = build_writer(cls, self._fields[cls], self._enum_names)
        if writer is not None:
            try:
                return writer(msg).encode()
            except Unwritable:
                pass
        return self._encoder.encode(self.to_json(msg)).encode()

    def _out_value(self, f: _Field, msg: MavlinkMessage) -> Any:
        if f.wire_type == "char":
            raw = getattr(msg, f"_{f.name}_raw", None)
            if raw is None:  # single char, or a message built without the raw copy
                raw = getattr(msg, f.name)
            if isinstance(raw, str):
                return raw.split("\0", 1)[0]
            return bytes(raw).split(b"\0", 1)[0].decode("utf-8", errors="replace")
        value = getattr(msg, f.name)
        if f.length:
            if f.wire_type in _FLOAT_TYPES:
                return [v if math.isfinite(v) else None for v in value]
            return list(value)
        if f.wire_type in _FLOAT_TYPES:
            return value if math.isfinite(value) else None
        if f.bitmask:
            return {"bits": value}
        if f.enum is not None:
            name = self._enum_names.get(f.enum, {}).get(value)
            return {"type": name} if name is not None else value
        return value

    # -- in: JSON -> message -------------------------------------------------------------

    def from_json(self, payload: bytes | str | Mapping[str, Any]) -> tuple[Header | None, Any]:
        """Parse mavlink-server JSON into (header or None, message); PayloadError if bad.

        Missing fields default to zero (empty strings, zero-filled arrays) so a hand-written
        command needs only the fields that matter; unknown fields are errors (typos).
        """
        if isinstance(payload, Mapping):
            doc: Any = payload
        else:
            try:
                doc = json.loads(payload)
            except (ValueError, UnicodeDecodeError) as exc:
                raise PayloadError(f"not JSON: {exc}") from None
        if not isinstance(doc, Mapping):
            raise PayloadError("expected a JSON object with 'message' (and 'header')")
        body = doc.get("message")
        if not isinstance(body, Mapping):
            raise PayloadError("missing 'message' object")
        name = body.get("type")
        if not isinstance(name, str):
            raise PayloadError("'message' needs a 'type' naming the MAVLink message")
        cls = self.message_class(name)
        if cls is None:
            raise PayloadError(f"unknown message type {name!r}")
        fields = self._fields[cls]
        known = {f.json_name for f in fields} | {f.name for f in fields} | {"type"}
        extra = sorted(set(body) - known)
        if extra:
            raise PayloadError(f"{cls.msgname}: unknown field(s) {', '.join(extra)}")
        args = []
        for f in fields:
            value = body.get(f.json_name, body.get(f.name) if f.name != "type" else None)
            args.append(self._in_value(cls.msgname, f, value))
        try:
            msg = cls(*args)
        except Exception as exc:  # noqa: BLE001 - generated constructors raise anything
            raise PayloadError(f"{cls.msgname}: {exc}") from None
        return self._header(doc.get("header")), msg

    def loads(self, payload: bytes | str) -> tuple[Header | None, Any]:
        return self.from_json(payload)

    def _header(self, raw: Any) -> Header | None:
        if raw is None:
            return None
        if not isinstance(raw, Mapping):
            raise PayloadError("'header' must be an object")
        try:
            sysid = int(raw["system_id"])
            compid = int(raw["component_id"])
            seq = int(raw.get("sequence", 0))
        except (KeyError, TypeError, ValueError):
            raise PayloadError("'header' needs integer system_id and component_id") from None
        if not (0 <= sysid <= 255 and 0 <= compid <= 255 and 0 <= seq <= 255):
            raise PayloadError(f"header ids out of range: {sysid}/{compid} seq {seq}")
        return Header(sysid, compid, seq)

    def _in_value(self, msgname: str, f: _Field, value: Any) -> Any:
        where = f"{msgname}.{f.json_name}"
        if f.wire_type == "char":
            return _char_bytes(where, value, max(f.length, 1))
        if f.length:
            if value is None:
                value = []
            if not isinstance(value, list) or len(value) > f.length:
                raise PayloadError(f"{where}: expected a list of at most {f.length} numbers")
            items = [self._scalar(where, f, v) for v in value]
            pad = 0.0 if f.wire_type in _FLOAT_TYPES else 0
            return items + [pad] * (f.length - len(items))
        return self._scalar(where, f, value)

    def _scalar(self, where: str, f: _Field, value: Any) -> float | int:
        if f.wire_type in _FLOAT_TYPES:
            if value is None:
                return math.nan
            if isinstance(value, str) and value.strip().lower() in _NON_FINITE_TEXT:
                return _NON_FINITE_TEXT[value.strip().lower()]
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise PayloadError(f"{where}: expected a number or null, got {value!r}")
            return float(value)
        if value is None:
            return 0
        if isinstance(value, Mapping):
            if "bits" in value:
                value = value["bits"]
            elif "type" in value:
                value = value["type"]
            else:
                raise PayloadError(f"{where}: expected {{'type': NAME}} or {{'bits': N}}")
        if isinstance(value, str):
            if value not in self._enum_values:
                raise PayloadError(f"{where}: unknown enum name {value!r}")
            value = self._enum_values[value]
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise PayloadError(f"{where}: expected an integer, got {value!r}")
        lo, hi = _INT_RANGES[f.wire_type]
        if not lo <= value <= hi:
            raise PayloadError(f"{where}: {value} is outside {f.wire_type} [{lo}, {hi}]")
        return value


def _char_bytes(where: str, value: Any, length: int) -> bytes:
    if value is None:
        return b""
    if isinstance(value, str):
        data = value.encode("utf-8")
    elif isinstance(value, list) and all(
        isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 for v in value
    ):
        data = bytes(value)
    else:
        raise PayloadError(f"{where}: expected a string or a list of byte values")
    if len(data) > length:
        raise PayloadError(f"{where}: {len(data)} bytes do not fit char[{length}]")
    return data


def decoded_samples(
    keys: KeySpace, mapper: JsonMapper, msg: MavlinkMessage
) -> tuple[tuple[str, bytes], tuple[str, bytes]]:
    """The two (key, payload) pairs a decoded message is published on: out and its own key."""
    payload = mapper.dumps(msg)
    own = keys.message(msg.get_srcSystem(), msg.get_srcComponent(), msg.get_type())
    return (keys.out, payload), (own, payload)


def encode_frame(
    msg: MavlinkMessage, system_id: int, component_id: int, sequence: int,
    signing: SigningSession | None = None,
) -> bytes:  # fmt: skip
    """A MAVLink 2 frame of ``msg`` from the given ids with the given sequence number,
    signed when a signing session is given."""
    mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    mav.seq = sequence % 256
    if signing is not None:
        signing.attach(mav)
    return msg.pack(mav)
