"""Vehicle behaviour that had no test: RTL, pre-flight auto-disarm, force-arm, arming in a
failsafe, and the stick modes STABILIZED and ALTCTL. Pure: simulated time, real codecs.

Expected values come from PX4's documented behaviour (commander, navigator, the flight
mode pages) and from physics, not from the vehicle's code.
"""

from __future__ import annotations

import math

import pytest
from vehicle_client import Client

from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.model import PHI, THETA, Z
from sitl.autopilot.vehicle import Vehicle

#: PX4's force-arm/disarm magic number in COMPONENT_ARM_DISARM param2 (MAVLink common.xml).
FORCE = 21196.0


@pytest.fixture
def client() -> Client:
    return Client(Vehicle())


def _take_off(client: Client, altitude_m: float) -> None:
    client.vehicle.params.set("MIS_TAKEOFF_ALT", altitude_m)
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    client.advance(altitude_m / 1.5 + 4.0)  # MPC_TKO_SPEED 1.5 m/s, then settle
    assert client.vehicle.mode is modes.AUTO_LOITER


def test_rtl_climbs_to_the_return_altitude_flies_home_and_lands(client: Client) -> None:
    v = client.vehicle
    v.params.set("RTL_RETURN_ALT", 6.0)
    _take_off(client, 3.0)
    # fly 8 m north with a position setpoint in OFFBOARD, then return
    target = M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 8.0, 0.0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0)
    for _ in range(3):
        client.send(target)
        client.advance(0.1)
    assert client.set_mode(modes.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    for _ in range(100):  # 10 s at 10 Hz
        client.send(target)
        client.advance(0.1)
    away = client.take("LOCAL_POSITION_NED")[-1]
    assert away.x == pytest.approx(8.0, abs=0.3)
    assert client.set_mode(modes.AUTO_RTL) == M.MAV_RESULT_ACCEPTED
    peak_alt, left_at_alt = 0.0, None
    for _ in range(300):  # up to 30 s
        client.advance(0.1)
        lpos = client.take("LOCAL_POSITION_NED")[-1]
        peak_alt = max(peak_alt, -lpos.z)
        if left_at_alt is None and abs(lpos.x - 8.0) > 0.5:
            left_at_alt = -lpos.z  # PX4 climbs first, then flies home
        if not v.armed:
            break
    assert peak_alt == pytest.approx(6.0, abs=0.3)  # RTL_RETURN_ALT
    assert left_at_alt is not None and left_at_alt > 5.5
    assert not v.armed and v.landed
    assert math.hypot(v.plant.state[0], v.plant.state[2]) < 0.6  # home (x, y NWU), 0.5 m radius
    texts = client.texts()
    assert "RTL: landing at home" in texts and "Disarmed by landing" in texts


def test_preflight_auto_disarm_after_com_disarm_prflt(client: Client) -> None:
    """PX4: armed on the ground and never taking off, it disarms after COM_DISARM_PRFLT."""
    v = client.vehicle
    assert v.params["COM_DISARM_PRFLT"] == 10.0  # PX4's default (commander_params.c)
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    client.advance(9.5)
    assert v.armed
    client.advance(1.0)
    assert not v.armed
    assert "Disarmed by auto preflight disarming" in client.texts()


def test_force_arm_skips_the_checks_and_force_disarm_works_in_the_air(client: Client) -> None:
    v = client.vehicle
    assert client.set_mode(modes.AUTO_LAND) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_DENIED
    assert any("Arming denied" in t for t in client.texts())
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE) == M.MAV_RESULT_ACCEPTED
    assert v.armed
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE)
    assert not v.armed
    assert client.set_mode(modes.POSCTL) == M.MAV_RESULT_ACCEPTED
    _take_off(client, 3.0)
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_DENIED  # in air
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE) == M.MAV_RESULT_ACCEPTED
    assert not v.armed  # a kill: it falls
    client.advance(2.0)
    assert v.plant.state[Z] < 1.0


def test_arming_is_refused_in_a_failsafe(client: Client) -> None:
    v = client.vehicle
    v.params.set("COM_DISARM_LAND", 0.0)  # stay armed on the ground after the failsafe
    client.send(M.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [1, 0, 0, 0], 0, 0, 0, 0.5))
    assert client.set_mode(modes.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    client.advance(2.0)  # no more setpoints: COM_OF_LOSS_T 1 s
    assert v.failsafe and v.mode is modes.AUTO_LOITER
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE)
    client.advance(5.0)  # down on the ground again, still in the failsafe
    assert v.landed and v.failsafe
    client.texts()
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_DENIED
    assert "Arming denied: failsafe active" in client.texts()
    assert client.set_mode(modes.POSCTL) == M.MAV_RESULT_ACCEPTED  # the user picks a mode
    assert not v.failsafe
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED


def _sticks(client: Client, seconds: float, pitch: int, roll: int, throttle: int,
            yaw: int = 0) -> None:  # fmt: skip
    for _ in range(round(seconds / 0.05)):
        client.send(M.MAVLink_manual_control_message(1, pitch, roll, throttle, yaw, 0))
        client.advance(0.05)


def test_stabilized_sticks_command_tilt_and_throttle(client: Client) -> None:
    """STABILIZED: roll/pitch sticks are tilt angles (full stick = MPC_TILTMAX_AIR), throttle
    is thrust with mid stick = hover, no altitude hold."""
    v = client.vehicle
    assert client.set_mode(modes.STABILIZED) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    _sticks(client, 2.0, 0, 0, 800)  # above hover: climbs
    assert v.plant.state[Z] > 1.0
    _sticks(client, 2.0, 0, 500, 500)  # half right roll stick
    tilt = v.autopilot.outer.max_tilt_rad
    assert v.plant.state[PHI] == pytest.approx(0.5 * tilt, abs=math.radians(2.0))
    assert client.take("LOCAL_POSITION_NED")[-1].vy > 0.5  # rolled right: flies east
    _sticks(client, 1.0, -1000, 0, 500)  # full pitch back
    # nose up: about FLU's left axis a positive angle puts the nose down, so this is -tilt
    assert v.plant.state[THETA] == pytest.approx(-tilt, abs=math.radians(2.0))


def test_altctl_holds_altitude_at_mid_throttle_and_climbs_above(client: Client) -> None:
    """ALTCTL: throttle is a climb rate with a dead band around mid stick; roll/pitch are
    tilt, so the vehicle drifts, while altitude holds."""
    v = client.vehicle
    assert client.set_mode(modes.ALTCTL) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    _sticks(client, 3.0, 0, 0, 1000)  # full throttle: climb at up to MPC_Z_VEL_MAX_UP
    z1 = v.plant.state[Z]
    assert 2.0 < z1 < 3.0 * 1.5 + 0.2
    _sticks(client, 4.0, 0, 300, 520)  # inside the dead band, some roll: altitude holds
    assert v.plant.state[Z] == pytest.approx(z1, abs=0.25)
    assert client.take("LOCAL_POSITION_NED")[-1].vy > 0.5  # drifts right (east)
