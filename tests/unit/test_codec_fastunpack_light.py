"""Light telemetry tuples (``FrameUnpacker.decode_frames(..., light=ids)``) hold what
pymavlink's own decode of the same frame holds, trimmed payloads and all; a frame with a
bad CRC is never turned into one."""

from __future__ import annotations

import math

from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mavlink.fastunpack import FrameUnpacker

LIGHT = frozenset({M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED})


class _Sink:
    def write(self, data: bytes) -> None:
        pass


def _frames(*messages: object, sysid: int = 7, compid: int = 1) -> bytes:
    mav = M.MAVLink(_Sink(), srcSystem=sysid, srcComponent=compid)
    return b"".join(bytes(m.pack(mav)) for m in messages)  # type: ignore[attr-defined]


def _reference(data: bytes) -> list[object]:
    parser = M.MAVLink(_Sink(), srcSystem=245, srcComponent=191)
    return parser.parse_buffer(data) or []


def test_light_tuples_hold_what_pymavlink_decodes() -> None:
    # Zeros at the end: MAVLink 2 trims them off the payload, so the frames are shorter.
    data = _frames(
        M.MAVLink_attitude_message(1234, 0.1, -0.2, 3.0, 0.0, 0.0, 0.0),
        M.MAVLink_local_position_ned_message(1234, 1.5, -2.25, -3.0, 0.5, 0.0, 0.0),
        M.MAVLink_heartbeat_message(2, 12, 129, 393216, 4, 3),
        M.MAVLink_attitude_message(1238, math.nan, -0.0, 1e-30, 1.0, 2.0, 3.0),
    )
    assert len(data) < 3 * 40 + 21  # trimmed
    mav = M.MAVLink(_Sink(), srcSystem=245, srcComponent=191)
    unpacker = FrameUnpacker(M)
    for _ in range(2):  # the first use checks the class, the second takes the plan
        ours = unpacker.decode_frames(mav, data, None, LIGHT)
        assert ours is not None
        reference = _reference(data)
        assert [m.get_type() for m in ours] == [m.get_type() for m in reference]
        for light, full in zip(ours, reference, strict=True):
            assert light.get_srcSystem() == 7 and light.get_srcComponent() == 1
            assert light.get_msgId() == full.get_msgId()
            if full.get_msgId() not in LIGHT:
                assert light is not full and type(light) is type(full)  # a message object
                continue
            assert isinstance(light, tuple)
            for name in full.fieldnames:
                a, b = getattr(light, name), getattr(full, name)
                assert type(a) is type(b)
                assert a == b or (math.isnan(a) and math.isnan(b)), name
                assert math.copysign(1.0, a) == math.copysign(1.0, b), name  # -0.0 kept


def test_a_corrupted_frame_is_not_made_a_light_tuple() -> None:
    good = _frames(M.MAVLink_attitude_message(10, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6))
    mav = M.MAVLink(_Sink(), srcSystem=245, srcComponent=191)
    unpacker = FrameUnpacker(M)
    assert unpacker.decode_frames(mav, good, None, LIGHT) is not None
    bad = bytearray(good)
    bad[14] ^= 0x40  # a payload bit flipped: the CRC no longer matches
    out = unpacker.decode_frames(mav, bytes(bad), None, LIGHT)
    assert out is None or not any(isinstance(m, tuple) for m in out)
