"""MAVLink 2 framing without pymavlink's per-message ``_pack``: the same bytes, faster.

pymavlink's ``msg.pack(mav)`` builds a header object, trims trailing zeros a byte at a
time in Python and runs two CRC objects: about 3 us a message, more than building the
message. A vehicle streaming 372 messages per simulated second at 100x real time spends
a tenth of its time there. ``FramePacker`` packs the payload with the message class's
own ``struct.Struct`` over its fields in wire order (the argument list pymavlink's
generated ``pack`` uses), trims with ``bytes.rstrip`` and runs pymavlink's CRC function
once. Unsigned frames only: the caller keeps pymavlink's ``pack`` for signing.

Every message class is checked on first use against pymavlink's own frame; a class
whose frame differs (a pymavlink release that packs it otherwise) stays on pymavlink's
path. tests/unit/test_codec_fastpack.py compares every message the SITL sends.
"""

from __future__ import annotations

import functools
import inspect
import struct
from collections.abc import Callable, Sequence
from typing import Any

#: MAVLink 2 header after the marker: len, incompat, compat, seq, sysid, compid, msgid (24 bit).
_HEADER = struct.Struct("<BBBBBBHB")
_CRC = struct.Struct("<H")
#: CRC_EXTRA as the one byte the CRC runs over last, by value.
_EXTRA_BYTES = tuple(bytes((value,)) for value in range(256))

Values = Callable[[Any], tuple[Any, ...]]


@functools.cache
def _values_function(cls: type[Any]) -> Values:
    """``lambda m: (m.a, m.b[0], m.b[1], m._c_raw, ...)``: the fields of ``cls`` in wire
    order as its generated ``pack`` passes them (numeric arrays element by element, char
    arrays as their raw bytes). A pure function of the generated class, compiled once
    per process: a fleet's 2000 codecs would otherwise compile it 2000 times."""
    terms = []
    for name, kind, length in zip(cls.ordered_fieldnames, _ordered_types(cls),
                                  cls.array_lengths, strict=True):  # fmt: skip
        if length and kind == "char":
            terms.append(f"m._{name}_raw")
        elif length:
            terms += [f"m.{name}[{i}]" for i in range(length)]
        else:
            terms.append(f"m.{name}")
    source = f"lambda m: ({', '.join(terms)},)"
    code = compile(source, f"<fastpack {cls.__name__}>", "eval")
    values: Values = eval(code)  # noqa: S307 - our own text
    return values


def _ordered_types(cls: type[Any]) -> list[str]:
    """``fieldtypes`` (in ``fieldnames`` order) rearranged into wire order."""
    by_name = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    return [by_name[name] for name in cls.ordered_fieldnames]


class FramePacker:
    """Unsigned MAVLink 2 frames, byte for byte pymavlink's, over a generated dialect."""

    def __init__(self, dialect: Any) -> None:
        self._dialect = dialect
        self._plans: dict[type, _Plan | None] = {}
        self.enabled = getattr(dialect, "mcrf4xx", None) is not None
        """pymavlink's C CRC (fastcrc) is there; without it nothing is faster than pack."""

    def frame(self, msg: Any, mav: Any) -> bytes | None:
        """The frame ``msg.pack(mav)`` would give with ``mav.seq``, with the same side
        effects on ``msg`` (``get_msgbuf``, ``get_header``, ...); None: call ``pack``."""
        plan = self._plans.get(type(msg), _UNCHECKED)
        if plan is None or not self.enabled:
            return None
        if plan is _UNCHECKED:
            return self._first(msg, mav)
        return self._pack(plan, msg, mav)

    def reframe(self, msg: Any, mav: Any) -> bytes | None:
        """``frame`` for a message that was just framed (by any packer, for another link)
        and has not changed since: its payload is reused, only the header (``mav``'s ids
        and sequence number) and the CRC are new. None: call ``frame`` or ``pack``."""
        plan = self._plans.get(type(msg))
        payload = getattr(msg, "_payload", None)
        if plan is None or plan is _UNCHECKED or not self.enabled or not payload:
            return None
        return self._wrap(plan, msg, mav, payload)

    def _pack(self, plan: _Plan, msg: Any, mav: Any) -> bytes:
        values, packer, _, _ = plan
        payload = packer.pack(*values(msg)).rstrip(b"\0") or b"\0"
        return self._wrap(plan, msg, mav, payload)

    def _wrap(self, plan: _Plan, msg: Any, mav: Any, payload: bytes) -> bytes:
        _, _, crc_extra, msg_id = plan
        seq, src, comp = mav.seq, mav.srcSystem, mav.srcComponent
        length = len(payload)
        body = _HEADER.pack(length, 0, 0, seq, src, comp, msg_id & 0xFFFF, msg_id >> 16) + payload
        # One CRC pass over the header, the payload and CRC_EXTRA (the CRC runs on).
        crc = self._dialect.mcrf4xx(body + _EXTRA_BYTES[crc_extra])
        frame = b"\xfd" + body + _CRC.pack(crc)
        msg._payload = payload
        msg._header = self._dialect.MAVLink_header(msg_id, 0, 0, length, seq, src, comp)
        msg._msgbuf = frame
        msg._crc = crc
        return frame

    def _first(self, msg: Any, mav: Any) -> bytes | None:
        """Pack ``msg`` both ways; keep the plan only if the frames are equal."""
        cls: Any = type(msg)  # Any: a generated class, hashable as every class is
        try:
            plan = (_values_function(cls), cls.unpacker, cls.crc_extra, cls.id)
        except Exception:  # noqa: BLE001 - an unusual generated class: pymavlink's path
            self._plans[cls] = None
            return None
        try:
            ours: bytes | None = self._pack(plan, msg, mav)
        except Exception:  # noqa: BLE001 - struct.error and friends
            ours = None
        try:
            reference: bytes = msg.pack(mav)  # also leaves msg as pymavlink leaves it
        except Exception:  # noqa: BLE001 - a value pymavlink refuses: let the caller's pack raise
            return None
        self._plans[cls] = plan if ours == reference else None
        return reference


_Plan = tuple[Values, struct.Struct, int, int]
#: Marks a message class not yet compared with pymavlink.
_UNCHECKED: Any = object()


# --- payloads packed straight from field values (no message object) ----------------


class Packed:
    """One message as its trimmed MAVLink 2 payload, packed straight from its field values
    (``PayloadPacker``): a link frames it (header, its own sequence number, CRC) without a
    pymavlink object. ``message()`` decodes the payload into pymavlink's object for
    whoever needs one (signing, an in-process reader), the same one ``cls(*values)`` is
    on the wire."""

    __slots__ = ("cls", "payload", "_message")

    def __init__(self, cls: type[Any], payload: bytes) -> None:
        self.cls = cls
        self.payload = payload
        self._message: Any = None

    def get_type(self) -> str:
        return str(self.cls.msgname)

    def message(self) -> Any:
        """The pymavlink message these bytes are (decoded once, from a frame of them)."""
        if self._message is None:
            cls = self.cls
            frame = frame_payload(cls.id, cls.crc_extra, self.payload, 0, 0, 0)
            self._message = _decoder().decode(bytearray(frame))
        return self._message


@functools.cache
def _decoder() -> Any:
    from quadlink.mavlink.dialect import mavlink2

    return mavlink2.MAVLink(None)


@functools.cache
def _crc() -> Callable[[bytes], int] | None:
    from quadlink.mavlink.dialect import mavlink2

    return getattr(mavlink2, "mcrf4xx", None)


def frame_payload(msg_id: int, crc_extra: int, payload: bytes, seq: int, src: int,
                  comp: int) -> bytes:  # fmt: skip
    """The unsigned MAVLink 2 frame of ``payload`` (already trimmed): pymavlink's
    ``_pack`` with its C CRC, in one pass (header, payload, CRC_EXTRA)."""
    body = _HEADER.pack(len(payload), 0, 0, seq, src, comp, msg_id & 0xFFFF, msg_id >> 16) + payload
    crc = _crc()
    if crc is None:
        from pymavlink.generator.mavcrc import x25crc

        value = x25crc(body + _EXTRA_BYTES[crc_extra]).crc
    else:
        value = crc(body + _EXTRA_BYTES[crc_extra])
    return b"\xfd" + body + _CRC.pack(value)


PackValues = Callable[..., bytes]


@functools.cache
def _payload_function(cls: type[Any]) -> PackValues:
    """``def pack(a0, a1, ...)`` taking ``cls.__init__``'s arguments (declaration order;
    arrays as sequences, char arrays as bytes) and returning the trimmed payload bytes:
    the struct over the wire order, as the generated ``pack`` calls it. Compiled once per
    class and process."""
    args = [f"a{i}" for i in range(len(cls.fieldnames))]
    by_name = dict(zip(cls.fieldnames, args, strict=True))
    # Extension fields have defaults in ``__init__``: the same defaults here.
    parameters = list(inspect.signature(cls.__init__).parameters.values())[1:]
    scope: dict[str, Any] = {"_s": cls.unpacker.pack}
    signature = []
    for arg, parameter in zip(args, parameters, strict=True):
        if parameter.default is inspect.Parameter.empty:
            signature.append(arg)
        else:
            scope[f"_d{arg}"] = parameter.default
            signature.append(f"{arg}=_d{arg}")
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    kinds = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    terms: list[str] = []
    for name in cls.ordered_fieldnames:
        arg, length = by_name[name], lengths[name]
        if length and kinds[name] == "char":
            terms.append(arg)
        elif length:
            terms += [f"{arg}[{i}]" for i in range(length)]
        else:
            terms.append(arg)
    source = (f"def pack({', '.join(signature)}):\n"
              f"    return _s({', '.join(terms)}).rstrip(b'\\0') or b'\\0'\n")  # fmt: skip
    exec(compile(source, f"<payload {cls.__name__}>", "exec"), scope)  # noqa: S102 - our own text
    function: PackValues = scope["pack"]
    return function


class PayloadPacker:
    """``packed(cls, values)``: a ``Packed`` of ``cls(*values)``, without building it.

    The first message of each class is also built and packed by pymavlink and the two
    frames compared; a class whose frames differ (a pymavlink release that packs it
    otherwise) gets pymavlink's objects from then on (``packed`` returns the message)."""

    def __init__(self) -> None:
        self._checked: dict[type, PackValues | None] = {}
        self.enabled = _crc() is not None
        """pymavlink's C CRC is there; without it a frame costs what pymavlink's does."""

    def packed(self, cls: type[Any], values: tuple[Any, ...]) -> Any:
        function = self._checked.get(cls, _UNCHECKED)
        if function is _UNCHECKED:
            function = self._check(cls, values)
        if function is None:
            return cls(*values)
        return Packed(cls, function(*values))

    def frame(self, cls: type[Any], values: Sequence[Any], mav: Any) -> bytes | None:
        """The frame ``cls(*values).pack(mav)`` gives with ``mav``'s ids and ``mav.seq``
        (which the caller advances, as ``MAVLink.send`` does), without the object: a
        client's high-rate send (the offboard setpoint). None: use pymavlink (a class
        whose frames differ, no C CRC, or a value pymavlink refuses: its error says why)."""
        values = tuple(values)
        function = self._checked.get(cls, _UNCHECKED)
        if function is _UNCHECKED:
            function = self._check(cls, values)
        if function is None:
            return None
        try:
            payload = function(*values)
        except (struct.error, TypeError, IndexError):
            return None
        return frame_payload(cls.id, cls.crc_extra, payload, mav.seq, mav.srcSystem,
                             mav.srcComponent)  # fmt: skip

    def function_for(self, cls: Any, values: tuple[Any, ...]) -> PackValues | None:
        """The compiled payload function of ``cls`` once its frame for ``values`` (any
        valid ones) equals pymavlink's; None: build pymavlink objects for this class."""
        function = self._checked.get(cls, _UNCHECKED)
        return self._check(cls, values) if function is _UNCHECKED else function

    def _check(self, cls: Any, values: tuple[Any, ...]) -> PackValues | None:
        function: PackValues | None
        try:
            function = _payload_function(cls) if self.enabled else None
            if function is not None:
                ours = frame_payload(cls.id, cls.crc_extra, function(*values), 7, 1, 1)
                mav = _decoder()
                mav.seq, mav.srcSystem, mav.srcComponent = 7, 1, 1
                if ours != cls(*values).pack(mav):
                    function = None
        except Exception:  # noqa: BLE001 - a value pymavlink refuses: its path, its error
            return None  # judged again on the next message of the class
        self._checked[cls] = function
        return function
