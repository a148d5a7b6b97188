"""The bridge's JSON out, written per message class: ``JsonMapper.dumps`` to the byte, faster.

``JsonMapper.to_json`` builds a dict field by field (testing each field's kind every
time) and ``json.JSONEncoder`` then walks it: on the bridge's uplink the encoder alone
cost about as much as decoding the frame. ``build_writer`` writes, once per class, a
function that concatenates the same text directly: the keys and the header's shape are
constants, each field is formatted by a helper chosen for its kind (integer, float, float
array, text, enum, bitmask). Exactly the encoder's output (compact separators,
ASCII-escaped strings, ``float.__repr__``, non-finite floats as ``null``) for the
values pymavlink decodes from the wire: plain ``int``, ``float``, ``str`` and lists of
them. Any other value (a bool, a numpy number, a field left ``None`` in a message built
by hand) raises ``Unwritable``, and the caller encodes that message the general way.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from json.encoder import encode_basestring_ascii  # the encoder's own (C) string escaping
from typing import Any, Protocol

Writer = Callable[[Any], str]


class Unwritable(Exception):
    """A value this writer does not format exactly as ``json`` would."""


class FieldSpec(Protocol):
    """What the writer needs of a field (``quadlink.bridge.keys._Field``)."""

    @property
    def name(self) -> str: ...
    @property
    def json_name(self) -> str: ...
    @property
    def wire_type(self) -> str: ...
    @property
    def length(self) -> int: ...
    @property
    def enum(self) -> str | None: ...
    @property
    def bitmask(self) -> bool: ...


def _int(value: Any) -> str:
    if type(value) is not int:
        raise Unwritable
    return int.__repr__(value)


def _float(value: Any) -> str:
    if type(value) is float:
        return float.__repr__(value) if math.isfinite(value) else "null"
    return _int(value)  # an int in a float field, as ``json`` writes it


def _ints(values: Any) -> str:
    if type(values) is not list and type(values) is not tuple:
        raise Unwritable
    return "[" + ",".join([_int(v) for v in values]) + "]"


def _floats(values: Any) -> str:
    if type(values) is not list and type(values) is not tuple:
        raise Unwritable
    return "[" + ",".join([_float(v) for v in values]) + "]"


def _text(raw: Any, value: Any) -> str:
    """A char field as ``JsonMapper._out_value`` reads it (the raw copy pymavlink keeps,
    else the value; up to the first NUL), escaped."""
    if raw is None:
        raw = value
    if isinstance(raw, str):
        return encode_basestring_ascii(raw.split("\0", 1)[0])
    if isinstance(raw, bytes | bytearray):
        return encode_basestring_ascii(bytes(raw).split(b"\0", 1)[0].decode("utf-8", "replace"))
    raise Unwritable


def _inline_int(expr: str) -> str:
    """``_int(expr)`` written out in the generated function: most fields are integers,
    and a call per field cost about as much as the formatting (``expr`` evaluated once)."""
    return f"(_repr(_v) if type(_v := {expr}) is int else _int(_v))"


def _inline_float(expr: str) -> str:
    """``_float(expr)`` written out for the common case, a finite float."""
    return f"(_frepr(_v) if type(_v := {expr}) is float and _finite(_v) else _float(_v))"


def build_writer(cls: type[Any], fields: Sequence[FieldSpec],
                 enum_names: Mapping[str, Mapping[int, str]]) -> Writer:  # fmt: skip
    """The function writing ``JsonMapper.to_json(msg)`` as compact JSON text for
    messages of ``cls`` (``fields`` in ``to_json``'s order)."""
    namespace: dict[str, Any] = {"_int": _int, "_float": _float, "_ints": _ints,
                                 "_floats": _floats, "_text": _text,
                                 "_esc": encode_basestring_ascii,
                                 "_repr": int.__repr__, "_frepr": float.__repr__,
                                 "_finite": math.isfinite}  # fmt: skip
    parts = ['\'{"header":{"system_id":\'', _inline_int("msg.get_srcSystem()"),
             "',\"component_id\":'", _inline_int("msg.get_srcComponent()"),
             "',\"sequence\":'", _inline_int("msg.get_seq()"),
             "'},\"message\":{\"type\":'", "_esc(msg.get_type())"]  # fmt: skip
    for i, f in enumerate(fields):
        parts.append(repr("," + json.dumps(f.json_name) + ":"))
        value = f"msg.{f.name}"
        if f.wire_type == "char":
            parts.append(f"_text(getattr(msg, {'_' + f.name + '_raw'!r}, None), {value})")
        elif f.length:
            parts.append(f"_floats({value})" if f.wire_type in ("float", "double")
                         else f"_ints({value})")  # fmt: skip
        elif f.wire_type in ("float", "double"):
            parts.append(_inline_float(value))
        elif f.bitmask:
            parts.append(repr('{"bits":') + f" + _int({value}) + '}}'")
        elif f.enum is not None:
            names = {v: '{"type":' + encode_basestring_ascii(n) + "}"
                     for v, n in enum_names.get(f.enum, {}).items()}  # fmt: skip
            namespace[f"_names{i}"] = names
            parts.append(f"(_names{i}.get({value}) or _int({value}))")
        else:
            parts.append(_inline_int(value))
    parts.append("'}}'")
    source = "def write(msg):\n    return (" + "\n            + ".join(parts) + ")\n"
    exec(compile(source, f"<json_out {cls.__name__}>", "exec"), namespace)  # noqa: S102
    writer: Writer = namespace["write"]
    return writer
