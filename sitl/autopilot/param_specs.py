"""The vehicle's parameter table: HOSMC gains, mode and failsafe settings, stream rates,
read-only vehicle facts. PX4's names where PX4 has the parameter (commander_params.c,
mc_pos_control_params.c), QL_* for what is this simulator's own."""

from __future__ import annotations

import math

from sitl.autopilot.config import LOCKSTEP_PARAM, M, VehicleConfig
from sitl.autopilot.parameters import INT32, ParamSpec, gain_param_names
from sitl.autopilot.telemetry import DEFAULT_RATES_HZ


def vehicle_parameter_specs(config: VehicleConfig) -> list[ParamSpec]:
    """The parameter table: HOSMC gains, mode/failsafe settings, read-only vehicle facts."""
    quad = config.quad
    outer = config.outer
    specs: list[ParamSpec] = []
    channels = (("Z", "altitude z"), ("PHI", "roll phi"), ("THE", "pitch theta"),
                ("PSI", "yaw psi"))  # fmt: skip
    for (name, what), g in zip(channels, config.gains.channels(), strict=True):
        lam, alpha, c = gain_param_names(name)
        specs += [
            ParamSpec(lam, g.lam, f"HOSMC {what}: lambda of eq. 3.3 (Table I)", minimum=0.0,
                      maximum=1e4),
            ParamSpec(alpha, g.alpha, f"HOSMC {what}: alpha of eq. 3.3 (Table I)", minimum=0.0,
                      maximum=1e4),
            ParamSpec(c, g.surface_c_per_s, f"HOSMC {what}: sliding surface c", minimum=0.0,
                      maximum=1e3, unit="1/s"),
        ]  # fmt: skip
    specs += [
        ParamSpec(
            "COM_OF_LOSS_T",
            1.0,
            "Offboard setpoint loss timeout",
            minimum=0.0,
            maximum=60.0,
            unit="s",
        ),
        ParamSpec(
            "COM_OBL_RC_ACT",
            5,
            "Offboard loss action: 0 Pos 1 Alt 2 Stab 3 RTL 4 Land 5 Hold 6 Terminate 7 Disarm",
            INT32,
            0,
            7,
        ),
        ParamSpec(
            "NAV_DLL_ACT",
            0,
            "GCS link loss action: 0 off 1 Hold 2 Return 3 Land 5 Terminate 6 Disarm",
            INT32,
            0,
            6,
        ),
        ParamSpec(
            "COM_DL_LOSS_T",
            10.0,
            "GCS link loss timeout (GCS heartbeats)",
            minimum=5.0,
            maximum=300.0,
            unit="s",
        ),
        ParamSpec(
            "COM_DISARM_LAND",
            2.0,
            "Disarm after landing (0: never)",
            minimum=0.0,
            maximum=20.0,
            unit="s",
        ),
        ParamSpec(
            "COM_DISARM_PRFLT",
            10.0,
            "Disarm if not taking off (0: never)",
            minimum=0.0,
            maximum=60.0,
            unit="s",
        ),
        ParamSpec(
            "MIS_TAKEOFF_ALT",
            2.5,
            "Takeoff altitude above home",
            minimum=0.5,
            maximum=100.0,
            unit="m",
        ),
        ParamSpec("NAV_ACC_RAD", 10.0, "Mission waypoint acceptance radius (PX4 default 10 m)",
                  minimum=0.05, maximum=200.0, unit="m"),
        ParamSpec("MPC_XY_CRUISE", outer.max_speed_xy_m_s,
                  "Mission cruise speed (PX4 default 5 m/s)", minimum=0.5, maximum=20.0,
                  unit="m/s"),
        ParamSpec(
            "RTL_RETURN_ALT",
            30.0,
            "Return altitude above home",
            minimum=0.0,
            maximum=150.0,
            unit="m",
        ),
        ParamSpec(
            "MPC_TKO_SPEED",
            outer.climb_speed_m_s,
            "Takeoff climb rate",
            minimum=0.1,
            maximum=5.0,
            unit="m/s",
        ),
        ParamSpec(
            "MPC_LAND_SPEED", 0.7, "Landing descent rate", minimum=0.1, maximum=3.0, unit="m/s"
        ),
        ParamSpec("MPC_XY_P", outer.pos_p_per_s, "Position loop P", minimum=0.0, maximum=5.0),
        ParamSpec(
            "MPC_XY_VEL_P_ACC", outer.vel_p_per_s, "Velocity loop P", minimum=0.0, maximum=10.0
        ),
        ParamSpec(
            "MPC_XY_VEL_MAX",
            outer.max_speed_xy_m_s,
            "Horizontal speed limit",
            minimum=0.1,
            maximum=20.0,
            unit="m/s",
        ),
        ParamSpec(
            "MPC_TILTMAX_AIR",
            math.degrees(outer.max_tilt_rad),
            "Tilt limit",
            minimum=5.0,
            maximum=80.0,
            unit="deg",
        ),
        ParamSpec(
            "MPC_THR_HOVER",
            quad.hover_thrust_n / quad.max_thrust_n,
            "Hover thrust, normalised (read-only: from the model)",
            read_only=True,
        ),
        ParamSpec(
            "QL_THR_MAX_N",
            quad.max_thrust_n,
            "Collective thrust that SET_ATTITUDE_TARGET thrust 1.0 stands for",
            read_only=True,
            unit="N",
        ),
        ParamSpec("QL_MASS_KG", quad.mass_kg, "Vehicle mass (Table II)", read_only=True),
        ParamSpec("QL_ARM_M", quad.arm_length_m, "Arm length (Table II)", read_only=True),
        ParamSpec("QL_PHYS_HZ", config.physics_rate_hz, "Physics rate", read_only=True),
        ParamSpec(
            LOCKSTEP_PARAM,
            round((config.lockstep_period_s or 0.0) * 1e6),
            "Lockstep period: simulated time one setpoint advances (0: free-running)",
            INT32,
            0,
            10**6,
            read_only=True,
            unit="us",
        ),  # fmt: skip
        ParamSpec(
            "MAV_SYS_ID", config.system_id, "MAVLink system id", INT32, 1, 254, read_only=True
        ),
        ParamSpec(
            "MAV_TYPE", M.MAV_TYPE_QUADROTOR, "MAVLink vehicle type", INT32, 0, 100, read_only=True
        ),
        ParamSpec(
            "SYS_AUTOSTART", 10016, "Airframe (PX4 none_iris)", INT32, 0, 10**7, read_only=True
        ),
        ParamSpec(
            "SYS_FAILURE_EN", 0, "Failure injection (MAV_CMD_INJECT_FAILURE): 0 off, 1 on (PX4)",
            INT32, 0, 1,
        ),
        ParamSpec(
            "MPC_XY_VEL_I_ACC", outer.vel_i_per_s2, "Velocity loop I", minimum=0.0, maximum=60.0
        ),
    ]
    for key, msg_id in (("ATT", M.MAVLINK_MSG_ID_ATTITUDE),
                        ("ATTQ", M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION),
                        ("LPOS", M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
                        ("GPOS", M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT),
                        ("IMU", M.MAVLINK_MSG_ID_HIGHRES_IMU),
                        ("ATTSP", M.MAVLINK_MSG_ID_ATTITUDE_TARGET)):  # fmt: skip
        specs.append(ParamSpec(f"QL_SR_{key}", DEFAULT_RATES_HZ[msg_id],
                               f"Stream rate of message {msg_id} (0: off)", minimum=0.0,
                               maximum=config.physics_rate_hz, unit="Hz"))  # fmt: skip
    return specs


STREAM_PARAMS = {
    "QL_SR_ATT": M.MAVLINK_MSG_ID_ATTITUDE,
    "QL_SR_ATTQ": M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "QL_SR_LPOS": M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "QL_SR_GPOS": M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "QL_SR_IMU": M.MAVLINK_MSG_ID_HIGHRES_IMU,
    "QL_SR_ATTSP": M.MAVLINK_MSG_ID_ATTITUDE_TARGET,
}


