"""The codec's own decoding gives pymavlink's message objects attribute for attribute, and
leaves everything unusual (bad CRC, unknown id, signing) to pymavlink's parser."""

from __future__ import annotations

import math
import random
from typing import Any

import pytest

from quadlink.mavlink.codec import MavlinkCodec, decode_whole_frames, mavlink2
from quadlink.mavlink.fastunpack import FrameUnpacker
from tests.unit.test_codec_fastpack import _everything_a_vehicle_sends

M = mavlink2


def _attributes(msg: Any) -> dict[str, Any]:
    """Every attribute, the header's as a dict, NaN as a string (NaN != NaN)."""
    out = {}
    for key, value in vars(msg).items():
        if key == "_header":
            value = vars(value)
        elif isinstance(value, float) and math.isnan(value):
            value = "nan"
        elif isinstance(value, list):
            value = ["nan" if isinstance(v, float) and math.isnan(v) else v for v in value]
        out[key] = value
    return out


def _pymavlink(frame: bytes) -> Any:
    return M.MAVLink(None).decode(bytearray(frame))


def _fast(unpacker: FrameUnpacker, frame: bytes) -> Any:
    """The unpacker's own object (the first call of a class returns pymavlink's)."""
    mav = M.MAVLink(None)
    unpacker.decode(mav, frame)
    return unpacker.decode(mav, frame)


@pytest.fixture
def unpacker() -> FrameUnpacker:
    u = FrameUnpacker(M)
    if not u.enabled:
        pytest.skip("pymavlink without fastcrc: the codec always uses decode")
    return u


def test_everything_a_vehicle_sends_decodes_as_pymavlink_does(unpacker: FrameUnpacker) -> None:
    codec = MavlinkCodec(1, 1)
    kinds = set()
    for msg in _everything_a_vehicle_sends():
        frame = codec.encode(msg)
        ours = _fast(unpacker, frame)
        assert ours is not None, msg.get_type()  # took the fast path
        assert _attributes(ours) == _attributes(_pymavlink(frame)), msg.get_type()
        kinds.add(msg.get_type())
    assert {"ATTITUDE", "LOCAL_POSITION_NED", "STATUSTEXT", "PARAM_VALUE", "HEARTBEAT",
            "ACTUATOR_OUTPUT_STATUS", "NAMED_VALUE_FLOAT", "SERVO_OUTPUT_RAW"} <= kinds  # fmt: skip


def test_what_clients_send_decodes_as_pymavlink_does_with_random_values(
    unpacker: FrameUnpacker,
) -> None:
    rng = random.Random(3)
    codec = MavlinkCodec(245, 191)
    for _ in range(200):
        f = [rng.choice([0.0, -0.0, rng.uniform(-1e3, 1e3), math.inf, math.nan]) for _ in range(8)]
        for msg in (
            M.MAVLink_set_attitude_target_message(rng.randrange(2**32), 1, 1, rng.randrange(256),
                                                  f[:4], *f[4:8]),
            M.MAVLink_command_long_message(1, 1, rng.randrange(65536), rng.randrange(256),
                                           *f[:7]),
            M.MAVLink_param_request_read_message(1, 1, rng.choice([b"QL_LOCKSTEP_US", b"A"]),
                                                 rng.randrange(-1, 100)),
            M.MAVLink_timesync_message(rng.randrange(-2**63, 2**63), rng.randrange(2**63)),
        ):  # fmt: skip
            frame = codec.encode(msg)
            ours = _fast(unpacker, frame)
            assert ours is not None, msg.get_type()
            assert _attributes(ours) == _attributes(_pymavlink(frame)), msg.get_type()


def test_a_truncated_payload_is_zero_filled_as_pymavlink_does(unpacker: FrameUnpacker) -> None:
    # MAVLink 2 trims trailing zero bytes: an all-zero ATTITUDE is one payload byte.
    frame = MavlinkCodec(1, 1).encode(M.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 0))
    assert frame[1] == 1
    ours = _fast(unpacker, frame)
    assert ours is not None and _attributes(ours) == _attributes(_pymavlink(frame))


def test_a_bad_crc_or_an_unknown_id_is_left_to_pymavlink(unpacker: FrameUnpacker) -> None:
    mav = M.MAVLink(None)
    frame = bytearray(MavlinkCodec(1, 1).encode(M.MAVLink_attitude_message(5, 1, 2, 3, 4, 5, 6)))
    unpacker.decode(mav, bytes(frame))  # the class is checked and kept
    frame[-1] ^= 0xFF
    assert unpacker.decode(mav, bytes(frame)) is None
    assert decode_whole_frames(mav, bytes(frame), unpacker) is None  # the full parser's case
    unknown = bytearray(frame)
    unknown[7:10] = (0xFF, 0xFF, 0x00)  # id 65535: not in common.xml
    assert unpacker.decode(mav, bytes(unknown)) is None


def test_a_packed_datagram_decodes_to_the_same_messages_either_way(
    unpacker: FrameUnpacker,
) -> None:
    codec = MavlinkCodec(1, 1)
    frames = [codec.encode(m) for m in _everything_a_vehicle_sends()[:60]]
    datagram = b"".join(frames)
    slow = decode_whole_frames(M.MAVLink(None), datagram)
    fast = decode_whole_frames(M.MAVLink(None), datagram, unpacker)
    assert slow is not None and fast is not None and len(slow) == len(fast) == 60
    assert [_attributes(a) for a in slow] == [_attributes(b) for b in fast]
