"""The bridge's fast uplink writes, from a frame's values alone, the JSON the general path
writes for the message pymavlink decodes from the same frame, byte for byte.

The reference is Python's own ``json.JSONEncoder`` on ``JsonMapper.to_json`` of the
message decoded the general way (``MavlinkCodec.decode``: pymavlink's objects), for every
message class of the dialect, with random field values (NaN, infinities, signed zero,
integer extremes, quoted and non-ASCII text, arrays) sent through MAVLink 2 frames that
trim their payload's trailing zeros, as every MAVLink 2 sender does.
"""

from __future__ import annotations

import json
import random
from typing import Any

from test_bridge_json_out import _random_message

from quadlink.bridge.frame_json import OBJECT_IDS, FrameJson
from quadlink.bridge.json_out import build_values_writer
from quadlink.bridge.keys import JsonMapper
from quadlink.mavlink.codec import MavlinkCodec, SingleFrameFields
from quadlink.mavlink.dialect import mavlink2
from quadlink.mavlink.fastunpack import wire_slices

_REFERENCE = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


def _general(frame: bytes) -> Any:
    (msg,) = MavlinkCodec(255, 190).decode(frame)
    return msg


def _item(frame: bytes) -> tuple[int, int, int, int, tuple[Any, ...]]:
    """The ``FrameValues`` the link makes of a one-frame datagram."""
    cls = mavlink2.mavlink_map[frame[7] | frame[8] << 8 | frame[9] << 16]
    found = SingleFrameFields(cls).values(frame)
    assert found is not None
    return (cls.id, found[0], found[1], frame[4], found[2])


def test_every_class_writes_from_values_what_json_writes_for_the_decoded_message() -> None:
    mapper, rng = JsonMapper(), random.Random(20261217)
    fast = FrameJson(mapper)
    sender = MavlinkCodec(7, 42)
    trimmed = 0
    classes = [c for c in mavlink2.mavlink_map.values() if c.id not in OBJECT_IDS]
    assert len(classes) > 200  # the common dialect
    for cls in classes:
        for k in range(4):
            frame = sender.encode(_random_message(rng, cls))
            trimmed += frame[1] < cls.unpacker.size
            msg = _general(frame)
            expected = _REFERENCE.encode(mapper.to_json(msg)).encode()
            if k == 0:
                assert cls.id not in fast.fields  # not before one frame was checked
                fast.learn(msg)
                assert cls.id in fast.fields, cls.msgname
            assert fast.dumps(_item(frame)) == expected, cls.msgname
    assert trimmed > 100  # zero-trimmed payloads were among them


def test_text_with_bytes_after_the_first_nul_and_invalid_utf8() -> None:
    """A char field is cut at its first NUL and decoded with replacement, as the general
    path reads it; what follows the NUL never shows."""
    mapper = JsonMapper()
    fast = FrameJson(mapper)
    cls = mavlink2.MAVLink_statustext_message
    sender = MavlinkCodec(1, 1)
    for text in (b"abc\0hidden", b"\xff\xfe bad utf8", b"", b"x" * 50, b'"quote" \\'):
        frame = sender.encode(cls(6, text, 0, 0))
        msg = _general(frame)
        fast.learn(msg)
        expected = _REFERENCE.encode(mapper.to_json(msg)).encode()
        assert fast.dumps(_item(frame)) == expected
        assert b"hidden" not in expected
    assert json.loads(fast.dumps(_item(sender.encode(cls(6, b"ab\0c", 0, 0)))))[
        "message"]["text"] == "ab"  # fmt: skip


def test_ids_the_tracker_reads_and_frames_that_prove_nothing_decide_nothing() -> None:
    mapper = JsonMapper()
    fast = FrameJson(mapper)
    heartbeat = MavlinkCodec(1, 1).encode(mavlink2.MAVLink_heartbeat_message(2, 12, 81, 0, 4, 3))
    fast.learn(_general(heartbeat))
    assert mavlink2.MAVLINK_MSG_ID_HEARTBEAT not in fast.fields  # the tracker needs objects

    v1 = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    attitude = mavlink2.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    frame_v1 = attitude.pack(v1, force_mavlink1=True)
    assert frame_v1[0] == mavlink2.PROTOCOL_MARKER_V1
    msg_v1 = mavlink2.MAVLink(None).parse_buffer(frame_v1)[0]
    fast.learn(msg_v1)
    assert attitude.id not in fast.fields  # a MAVLink 1 frame is no proof for MAVLink 2
    fast.learn(mavlink2.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0))
    assert attitude.id not in fast.fields  # built by hand: no frame at all
    fast.learn(_general(MavlinkCodec(1, 1).encode(attitude)))
    assert attitude.id in fast.fields  # the first MAVLink 2 frame decides


def test_an_id_whose_text_differs_stays_on_the_general_path() -> None:
    """If the values writer and the general path ever disagree on a frame, the id never
    takes the fast path (here the general path is made to write something else)."""

    class Other(JsonMapper):
        def dumps(self, msg: Any) -> bytes:
            return super().dumps(msg) + b" "

    fast = FrameJson(Other())
    frame = MavlinkCodec(1, 1).encode(mavlink2.MAVLink_timesync_message(5, 6))
    fast.learn(_general(frame))
    fast.learn(_general(frame))
    assert fast.fields == {} and fast.writers == {}


def test_the_values_writer_refuses_fields_that_are_not_the_constructors() -> None:
    mapper = JsonMapper()
    cls = mavlink2.MAVLink_attitude_message
    fields = mapper.field_specs(cls)
    assert fields is not None
    assert build_values_writer(cls, fields[::-1], mapper.enum_names) is None
    assert build_values_writer(cls, fields, mapper.enum_names) is not None


def test_wire_slices_find_every_field_pymavlink_decodes() -> None:
    """``fastunpack.wire_slices`` against pymavlink's own decode: each field's items in the
    unpacked tuple are the message's value (text: its bytes before the first NUL)."""
    rng = random.Random(17)
    sender = MavlinkCodec(3, 4)
    for cls in mavlink2.mavlink_map.values():
        frame = sender.encode(_random_message(rng, cls))
        msg = mavlink2.MAVLink(None).decode(bytearray(frame))
        payload = frame[10:-2]
        values = cls.unpacker.unpack(payload + bytes(cls.unpacker.size - len(payload)))
        for name, (tip, count, text) in zip(cls.fieldnames, wire_slices(cls), strict=True):
            got = getattr(msg, name)
            if text:
                assert values[tip].split(b"\0", 1)[0] == msg.__dict__[f"_{name}_raw"].split(
                    b"\0", 1)[0], (cls.msgname, name)  # fmt: skip
            elif count > 1 or isinstance(got, list):
                assert list(values[tip : tip + count]) == got or all(
                    a == b or a != a for a, b in zip(values[tip : tip + count], got, strict=True)
                ), (cls.msgname, name)  # NaN equals NaN
            else:
                assert values[tip] == got or (values[tip] != values[tip] and got != got), name
