"""MAVLink 2 decoding without pymavlink's ``MAVLink.decode``: the same message objects, faster.

``MAVLink.decode`` unpacks the header through a sliced copy, builds the CRC through a
Python object, reorders the payload's fields in a loop that tests every field's type and
strips strings in another: about 6 us a message on this machine, the largest single cost
of a lockstep step on both ends (the vehicle decodes each setpoint, the client two or
three telemetry messages). ``FrameUnpacker`` does the same work with the class's own
``struct.Struct``, pymavlink's C CRC once, and a constructor call generated per class
that passes the unpacked values in ``fieldnames`` order (arrays as lists, strings
stripped), then sets the attributes ``decode`` sets (``_msgbuf``, ``_payload``,
``_crc``, ``_header``, ``_signed``).

Unsigned frames only, of ids the dialect knows. Every class is checked on first use
against pymavlink's own decode of the same frame (every attribute, NaN-aware); a class
whose object differs stays on pymavlink's path. ``decode`` returns None for anything
else (a bad CRC, an unknown id, a signed frame): the caller then decodes the general way,
so errors are found and counted exactly as before.
"""

from __future__ import annotations

import math
import struct
from collections import namedtuple
from collections.abc import Callable, Container
from typing import Any

#: MAVLink 2 header after the marker: len, incompat, compat, seq, sysid, compid, msgid (24 bit).
_HEADER = struct.Struct("<BBBBBBHB")
#: Marker + header, and the CRC after the payload (MAVLink 2, unsigned).
_HEADER_LEN = 10
_CRC_LEN = 2
#: A MAVLink 2 frame with an empty payload; its first byte.
_MIN_FRAME = _HEADER_LEN + _CRC_LEN
_MARKER_V2 = 0xFD

Build = Callable[[tuple[Any, ...]], Any]
#: (unpacker, payload size, CRC_EXTRA as one byte, build)
_Plan = tuple[struct.Struct, int, bytes, Build]
#: Marks a message id not yet compared with pymavlink.
_UNCHECKED: Any = object()
#: ``collections.namedtuple``, called with names known only at run time.
_NAMED_TUPLE: Callable[..., Any] = namedtuple
#: Light decoding: (unpacker, payload size, CRC_EXTRA byte, build(values, sysid, compid)).
_LightPlan = tuple[struct.Struct, int, bytes, Callable[[tuple[Any, ...], int, int], Any]]


def checked_values(crc: Any, unpacker: struct.Struct, size: int, crc_extra: bytes,
                   data: bytes, start: int, end: int) -> tuple[Any, ...] | None:
    """The payload values of the MAVLink 2 frame ``data[start:end]`` if its CRC (with
    CRC_EXTRA, through pymavlink's C ``crc``) holds, else None; a trimmed payload
    zero-filled and a longer one cut, as pymavlink's decode does. The one check-and-unpack
    of every fast reader (message objects, light tuples, ``codec.SingleFrameFields``)."""
    crc_at = end - _CRC_LEN
    if crc(crc_extra, crc(data[start + 1 : crc_at])) != data[crc_at] | data[crc_at + 1] << 8:
        return None
    at = start + _HEADER_LEN
    if crc_at - at == size:
        return unpacker.unpack_from(data, at)
    payload = data[at:crc_at]
    return unpacker.unpack(payload + bytes(size - len(payload)) if len(payload) < size
                           else payload[:size])  # fmt: skip


def wire_slices(cls: type[Any]) -> tuple[tuple[int, int, bool], ...]:
    """Where each field of ``cls`` (in ``fieldnames`` order, as the constructor takes them)
    sits in the tuple its ``unpacker`` returns: (first index, item count, text), as
    ``_build_function`` reads them; for a reader that writes from the values with no
    message object (the bridge's JSON). Text (``char`` arrays) is one bytes item."""
    order_map, len_map = cls.orders, cls.lengths
    codes = _struct_codes(cls.unpacker.format)
    no_arrays = sum(len_map) == len(len_map)
    out = []
    for order in order_map:
        tip, count = (order, 1) if no_arrays else (sum(len_map[:order]), len_map[order])
        out.append((tip, count, codes[tip] in "sc"))
    return tuple(out)


def light_class(cls: type[Any]) -> type[Any] | None:
    """A named tuple of ``cls``'s fields and its sender (``src_system``, ``src_component``)
    that answers ``get_type``, ``get_msgId``, ``get_srcSystem`` and ``get_srcComponent``
    as the message does: what a reader of a telemetry message's numbers needs, made in one
    tuple instead of a message object, its header object and two buffer copies. None for
    a class with arrays or text (only plain numbers are worth it, and safe to compare)."""
    if any(cls.array_lengths) or "char" in cls.fieldtypes:
        return None
    base: Any = _NAMED_TUPLE(f"Light{cls.msgname.title().replace('_', '')}",
                             [*cls.fieldnames, "src_system", "src_component"])  # fmt: skip
    msgname, msg_id = cls.msgname, cls.id

    class Light(base):  # type: ignore[misc]  # its base is made at run time
        __slots__ = ()

        def get_type(self) -> str:
            return msgname  # type: ignore[no-any-return]

        def get_msgId(self) -> int:  # noqa: N802 - pymavlink's name
            return msg_id  # type: ignore[no-any-return]

        def get_srcSystem(self) -> int:  # noqa: N802 - pymavlink's name
            return self.src_system  # type: ignore[no-any-return]

        def get_srcComponent(self) -> int:  # noqa: N802 - pymavlink's name
            return self.src_component  # type: ignore[no-any-return]

    Light.__name__ = Light.__qualname__ = base.__name__
    return Light


def _light_plan(cls: type[Any]) -> _LightPlan | None:
    light = light_class(cls)
    if light is None:
        return None
    args = ", ".join(f"t[{order}]" for order in cls.orders)
    namespace: dict[str, Any] = {"new": tuple.__new__, "L": light}
    source = f"def build(t, s, c):\n    return new(L, ({args}, s, c))\n"
    exec(compile(source, f"<fastunpack light {cls.__name__}>", "exec"), namespace)  # noqa: S102
    return cls.unpacker, cls.unpacker.size, bytes((cls.crc_extra,)), namespace["build"]


def _build_function(cls: type[Any]) -> Build:
    """The message ``MAVLink.decode`` makes from the unpacked wire-order tuple ``t``,
    written out once per class: ``cls(t[2], [t[3], t[4]], t[5].rstrip(b"\\0"), ...)``, or,
    for a class without text fields (whose constructor only assigns), the object made
    without calling it: a copy of the attributes every instance starts with, and the
    fields (tested equal to the constructor's result on first use all the same)."""
    order_map, len_map = cls.orders, cls.lengths
    struct_codes = _struct_codes(cls.unpacker.format)
    no_arrays = sum(len_map) == len(len_map)
    args = []
    for i in range(len(order_map)):
        order = order_map[i]
        if no_arrays:
            tip, count = order, 1
        else:
            tip, count = sum(len_map[:order]), len_map[order]
        text = struct_codes[tip] in "sc"
        if count == 1 or text:
            args.append(f"t[{tip}].rstrip(b'\\x00')" if text else f"t[{tip}]")
        else:
            args.append("[" + ", ".join(f"t[{tip + k}]" for k in range(count)) + "]")
    namespace: dict[str, Any] = {"cls": cls}
    if "char" in cls.fieldtypes:
        source = f"def build(t):\n    return cls({', '.join(args)})\n"
    else:
        sample = cls(*[[0] * n if n else 0 for n in cls.array_lengths])
        namespace["base"] = {k: v for k, v in vars(sample).items() if k not in cls.fieldnames}
        namespace["new"] = object.__new__
        source = "def build(t):\n    m = new(cls)\n    d = m.__dict__\n    d.update(base)\n"
        source += "".join(f"    d[{name!r}] = {arg}\n"
                          for name, arg in zip(cls.fieldnames, args, strict=True))  # fmt: skip
        source += "    return m\n"
    exec(compile(source, f"<fastunpack {cls.__name__}>", "exec"), namespace)  # noqa: S102
    build: Build = namespace["build"]
    return build


def _struct_codes(fmt: str) -> list[str]:
    """One code per item ``struct.unpack`` returns: ``"<B50sH3f"`` -> B s H f f f."""
    codes: list[str] = []
    count = ""
    for ch in fmt.lstrip("<>=!@"):
        if ch.isdigit():
            count += ch
            continue
        n = int(count) if count else 1
        codes += [ch] if ch == "s" else [ch] * n
        count = ""
    return codes


def _same(a: Any, b: Any) -> bool:
    """Equal attribute by attribute; NaN equals NaN, headers compared by their fields."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if hasattr(a, "__dict__") and not isinstance(a, type):
        da, db = vars(a), vars(b)
        return da.keys() == db.keys() and all(_same(da[k], db[k]) for k in da)
    return bool(a == b)


class FrameUnpacker:
    """Unsigned MAVLink 2 frames to pymavlink message objects, over a generated dialect."""

    def __init__(self, dialect: Any) -> None:
        self._dialect = dialect
        self._map: dict[int, Any] = dialect.mavlink_map
        self._plans: dict[int, _Plan | None] = {}
        self._light_plans: dict[int, _LightPlan | None] = {}
        self._crc: Any = getattr(dialect, "mcrf4xx", None)
        self.enabled = self._crc is not None
        """pymavlink's C CRC (fastcrc) is there; without it nothing is faster than decode."""

    def decode(self, mav: Any, frame: bytes) -> Any:
        """The message ``mav.decode(bytearray(frame))`` would return for one whole unsigned
        MAVLink 2 frame, or None: then call ``mav.decode`` (it raises or returns the same).
        The caller has checked the marker, the length and that nothing signs."""
        msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
        plan = self._plans.get(msg_id, _UNCHECKED)
        if plan is None or not self.enabled:
            return None
        if plan is _UNCHECKED:
            return self._first(mav, frame, msg_id)
        return self._decode(plan, frame, msg_id)

    def decode_frames(self, mav: Any, data: bytes, wanted: Container[int] | None = None,
                      light: Container[int] = ()) -> list[Any] | None:  # fmt: skip
        """The messages of ``data`` if it is whole unsigned MAVLink 2 frames back to back
        (a packed datagram, or whole frames cut from a stream), else None: then the caller
        gives all of ``data`` to pymavlink's parser and nothing has been counted.

        ``codec.decode_whole_frames`` with a filter: a frame whose id is not in ``wanted``
        (None: every id is) is passed over undecoded, its CRC unchecked: nobody reads it,
        so nothing is decided on bytes left unverified. ``mav`` counts what was returned.
        A frame whose id is in ``light`` comes back as a ``light_class`` tuple (checked
        against pymavlink's decode on first use, as the message objects are)."""
        if mav.signing.secret_key is not None or mav.callback is not None or not self.enabled:
            return None
        n, i = len(data), 0
        out: list[Any] = []
        plans, light_plans, decode_light = self._plans, self._light_plans, self._decode_light
        while i < n:
            if n - i < _MIN_FRAME or data[i] != _MARKER_V2 or data[i + 2]:
                return None
            end = i + data[i + 1] + _MIN_FRAME
            if end > n:
                return None
            msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            if wanted is not None and msg_id not in wanted:
                i = end
                continue
            if msg_id in light:
                light_plan = light_plans.get(msg_id, _UNCHECKED)
                if light_plan is _UNCHECKED:
                    light_plan = self._first_light(mav, data[i:end], msg_id)
                if light_plan is not None:
                    msg = decode_light(light_plan, data, i, end)
                    if msg is not None:
                        out.append(msg)
                        i = end
                        continue
            frame = data[i:end]
            plan = plans.get(msg_id, _UNCHECKED)
            if plan is _UNCHECKED:
                msg = self._first(mav, frame, msg_id)
            elif plan is None:
                msg = None
            else:
                msg = self._decode(plan, frame, msg_id)
            if msg is None:
                try:
                    msg = mav.decode(bytearray(frame))
                except Exception:  # noqa: BLE001 - MAVError, struct.error: for the full parser
                    return None
                if msg.get_type().startswith("UNKNOWN_"):
                    return None
            out.append(msg)
            i = end
        mav.total_packets_received += len(out)
        mav.total_bytes_received += n
        return out

    def _decode_light(self, plan: _LightPlan, data: bytes, start: int, end: int) -> Any:
        """The ``light_class`` tuple of the frame at ``data[start:end]``, or None (a bad
        CRC: the message path then decides, as for any frame)."""
        unpacker, size, crc_extra, build = plan
        values = checked_values(self._crc, unpacker, size, crc_extra, data, start, end)
        if values is None:
            return None
        return build(values, data[start + 5], data[start + 6])

    def _first_light(self, mav: Any, frame: bytes, msg_id: int) -> _LightPlan | None:
        """The light plan of ``msg_id`` if its tuple holds what pymavlink's object holds
        for ``frame`` (every field, the sender); else None for good. A frame pymavlink
        refuses decides nothing (checked again on the next)."""
        cls = self._map.get(msg_id)
        try:
            plan = None if cls is None else _light_plan(cls)
        except Exception:  # noqa: BLE001 - an unusual generated class: the message path
            plan = None
        if plan is None:
            self._light_plans[msg_id] = None
            return None
        ours = self._decode_light(plan, frame, 0, len(frame))
        if ours is None:
            return None
        try:
            reference = mav.decode(bytearray(frame))
        except Exception:  # noqa: BLE001
            return None
        same = ours.src_system == reference.get_srcSystem() and \
            ours.src_component == reference.get_srcComponent() and \
            all(_same(getattr(reference, name), getattr(ours, name))
                for name in reference.fieldnames)  # fmt: skip
        self._light_plans[msg_id] = plan if same else None
        return self._light_plans[msg_id]

    def _decode(self, plan: _Plan, frame: bytes, msg_id: int) -> Any:
        unpacker, size, crc_extra, build = plan
        values = checked_values(self._crc, unpacker, size, crc_extra, frame, 0, len(frame))
        if values is None:
            return None  # pymavlink's decode says why (or ignores it, MAVLINK_IGNORE_CRC)
        crc_at = len(frame) - _CRC_LEN
        crc = frame[crc_at] | frame[crc_at + 1] << 8
        try:
            msg = build(values)
        except Exception:  # noqa: BLE001 - a value the constructor refuses: pymavlink's path
            return None
        mlen, incompat, compat, seq, sysid, compid, _, _ = _HEADER.unpack_from(frame, 1)
        msgbuf = bytearray(frame)
        msg._signed = False
        msg._msgbuf = msgbuf
        msg._payload = msgbuf[6:crc_at]  # sic: pymavlink's decode keeps 4 header bytes here
        msg._crc = crc
        msg._header = self._dialect.MAVLink_header(msg_id, incompat, compat, mlen, seq, sysid,
                                                   compid)  # fmt: skip
        return msg

    def _first(self, mav: Any, frame: bytes, msg_id: int) -> Any:
        """Decode ``frame`` both ways; keep the plan only if the objects are the same."""
        cls = self._map.get(msg_id)
        if cls is None:
            self._plans[msg_id] = None
            return None
        try:
            plan: _Plan = (cls.unpacker, cls.unpacker.size, bytes((cls.crc_extra,)),
                           _build_function(cls))  # fmt: skip
        except Exception:  # noqa: BLE001 - an unusual generated class: pymavlink's path
            self._plans[msg_id] = None
            return None
        ours = self._decode(plan, frame, msg_id)
        if ours is None:
            return None  # a bad frame tells nothing about the class: check the next one
        try:
            reference = mav.decode(bytearray(frame))
        except Exception:  # noqa: BLE001 - pymavlink refuses what we accepted: its path
            self._plans[msg_id] = None
            return None
        self._plans[msg_id] = plan if _same(ours, reference) else None
        return reference
