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

from quadlink.mavlink.fastunpack import wire_slices

Writer = Callable[[Any], str]
ValuesWriter = Callable[[tuple[Any, ...], int, int, int], str]
"""``write(values, system_id, component_id, sequence)``: ``build_values_writer``."""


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


def _namespace() -> dict[str, Any]:
    return {"_int": _int, "_float": _float, "_ints": _ints, "_floats": _floats,
            "_text": _text, "_esc": encode_basestring_ascii, "_repr": int.__repr__,
            "_frepr": float.__repr__, "_finite": math.isfinite}  # fmt: skip


def _enum_json(enum_names: Mapping[str, Mapping[int, str]], enum: str) -> dict[int, str]:
    """Each named value of ``enum`` as its JSON text, ``{"type":"NAME"}``."""
    return {n: '{"type":' + encode_basestring_ascii(name) + "}"
            for n, name in enum_names.get(enum, {}).items()}  # fmt: skip


def _body_parts(fields: Sequence[FieldSpec], enum_names: Mapping[str, Mapping[int, str]],
                value: Callable[[int, FieldSpec], str], text: Callable[[int, FieldSpec], str],
                namespace: dict[str, Any]) -> list[str]:  # fmt: skip
    """The expressions writing ``,"name":value`` for every field, after the type: one
    formatting per field kind, shared by both writers (``value``/``text``: the source of
    field ``i``'s value, and of a char field's text)."""
    parts = []
    for i, f in enumerate(fields):
        parts.append(repr("," + json.dumps(f.json_name) + ":"))
        v = value(i, f)
        if f.wire_type == "char":
            parts.append(text(i, f))
        elif f.length:
            parts.append(f"_floats({v})" if f.wire_type in ("float", "double")
                         else f"_ints({v})")  # fmt: skip
        elif f.wire_type in ("float", "double"):
            parts.append(_inline_float(v))
        elif f.bitmask:
            parts.append(repr('{"bits":') + f" + _int({v}) + '}}'")
        elif f.enum is not None:
            namespace[f"_names{i}"] = _enum_json(enum_names, f.enum)
            parts.append(f"(_names{i}.get({v}) or _int({v}))")
        else:
            parts.append(_inline_int(v))
    parts.append("'}}'")
    return parts


def _compile(signature: str, parts: list[str], namespace: dict[str, Any], name: str) -> Any:
    source = f"def write({signature}):\n    return (" + "\n            + ".join(parts) + ")\n"
    exec(compile(source, f"<json_out {name}>", "exec"), namespace)  # noqa: S102
    return namespace["write"]


def build_writer(cls: type[Any], fields: Sequence[FieldSpec],
                 enum_names: Mapping[str, Mapping[int, str]]) -> Writer:  # fmt: skip
    """The function writing ``JsonMapper.to_json(msg)`` as compact JSON text for
    messages of ``cls`` (``fields`` in ``to_json``'s order)."""
    namespace = _namespace()
    parts = ['\'{"header":{"system_id":\'', _inline_int("msg.get_srcSystem()"),
             "',\"component_id\":'", _inline_int("msg.get_srcComponent()"),
             "',\"sequence\":'", _inline_int("msg.get_seq()"),
             "'},\"message\":{\"type\":'", "_esc(msg.get_type())"]  # fmt: skip
    parts += _body_parts(
        fields, enum_names, lambda i, f: f"msg.{f.name}",
        lambda i, f: f"_text(getattr(msg, {'_' + f.name + '_raw'!r}, None), msg.{f.name})",
        namespace)  # fmt: skip
    writer: Writer = _compile("msg", parts, namespace, cls.__name__)
    return writer


def _fast_floats(values: tuple[float, ...]) -> str:
    return ",".join([float.__repr__(v) if math.isfinite(v) else "null" for v in values])


def _fast_ints(values: tuple[int, ...]) -> str:
    return ",".join(map(int.__repr__, values))


def build_values_writer(
    cls: type[Any], fields: Sequence[FieldSpec], enum_names: Mapping[str, Mapping[int, str]]
) -> ValuesWriter | None:
    """``build_writer`` for a frame's unpacked values with no message object: the
    function ``write(t, system_id, component_id, sequence)`` whose text is ``build_writer``'s
    for the message pymavlink decodes from the same frame (``t``: ``cls.unpacker``'s
    tuple, in wire order; ``fastunpack.wire_slices`` says where each field is).

    The values come from ``struct``, so their types are known (``int`` for integer
    codes, ``float`` for ``f``/``d``, ``bytes`` for ``s``) and nothing is tested per
    value but finiteness: the whole text is one f-string. A char field is its bytes up
    to the first NUL, as the message's ``_<name>_raw`` copy reads. None for a class
    whose layout it does not know (``fields`` not the constructor's, bytes outside char
    fields)."""
    slices = wire_slices(cls)
    if [f.name for f in fields] != list(cls.fieldnames) or len(slices) != len(fields):
        return None
    namespace: dict[str, Any] = {"_text": _text, "_frepr": float.__repr__,
                                 "_finite": math.isfinite, "_floats": _fast_floats,
                                 "_ints": _fast_ints, "_null": "null"}  # fmt: skip
    text = ['{{"header":{{"system_id":{s},"component_id":{c},"sequence":{q}}},'
            '"message":{{"type":' + encode_basestring_ascii(cls.msgname)]  # fmt: skip
    for i, ((tip, count, is_text), f) in enumerate(zip(slices, fields, strict=True)):
        if is_text != (f.wire_type == "char"):
            return None
        text.append(("," + json.dumps(f.json_name) + ":").replace("{", "{{").replace("}", "}}"))
        v = f"t[{tip}]"
        if is_text:
            text.append(f"{{_text({v}, None)}}")
        elif f.length:
            kind = "_floats" if f.wire_type in ("float", "double") else "_ints"
            text.append(f"[{{{kind}(t[{tip}:{tip + count}])}}]")
        elif f.wire_type in ("float", "double"):
            text.append(f"{{_frepr({v}) if _finite({v}) else _null}}")
        elif f.bitmask:
            text.append(f'{{{{"bits":{{{v}}}}}}}')
        elif f.enum is not None:
            namespace[f"_names{i}"] = _enum_json(enum_names, f.enum)
            text.append(f"{{_names{i}.get({v}) or {v}}}")
        else:
            text.append(f"{{{v}}}")
    text.append("}}}}")
    source = f"def write(t, s, c, q):\n    return f{''.join(text)!r}\n"
    exec(compile(source, f"<json_out {cls.__name__} values>", "exec"), namespace)  # noqa: S102
    writer: ValuesWriter = namespace["write"]
    return writer
