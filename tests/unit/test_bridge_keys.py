"""The bridge's pure parts: key space, JSON mapping of every common message, Zenoh settings."""

from __future__ import annotations

import json
import math
import random
import struct

import pytest

from quadlink.bridge.config import ZenohOptions, options_from_query, zenoh_settings
from quadlink.bridge.keys import (
    Header,
    JsonMapper,
    KeySpace,
    PayloadError,
    decoded_samples,
    encode_frame,
)
from quadlink.bridge.vehicles import VehicleTracker
from quadlink.mavlink.codec import mavlink2 as M

_INT_BITS = {"int8_t": (True, 8), "uint8_t": (False, 8), "int16_t": (True, 16),
             "uint16_t": (False, 16), "int32_t": (True, 32), "uint32_t": (False, 32),
             "int64_t": (True, 64), "uint64_t": (False, 64)}  # fmt: skip


@pytest.fixture(scope="module")
def mapper() -> JsonMapper:
    return JsonMapper()


def _value(rng: random.Random, wire: str) -> float | int:
    if wire == "float":
        return float(struct.unpack("<f", struct.pack("<f", rng.uniform(-1e3, 1e3)))[0])
    if wire == "double":
        return rng.uniform(-1e6, 1e6)
    signed, bits = _INT_BITS[wire]
    return rng.randint(-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if signed else rng.getrandbits(bits)


def _random_message(cls: type, rng: random.Random):  # noqa: ANN202
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = []
    for name, wire in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths[name]
        if wire == "char":
            k = rng.randint(0, max(n, 1))
            args.append(bytes(rng.choice(b"abcXYZ_09 ") for _ in range(k)))
        elif n:
            args.append([_value(rng, wire) for _ in range(n)])
        else:
            args.append(_value(rng, wire))
    return cls(*args)


def test_every_common_message_round_trips_through_json_byte_for_byte(mapper: JsonMapper) -> None:
    rng = random.Random(6)
    mav = M.MAVLink(None, srcSystem=7, srcComponent=42)
    names = []
    for cls in M.mavlink_map.values():
        original = _random_message(cls, rng)
        frame = original.pack(mav)
        (decoded,) = M.MAVLink(None).parse_buffer(frame)
        text = mapper.dumps(decoded)
        doc = json.loads(text)  # strict JSON (no NaN literals) that any parser accepts
        assert doc["header"] == {"system_id": 7, "component_id": 42, "sequence": decoded.get_seq()}
        assert doc["message"]["type"] == cls.msgname
        header, rebuilt = mapper.loads(text)
        assert header == Header(7, 42, decoded.get_seq())
        again = encode_frame(rebuilt, header.system_id, header.component_id, header.sequence)
        assert again == frame, cls.msgname
        names.append(cls.msgname)
    assert len(names) == len(M.mavlink_map) > 200


def test_heartbeat_uses_mavlink_server_enum_and_bitmask_objects(mapper: JsonMapper) -> None:
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0x81, 7,
                                     M.MAV_STATE_ACTIVE, 3)  # fmt: skip
    body = mapper.to_json(hb)["message"]
    assert body == {"type": "HEARTBEAT", "mavtype": {"type": "MAV_TYPE_QUADROTOR"},
                    "autopilot": {"type": "MAV_AUTOPILOT_PX4"}, "base_mode": {"bits": 0x81},
                    "custom_mode": 7, "system_status": {"type": "MAV_STATE_ACTIVE"},
                    "mavlink_version": 3}  # fmt: skip


def test_in_accepts_plain_numbers_objects_and_names_alike(mapper: JsonMapper) -> None:
    forms = [
        {"mavtype": 2, "autopilot": 12, "base_mode": 129, "system_status": 4},
        {
            "mavtype": {"type": "MAV_TYPE_QUADROTOR"},
            "autopilot": {"type": "MAV_AUTOPILOT_PX4"},
            "base_mode": {"bits": 129},
            "system_status": {"type": "MAV_STATE_ACTIVE"},
        },
        {
            "mavtype": "MAV_TYPE_QUADROTOR",
            "autopilot": "MAV_AUTOPILOT_PX4",
            "base_mode": 129.0,
            "system_status": "MAV_STATE_ACTIVE",
        },
    ]
    frames = set()
    for fields in forms:
        header, msg = mapper.from_json({"message": {"type": "HEARTBEAT", **fields}})
        assert header is None
        assert (msg.type, msg.autopilot, msg.base_mode, msg.system_status) == (2, 12, 129, 4)
        frames.add(encode_frame(msg, 255, 190, 0))
    assert len(frames) == 1


def test_nan_goes_out_as_null_and_null_comes_back_as_nan(mapper: JsonMapper) -> None:
    cmd = M.MAVLink_command_long_message(1, 1, 400, 0, 1.0, math.nan, math.inf, -math.inf,
                                         math.nan, math.nan, math.nan)  # fmt: skip
    text = mapper.dumps(cmd)
    assert b"NaN" not in text and b"Infinity" not in text
    body = json.loads(text)["message"]
    assert body["param1"] == 1.0 and body["param2"] is None and body["param3"] is None
    _, back = mapper.loads(text)
    assert back.param1 == 1.0 and math.isnan(back.param2) and math.isnan(back.param7)
    _, named = mapper.from_json({"message": {"type": "COMMAND_LONG", "param1": "Infinity",
                                             "param2": "-inf", "param3": "NaN"}})  # fmt: skip
    assert named.param1 == math.inf and named.param2 == -math.inf and math.isnan(named.param3)


def test_char_arrays_are_strings_and_byte_lists_are_accepted(mapper: JsonMapper) -> None:
    st = M.MAVLink_statustext_message(6, "héllo ✈".encode(), 0, 0)
    body = mapper.to_json(st)["message"]
    assert body["text"] == "héllo ✈"
    _, back = mapper.from_json({"message": body})
    assert back._text_raw == "héllo ✈".encode()
    _, from_list = mapper.from_json({"message": {"type": "STATUSTEXT", "text": [104, 105]}})
    assert from_list._text_raw == b"hi"
    bad = M.MAVLink_statustext_message(6, b"ok\xff", 0, 0)
    assert mapper.to_json(bad)["message"]["text"] == "ok\ufffd"  # JSON is lossy; raw is not
    ftp = M.MAVLink_file_transfer_protocol_message(0, 1, 1, list(range(251)))
    assert mapper.to_json(ftp)["message"]["payload"] == list(range(251))
    _, short = mapper.from_json({"message": {"type": "FILE_TRANSFER_PROTOCOL", "payload": [9]}})
    assert short.payload == [9] + [0] * 250


def test_param_id_fits_sixteen_bytes_exactly(mapper: JsonMapper) -> None:
    _, ok = mapper.from_json({"message": {"type": "PARAM_SET", "param_id": "A" * 16}})
    assert ok._param_id_raw == b"A" * 16
    with pytest.raises(PayloadError, match=r"char\[16\]"):
        mapper.from_json({"message": {"type": "PARAM_SET", "param_id": "A" * 17}})


@pytest.mark.parametrize(
    ("payload", "match"),
    [
        (b"{not json", "not JSON"),
        (b"[1, 2]", "JSON object"),
        (b'{"header": {}}', "missing 'message'"),
        (b'{"message": {"mavtype": 2}}', "'type'"),
        (b'{"message": {"type": "NO_SUCH"}}', "unknown message type"),
        (b'{"message": {"type": "HEARTBEAT", "colour": 1}}', "unknown field"),
        (b'{"message": {"type": "HEARTBEAT", "custom_mode": -1}}', "outside uint32_t"),
        (b'{"message": {"type": "HEARTBEAT", "custom_mode": 1.5}}', "expected an integer"),
        (b'{"message": {"type": "HEARTBEAT", "custom_mode": true}}', "expected an integer"),
        (b'{"message": {"type": "HEARTBEAT", "mavtype": "MAV_NOPE"}}', "unknown enum name"),
        (b'{"message": {"type": "ATTITUDE", "roll": "fast"}}', "expected a number"),
        (b'{"message": {"type": "ATTITUDE_TARGET", "q": [1, 2, 3, 4, 5]}}', "at most 4"),
        (
            b'{"header": {"system_id": 300, "component_id": 1}, "message": {"type": "HEARTBEAT"}}',
            "out of range",
        ),
        (b'{"header": 3, "message": {"type": "HEARTBEAT"}}', "'header' must be"),
        (b"\xff\xfe", "not JSON"),
    ],
)
def test_bad_json_is_one_line_payload_error(mapper: JsonMapper, payload: bytes, match: str) -> None:
    with pytest.raises(PayloadError, match=match) as info:
        mapper.loads(payload)
    assert "\n" not in str(info.value)


def test_key_space_follows_mavlink_server_layout(mapper: JsonMapper) -> None:
    keys = KeySpace("/site/a/")
    assert (keys.out, keys.inbound, keys.raw_out, keys.raw_in) == (
        "site/a/out", "site/a/in", "site/a/raw/out", "site/a/raw/in")  # fmt: skip
    assert keys.alive(3) == "site/a/3/alive" and keys.all_alive == "site/a/*/alive"
    assert keys.system_of_alive("site/a/3/alive") == 3
    assert keys.system_of_alive("site/b/3/alive") is None
    assert keys.system_of_alive("site/a/3/1/HEARTBEAT") is None
    att = M.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0, 0, 0)
    (frame,) = M.MAVLink(None).parse_buffer(att.pack(M.MAVLink(None, 2, 1)))
    (k1, p1), (k2, p2) = decoded_samples(keys, mapper, frame)
    assert (k1, k2) == ("site/a/out", "site/a/2/1/ATTITUDE") and p1 == p2
    for bad in ("", "/", "a/*", "a/$b", "a?b", "a//b", "a#"):
        with pytest.raises(ValueError, match="bad key prefix"):
            KeySpace(bad)


def test_zenoh_settings_default_to_a_loopback_peer_without_multicast() -> None:
    settings = dict(zenoh_settings(ZenohOptions(listen=("tcp/127.0.0.1:7447",))))
    assert json.loads(settings["mode"]) == "peer"
    assert json.loads(settings["listen/endpoints"]) == ["tcp/127.0.0.1:7447"]
    assert json.loads(settings["scouting/multicast/enabled"]) is False
    client = dict(zenoh_settings(ZenohOptions(mode="client", connect=("tcp/10.0.0.2:7447",))))
    assert json.loads(client["connect/endpoints"]) == ["tcp/10.0.0.2:7447"]
    assert json.loads(client["listen/endpoints"]) == []  # a client link never opens a port


def test_zenoh_options_from_a_connection_string_query() -> None:
    opts = options_from_query("connect=tcp/127.0.0.1:7447&connect=tcp/h:1&mode=client")
    assert opts.connect == ("tcp/127.0.0.1:7447", "tcp/h:1") and opts.mode == "client"
    assert options_from_query("") == ZenohOptions(connect=("tcp/127.0.0.1:7447",))
    for bad, match in (("mode=router", "mode"), ("colour=red", "unknown"), ("connect=", "empty"),
                       ("connect=udp127", "endpoint")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            options_from_query(bad)


def _hb(sysid: int, kind: int = M.MAV_TYPE_QUADROTOR, autopilot: int = M.MAV_AUTOPILOT_PX4):  # noqa: ANN202
    msg = M.MAVLink_heartbeat_message(kind, autopilot, 0, 0, 0, 3)
    (out,) = M.MAVLink(None).parse_buffer(msg.pack(M.MAVLink(None, sysid, 1)))
    return out


def test_vehicle_tracker_declares_on_first_heartbeat_and_expires_after_silence() -> None:
    t = VehicleTracker(timeout_s=3.0)
    assert t.observe(_hb(1), now=0.0) == 1
    assert t.observe(_hb(1), now=1.0) is None  # already alive
    assert t.observe(_hb(255, M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID), now=1.0) is None
    assert t.observe(_hb(9, M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID), 1.0) is None
    assert t.observe(_hb(2), now=2.0) == 2
    assert t.expired(now=3.9) == []
    assert t.expired(now=4.1) == [1]
    assert t.alive == (2,)
    assert t.observe(_hb(1), now=4.2) == 1  # back: declared again
