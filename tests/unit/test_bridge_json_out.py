"""The bridge's per-class JSON writers give exactly what the ``json`` module writes.

The reference is Python's own ``json.JSONEncoder`` (compact separators, strict: no NaN
literals) on ``JsonMapper.to_json``'s dict, for every message class of the dialect, with
random field values sent through a MAVLink 2 frame and decoded as the bridge decodes
them (so the values are what pymavlink gives on the uplink): byte for byte.
"""

from __future__ import annotations

import json
import math
import random
from typing import Any

import numpy as np
import pytest

from quadlink.bridge.json_out import Unwritable, build_writer
from quadlink.bridge.keys import JsonMapper
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.dialect import mavlink2

_REFERENCE = json.JSONEncoder(separators=(",", ":"), allow_nan=False)
_INT_BITS = {"int8_t": (8, True), "uint8_t": (8, False), "int16_t": (16, True),
             "uint16_t": (16, False), "int32_t": (32, True), "uint32_t": (32, False),
             "int64_t": (64, True), "uint64_t": (64, False)}  # fmt: skip
_TEXT = "ok \"quoted\" back\\slash tab\t é ü"


def _value(rng: random.Random, wire: str) -> Any:
    if wire in ("float", "double"):
        return rng.choice([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-30,
                           rng.uniform(-1e6, 1e6), rng.uniform(-1, 1)])  # fmt: skip
    bits, signed = _INT_BITS[wire]
    low, high = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if signed else (0, 2**bits - 1)
    return rng.choice([low, high, 0, 1, rng.randint(low, high)])


def _random_message(rng: random.Random, cls: type[Any]) -> Any:
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = []
    for name, wire in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        length = lengths[name]
        if wire == "char":
            size = max(length, 1)
            text = _TEXT.encode()[: rng.randint(0, size)]
            args.append(text.decode("utf-8", "ignore").encode())
        elif length:
            args.append([_value(rng, wire) for _ in range(length)])
        else:
            args.append(_value(rng, wire))
    return cls(*args)


def _wire_decoded(msg: Any) -> Any:
    (decoded,) = MavlinkCodec(255, 190).decode(MavlinkCodec(7, 42).encode(msg))
    return decoded


def test_every_class_writes_what_json_writes() -> None:
    mapper = JsonMapper()
    rng = random.Random(20261217)
    classes = list(mavlink2.mavlink_map.values())
    assert len(classes) > 200  # the common dialect
    for cls in classes:
        writer = build_writer(cls, mapper._fields[cls], mapper._enum_names)
        for _ in range(3):
            msg = _wire_decoded(_random_message(rng, cls))
            expected = _REFERENCE.encode(mapper.to_json(msg)).encode()
            assert writer(msg).encode() == expected, cls.msgname  # never declines these
            assert mapper.dumps(msg) == expected, cls.msgname
            json.loads(expected)  # strict JSON


def test_enum_values_without_a_name_and_bitmasks() -> None:
    mapper = JsonMapper()
    msg = _wire_decoded(mavlink2.MAVLink_heartbeat_message(250, 12, 81, 0, 4, 3))
    doc = json.loads(mapper.dumps(msg))["message"]
    assert doc["mavtype"] == 250  # no MAV_TYPE is 250: the number itself
    assert doc["autopilot"] == {"type": "MAV_AUTOPILOT_PX4"}  # 12 in common.xml
    assert doc["base_mode"] == {"bits": 81}
    assert mapper.dumps(msg) == _REFERENCE.encode(mapper.to_json(msg)).encode()


def test_values_json_would_write_differently_take_the_general_path() -> None:
    """A message built by hand with a bool or a numpy float in a float field: the writer
    declines (``json`` writes ``true``; numpy's repr is not ``float.__repr__``), and
    ``dumps`` is still ``json``'s text."""
    mapper = JsonMapper()
    cls = mavlink2.MAVLink_attitude_message
    writer = build_writer(cls, mapper._fields[cls], mapper._enum_names)
    for odd in (True, np.float64(2.0)):
        msg = cls(1, odd, 0.0, 0.0, 0.0, 0.0, 0.0)
        with pytest.raises(Unwritable):
            writer(msg)
        assert mapper.dumps(msg) == _REFERENCE.encode(mapper.to_json(msg)).encode()
