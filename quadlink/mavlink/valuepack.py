"""MAVLink 2 frames straight from field values: no pymavlink message object on the way.

A client that sends one message type at a high rate (the offboard program's
SET_ATTITUDE_TARGET, once per lockstep step) pays more for the pymavlink object
(``__init__``, the header object, the attributes ``pack`` leaves) than for the frame.
``ValuePacker.frame(cls, values, mav)`` takes the values in the order of the class's
constructor (arrays as sequences, trailing extension fields optional, as there), packs
them with the class's own ``struct.Struct`` in wire order, trims the payload's trailing
zeros and runs pymavlink's C CRC once. Unsigned frames only: a signing caller builds
the object and lets pymavlink sign it.

Each class is checked on its first frame against pymavlink's own ``pack`` of the same
values; a class whose frame differs (or has text fields: ``char[]`` is packed from
``str`` by the constructor) stays on pymavlink's path (``frame`` returns None).
tests/unit/test_codec_valuepack.py compares frames with random values.
"""

from __future__ import annotations

import inspect
import struct
from collections.abc import Callable, Sequence
from typing import Any

#: MAVLink 2 header after the marker: len, incompat, compat, seq, sysid, compid, msgid (24 bit).
_HEADER = struct.Struct("<BBBBBBHB")
_CRC = struct.Struct("<H")

Order = Callable[..., tuple[Any, ...]]
#: (constructor order -> wire order, payload struct, CRC_EXTRA byte, msgid low 16, msgid high 8)
_Plan = tuple[Order, struct.Struct, bytes, int, int]
_UNCHECKED: Any = object()


def _order_function(cls: type[Any]) -> Order:
    """``def order(a, b, c=(0, 0)): return (b, a, c[0], c[1])``: the constructor's
    arguments (``fieldnames`` order, its defaults kept) in wire order, arrays element by
    element. ValueError for a class with text fields."""
    if "char" in cls.fieldtypes:
        raise ValueError(f"{cls.__name__} has text fields")
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    if [p.name for p in params] != list(cls.fieldnames):
        raise ValueError(f"{cls.__name__}'s constructor is not its fieldnames")
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = []
    for p in params:
        args.append(p.name if p.default is inspect.Parameter.empty else f"{p.name}={p.default!r}")
    terms = []
    for name in cls.ordered_fieldnames:
        n = lengths[name]
        terms += [f"{name}[{k}]" for k in range(n)] if n else [name]
    source = f"def order({', '.join(args)}):\n    return ({', '.join(terms)},)\n"
    namespace: dict[str, Any] = {}
    exec(compile(source, f"<valuepack {cls.__name__}>", "exec"), namespace)  # noqa: S102
    order: Order = namespace["order"]
    return order


class ValuePacker:
    """Unsigned MAVLink 2 frames from field values, byte for byte pymavlink's."""

    def __init__(self, dialect: Any) -> None:
        self._plans: dict[type, _Plan | None] = {}
        self._crc: Any = getattr(dialect, "mcrf4xx", None)
        self.enabled = self._crc is not None
        """pymavlink's C CRC (fastcrc) is there; without it nothing is faster than pack."""

    def frame(self, cls: type[Any], values: Sequence[Any], mav: Any) -> bytes | None:
        """The frame ``cls(*values).pack(mav)`` gives with ``mav``'s ids and ``mav.seq``
        (which the caller advances, as ``MAVLink.send`` does); None: use pymavlink."""
        plan = self._plans.get(cls, _UNCHECKED)
        if plan is None or not self.enabled:
            return None
        if plan is _UNCHECKED:
            return self._first(cls, values, mav)
        try:
            return self._pack(plan, values, mav)
        except (struct.error, TypeError, IndexError):
            return None  # a value out of its field's range: pymavlink's pack says why

    def _pack(self, plan: _Plan, values: Sequence[Any], mav: Any) -> bytes:
        order, packer, crc_extra, id_low, id_high = plan
        payload = packer.pack(*order(*values)).rstrip(b"\0") or b"\0"
        body = _HEADER.pack(len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                            id_low, id_high) + payload  # fmt: skip
        return b"\xfd" + body + _CRC.pack(self._crc(body + crc_extra))

    def _first(self, cls: type[Any], values: Sequence[Any], mav: Any) -> bytes | None:
        """Pack both ways; keep the plan only if the frames are equal."""
        try:
            plan: _Plan = (_order_function(cls), cls.unpacker, bytes((cls.crc_extra,)),
                           cls.id & 0xFFFF, cls.id >> 16)  # fmt: skip
        except Exception:  # noqa: BLE001 - an unusual generated class: pymavlink's path
            self._plans[cls] = None
            return None
        try:
            ours = self._pack(plan, values, mav)
        except (struct.error, TypeError, IndexError):
            return None  # these values tell nothing about the class: check the next ones
        seq = mav.seq
        try:
            reference = bytes(cls(*values).pack(mav))
        except Exception:  # noqa: BLE001 - a value pymavlink refuses: its path says why
            return None
        finally:
            mav.seq = seq  # pack does not advance it, but be sure
        self._plans[cls] = plan if ours == reference else None
        return reference
