"""A lockstep setpoint read straight from its frame (``codec.SingleFrameFields``, the runner's
fast path) is what pymavlink decodes from the same bytes, and the vehicle flies, counts and
refuses it exactly as it does the message object; anything unusual goes the general way."""

from __future__ import annotations

import math
import random
from typing import Any

import pytest

from quadlink.mavlink.codec import MavlinkCodec, SingleFrameFields, mavlink2
from quadlink.mavlink.signing import SigningKey, SigningSession
from sitl.autopilot.config import VehicleConfig
from sitl.autopilot.vehicle import Vehicle
from sitl.runner import Runner, RunnerConfig, attitude_target_values

M = mavlink2
CLS = M.MAVLink_set_attitude_target_message


def _fields() -> SingleFrameFields:
    fields = SingleFrameFields(CLS)
    if not fields.enabled:
        pytest.skip("pymavlink without fastcrc: the runner decodes every setpoint as a message")
    return fields


def _frame(msg: Any, src: int = 245, comp: int = 191) -> bytes:
    return bytes(msg.pack(M.MAVLink(None, srcSystem=src, srcComponent=comp)))


def _wire(msg: Any) -> list[Any]:
    """pymavlink's decoded fields flattened in wire order (its ``ordered_fieldnames``)."""
    out: list[Any] = []
    for name in CLS.ordered_fieldnames:
        value = getattr(msg, name)
        out += value if isinstance(value, list) else [value]
    return ["nan" if isinstance(v, float) and math.isnan(v) else v for v in out]


def _setpoints() -> list[Any]:
    rng = random.Random(17)
    out = [CLS(0, 0, 0, 0, [0.0] * 4, 0.0, 0.0, 0.0, 0.0),  # payload trimmed to one byte
           CLS(12, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5),
           CLS(13, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, math.nan),
           CLS(14, 1, 1, 0, [0.7, 0.1, -0.1, 0.7], 0.3, math.inf, -0.2, 0.6)]  # fmt: skip
    for _ in range(40):
        q = [rng.uniform(-1, 1) for _ in range(4)]
        rates = [rng.uniform(-3, 3) for _ in range(3)]
        out.append(CLS(rng.randrange(2**32), rng.randrange(3), rng.randrange(3),
                       rng.choice([0, 7, 64, 128, 135, 32 | 7]), q, *rates,
                       rng.uniform(-0.5, 1.5)))  # fmt: skip
    return out


def test_the_values_are_pymavlinks_own_decode_of_the_same_bytes() -> None:
    fields = _fields()
    for msg in _setpoints():
        frame = _frame(msg)
        found = fields.values(frame)
        assert found is not None
        src, comp, values = found
        reference = M.MAVLink(None).decode(bytearray(frame))
        assert (src, comp) == (245, 191)
        assert ["nan" if isinstance(v, float) and math.isnan(v) else v for v in values] \
            == _wire(reference)  # fmt: skip


def test_anything_but_one_good_unsigned_frame_of_the_id_is_left_to_the_general_path() -> None:
    fields = _fields()
    good = _frame(CLS(1, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5))
    bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
    other_id = _frame(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    v1 = bytes(CLS(1, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5).pack(
        M.MAVLink(None, srcSystem=245, srcComponent=191, use_native=False), force_mavlink1=True))
    signer = M.MAVLink(None, srcSystem=245, srcComponent=191)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    signed = bytes(CLS(1, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5).pack(signer))
    assert v1[0] == 0xFE and signed[2] & M.MAVLINK_IFLAG_SIGNED
    for data in (bad_crc, other_id, good + good, good[:-3], v1, signed, good + b"\x00"):
        assert fields.values(data) is None, data.hex()


def _runner(vehicle: Vehicle) -> Runner:
    from quadlink.io.udp import UdpEndpointSpec

    return Runner(vehicle, [UdpEndpointSpec("api", "127.0.0.1", 0, None)],
                  RunnerConfig(lockstep=True))  # fmt: skip


def _flying_vehicle() -> Vehicle:
    v = Vehicle(VehicleConfig(lockstep_period_s=0.004))
    v.commander.arm(force=True)
    return v


def test_the_vehicle_takes_values_exactly_as_it_takes_the_message() -> None:
    """One vehicle fed through the runner (values), one through ``receive`` (objects): the
    same setpoints flown, the same refusals counted, the same steps granted."""
    _fields()
    by_values, by_message = _flying_vehicle(), _flying_vehicle()
    runner = _runner(by_values)
    assert runner._attitude_values is not None  # the fast path is the one under test
    decoder = MavlinkCodec(1, 1)
    echo = CLS(1, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.9)  # our own ids: ignored
    for msg, src in [*((m, 245) for m in _setpoints()), (echo, 1)]:
        frame = _frame(msg, src=src, comp=1 if src == 1 else 191)
        runner._handle_datagram("api", frame)
        for decoded in decoder.decode(frame):
            by_message.receive(decoded, "api")
            request = by_message.take_lockstep_request_s()
            if request > 0.0:
                by_message.advance_to(by_message.now_s + request)
        nav_a, nav_b = by_values.navigator, by_message.navigator
        assert nav_a.offboard_attitude == nav_b.offboard_attitude
        assert nav_a.offboard_thrust_fraction == nav_b.offboard_thrust_fraction
        assert by_values.counters == by_message.counters
        assert by_values.now_s == by_message.now_s
    # Refusals happened (a NaN thrust, an infinite rate, foreign targets), and steps ran.
    assert by_values.counters["bad_setpoint"] >= 2 and by_values.counters["ignored_target"] > 0
    assert by_values.step_count > 0
    assert (by_values.truth_state == by_message.truth_state).all()
    counted = runner.links[0].codec.counters
    assert (counted.datagrams, counted.messages) == (len(_setpoints()) + 1,) * 2


def test_a_bad_frame_is_still_counted_and_a_signed_link_keeps_the_message_path() -> None:
    _fields()
    runner = _runner(_flying_vehicle())
    good = _frame(CLS(1, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5))
    runner._handle_datagram("api", good[:-1] + bytes([good[-1] ^ 0xFF]))
    counters = runner.links[0].codec.counters
    assert (counters.datagrams, counters.messages, counters.bad_crc) == (1, 0, 1)
    signed = _runner(_flying_vehicle())
    session = SigningSession(SigningKey(bytes(range(32))), now_unix_s=0.0, link_id=0)
    signed.links[0].codec.set_signing(session)
    assert signed.links[0].codec.decode_values(good, signed._attitude_values) is None


def test_a_face_that_takes_attitude_targets_over_gets_the_message() -> None:
    vehicle = Vehicle()
    assert vehicle.takes_attitude_target_values
    vehicle._handlers["SET_ATTITUDE_TARGET"] = lambda msg, link: None
    assert not vehicle.takes_attitude_target_values
    assert attitude_target_values(vehicle) is None
