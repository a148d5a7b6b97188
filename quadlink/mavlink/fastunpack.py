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

    def decode_frames(self, mav: Any, data: bytes, wanted: Container[int] | None = None
                      ) -> list[Any] | None:  # fmt: skip
        """The messages of ``data`` if it is whole unsigned MAVLink 2 frames back to back
        (a packed datagram, or whole frames cut from a stream), else None: then the caller
        gives all of ``data`` to pymavlink's parser and nothing has been counted.

        ``codec.decode_whole_frames`` with a filter: a frame whose id is not in ``wanted``
        (None: every id is) is passed over undecoded, its CRC unchecked: nobody reads it,
        so nothing is decided on bytes left unverified. ``mav`` counts what was returned."""
        if mav.signing.secret_key is not None or mav.callback is not None or not self.enabled:
            return None
        n, i = len(data), 0
        out: list[Any] = []
        plans = self._plans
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

    def _decode(self, plan: _Plan, frame: bytes, msg_id: int) -> Any:
        unpacker, size, crc_extra, build = plan
        crc_at = len(frame) - _CRC_LEN
        crc = frame[crc_at] | frame[crc_at + 1] << 8
        mcrf4xx = self._crc
        if mcrf4xx(crc_extra, mcrf4xx(frame[1:crc_at])) != crc:
            return None  # pymavlink's decode says why (or ignores it, MAVLINK_IGNORE_CRC)
        payload = frame[_HEADER_LEN:crc_at]
        n = len(payload)
        if n != size:
            payload = payload + bytes(size - n) if n < size else payload[:size]
        try:
            msg = build(unpacker.unpack(payload))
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
