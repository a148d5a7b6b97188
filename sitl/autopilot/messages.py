"""The vehicle's outgoing messages, built from its state on demand.

``TelemetryBuilder`` reads a ``VehicleView`` (``Vehicle`` is one) and never changes it;
it turns the paper-frame plant state into MAVLink's NED/FRD messages with simulated-time
stamps. Kept apart from the state machine so the encoding rules (PX4's HEARTBEAT,
SYS_STATUS health bits, specific force in HIGHRES_IMU) sit in one place.

Frames: roll = phi, pitch = -theta, yaw = -psi; positions and velocities (x, -y, -z); the
paper's model identifies body rates with Euler-angle rates (eq. 2.37), so rollspeed = phi',
pitchspeed = -theta', yawspeed = -psi'.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from quadlink.frames import euler_to_quaternion, wrap_angle
from quadlink.geo import ned_to_latlon_deg
from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import MavlinkMessage, mavlink2
from quadlink.mavlink.fastpack import Packed, PayloadPacker
from quadlink.model import PHI, PSI, THETA, VX, VY, VZ, P, Q, QuadParams, R, X, Y, Z
from sitl.autopilot.flavours.face import AutopilotFace
from sitl.autopilot.loops import Autopilot
from sitl.autopilot.world_vehicle import VehicleWorld
from sitl.plant.quadrotor import Quadrotor

M = mavlink2
#: Earth field at PX4's default SITL home (Zurich), gauss, NED (WMM, rounded).
MAG_FIELD_NED_GAUSS = (0.21, 0.01, 0.43)
_MAG_FIELD_NWU_GAUSS = (MAG_FIELD_NED_GAUSS[0], -MAG_FIELD_NED_GAUSS[1],
                        -MAG_FIELD_NED_GAUSS[2])  # fmt: skip

# SYS_STATUS sensor bits this vehicle has (contract §2.3: present = enabled = healthy).
_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
)  # fmt: skip
_PREARM = M.MAV_SYS_STATUS_PREARM_CHECK

CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
)  # fmt: skip
#: flight_sw_version: major<<24 | minor<<16 | patch<<8 | type (255 = official). Says PX4
#: 1.15 to clients that switch behaviour on the version.
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255


#: NAMED_VALUE_FLOAT names of the HOSMC sliding variables, channel order z, phi, theta,
#: psi (10 characters at most: the field is char[10]).
SLIDING_VARIABLE_NAMES = (b"S_Z", b"S_PHI", b"S_THE", b"S_PSI")
_ZERO_QUATERNION = (0.0, 0.0, 0.0, 0.0)


class VehicleConfigView(Protocol):
    """The parts of ``sitl.autopilot.vehicle.VehicleConfig`` the messages show."""

    @property
    def system_id(self) -> int: ...
    @property
    def quad(self) -> QuadParams: ...
    @property
    def home_lat_deg(self) -> float: ...
    @property
    def home_lon_deg(self) -> float: ...
    @property
    def home_alt_m(self) -> float: ...
    @property
    def boot_unix_time_s(self) -> float: ...


class VehicleView(Protocol):
    """What ``TelemetryBuilder`` reads of the vehicle, read-only (``sitl.autopilot.vehicle.Vehicle``
    satisfies it structurally): the messages cannot change the state they report, and
    this module needs not import the state machine that owns it."""

    @property
    def config(self) -> VehicleConfigView: ...
    @property
    def now_s(self) -> float: ...
    @property
    def plant(self) -> Quadrotor: ...
    @property
    def autopilot(self) -> Autopilot: ...
    @property
    def armed(self) -> bool: ...
    @property
    def armed_since_s(self) -> float: ...
    @property
    def mode(self) -> modes.Px4Mode: ...
    @property
    def failsafe(self) -> bool: ...
    @property
    def landed(self) -> bool: ...
    @property
    def rtl_phase(self) -> int: ...
    @property
    def mission_landing(self) -> bool: ...
    @property
    def home_ned_m(self) -> tuple[float, float, float]: ...
    @property
    def accel_nwu_m_s2(self) -> tuple[float, float, float]: ...
    @property
    def estimate(self) -> np.ndarray:
        """The state the telemetry reports: the world's estimate (the truth when the
        sensors are ideal)."""
    @property
    def world(self) -> VehicleWorld: ...
    def prearm_failure(self) -> str | None: ...
    @property
    def face(self) -> AutopilotFace: ...


class TelemetryBuilder:
    """Builds each message the vehicle streams or sends on request."""

    def __init__(self, vehicle: VehicleView) -> None:
        self.v = vehicle
        self._sigma_turn = 0

    def streamed_values(self) -> dict[int, tuple[type, Callable[[], tuple[Any, ...]]]]:
        """The streamed messages that are built from values: (pymavlink class, the field
        values in ``__init__``'s order). One definition for both ways of sending them:
        the class over the values (``builders``) or the payload packed straight from them
        (``packed_builders``, byte for byte the same frames)."""
        return {
            M.MAVLINK_MSG_ID_SYS_STATUS: (M.MAVLink_sys_status_message, self._sys_status),
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: (M.MAVLink_extended_sys_state_message,
                                                  self._extended_sys_state),
            M.MAVLINK_MSG_ID_ATTITUDE: (M.MAVLink_attitude_message, self._attitude),
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: (M.MAVLink_attitude_quaternion_message,
                                                   self._attitude_quaternion),
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: (M.MAVLink_local_position_ned_message,
                                                  self._local_position_ned),
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: (M.MAVLink_global_position_int_message,
                                                   self._global_position_int),
            M.MAVLINK_MSG_ID_GPS_RAW_INT: (M.MAVLink_gps_raw_int_message, self._gps_raw_int),
            M.MAVLINK_MSG_ID_HIGHRES_IMU: (M.MAVLink_highres_imu_message, self._highres_imu),
            M.MAVLINK_MSG_ID_BATTERY_STATUS: (M.MAVLink_battery_status_message,
                                              self._battery_status),
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: (M.MAVLink_servo_output_raw_message,
                                                self._servo_output_raw),
            M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: (M.MAVLink_actuator_output_status_message,
                                                      self._actuator_output_status),
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: (M.MAVLink_attitude_target_message,
                                               self._attitude_target),
            M.MAVLINK_MSG_ID_VFR_HUD: (M.MAVLink_vfr_hud_message, self._vfr_hud),
            M.MAVLINK_MSG_ID_SYSTEM_TIME: (M.MAVLink_system_time_message, self._system_time),
            M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: (M.MAVLink_named_value_float_message,
                                                 self._sliding_variable),
        }  # fmt: skip

    def builders(self) -> dict[int, Callable[[], Any]]:
        """Every streamed message's builder: pymavlink objects."""
        table: dict[int, Callable[[], Any]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
        }
        for msg_id, (cls, values) in self.streamed_values().items():
            table[msg_id] = functools.partial(_built, cls, values)
        return table

    def packed_builders(self, packer: PayloadPacker) -> dict[int, Callable[[], Any]]:
        """``builders`` with the value-built messages packed straight into payloads
        (``fastpack.Packed``) for a runner that frames them per link."""
        table = self.builders()
        turn = self._sigma_turn  # the check below builds each message once
        for msg_id, (cls, values) in self.streamed_values().items():
            function = packer.function_for(cls, values())
            if function is not None:
                table[msg_id] = functools.partial(_packed, cls, function, values)
        self._sigma_turn = turn
        return table

    def requestable(self) -> dict[int, Callable[[], MavlinkMessage]]:
        out = self.builders()
        out[M.MAVLINK_MSG_ID_AUTOPILOT_VERSION] = self.autopilot_version
        return out

    @property
    def time_boot_ms(self) -> int:
        return int(round(self.v.now_s * 1000.0)) & 0xFFFFFFFF

    @property
    def time_usec(self) -> int:
        return int(round(self.v.now_s * 1e6))

    def attitude_ned(self) -> tuple[float, float, float]:
        s = self.v.estimate
        return float(s[PHI]), float(-s[THETA]), wrap_angle(float(-s[PSI]))

    def body_rates_frd(self) -> tuple[float, float, float]:
        s = self.v.estimate
        return float(s[P]), float(-s[Q]), float(-s[R])

    def _gyro_frd(self) -> tuple[float, float, float]:
        """What the gyro says: the body rates, or with noisy sensors its last raw sample."""
        world = self.v.world
        if world.ideal_sensors:
            return self.body_rates_frd()
        g = world.imu_samples[0]
        return float(g[0]), float(-g[1]), float(-g[2])

    def position_ned(self) -> tuple[float, float, float]:
        s = self.v.estimate
        return float(s[X]), float(-s[Y]), float(-s[Z])

    def velocity_ned(self) -> tuple[float, float, float]:
        s = self.v.estimate
        return float(s[VX]), float(-s[VY]), float(-s[VZ])

    def _latlon_e7(self, north_m: float, east_m: float) -> tuple[int, int]:
        """Flat-earth offsets around the configured home (``quadlink.geo``: the mission
        executor reads items back with the inverse)."""
        config = self.v.config
        lat, lon = ned_to_latlon_deg(north_m, east_m, config.home_lat_deg, config.home_lon_deg)
        return int(round(lat * 1e7)), int(round(lon * 1e7))

    @property
    def landed_state(self) -> int:
        if self.v.landed or (not self.v.armed and self.v.plant.on_ground):
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.v.mode is modes.AUTO_TAKEOFF and self.v.armed:
            return M.MAV_LANDED_STATE_TAKEOFF
        landing_home = self.v.mode is modes.AUTO_RTL and self.v.rtl_phase == 2
        landing_item = self.v.mode is modes.AUTO_MISSION and self.v.mission_landing
        if self.v.mode is modes.AUTO_LAND or landing_home or landing_item:
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR

    def heartbeat(self) -> MavlinkMessage:
        """HEARTBEAT as PX4 encodes it (HEARTBEAT.hpp; contract §1.1), or the face's."""
        own = self.v.face.heartbeat()
        if own is not None:
            return own
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.v.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        mode = self.v.mode
        if mode in (modes.MANUAL, modes.STABILIZED, modes.ALTCTL, modes.POSCTL):
            base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        else:  # AUTO_* and OFFBOARD
            base |= (M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                     | M.MAV_MODE_FLAG_GUIDED_ENABLED)  # fmt: skip
        if not self.v.armed:
            status = M.MAV_STATE_STANDBY
        elif self.v.failsafe:
            status = M.MAV_STATE_CRITICAL
        else:
            status = M.MAV_STATE_ACTIVE
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base,
                                           mode.custom_mode, status, 3)  # fmt: skip

    def _sys_status(self) -> tuple[Any, ...]:
        present = _SENSORS | _PREARM
        health = _SENSORS | (0 if self.v.armed or self.v.prearm_failure() else _PREARM)
        # No geofence: absent, but its health bit set, as clients read a clear bit as a breach.
        health |= M.MAV_SYS_STATUS_GEOFENCE
        voltage_mv, current_ca, remaining = self._battery()
        return (present, present, health, 100, voltage_mv, current_ca, remaining, 0, 0, 0, 0,
                0, 0)  # fmt: skip

    def _battery(self) -> tuple[int, int, int]:
        """A 4S battery: voltage sags with thrust, charge drops with armed time."""
        flight_s = (self.v.now_s - self.v.armed_since_s) if self.v.armed else 0.0
        remaining = max(20, 100 - int(flight_s / 30.0))
        load = self._thrust_fraction()
        voltage = 16.8 - 0.012 * (100 - remaining) - 0.4 * load
        current_a = 0.5 + 20.0 * load if self.v.armed else 0.3
        return int(voltage * 1000), int(current_a * 100), remaining

    def _thrust_fraction(self) -> float:
        """Collective thrust asked for, as 0..1 of the maximum (U1 may ask for less than 0)."""
        return min(1.0, max(0.0, self.v.autopilot.thrust_n / self.v.config.quad.max_thrust_n))

    def _extended_sys_state(self) -> tuple[Any, ...]:
        return M.MAV_VTOL_STATE_UNDEFINED, self.landed_state

    def _attitude(self) -> tuple[Any, ...]:
        # The hottest streams read the state once as Python floats (the same values
        # ``attitude_ned`` and ``body_rates_frd`` give, element by element).
        s = self.v.estimate.tolist()
        return (self.time_boot_ms, s[PHI], -s[THETA], wrap_angle(-s[PSI]), s[P], -s[Q], -s[R])

    def _attitude_quaternion(self) -> tuple[Any, ...]:
        s = self.v.estimate.tolist()  # ``attitude_ned`` and ``body_rates_frd``, read once
        w, x, y, z = euler_to_quaternion(s[PHI], -s[THETA], wrap_angle(-s[PSI]))
        return self.time_boot_ms, w, x, y, z, s[P], -s[Q], -s[R], _ZERO_QUATERNION

    def _local_position_ned(self) -> tuple[Any, ...]:
        s = self.v.estimate.tolist()
        return (self.time_boot_ms, s[X], -s[Y], -s[Z], s[VX], -s[VY], -s[VZ])

    def _global_position_int(self) -> tuple[Any, ...]:
        v = self.v
        s = v.estimate.tolist()  # ``position_ned``, ``velocity_ned``, ``attitude_ned``, once
        n, e, d = s[X], -s[Y], -s[Z]
        lat, lon = self._latlon_e7(n, e)
        alt_mm = int(round((v.config.home_alt_m - d) * 1000))
        rel_mm = int(round((v.home_ned_m[2] - d) * 1000))
        hdg = int(round(math.degrees(wrap_angle(-s[PSI])) * 100)) % 36000
        return (self.time_boot_ms, lat, lon, alt_mm, rel_mm, _i16(s[VX] * 100),
                _i16(-s[VY] * 100), _i16(-s[VZ] * 100), hdg)  # fmt: skip

    def _gps_raw_int(self) -> tuple[Any, ...]:
        n, e, d = self.position_ned()
        vn, ve, vd = self.velocity_ned()
        lat, lon = self._latlon_e7(n, e)
        speed = math.hypot(vn, ve)
        cog = int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000 if speed > 0.2 else 65535
        return (
            self.time_usec,
            M.GPS_FIX_TYPE_3D_FIX,
            lat,
            lon,
            int(round((self.v.config.home_alt_m - d) * 1000)),
            70,
            90,
            int(speed * 100),
            cog,
            12,
        )
        # fmt: skip

    def _highres_imu(self) -> tuple[Any, ...]:
        """Specific force and rates in body FRD (≈ [0, 0, -g] at rest), field, baro."""
        s = self.v.estimate.tolist()
        g = self.v.config.quad.gravity_m_s2
        ax, ay, az = self.v.accel_nwu_m_s2
        f_world = (ax, ay, az + g)  # NWU: specific force = a - g_vec, g_vec = (0, 0, -g)
        rotation = _world_to_body_rotation(s[PHI], s[THETA], s[PSI])
        fb = _rotate(rotation, f_world)  # FLU
        mb = _rotate(rotation, _MAG_FIELD_NWU_GAUSS)
        p, q, r = self._gyro_frd()
        alt = self.v.config.home_alt_m + s[Z]
        pressure_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return (self.time_usec, fb[0], -fb[1], -fb[2], p, q, r, mb[0], -mb[1], -mb[2],
                pressure_hpa, 0.0, alt, 20.0, 0b1101111111111, 0)  # fmt: skip

    def _battery_status(self) -> tuple[Any, ...]:
        voltage_mv, current_ca, remaining = self._battery()
        cell = voltage_mv // 4
        voltages = [cell] * 4 + [65535] * 6
        return (0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, voltages,
                current_ca, -1, -1, remaining)  # fmt: skip

    def home_position(self) -> MavlinkMessage:
        n, e, d = self.v.home_ned_m
        lat, lon = self._latlon_e7(n, e)
        alt_mm = int(round((self.v.config.home_alt_m - d) * 1000))
        return M.MAVLink_home_position_message(lat, lon, alt_mm, n, e, d, [1.0, 0.0, 0.0, 0.0],
                                               0.0, 0.0, 0.0, self.time_usec)  # fmt: skip

    def _pwm(self) -> list[int]:
        w_max = self.v.config.quad.max_rotor_speed_rad_s
        if not self.v.armed:
            return [900] * 4
        return [
            int(1000 + 1000 * min(1.0, abs(w) / w_max))
            for w in self.v.plant.rotor_speeds_rad_s.tolist()
        ]

    def _servo_output_raw(self) -> tuple[Any, ...]:
        return (self.time_usec & 0xFFFFFFFF, 0, *self._pwm(), 0, 0, 0, 0)

    def _actuator_output_status(self) -> tuple[Any, ...]:
        """Rotor speeds in rad/s (not normalised): the plant's real input."""
        speeds = self.v.plant.rotor_speeds_rad_s.tolist() + [0.0] * 28
        return self.time_usec, 0b1111, speeds

    def _attitude_target(self) -> tuple[Any, ...]:
        ref = self.v.autopilot.reference.tolist()
        q = list(euler_to_quaternion(ref[PHI], -ref[THETA], wrap_angle(-ref[PSI])))
        thrust = self._thrust_fraction()
        return (self.time_boot_ms, 0, q, ref[P], -ref[Q], -ref[R], thrust)

    def _sliding_variable(self) -> tuple[Any, ...]:
        """The next of the four sliding variables sigma = c e + e' (eq. 3.6, 3.9, 3.12,
        3.15) of the inner loop, paper frame, as NAMED_VALUE_FLOAT (the GCS plots them)."""
        channel = self._sigma_turn
        self._sigma_turn = (channel + 1) % len(SLIDING_VARIABLE_NAMES)
        sigma = float(self.v.autopilot.sigmas[channel])
        return self.time_boot_ms, SLIDING_VARIABLE_NAMES[channel], sigma

    def _vfr_hud(self) -> tuple[Any, ...]:
        s = self.v.estimate.tolist()  # ``velocity_ned``, ``attitude_ned``, ``position_ned``
        speed = math.hypot(s[VX], -s[VY])
        heading = int(round(math.degrees(wrap_angle(-s[PSI])))) % 360
        throttle = int(round(100 * self._thrust_fraction()))
        alt = self.v.config.home_alt_m + s[Z]  # minus NED down
        return speed, speed, heading, throttle, alt, s[VZ]  # climb: minus NED vd

    def _system_time(self) -> tuple[Any, ...]:
        unix_us = int((self.v.config.boot_unix_time_s + self.v.now_s) * 1e6)
        return unix_us, self.time_boot_ms

    def autopilot_version(self) -> MavlinkMessage:
        sysid = self.v.config.system_id
        uid = 0x51_4C_00_00_00_00_00_00 | sysid  # "QL" + sysid: stable per instance
        capabilities, version = self.v.face.version() or (CAPABILITIES, FLIGHT_SW_VERSION)
        return M.MAVLink_autopilot_version_message(
            capabilities, version, 0, 0, 0, list(b"quadlink"), [0] * 8, [0] * 8,
            0, 0, uid)  # fmt: skip


def _built(cls: type, values: Callable[[], tuple[Any, ...]]) -> MavlinkMessage:
    message: MavlinkMessage = cls(*values())
    return message


def _packed(cls: type, pack: Callable[..., bytes], values: Callable[[], tuple[Any, ...]]) -> Packed:
    return Packed(cls, pack(*values()))


def _i16(value: float) -> int:
    return max(-32768, min(32767, int(round(value))))


_Rotation = tuple[float, float, float, float, float, float, float, float, float]


def _world_to_body_rotation(phi: float, theta: float, psi: float) -> _Rotation:
    """R^T for the paper's R = Rz(psi) Ry(theta) Rx(phi) (NWU world -> FLU body), row by
    row (the rows of R^T are the columns of R): once for both vectors a message turns."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return (cp * ct, sp * ct, st,
            cp * st * sf - sp * cf, sp * st * sf + cp * cf, ct * sf,
            cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf)  # fmt: skip


def _rotate(r: _Rotation, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """R^T v (``_world_to_body_rotation``)."""
    x, y, z = v
    return (r[0] * x + r[1] * y - r[2] * z,
            r[3] * x + r[4] * y + r[5] * z,
            r[6] * x + r[7] * y + r[8] * z)  # fmt: skip
