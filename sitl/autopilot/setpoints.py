"""SET_ATTITUDE_TARGET and SET_POSITION_TARGET_LOCAL_NED decoded to paper-frame setpoints.

Pure functions of the message: the frames (NED/FRD -> NWU/FLU) through ``quadlink.frames``,
the type_mask bits of common.xml, and the refusals (NaN, a quaternion off the unit sphere,
a frame other than LOCAL_NED) as None, so the vehicle counts a bad setpoint and flies on.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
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
#: SET_ATTITUDE_TARGET's payload as ``Vehicle.receive_attitude_target_values`` reads it:
#: (field, values) in wire order (common.xml's fields sorted by type size, as pymavlink's
#: ``ordered_fieldnames`` and ``lengths`` give them); a dialect that differs (a new
#: extension field) keeps the message-object path.
ATTITUDE_TARGET_WIRE_ORDER = (("time_boot_ms", 1), ("q", 4), ("body_roll_rate", 1),
                              ("body_pitch_rate", 1), ("body_yaw_rate", 1), ("thrust", 1),
                              ("target_system", 1), ("target_component", 1),
                              ("type_mask", 1))  # fmt: skip
#: thrust_body when the message has none (a dialect without the field, or all zeros).
_NO_THRUST_BODY = (0.0, 0.0, 0.0)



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
    """SET_ATTITUDE_TARGET -> paper-frame setpoint (``attitude_target_setpoint``)."""
    return attitude_target_setpoint(msg.type_mask, msg.q, msg.body_roll_rate,
                                    msg.body_pitch_rate, msg.body_yaw_rate, msg.thrust,
                                    getattr(msg, "thrust_body", None))  # fmt: skip


def attitude_target_setpoint(
    type_mask: int, q: Sequence[float], body_roll_rate: float, body_pitch_rate: float,
    body_yaw_rate: float, thrust: float, thrust_body: Sequence[float] | None,
) -> AttitudeSetpoint | None:  # fmt: skip
    """SET_ATTITUDE_TARGET's fields -> paper-frame setpoint, honouring type_mask (contract
    §9.1); from a message object or straight from a frame's payload (the lockstep path).

    q is NED -> FRD; it is not looked at when ATTITUDE_IGNORE is set (MAVSDK then sends
    zeros). thrust 0..1 (clamped), or -thrust_body[2] with THRUST_BODY_SET (zeros when the
    dialect has no thrust_body). None if malformed: a NaN anywhere used, or a quaternion
    whose norm is off 1 by more than ``QUATERNION_NORM_TOLERANCE`` (a sender's bug, not
    rounding: float32 is good to 1e-7). Written out field by field: this runs once per
    lockstep step.
    """
    mask = type_mask
    angles = None
    if not mask & _IGN_ATTITUDE:
        q0, q1, q2, q3 = float(q[0]), float(q[1]), float(q[2]), float(q[3])
        norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        if not (math.isfinite(norm) and abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE):
            return None
        angles = euler_ned_to_nwu(*quaternion_to_euler(q0 / norm, q1 / norm, q2 / norm,
                                                       q3 / norm))  # fmt: skip
    # FRD body rates -> FLU: roll as is, pitch and yaw negated.
    roll_rate = pitch_rate = yaw_rate = None
    if not mask & _IGN_ROLL_RATE:
        if not math.isfinite(body_roll_rate):
            return None
        roll_rate = 1.0 * body_roll_rate
    if not mask & _IGN_PITCH_RATE:
        if not math.isfinite(body_pitch_rate):
            return None
        pitch_rate = -1.0 * body_pitch_rate
    if not mask & _IGN_YAW_RATE:
        if not math.isfinite(body_yaw_rate):
            return None
        yaw_rate = -1.0 * body_yaw_rate
    value: float | None
    if mask & _IGN_THROTTLE:
        value = None
    elif mask & _THRUST_BODY_SET:
        value = -float((thrust_body or _NO_THRUST_BODY)[2])
    else:
        value = float(thrust)
    if value is not None:
        if not math.isfinite(value):
            return None
        value = max(0.0, min(1.0, value))
    return AttitudeSetpoint(angles, (roll_rate, pitch_rate, yaw_rate), value)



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
