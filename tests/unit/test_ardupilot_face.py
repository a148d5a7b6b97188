"""The ArduPilot flavour of the in-process vehicle, against ArduCopter's documented
behaviour: mode numbers as pymavlink's ArduCopter map has them (``mode_mapping_acm``),
C-cast parameters, SET_MODE's ACK, REQUEST_DATA_STREAM, arming and takeoff rules,
SET_ATTITUDE_TARGET's climb-rate thrust and GUID_TIMEOUT (contract §10), the GCS
failsafe. Sources are named per test; none of the expected values come from the face.
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from vehicle_client import Client  # noqa: E402

from quadlink.frames import euler_to_quaternion  # noqa: E402
from quadlink.mavlink.client import Command  # noqa: E402
from quadlink.mavlink.codec import mavlink2 as M  # noqa: E402
from quadlink.mavlink.flavours import Flavour  # noqa: E402
from sitl.autopilot.config import VehicleConfig  # noqa: E402
from sitl.autopilot.vehicle import Vehicle  # noqa: E402

ACM = {name: number for number, name in mavutil.mode_mapping_acm.items()}  # pymavlink
#: ArduCopter's GUID_TIMEOUT default, s (ArduCopter/Parameters.cpp; contract §10).
GUID_TIMEOUT_S = 3.0


class Copter(Client):
    """A GCS on an in-process ArduPilot-flavoured vehicle, ArduPilot conventions."""

    def __init__(self, **config: object) -> None:
        super().__init__(Vehicle(VehicleConfig(autopilot="ardupilot", **config)))  # type: ignore[arg-type]
        self.advance(0.5)

    def cmd(self, code: int, *params: float) -> int:
        self.send(Command(1, 1, code, Flavour.ARDUPILOT.command_params(*params), "").message())
        acks = [m for m in self.take("COMMAND_ACK") if m.command == code]
        assert len(acks) == 1, acks
        return acks[0].result

    def mode(self, name: str) -> int:
        return self.cmd(M.MAV_CMD_DO_SET_MODE, 1, ACM[name])

    def shown_mode(self) -> str:
        self.take("HEARTBEAT")
        self.advance(1.01)
        return mavutil.mode_string_v10(self.take("HEARTBEAT")[-1])

    def param(self, name: str) -> float:
        self.take("PARAM_VALUE")
        self.send(M.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
        return self.take("PARAM_VALUE")[-1].param_value

    def set_param(self, name: str, value: float, param_type: int) -> float:
        self.send(M.MAVLink_param_set_message(1, 1, name.encode(), value, param_type))
        return self.take("PARAM_VALUE")[-1].param_value

    def airborne_in_guided(self, altitude_m: float = 3.0) -> None:
        assert self.mode("GUIDED") == M.MAV_RESULT_ACCEPTED
        assert self.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert self.cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude_m) == 0
        self.advance(8.0)

    def attitude_target(self, roll_rad: float, thrust: float) -> None:
        q = euler_to_quaternion(roll_rad, 0.0, 0.0)
        self.send(M.MAVLink_set_attitude_target_message(
            0, 1, 1, 0b111, list(q), 0.0, 0.0, 0.0, thrust))  # fmt: skip

    def climb_rate_m_s(self) -> float:
        return -self.take("LOCAL_POSITION_NED")[-1].vz

    def altitude_m(self) -> float:
        return self.take("GLOBAL_POSITION_INT")[-1].relative_alt / 1000.0


def test_heartbeat_is_an_arducopter_in_stabilize_and_every_flown_mode_shows_its_number() -> None:
    c = Copter()
    hb = c.take("HEARTBEAT")[-1]
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert mavutil.mode_string_v10(hb) == "STABILIZE"
    for name in ("ALT_HOLD", "LOITER", "POSHOLD", "BRAKE", "GUIDED", "GUIDED_NOGPS", "RTL",
                 "LAND", "STABILIZE"):  # fmt: skip
        assert c.mode(name) == M.MAV_RESULT_ACCEPTED, name
        assert c.shown_mode() == name
    assert c.mode("ACRO") == M.MAV_RESULT_FAILED  # not emulated: refused, mode unchanged
    assert c.shown_mode() == "STABILIZE"


def test_set_mode_is_acked_with_the_message_id_as_ardupilot_does() -> None:
    c = Copter()
    c.send(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ACM["LOITER"]))
    ack = c.take("COMMAND_ACK")[-1]
    assert (ack.command, ack.result) == (M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_ACCEPTED)
    assert c.shown_mode() == "LOITER"


def test_parameters_are_arducopter_names_c_cast() -> None:
    c = Copter()
    # C-cast: an INT32's value itself in the float (bytewise, 1 would be ~1.4e-45).
    assert c.param("SYSID_THISMAV") == 1.0
    assert c.set_param("FS_GCS_ENABLE", 5.0, M.MAV_PARAM_TYPE_INT32) == 5.0
    assert c.param("GUID_TIMEOUT") == pytest.approx(GUID_TIMEOUT_S)
    assert c.param("RTL_ALT") == 1500.0  # ArduCopter's default, cm
    # A parameter changes what the vehicle flies: WPNAV_SPEED (cm/s) is the speed limit.
    c.set_param("WPNAV_SPEED", 150.0, M.MAV_PARAM_TYPE_REAL32)
    assert c.vehicle.autopilot.outer.max_speed_xy_m_s == pytest.approx(1.5)
    c.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                          M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
    caps = c.take("AUTOPILOT_VERSION")[-1].capabilities
    assert caps & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert not caps & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE


def test_request_data_stream_sets_the_rate_as_mavproxy_asks() -> None:
    c = Copter()
    c.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_ALL, 4, 1))
    c.advance(0.5)
    c.take("ATTITUDE")
    c.advance(5.0)
    assert len(c.take("ATTITUDE")) == pytest.approx(20, abs=1)  # 4 Hz for 5 s
    assert c.param("SR0_EXTRA1") == 4.0
    c.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_POSITION, 4, 0))
    c.advance(1.0)
    c.take("GLOBAL_POSITION_INT")
    c.advance(3.0)
    assert c.take("GLOBAL_POSITION_INT") == []  # start_stop 0 stops it


def test_a_data_stream_request_does_not_slow_a_message_a_client_set_the_interval_of() -> None:
    """MAVProxy on one port, an offboard program on another: ArduPilot keeps each link's
    SET_MESSAGE_INTERVAL (GCS_MAVLINK::set_message_interval is per link)."""
    c = Copter()
    assert c.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 10_000) == 0
    c.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_ALL, 4, 1))
    c.advance(0.5)
    c.take("ATTITUDE")
    c.take("GLOBAL_POSITION_INT")
    c.advance(2.0)
    assert len(c.take("ATTITUDE")) == pytest.approx(200, abs=2)  # still 100 Hz
    assert len(c.take("GLOBAL_POSITION_INT")) == pytest.approx(8, abs=1)  # 4 Hz


def test_arming_and_takeoff_follow_arducopter_rules() -> None:
    c = Copter()
    assert c.mode("LAND") == M.MAV_RESULT_ACCEPTED
    c.texts()
    assert c.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
    assert "Arm: Mode not armable" in c.texts()  # ArduCopter/AP_Arming.cpp arm_checks
    assert c.mode("GUIDED") == M.MAV_RESULT_ACCEPTED
    # Mode::do_user_takeoff: disarmed is a failure.
    assert c.cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 4.0) == M.MAV_RESULT_FAILED
    assert c.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert c.cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 4.0) == M.MAV_RESULT_ACCEPTED
    c.advance(8.0)
    assert c.altitude_m() == pytest.approx(4.0, abs=0.15)  # param7: metres above home
    assert c.shown_mode() == "GUIDED"  # a GUIDED takeoff stays in GUIDED


def test_attitude_thrust_is_a_climb_rate_demand_unless_guid_options_bit_3() -> None:
    c = Copter()
    c.airborne_in_guided()
    up = c.param("WPNAV_SPEED_UP") / 100.0
    for _ in range(200):  # thrust 0.75, level, 2 s at 100 Hz
        c.attitude_target(0.0, 0.75)
        c.advance(0.01)
    # ModeGuided: (thrust - 0.5) * 2 * WPNAV_SPEED_UP (contract §10)
    assert c.climb_rate_m_s() == pytest.approx((0.75 - 0.5) * 2 * up, abs=0.05)
    for _ in range(200):
        c.attitude_target(0.0, 0.5)
        c.advance(0.01)
    assert abs(c.climb_rate_m_s()) < 0.05  # 0.5: hold altitude
    # Bit 3: thrust is thrust. Hover thrust is m g over the rotors' maximum (physics):
    # taken as a climb-rate demand that fraction (< 0.5) would descend.
    quad = c.vehicle.config.quad
    hover = quad.mass_kg * quad.gravity_m_s2 / quad.max_thrust_n
    assert c.set_param("GUID_OPTIONS", 8.0, M.MAV_PARAM_TYPE_INT32) == 8.0
    for _ in range(100):
        c.attitude_target(0.0, hover)
        c.advance(0.01)
    assert abs(c.climb_rate_m_s()) < 0.05
    for _ in range(50):  # 0.75 of the maximum: (0.75 T_max - m g) / m, about 8 m/s^2
        c.attitude_target(0.0, 0.75)
        c.advance(0.01)
    assert c.climb_rate_m_s() > 2.0  # a climb-rate demand would give 0.75 m/s at most


def test_guid_timeout_levels_and_holds_altitude() -> None:
    c = Copter()
    c.airborne_in_guided()
    roll = math.radians(10.0)
    for _ in range(100):
        c.attitude_target(roll, 0.5)
        c.advance(0.01)
    c.advance(GUID_TIMEOUT_S - 0.5)  # silent, not yet timed out
    assert c.take("ATTITUDE")[-1].roll == pytest.approx(roll, abs=math.radians(1.0))
    altitude = c.altitude_m()
    c.advance(2.0)  # past GUID_TIMEOUT
    assert abs(c.take("ATTITUDE")[-1].roll) < math.radians(1.0)  # levelled
    assert c.altitude_m() == pytest.approx(altitude, abs=0.2)  # altitude held
    assert c.shown_mode() == "GUIDED"


def test_targets_outside_guided_are_ignored() -> None:
    c = Copter()
    assert c.mode("LOITER") == M.MAV_RESULT_ACCEPTED
    assert c.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    for _ in range(100):
        c.attitude_target(0.0, 1.0)
        c.advance(0.01)
    assert c.altitude_m() == pytest.approx(0.0, abs=0.02)  # on the ground, still
    assert c.shown_mode() == "LOITER"


def test_gcs_failsafe_lands_after_fs_gcs_timeout() -> None:
    c = Copter()
    c.set_param("FS_GCS_ENABLE", 5.0, M.MAV_PARAM_TYPE_INT32)  # 5: LAND
    c.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    c.texts()
    c.airborne_in_guided()  # 8 s of silence from the GCS since its heartbeat
    assert c.shown_mode() == "LAND"  # FS_GCS_TIMEOUT (5 s) passed, armed: LAND
    assert c.texts() == ["GCS Failsafe"]  # ArduCopter/events.cpp's words, nothing of PX4's


def test_position_and_velocity_targets_in_guided() -> None:
    """SET_POSITION_TARGET_LOCAL_NED in GUIDED: a position is flown to and held; a
    velocity is flown until GUID_TIMEOUT, then the vehicle stops (contract §10)."""
    c = Copter()
    c.airborne_in_guided(3.0)
    pos_only = 0b110111111000  # position x, y, z used; velocity, accel, yaw ignored
    c.send(M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, pos_only, 2.0, 0.0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0))
    c.advance(12.0)
    here = c.take("LOCAL_POSITION_NED")[-1]
    assert (here.x, here.y, here.z) == pytest.approx((2.0, 0.0, -3.0), abs=0.1)
    assert c.shown_mode() == "GUIDED"
    vel_only = 0b110111000111  # velocity used
    c.send(M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, vel_only, 0, 0, 0, 0.0, 1.0, 0.0, 0, 0, 0, 0, 0))
    c.advance(2.0)
    assert c.take("LOCAL_POSITION_NED")[-1].vy == pytest.approx(1.0, abs=0.2)  # flying east
    c.advance(GUID_TIMEOUT_S + 4.0)  # no new target: stopped and holding
    assert abs(c.take("LOCAL_POSITION_NED")[-1].vy) < 0.05
    assert c.shown_mode() == "GUIDED"


def test_position_targets_are_ignored_in_guided_nogps() -> None:
    c = Copter()
    c.airborne_in_guided(3.0)
    assert c.mode("GUIDED_NOGPS") == M.MAV_RESULT_ACCEPTED
    c.send(M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 5.0, 0.0, -3.0, 0, 0, 0, 0, 0, 0, 0,
        0))  # fmt: skip
    c.advance(5.0)
    here = c.take("LOCAL_POSITION_NED")[-1]
    assert abs(here.x) < 0.3 and here.z == pytest.approx(-3.0, abs=0.2)  # level, holding
