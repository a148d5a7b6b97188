"""Frames packed straight from field values (fastpack.PayloadPacker.frame: the offboard
program's setpoint) are pymavlink's frames byte for byte; values pymavlink refuses are
left to pymavlink."""

from __future__ import annotations

import math
import random
import struct

import pytest

from quadlink.mavlink.dialect import mavlink2
from quadlink.mavlink.fastpack import PayloadPacker

M = mavlink2


def _reference(cls: type[M.MAVLink_message], values: tuple, seq: int) -> bytes:
    mav = M.MAVLink(None, srcSystem=245, srcComponent=191)
    mav.seq = seq
    return bytes(cls(*values).pack(mav))


def _float32(rng: random.Random) -> float:
    """A value that survives float32 (the wire type) with zeros and specials mixed in:
    zero bytes at the payload's end are what MAVLink 2 trims."""
    pick = rng.random()
    if pick < 0.2:
        return 0.0
    if pick < 0.25:
        return rng.choice([math.nan, math.inf, -math.inf, -0.0])
    return struct.unpack("<f", struct.pack("<f", rng.uniform(-1e3, 1e3)))[0]


def test_set_attitude_target_frames_as_pymavlink_does_with_random_values() -> None:
    rng = random.Random(17)
    packer = PayloadPacker()
    mav = M.MAVLink(None, srcSystem=245, srcComponent=191)
    cls = M.MAVLink_set_attitude_target_message
    for i in range(2000):
        mav.seq = i % 256
        values = (rng.randrange(1 << 32), rng.randrange(256), rng.randrange(256),
                  rng.randrange(256), [_float32(rng) for _ in range(4)], _float32(rng),
                  _float32(rng), _float32(rng), _float32(rng))  # fmt: skip
        assert packer.frame(cls, values, mav) == _reference(cls, values, i % 256), values
    assert packer._checked[cls] is not None  # the fast plan, not pymavlink's path


def test_all_zero_fields_leave_one_payload_byte_as_the_spec_says() -> None:
    # MAVLink 2 truncates trailing zeros but keeps one byte (mavlink-devguide, "Payload
    # truncation"): 12 + 1 bytes for a frame of zeros.
    packer = PayloadPacker()
    mav = M.MAVLink(None, srcSystem=245, srcComponent=191)
    values = (0, 0, 0, 0, [0.0] * 4, 0.0, 0.0, 0.0, 0.0)
    frame = packer.frame(M.MAVLink_set_attitude_target_message, values, mav)
    assert frame is not None and len(frame) == 13 and frame[1] == 1
    assert frame == _reference(M.MAVLink_set_attitude_target_message, values, 0)


def test_other_client_messages_frame_as_pymavlink_does() -> None:
    packer = PayloadPacker()
    mav = M.MAVLink(None, srcSystem=245, srcComponent=191)
    cases = [
        (M.MAVLink_heartbeat_message, (M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID,
                                       0, 0, M.MAV_STATE_ACTIVE, 3)),
        (M.MAVLink_command_long_message, (1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1.0, 6.0,
                                          *[math.nan] * 5)),
        (M.MAVLink_timesync_message, (0, 123456789012345)),
        (M.MAVLink_set_position_target_local_ned_message, (7, 1, 1, 1, 0xFF8, 1.0, 2.0,
                                                           -3.0, *[0.0] * 8)),
    ]  # fmt: skip
    for cls, values in cases:
        assert packer.frame(cls, values, mav) == _reference(cls, values, 0), cls.__name__


def test_a_class_with_text_frames_as_pymavlink_does_or_is_left_to_it() -> None:
    packer = PayloadPacker()
    mav = M.MAVLink(None, srcSystem=245, srcComponent=191)
    for cls, values in ((M.MAVLink_statustext_message, (6, b"hello")),
                        (M.MAVLink_param_request_read_message, (1, 1, b"X", -1))):  # fmt: skip
        frame = packer.frame(cls, values, mav)
        assert frame is None or frame == _reference(cls, values, 0), cls.__name__


def test_a_value_pymavlink_refuses_is_left_to_pymavlink() -> None:
    packer = PayloadPacker()
    mav = M.MAVLink(None, srcSystem=245, srcComponent=191)
    cls = M.MAVLink_set_attitude_target_message
    bad = (1, 1, 1, 300, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5)  # type_mask > uint8
    assert packer.frame(cls, bad, mav) is None
    with pytest.raises(struct.error):
        cls(*bad).pack(mav)  # pymavlink's own error, for the caller to see
    good = (1, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5)
    assert packer.frame(cls, good, mav) == _reference(cls, good, 0)
