"""SET_ATTITUDE_TARGET and SET_POSITION_TARGET_LOCAL_NED decoded to paper-frame setpoints.

Pure functions of the message: the frames (NED/FRD -> NWU/FLU) through ``quadlink.frames``,
the type_mask bits of common.xml, and the refusals (NaN, a quaternion off the unit sphere,
a frame other than LOCAL_NED) as None, so the vehicle counts a bad setpoint and flies on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadlink.frames import euler_ned_to_nwu, quaternion_to_euler
from quadlink.mavlink.codec import MavlinkMessage, mavlink2

M = mavlink2
#: A setpoint quaternion's norm may differ from 1 by this much (then it is renormalised).
QUATERNION_NORM_TOLERANCE = 0.01

# SET_ATTITUDE_TARGET type_mask bits (common.xml ATTITUDE_TARGET_TYPEMASK).
_IGN_ROLL_RATE = 1
_IGN_PITCH_RATE = 2
_IGN_YAW_RATE = 4
_THRUST_BODY_SET = 32
_IGN_THROTTLE = 64
_IGN_ATTITUDE = 128
# SET_POSITION_TARGET_LOCAL_NED type_mask bits (POSITION_TARGET_TYPEMASK).
_IGN_POS = 0b111
_IGN_VEL = 0b111000
_IGN_YAW = 1024



@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """A decoded SET_ATTITUDE_TARGET, paper frame, with what it leaves unset as None."""

    angles_rad: tuple[float, float, float] | None
    """(phi, theta, psi), or None when the attitude is ignored."""
    rates_rad_s: tuple[float | None, float | None, float | None]
    """(phi', theta', psi') each None when ignored."""
    thrust_fraction: float | None
    """0..1 of ``QuadParams.max_thrust_n``; None: keep the previous thrust."""


@dataclass(frozen=True, slots=True)
class PositionSetpoint:
    """A decoded SET_POSITION_TARGET_LOCAL_NED, paper frame."""

    position_m: tuple[float, float, float] | None
    velocity_m_s: tuple[float, float, float] | None
    yaw_rad: float | None



def decode_attitude_target(msg: MavlinkMessage) -> AttitudeSetpoint | None:
    """SET_ATTITUDE_TARGET -> paper-frame setpoint, honouring type_mask (contract §9.1).

    q is NED -> FRD; it is not looked at when ATTITUDE_IGNORE is set (MAVSDK then sends
    zeros). thrust 0..1 (clamped), or -thrust_body[2] with THRUST_BODY_SET. None if
    malformed: a NaN anywhere used, or a quaternion whose norm is off 1 by more than
    ``QUATERNION_NORM_TOLERANCE`` (a sender's bug, not rounding: float32 is good to 1e-7).
    """
    mask = msg.type_mask
    angles = None
    if not mask & _IGN_ATTITUDE:
        q = [float(v) for v in msg.q]
        norm = math.sqrt(sum(v * v for v in q))
        if not (math.isfinite(norm) and abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE):
            return None
        w, x, y, z = (v / norm for v in q)
        angles = euler_ned_to_nwu(*quaternion_to_euler(w, x, y, z))
    rates: list[float | None] = []
    for bit, value, sign in ((_IGN_ROLL_RATE, msg.body_roll_rate, 1.0),
                             (_IGN_PITCH_RATE, msg.body_pitch_rate, -1.0),
                             (_IGN_YAW_RATE, msg.body_yaw_rate, -1.0)):  # fmt: skip
        if mask & bit:
            rates.append(None)
        elif not math.isfinite(value):
            return None
        else:
            rates.append(sign * value)
    thrust: float | None
    if mask & _IGN_THROTTLE:
        thrust = None
    elif mask & _THRUST_BODY_SET:
        tb = getattr(msg, "thrust_body", None) or [0.0, 0.0, 0.0]
        thrust = -float(tb[2])
    else:
        thrust = float(msg.thrust)
    if thrust is not None:
        if not math.isfinite(thrust):
            return None
        thrust = max(0.0, min(1.0, thrust))
    return AttitudeSetpoint(angles, (rates[0], rates[1], rates[2]), thrust)



def decode_position_target(msg: MavlinkMessage) -> PositionSetpoint | None:
    """SET_POSITION_TARGET_LOCAL_NED -> paper-frame setpoint (position and/or velocity,
    optional yaw, honouring type_mask); None if not LOCAL_NED, empty or not finite."""
    if msg.coordinate_frame != M.MAV_FRAME_LOCAL_NED:
        return None
    mask = msg.type_mask
    pos = None if mask & _IGN_POS else (msg.x, -msg.y, -msg.z)
    vel = None if mask & _IGN_VEL else (msg.vx, -msg.vy, -msg.vz)
    yaw = None if mask & _IGN_YAW else -msg.yaw
    values = [*(pos or ()), *(vel or ()), *([] if yaw is None else [yaw])]
    if (pos is None and vel is None) or not all(math.isfinite(v) for v in values):
        return None
    return PositionSetpoint(pos, vel, yaw)
