"""A lockstep vehicle in OFFBOARD on attitude setpoints runs each setpoint's physics steps
as one compiled call; flown one ``step()`` at a time it ends in the same state to the bit,
with the same frames, through a take-off from the ground, a tilt, and a touch-down."""

from __future__ import annotations

import math

import pytest
from vehicle_client import Client

from quadlink.frames import euler_to_quaternion
from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.model import PAPER_INITIAL_STATE, Z
from sitl.autopilot.config import VehicleConfig
from sitl.autopilot.vehicle import Vehicle

PERIOD_S = 0.004
IGNORE_RATES = 0b111


def _setpoint(thrust: float, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> bytes:
    q = list(euler_to_quaternion(roll, pitch, yaw))
    msg = M.MAVLink_set_attitude_target_message(0, 1, 1, IGNORE_RATES, q, 0.0, 0.0, 0.0, thrust)
    return MavlinkCodec(245, 190).encode(msg)


def _frames(vehicle: Vehicle) -> list[bytes]:
    codec = MavlinkCodec(1, 1)
    return [codec.encode(out.message) for out in vehicle.drain()]


@pytest.mark.parametrize("initial", ["ground", "paper"])
def test_offboard_attitude_steps_fused_equal_single_steps(initial: str) -> None:
    """From the ground, and from eq. 3.17 held until armed with OFFBOARD entered before
    arming (as ``quadlink offboard`` does): the steps while disarmed stay the vehicle's
    disarmed ones (held, motors off), those in the air fused."""
    paper = initial == "paper"
    config = VehicleConfig(lockstep_period_s=PERIOD_S, hold_until_armed=paper,
                           initial_state=PAPER_INITIAL_STATE if paper else None)  # fmt: skip
    fused, single = Vehicle(config), Vehicle(config)
    decoders = {id(v): MavlinkCodec(1, 1) for v in (fused, single)}
    one_by_one = []
    step = fused.step
    fused.step = lambda: (one_by_one.append(1), step())  # type: ignore[method-assign]

    def fly(frame: bytes) -> None:
        for v in (fused, single):
            for msg in decoders[id(v)].decode(frame):
                v.receive(msg, "api")
            target = v.now_s + v.take_lockstep_request_s()
            if v is fused:
                v.advance_to(target)
            else:
                while v.now_s + 0.5 * v.dt_s <= target:
                    v.step()
        assert fused.now_s == single.now_s
        assert fused.plant.state.tobytes() == single.plant.state.tobytes()
        assert _frames(fused) == _frames(single)

    for _ in range(50):  # setpoints stream before OFFBOARD is accepted
        fly(_setpoint(0.0))
    for v in (fused, single):
        assert Client(v).set_mode(modes.OFFBOARD) == M.MAV_RESULT_ACCEPTED
        v.drain()
    held_z = fused.plant.state[Z]
    for _ in range(50):  # in OFFBOARD, not armed yet: held (paper) or resting, motors off
        fly(_setpoint(0.9))
    assert fused.plant.state[Z] == held_z and not fused.armed
    for v in (fused, single):
        assert Client(v).command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        v.drain()
    hover = fused.config.quad.hover_thrust_n / fused.config.quad.max_thrust_n
    steps = 0
    for thrust, roll, count in ((0.7, 0.0, 200), (hover, 0.1, 300), (hover, -0.05, 200),
                                (0.5 * hover, 0.0, 1000)):  # fmt: skip
        for _ in range(count):
            fly(_setpoint(thrust, roll, 0.5 * roll, 0.2))
            steps += round(PERIOD_S / fused.dt_s)
    assert fused.mode is modes.OFFBOARD and fused.armed
    assert fused.plant.state[Z] == 0.0  # back on the ground
    assert fused.has_taken_off or paper  # (from 6 m there is no take-off to see)
    assert len(one_by_one) < 0.7 * steps  # in the air, most steps ran fused


def test_a_pitch_setpoint_is_flown_as_its_angle() -> None:
    """An independent check of what the fused steps fly: a held 0.1 rad pitch command
    (NED, nose up) settles at 0.1 rad in the telemetry's ATTITUDE.pitch."""
    v = Vehicle(VehicleConfig(lockstep_period_s=PERIOD_S))
    codec = MavlinkCodec(1, 1)
    client = Client(v)
    hover = v.config.quad.hover_thrust_n / v.config.quad.max_thrust_n
    for _ in range(50):
        for msg in codec.decode(_setpoint(0.0)):
            v.receive(msg, "api")
        v.advance_to(v.now_s + v.take_lockstep_request_s())
    assert client.set_mode(modes.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    for i in range(1500):  # 6 s: climb, then hold the pitch
        pitch = 0.1 if i > 500 else 0.0
        for msg in codec.decode(_setpoint(1.2 * hover, 0.0, pitch, 0.0)):
            v.receive(msg, "api")
        v.advance_to(v.now_s + v.take_lockstep_request_s())
    client.collect()
    pitch_seen = client.take("ATTITUDE")[-1].pitch
    assert math.isclose(pitch_seen, 0.1, abs_tol=2e-3)
