"""The codec's own framing gives pymavlink's frames byte for byte, and steps aside for signing."""

from __future__ import annotations

import math
import random

import pytest

from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import MavlinkCodec, mavlink2
from quadlink.mavlink.fastpack import FramePacker, Packed, PayloadPacker
from sitl.autopilot.vehicle import Vehicle

M = mavlink2


def _reference(msg: M.MAVLink_message, sysid: int, compid: int, seq: int) -> bytes:
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    return bytes(msg.pack(mav))


def _everything_a_vehicle_sends() -> list[M.MAVLink_message]:
    """Telemetry of every stream on the ground and in the air, plus command answers."""
    v = Vehicle()
    gcs = MavlinkCodec(255, 190)
    side = MavlinkCodec(1, 1)
    sent = []

    def send(msg: M.MAVLink_message) -> None:
        for m in side.decode(gcs.encode(msg)):
            v.receive(m, "gcs")

    for msg_id in v.telemetry.requestable():
        send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, msg_id,
                                            *[0.0] * 6))  # fmt: skip
    v.advance_to(1.0)
    send(M.MAVLink_param_request_read_message(1, 1, b"MIS_TAKEOFF_ALT", -1))
    send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1.0,
                                        *[math.nan] * 6))  # fmt: skip
    send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, *[math.nan] * 7))
    v.advance_to(4.0)
    sent = [out.message for out in v.drain()]
    assert len({m.get_type() for m in sent}) >= 20
    return sent


def test_every_message_the_vehicle_sends_frames_as_pymavlink_does() -> None:
    codec = MavlinkCodec(1, 1)
    kinds = set()
    for i, msg in enumerate(_everything_a_vehicle_sends()):
        expected = _reference(msg, 1, 1, i % 256)
        assert codec.encode(msg) == expected, msg.get_type()
        assert bytes(msg.get_msgbuf()) == expected  # what a tlog records
        assert (msg.get_seq(), msg.get_srcSystem(), msg.get_srcComponent()) == (i % 256, 1, 1)
        kinds.add(msg.get_type())
    assert {"ATTITUDE", "LOCAL_POSITION_NED", "HIGHRES_IMU", "COMMAND_ACK", "PARAM_VALUE",
            "STATUSTEXT", "ACTUATOR_OUTPUT_STATUS", "NAMED_VALUE_FLOAT"} <= kinds  # fmt: skip


def test_the_hot_messages_take_the_fast_path_with_random_values() -> None:
    rng = random.Random(7)
    packer = FramePacker(M)
    mav = M.MAVLink(None, srcSystem=42, srcComponent=1)
    if not packer.enabled:
        pytest.skip("pymavlink without fastcrc: the codec always uses pack")
    for _ in range(300):
        values = [rng.choice([0.0, -0.0, rng.uniform(-1e3, 1e3), math.inf]) for _ in range(6)]
        msgs = [
            M.MAVLink_attitude_message(rng.randrange(2**32), *values),
            M.MAVLink_local_position_ned_message(rng.randrange(2**32), *values),
            M.MAVLink_attitude_target_message(rng.randrange(2**32), rng.randrange(256),
                                              values[:4], *values[4:], 0.0, 0.0),
            M.MAVLink_named_value_float_message(rng.randrange(2**32),
                                                rng.choice([b"S_Z", b"", b"0123456789"]),
                                                values[0]),
            M.MAVLink_global_position_int_message(rng.randrange(2**32),
                                                  *(rng.randrange(-2**31, 2**31) for _ in range(2)),
                                                  0, 0, 0, 0, 0, rng.randrange(65536)),
        ]  # fmt: skip
        for msg in msgs:
            mav.seq = rng.randrange(256)
            expected = _reference(msg, 42, 1, mav.seq)
            got = packer.frame(msg, mav)
            assert got is None or got == expected, msg.get_type()
            assert packer.frame(msg, mav) == expected  # checked once: now always ours
    # Trailing zeros are cut down to one byte, as MAVLink 2 and pymavlink do.
    zero = M.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert packer.frame(zero, mav) == _reference(zero, 42, 1, mav.seq)
    assert zero.get_msgbuf()[1] == 1


def test_signed_links_keep_pymavlink_packing() -> None:
    codec = MavlinkCodec(1, 1)
    msg = M.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    unsigned = codec.encode(msg)
    signing = codec._mav.signing  # the codec's pymavlink state, as signing support sets it
    signing.secret_key = bytes(range(32))
    signing.sign_outgoing = True
    signing.link_id = 1
    signing.timestamp = 1
    signed = codec.encode(msg)
    assert signed[2] & M.MAVLINK_IFLAG_SIGNED
    assert len(signed) == len(unsigned) + M.MAVLINK_SIGNATURE_BLOCK_LEN
    parser = M.MAVLink(None)
    parser.signing.secret_key = bytes(range(32))
    decoded = parser.parse_buffer(signed)
    assert decoded and decoded[0].get_type() == "ATTITUDE" and decoded[0].roll == pytest.approx(0.1)


def test_a_second_link_reusing_the_payload_frames_as_pymavlink_does() -> None:
    """The vehicle frames each message once per link; the second link reuses the first's
    payload (``framed_elsewhere``): its frames must still be pymavlink's own, with its own
    sequence numbers (the links' counters differ, as after a reply on one link)."""
    first, second = MavlinkCodec(1, 1), MavlinkCodec(1, 1)
    for _ in range(7):
        second.encode(M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))  # out of step
    for i, msg in enumerate(_everything_a_vehicle_sends()):
        assert first.encode(msg) == _reference(msg, 1, 1, i % 256), msg.get_type()
        expected = _reference(msg, 1, 1, (i + 7) % 256)
        assert second.encode(msg, framed_elsewhere=True) == expected, msg.get_type()
        assert bytes(msg.get_msgbuf()) == expected  # what a tlog of the second link records


def test_payloads_packed_from_a_flying_vehicle_frame_as_pymavlink_does() -> None:
    """Every message the vehicle streams from values (``streamed_values``): the frame of
    the payload packed straight from them equals pymavlink's ``cls(*values).pack`` with
    the same ids and sequence number, on the ground and through a takeoff, and the
    message decoded from it is the one pymavlink builds."""
    packer = PayloadPacker()
    if not packer.enabled:
        pytest.skip("pymavlink without fastcrc: the vehicle builds pymavlink objects")
    v = Vehicle()
    codec = MavlinkCodec(1, 1)
    table = v.telemetry.streamed_values()
    checked: set[str] = set()
    seq = 0
    for t_s, action in ((0.3, None), (0.6, "arm"), (2.0, None), (6.0, None), (9.0, "land")):
        v.advance_to(t_s)
        if action == "arm":
            v.commander.arm(force=True)
            assert v.commander.takeoff(3.0) == M.MAV_RESULT_ACCEPTED
        elif action == "land":
            assert v.request_mode(modes.AUTO_LAND) == M.MAV_RESULT_ACCEPTED
        tb = v.telemetry  # the hot streams read the state their own way: the same values
        assert tb._attitude()[1:] == (*tb.attitude_ned(), *tb.body_rates_frd())
        assert tb._local_position_ned()[1:] == (*tb.position_ned(), *tb.velocity_ned())
        for msg_id, (cls, values_of) in table.items():
            for _ in range(4 if msg_id == M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT else 1):
                values = values_of()
                packed = packer.packed(cls, values)
                assert isinstance(packed, Packed), cls.msgname  # the fast path, not a fallback
                expected = _reference(cls(*values), 1, 1, seq)
                assert codec.encode_packed(packed) == expected, cls.msgname
                seq = (seq + 1) % 256
                decoded = packed.message()
                reference = M.MAVLink(None).decode(bytearray(expected))
                assert decoded.get_type() == reference.get_type()
                assert decoded.to_dict() == reference.to_dict(), cls.msgname
                checked.add(cls.msgname)
    assert v.now_s >= 9.0 and -v.position_ned()[2] > 1.0  # it flew
    assert {"ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
            "HIGHRES_IMU", "NAMED_VALUE_FLOAT", "ACTUATOR_OUTPUT_STATUS", "SERVO_OUTPUT_RAW",
            "ATTITUDE_TARGET", "SYS_STATUS", "EXTENDED_SYS_STATE", "GPS_RAW_INT",
            "BATTERY_STATUS", "VFR_HUD", "SYSTEM_TIME"} <= checked  # fmt: skip


def test_payload_packing_with_random_values_and_extension_defaults() -> None:
    """Random field values (signed zero, infinities, full integer ranges, short and full
    char arrays) and messages given without their extension fields (SERVO_OUTPUT_RAW's
    servo9..16, HIGHRES_IMU's id): pymavlink's frames."""
    packer = PayloadPacker()
    if not packer.enabled:
        pytest.skip("pymavlink without fastcrc")
    rng = random.Random(11)
    codec = MavlinkCodec(42, 1)
    seq = 0
    for _ in range(300):
        f = [rng.choice([0.0, -0.0, rng.uniform(-1e3, 1e3), math.inf]) for _ in range(14)]
        cases = [
            (M.MAVLink_attitude_message, (rng.randrange(2**32), *f[:6])),
            (M.MAVLink_named_value_float_message,
             (rng.randrange(2**32), rng.choice([b"S_Z", b"", b"0123456789"]), f[0])),
            (M.MAVLink_servo_output_raw_message,
             (rng.randrange(2**32), rng.randrange(256), *(rng.randrange(65536) for _ in range(8)))),
            (M.MAVLink_highres_imu_message, (rng.randrange(2**64), *f[:13], rng.randrange(65536))),
            (M.MAVLink_actuator_output_status_message,
             (rng.randrange(2**64), rng.randrange(2**32), [rng.uniform(-1, 1) for _ in range(32)])),
        ]  # fmt: skip
        for cls, values in cases:
            packed = packer.packed(cls, values)
            assert isinstance(packed, Packed)
            assert codec.encode_packed(packed) == _reference(cls(*values), 42, 1, seq)
            seq = (seq + 1) % 256
    zero = packer.packed(M.MAVLink_attitude_message, (0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert zero.payload == b"\0"  # trailing zeros cut down to one byte, as MAVLink 2 does


def test_packed_payloads_on_a_signed_link_go_through_pymavlink() -> None:
    codec = MavlinkCodec(1, 1)
    packed = PayloadPacker().packed(M.MAVLink_attitude_message, (1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0))
    signing = codec._mav.signing
    signing.secret_key = bytes(range(32))
    signing.sign_outgoing = True
    signing.link_id = 1
    signing.timestamp = 1
    signed = codec.encode_packed(packed)
    assert signed[2] & M.MAVLINK_IFLAG_SIGNED
    parser = M.MAVLink(None)
    parser.signing.secret_key = bytes(range(32))
    decoded = parser.parse_buffer(signed)
    assert decoded and decoded[0].get_type() == "ATTITUDE" and decoded[0].roll == pytest.approx(0.1)
