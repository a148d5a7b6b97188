"""A PX4-style PID cascade in the HOSMC's role: the four inner channels z, phi, theta, psi.

The baseline the paper's super-twisting controller is compared with (issue 13 item 3;
shared/reference/robustness.md §4; docs/pid.md). Same inputs and outputs as
``quadlink.control.hosmc.hosmc_step``: the 12-state the controller sees, the 12-vector
reference the SITL builds (z, vz, phi, theta, psi and their rates), U1..U4 out (N, N m).

- z: altitude P (MPC_Z_P) -> vertical velocity PID in m/s^2 (MPC_Z_VEL_*_ACC, |I_z| <= g,
  integration frozen while the thrust is at a limit in the error's direction) ->
  collective thrust normalised by the hover thrust, T = T_h (g + a_z) / (g cos tilt_sp)
  (PX4's T = [a_z T_h/g - T_h] / (e_z . b_z) with NED's a_z = -a_up), clamped to
  [MPC_THR_MIN, MPC_THR_MAX] (PositionControl.cpp, §4.4).
- attitude: PX4's quaternion P with yaw weight (AttitudeControl.cpp steps 1-5, §4.2; the
  newest reference model in front of it is left out) -> body-rate setpoint, limited ->
  rate PID with D on the filtered gyro derivative, i_f factor, integrator limits
  MC_*R_INT_LIM and saturation-aware integration (rate_control.cpp, §4.3) -> torque
  normalised to [-1, 1].
- normalised -> physical (§4.6, PX4's pseudo-inverse allocation on a plus quad):
  U1 = 4 T_max T_n, U2,3 = 2 l T_max tau_n, U4 = 4 k_m T_max tau_n with k_m = d / b.

Frames: paper frame, NWU world and FLU body; the quaternions are the body-to-world
rotation of ``quadlink.frames.euler_to_quaternion``. Assumption: the paper's model drives
(phi', theta', psi') with the body torques directly (eq. 2.31-2.33, sitl/plant/dynamics.py), so
its body rates ARE the Euler rates; the gyro here is state[P], state[Q], state[R], and the
body-frame rate setpoint of the quaternion law is applied to them unchanged.

``thrust_ff_n`` keeps the HOSMC's meaning, "the hover thrust to feed forward, N, tilt
compensated": > 0 it replaces MPC_THR_HOVER by thrust_ff_n / (4 T_max) (the role of PX4's
hover-thrust estimator); 0 uses the gains' MPC_THR_HOVER (PX4 always normalises).

Public API (stable; the world loop and the SITL call ``inner_step``):
``PidGains``, ``pid_gains_for``, ``PAPER_PID_GAINS``, ``PID_STATE_SIZE``,
``new_pid_state``, ``pid_step``, ``z_chain``, ``inner_step``, ``Pid``; the codes in
``quadlink.control.select``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from quadlink.control.hosmc import hosmc_step
from quadlink.control.select import CONTROLLER_HOSMC, CONTROLLER_NAMES, CONTROLLER_PID
from quadlink.frames import euler_to_quaternion, wrap_angle_kernel
from quadlink.jit import kernel
from quadlink.model import PAPER_PARAMS, PHI, PSI, STATE_SIZE, THETA, VZ, QuadParams, Z

__all__ = [
    "CONTROLLER_HOSMC", "CONTROLLER_NAMES", "CONTROLLER_PID", "PAPER_PID_GAINS",
    "PID_STATE_SIZE", "Pid", "PidGains", "inner_step", "new_pid_state", "pid_gains_for",
    "pid_step", "z_chain",
]  # fmt: skip

#: PX4's i_f reference rate: i_f = max(0, 1 - (e / 400 deg/s)^2) (rate_control.cpp, §4.3).
I_FACTOR_RATE_RAD_S = math.radians(400.0)

# PX4 SIH quad (simulator's defaults, shared/reference/robustness.md §3 and §4.6), the
# airframe on which PX4's default rate gains give their crossover: normalised torque 1
# is 2 l T_max = 2.83 N m about x/y and 4 Q_max = 4 x 0.1 N m about z; I = 0.025/0.025/0.03.
SIH_ROLL_PITCH_TORQUE_PER_UNIT_N_M = 2.83
SIH_YAW_TORQUE_PER_UNIT_N_M = 4.0 * 0.1
SIH_IXX_KG_M2 = 0.025
SIH_IYY_KG_M2 = 0.025
SIH_IZZ_KG_M2 = 0.03


@dataclass(frozen=True, slots=True)
class PidGains:
    """PX4's parameters (names lower-cased, defaults PX4's, §4.5) plus the airframe map.

    Build it with ``pid_gains_for(params)``: that sets the airframe fields and the two
    PX4 values that depend on the airframe (MPC_THR_HOVER and MC_*RATE_K). Angles are
    rad and rates rad/s here where PX4 takes degrees.
    """

    # --- airframe map (§4.6), no PX4 default: from QuadParams --------------------------
    max_thrust_n: float
    """4 T_max: collective thrust at normalised thrust 1 (U1 = 4 T_max T_n), N."""
    roll_pitch_torque_per_unit_n_m: float
    """2 l T_max: roll/pitch torque at normalised torque 1 (U2,3 = 2 l T_max tau_n), N m."""
    yaw_torque_per_unit_n_m: float
    """4 k_m T_max, k_m = d/b: yaw torque at normalised torque 1 (U4), N m."""
    gravity_m_s2: float
    """g of the hover-thrust normalisation and of the |I_z| <= g limit, m/s^2."""
    # --- vertical (multicopter_position_control_*_params.yaml) --------------------------
    mpc_thr_hover: float = 0.5
    """MPC_THR_HOVER: normalised thrust that holds hover (PX4 0.5; airframe: m g / 4 T_max)."""
    mpc_z_p: float = 1.0
    """MPC_Z_P: vertical velocity setpoint per metre of altitude error, 1/s."""
    mpc_z_vel_p_acc: float = 4.0
    """MPC_Z_VEL_P_ACC: vertical acceleration per m/s of velocity error, 1/s."""
    mpc_z_vel_i_acc: float = 2.0
    """MPC_Z_VEL_I_ACC: integral gain, m/s^2 per m of integrated velocity error, 1/s^2."""
    mpc_z_vel_d_acc: float = 0.0
    """MPC_Z_VEL_D_ACC: m/s^2 per m/s^2 of measured vertical acceleration (on the measurement)."""
    mpc_z_vel_max_up: float = 3.0
    """MPC_Z_VEL_MAX_UP: climb-rate limit of the altitude loop, m/s."""
    mpc_z_vel_max_dn: float = 1.5
    """MPC_Z_VEL_MAX_DN: descent-rate limit of the altitude loop, m/s."""
    mpc_veld_lp_hz: float = 5.0
    """MPC_VELD_LP: low-pass cut-off of the velocity derivative (the D input), Hz."""
    mpc_thr_min: float = 0.12
    """MPC_THR_MIN: lowest normalised collective thrust in flight."""
    mpc_thr_max: float = 1.0
    """MPC_THR_MAX: highest normalised collective thrust."""
    mpc_tiltmax_air_rad: float = math.radians(45.0)
    """MPC_TILTMAX_AIR (45 deg): caps the tilt the thrust projection divides by."""
    # --- attitude (mc_att_control_params.yaml) ------------------------------------------
    mc_roll_p: float = 4.0
    """MC_ROLL_P: roll-rate setpoint per rad of attitude error, 1/s."""
    mc_pitch_p: float = 4.0
    """MC_PITCH_P, 1/s."""
    mc_yaw_p: float = 2.8
    """MC_YAW_P, 1/s (divided by MC_YAW_WEIGHT inside, as setProportionalGain does)."""
    mc_yaw_weight: float = 0.4
    """MC_YAW_WEIGHT: share of the yaw error corrected together with roll/pitch, 0..1."""
    mc_rollrate_max_rad_s: float = math.radians(220.0)
    """MC_ROLLRATE_MAX (220 deg/s), rad/s."""
    mc_pitchrate_max_rad_s: float = math.radians(220.0)
    """MC_PITCHRATE_MAX (220 deg/s), rad/s."""
    mc_yawrate_max_rad_s: float = math.radians(200.0)
    """MC_YAWRATE_MAX (200 deg/s), rad/s."""
    # --- body rates (mc_rate_control_params.yaml); torque in normalised units ----------
    mc_rollrate_p: float = 0.15
    """MC_ROLLRATE_P: normalised torque per rad/s, s."""
    mc_rollrate_i: float = 0.2
    """MC_ROLLRATE_I: normalised torque per rad of integrated rate error."""
    mc_rollrate_d: float = 0.003
    """MC_ROLLRATE_D: normalised torque per rad/s^2 of measured angular acceleration, s^2."""
    mc_rollrate_ff: float = 0.0
    """MC_ROLLRATE_FF: normalised torque per rad/s of rate setpoint, s."""
    mc_rollrate_k: float = 1.0
    """MC_ROLLRATE_K: multiplies P, I and D (PX4 1.0; airframe: crossover kept, see docs)."""
    mc_pitchrate_p: float = 0.15
    """MC_PITCHRATE_P, s."""
    mc_pitchrate_i: float = 0.2
    """MC_PITCHRATE_I."""
    mc_pitchrate_d: float = 0.003
    """MC_PITCHRATE_D, s^2."""
    mc_pitchrate_ff: float = 0.0
    """MC_PITCHRATE_FF, s."""
    mc_pitchrate_k: float = 1.0
    """MC_PITCHRATE_K."""
    mc_yawrate_p: float = 0.2
    """MC_YAWRATE_P, s."""
    mc_yawrate_i: float = 0.1
    """MC_YAWRATE_I."""
    mc_yawrate_d: float = 0.0
    """MC_YAWRATE_D, s^2."""
    mc_yawrate_ff: float = 0.0
    """MC_YAWRATE_FF, s."""
    mc_yawrate_k: float = 1.0
    """MC_YAWRATE_K."""
    mc_rr_int_lim: float = 0.30
    """MC_RR_INT_LIM: |roll-rate integrator| bound, normalised torque."""
    mc_pr_int_lim: float = 0.30
    """MC_PR_INT_LIM, normalised torque."""
    mc_yr_int_lim: float = 0.30
    """MC_YR_INT_LIM, normalised torque."""
    mc_yaw_tq_cutoff_hz: float = 2.0
    """MC_YAW_TQ_CUTOFF: low-pass on the yaw torque, Hz (0: off)."""
    imu_dgyro_cutoff_hz: float = 20.0
    """IMU_DGYRO_CUTOFF: low-pass on the gyro derivative the D term reads, Hz (PX4 20;
    PX4's filter is 2nd-order Butterworth, this one 1st-order)."""
    saturation_aware: bool = True
    """Stop integrating into a saturated output (PX4's allocator feedback; see ``pid_step``)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = float(getattr(self, f.name))
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"PidGains.{f.name} must be finite and >= 0, got {value!r}")
        for name in ("max_thrust_n", "roll_pitch_torque_per_unit_n_m",
                     "yaw_torque_per_unit_n_m", "gravity_m_s2", "mpc_thr_hover"):  # fmt: skip
            if not getattr(self, name) > 0.0:
                raise ValueError(f"PidGains.{name} must be > 0")
        if not 0.0 <= self.mc_yaw_weight <= 1.0:
            raise ValueError("PidGains.mc_yaw_weight must be in [0, 1]")
        if not self.mpc_thr_min <= self.mpc_thr_max:
            raise ValueError("PidGains.mpc_thr_min must not exceed mpc_thr_max")

    def as_array(self) -> np.ndarray:
        """Pack into the float64 vector ``pid_step`` takes (order: the ``G_*`` indices)."""
        return np.array([float(getattr(self, f.name)) for f in fields(self)], dtype=np.float64)


# Positions in PidGains.as_array() (the field order above).
(
    G_THRUST_UNIT, G_ROLL_PITCH_UNIT, G_YAW_UNIT, G_GRAVITY,
    G_THR_HOVER, G_Z_P, G_ZV_P, G_ZV_I, G_ZV_D, G_ZV_MAX_UP, G_ZV_MAX_DN, G_VELD_LP,
    G_THR_MIN, G_THR_MAX, G_TILT_MAX,
    G_ROLL_P, G_PITCH_P, G_YAW_P, G_YAW_WEIGHT, G_ROLLRATE_MAX, G_PITCHRATE_MAX, G_YAWRATE_MAX,
    G_RR_P, G_RR_I, G_RR_D, G_RR_FF, G_RR_K,
    G_PR_P, G_PR_I, G_PR_D, G_PR_FF, G_PR_K,
    G_YR_P, G_YR_I, G_YR_D, G_YR_FF, G_YR_K,
    G_RR_INT_LIM, G_PR_INT_LIM, G_YR_INT_LIM, G_YAW_TQ_CUTOFF, G_DGYRO_CUTOFF, G_SAT_AWARE,
) = range(43)  # fmt: skip
PID_GAINS_SIZE = 43
#: Stride between the roll, pitch and yaw rate-gain groups (P, I, D, FF, K).
_RATE_GROUP = G_PR_P - G_RR_P


def pid_gains_for(params: QuadParams, **px4: float) -> PidGains:
    """PX4's defaults on this airframe; ``px4`` overrides any PX4 field by name.

    - MPC_THR_HOVER = m g / (4 T_max), the airframe's true hover (0.416 for Table II).
    - MC_*RATE_K = (PX4 SIH torque per unit / I) / (this airframe's torque per unit / I):
      the rate-loop crossover K P (torque per unit) / I (§4.6) stays what PX4's defaults
      give on the SIH quad, 17 rad/s about x/y and 2.7 rad/s about z. The paper's vehicle
      has 5.2 times SIH's roll authority per inertia, so unscaled gains would cross over
      at 88 rad/s, past what the motor lag of the robustness suite allows.
    Vertical and attitude gains are in m/s^2 per m/s and 1/s, airframe-free once the
    thrust is normalised by hover; they stay PX4's.
    """
    t_max = params.max_rotor_thrust_n
    roll_unit = 2.0 * params.arm_length_m * t_max
    yaw_unit = 4.0 * (params.yaw_drag_coeff_n_m_s2 / params.lift_coeff_n_s2) * t_max
    scaled: dict[str, float] = {
        "mpc_thr_hover": params.hover_thrust_n / (4.0 * t_max),
        "mc_rollrate_k": (SIH_ROLL_PITCH_TORQUE_PER_UNIT_N_M / SIH_IXX_KG_M2)
        / (roll_unit / params.ixx_kg_m2),
        "mc_pitchrate_k": (SIH_ROLL_PITCH_TORQUE_PER_UNIT_N_M / SIH_IYY_KG_M2)
        / (roll_unit / params.iyy_kg_m2),
        "mc_yawrate_k": (SIH_YAW_TORQUE_PER_UNIT_N_M / SIH_IZZ_KG_M2)
        / (yaw_unit / params.izz_kg_m2),
    }
    scaled.update(px4)
    return PidGains(
        max_thrust_n=4.0 * t_max,
        roll_pitch_torque_per_unit_n_m=roll_unit,
        yaw_torque_per_unit_n_m=yaw_unit,
        gravity_m_s2=params.gravity_m_s2,
        **scaled,  # type: ignore[arg-type]
    )


#: PX4's defaults scaled to the paper's Table II airframe.
PAPER_PID_GAINS = pid_gains_for(PAPER_PARAMS)

# Positions in the PID state (``new_pid_state``).
(
    S_INITIALISED,  # 0 before the first step: no previous gyro/velocity to differentiate
    S_Z_INT,  # vertical velocity integrator, m/s^2
    S_VZ_PREV,  # last measured vertical velocity, m/s
    S_VZ_DOT,  # filtered vertical acceleration, m/s^2
    S_RATE_INT,  # 3 slots: rate integrators roll, pitch, yaw, normalised torque
    _S_RATE_INT_1,
    _S_RATE_INT_2,
    S_RATE_PREV,  # 3 slots: last gyro, rad/s
    _S_RATE_PREV_1,
    _S_RATE_PREV_2,
    S_RATE_DOT,  # 3 slots: filtered angular acceleration, rad/s^2
    _S_RATE_DOT_1,
    _S_RATE_DOT_2,
    S_YAW_TORQUE,  # low-passed yaw torque, normalised
    S_SAT,  # 4 slots, thrust, roll, pitch, yaw: +1 / -1 saturated up / down, 0 free
    _S_SAT_1,
    _S_SAT_2,
    _S_SAT_3,
) = range(18)
PID_STATE_SIZE = 18


def new_pid_state() -> np.ndarray:
    """A PID state at rest (integrators and filters empty): zeros of ``PID_STATE_SIZE``."""
    return np.zeros(PID_STATE_SIZE, dtype=np.float64)


@kernel
def _lowpass_alpha(cutoff_hz: float, dt_s: float) -> float:
    """Weight of the new sample in PX4's first-order low-pass (AlphaFilter:
    alpha = dt / (dt + 1 / (2 pi f_c))); 1 = off."""
    if cutoff_hz <= 0.0:
        return 1.0
    return dt_s / (dt_s + 1.0 / (2.0 * math.pi * cutoff_hz))


@kernel
def _clamp(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


@kernel
def _qmul(
    aw: float, ax: float, ay: float, az: float, bw: float, bx: float, by: float, bz: float
) -> tuple[float, float, float, float]:
    """Hamilton product a b."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@kernel
def _dcm_z(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Third column of the rotation matrix of q (matrix::Quaternion::dcm_z)."""
    return 2.0 * (w * y + x * z), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z


@kernel
def _quat_between(
    sx: float, sy: float, sz: float, dx: float, dy: float, dz: float
) -> tuple[float, float, float, float]:
    """Shortest rotation taking unit vector s to d (matrix::Quaternion(src, dst))."""
    cx, cy, cz = sy * dz - sz * dy, sz * dx - sx * dz, sx * dy - sy * dx
    dot = sx * dx + sy * dy + sz * dz
    if math.sqrt(cx * cx + cy * cy + cz * cz) < 1e-5 and dot < 0.0:
        # Opposite vectors: turn about the world axis least aligned with s.
        ax, ay, az = abs(sx), abs(sy), abs(sz)
        if ax < ay:
            ex, ey, ez = (1.0, 0.0, 0.0) if ax < az else (0.0, 0.0, 1.0)
        else:
            ex, ey, ez = (0.0, 1.0, 0.0) if ay < az else (0.0, 0.0, 1.0)
        w = 0.0
        cx, cy, cz = sy * ez - sz * ey, sz * ex - sx * ez, sx * ey - sy * ex
    else:
        w = dot + math.sqrt((sx * sx + sy * sy + sz * sz) * (dx * dx + dy * dy + dz * dz))
    n = math.sqrt(w * w + cx * cx + cy * cy + cz * cz)
    return w / n, cx / n, cy / n, cz / n


@kernel
def _canonical(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """q or -q, whichever has w >= 0 (the same rotation, the short way)."""
    if w < 0.0:
        return -w, -x, -y, -z
    return w, x, y, z


@kernel
def attitude_rate_setpoint(
    phi: float, theta: float, psi: float, phi_sp: float, theta_sp: float, psi_sp: float,
    yaw_rate_sp: float, gains: np.ndarray,
) -> tuple[float, float, float]:  # fmt: skip
    """PX4's quaternion attitude P with yaw weight (AttitudeControl::update, §4.2 1-5):
    the body-rate setpoint (rad/s, FLU) that turns attitude (phi, theta, psi) toward the
    setpoint, roll/pitch first, plus the world-z yaw-rate feed-forward, each limited."""
    qw, qx, qy, qz = euler_to_quaternion(phi, theta, psi)
    dw, dx, dy, dz = euler_to_quaternion(phi_sp, theta_sp, psi_sp)
    # 2. The reduced setpoint: only the thrust axis moved, from e_z(q) to e_z(q_d).
    ezx, ezy, ezz = _dcm_z(qw, qx, qy, qz)
    edx, edy, edz = _dcm_z(dw, dx, dy, dz)
    rw, rx, ry, rz = _quat_between(ezx, ezy, ezz, edx, edy, edz)
    if abs(rx) > 1.0 - 1e-5 or abs(ry) > 1.0 - 1e-5:
        rw, rx, ry, rz = dw, dx, dy, dz  # thrust axes opposite: full attitude instead
    else:
        rw, rx, ry, rz = _qmul(rw, rx, ry, rz, qw, qx, qy, qz)
    # 3. Mix in only MC_YAW_WEIGHT of the remaining yaw rotation.
    mw, mx, my, mz = _qmul(rw, -rx, -ry, -rz, dw, dx, dy, dz)
    mw, mx, my, mz = _canonical(mw, mx, my, mz)
    weight = gains[G_YAW_WEIGHT]
    mw = _clamp(mw, -1.0, 1.0)
    mz = _clamp(mz, -1.0, 1.0)
    tw, tx, ty, tz = _qmul(rw, rx, ry, rz, math.cos(weight * math.acos(mw)), 0.0, 0.0,
                           math.sin(weight * math.asin(mz)))  # fmt: skip
    # 4. Error rotation from q to that setpoint, as 2 Im(q_e) (sin(angle/2) x axis).
    ew, ex, ey, ez = _qmul(qw, -qx, -qy, -qz, tw, tx, ty, tz)
    ew, ex, ey, ez = _canonical(ew, ex, ey, ez)
    yaw_gain = gains[G_YAW_P] / weight if weight > 1e-4 else gains[G_YAW_P]
    # 5. Rate setpoint, plus the yaw-rate feed-forward about world z seen in the body.
    wx, wy, wz = _dcm_z(qw, -qx, -qy, -qz)
    p_sp = 2.0 * ex * gains[G_ROLL_P] + wx * yaw_rate_sp
    q_sp = 2.0 * ey * gains[G_PITCH_P] + wy * yaw_rate_sp
    r_sp = 2.0 * ez * yaw_gain + wz * yaw_rate_sp
    return (
        _clamp(p_sp, -gains[G_ROLLRATE_MAX], gains[G_ROLLRATE_MAX]),
        _clamp(q_sp, -gains[G_PITCHRATE_MAX], gains[G_PITCHRATE_MAX]),
        _clamp(r_sp, -gains[G_YAWRATE_MAX], gains[G_YAWRATE_MAX]),
    )


@kernel
def z_chain(
    z_m: float, vz_m_s: float, z_sp_m: float, vz_ff_m_s: float, cos_tilt_sp: float,
    hover_norm: float, pid_state: np.ndarray, gains: np.ndarray, dt_s: float,
) -> float:  # fmt: skip
    """PX4's vertical cascade, z up: normalised collective thrust in [THR_MIN, THR_MAX].

    Altitude P (+ the velocity feed-forward) -> climb-rate setpoint within the limits ->
    velocity PID (D on the filtered measured acceleration) in m/s^2 -> T = T_h (g + a) /
    (g cos tilt_sp). The integrator then advances (as PositionControl does, after the
    output), frozen while the thrust sits at a limit in the error's direction, and is
    kept within |I_z| <= g. ``hover_norm`` is T_h, normalised; ``cos_tilt_sp`` is e_z . b_z
    of the attitude setpoint, floored at cos(MPC_TILTMAX_AIR).
    """
    g = gains[G_GRAVITY]
    vz_sp = gains[G_Z_P] * (z_sp_m - z_m) + vz_ff_m_s
    vz_sp = _clamp(vz_sp, -gains[G_ZV_MAX_DN], gains[G_ZV_MAX_UP])
    error = vz_sp - vz_m_s
    if pid_state[S_INITIALISED] == 0.0:
        pid_state[S_VZ_PREV] = vz_m_s
        pid_state[S_VZ_DOT] = 0.0
    elif dt_s > 0.0:
        raw = (vz_m_s - pid_state[S_VZ_PREV]) / dt_s
        pid_state[S_VZ_DOT] += _lowpass_alpha(gains[G_VELD_LP], dt_s) * (raw - pid_state[S_VZ_DOT])
        pid_state[S_VZ_PREV] = vz_m_s
    accel = (gains[G_ZV_P] * error + pid_state[S_Z_INT]
             - gains[G_ZV_D] * pid_state[S_VZ_DOT])  # fmt: skip
    cos_tilt = max(cos_tilt_sp, math.cos(gains[G_TILT_MAX]))
    thrust = hover_norm * (g + accel) / (g * cos_tilt)
    saturated = 0.0
    if thrust >= gains[G_THR_MAX]:
        saturated = 1.0
    elif thrust <= gains[G_THR_MIN]:
        saturated = -1.0
    pid_state[S_SAT] = saturated
    if dt_s > 0.0 and not (saturated * error > 0.0 or (saturated != 0.0 and error == 0.0)):
        integral = pid_state[S_Z_INT] + gains[G_ZV_I] * error * dt_s
        pid_state[S_Z_INT] = _clamp(integral, -g, g)
    pid_state[S_INITIALISED] = 1.0
    return _clamp(thrust, gains[G_THR_MIN], gains[G_THR_MAX])


@kernel
def _rate_axis(
    axis: int, rate_sp: float, rate: float, pid_state: np.ndarray, gains: np.ndarray,
    int_limit: float, dt_s: float, first: bool,
) -> float:  # fmt: skip
    """One axis of PX4's rate PID (RateControl::update): normalised torque, clamped to
    [-1, 1]; then the integrator step with saturation awareness and the i_f factor."""
    base = G_RR_P + axis * _RATE_GROUP
    k = gains[base + 4]
    error = rate_sp - rate
    torque = (k * gains[base] * error + pid_state[S_RATE_INT + axis]
              - k * gains[base + 2] * pid_state[S_RATE_DOT + axis]
              + gains[base + 3] * rate_sp)  # fmt: skip
    if axis == 2:
        lp = _lowpass_alpha(gains[G_YAW_TQ_CUTOFF], dt_s) if dt_s > 0.0 else 0.0
        if first:
            lp = 1.0
        pid_state[S_YAW_TORQUE] += lp * (torque - pid_state[S_YAW_TORQUE])
        torque = pid_state[S_YAW_TORQUE]
    told = pid_state[S_SAT + 1 + axis]
    saturated = 1.0 if torque >= 1.0 else (-1.0 if torque <= -1.0 else 0.0)
    if gains[G_SAT_AWARE] != 0.0 and dt_s > 0.0:
        if saturated > 0.0 or told > 0.0:
            error = min(error, 0.0)
        if saturated < 0.0 or told < 0.0:
            error = max(error, 0.0)
    pid_state[S_SAT + 1 + axis] = saturated
    if dt_s > 0.0:
        i_factor = error / I_FACTOR_RATE_RAD_S
        i_factor = max(0.0, 1.0 - i_factor * i_factor)
        integral = pid_state[S_RATE_INT + axis] + i_factor * k * gains[base + 1] * error * dt_s
        if math.isfinite(integral):
            pid_state[S_RATE_INT + axis] = _clamp(integral, -int_limit, int_limit)
    return _clamp(torque, -1.0, 1.0)


@kernel
def pid_step(
    state: np.ndarray,
    reference: np.ndarray,
    pid_state: np.ndarray,
    gains_arr: np.ndarray,
    thrust_ff_n: float,
    dt_s: float,
    controls_out: np.ndarray,
    aux_out: np.ndarray,
) -> None:
    """One step of the cascade; the argument meaning of ``hosmc_step``.

    Writes U1..U4 (N, N m) into ``controls_out`` and the channel errors state - reference
    (z, phi, theta, wrapped psi) into ``aux_out``; updates ``pid_state`` in place.

    Saturation awareness: after the step, ``pid_state[S_SAT + 1 + axis]`` (axis 0..2 =
    roll, pitch, yaw) holds +1 / -1 where this step's torque hit +-1. A caller that
    knows more (the mixer could not give the torque) may write +1 / -1 there before the
    next step, as PX4's allocator reports saturation; the next step then integrates
    only errors that move the output away from that limit.
    """
    phi_sp, theta_sp, psi_sp = reference[PHI], reference[THETA], reference[PSI]
    first = pid_state[S_INITIALISED] == 0.0
    # z: hover thrust from the caller's feed-forward if given, else MPC_THR_HOVER.
    unit = gains_arr[G_THRUST_UNIT]
    hover = thrust_ff_n / unit if thrust_ff_n > 0.0 else gains_arr[G_THR_HOVER]
    cos_tilt_sp = math.cos(phi_sp) * math.cos(theta_sp)
    thrust = z_chain(state[Z], state[VZ], reference[Z], reference[VZ], cos_tilt_sp, hover,
                     pid_state, gains_arr, dt_s)  # fmt: skip
    # attitude -> body-rate setpoint (the gyro is the Euler rates: see the module doc)
    p_sp, q_sp, r_sp = attitude_rate_setpoint(
        state[PHI], state[THETA], state[PSI], phi_sp, theta_sp, psi_sp, reference[PSI + 1],
        gains_arr,
    )  # fmt: skip
    if first or dt_s <= 0.0:
        if first:
            for axis in range(3):
                pid_state[S_RATE_PREV + axis] = state[PHI + 1 + 2 * axis]
                pid_state[S_RATE_DOT + axis] = 0.0
    else:
        lp = _lowpass_alpha(gains_arr[G_DGYRO_CUTOFF], dt_s)
        for axis in range(3):
            rate = state[PHI + 1 + 2 * axis]
            raw = (rate - pid_state[S_RATE_PREV + axis]) / dt_s
            pid_state[S_RATE_DOT + axis] += lp * (raw - pid_state[S_RATE_DOT + axis])
            pid_state[S_RATE_PREV + axis] = rate
    roll = _rate_axis(0, p_sp, state[PHI + 1], pid_state, gains_arr, gains_arr[G_RR_INT_LIM],
                      dt_s, first)  # fmt: skip
    pitch = _rate_axis(1, q_sp, state[THETA + 1], pid_state, gains_arr,
                       gains_arr[G_PR_INT_LIM], dt_s, first)  # fmt: skip
    yaw = _rate_axis(2, r_sp, state[PSI + 1], pid_state, gains_arr, gains_arr[G_YR_INT_LIM],
                     dt_s, first)  # fmt: skip
    controls_out[0] = thrust * unit
    controls_out[1] = roll * gains_arr[G_ROLL_PITCH_UNIT]
    controls_out[2] = pitch * gains_arr[G_ROLL_PITCH_UNIT]
    controls_out[3] = yaw * gains_arr[G_YAW_UNIT]
    aux_out[0] = state[Z] - reference[Z]
    aux_out[1] = state[PHI] - phi_sp
    aux_out[2] = state[THETA] - theta_sp
    aux_out[3] = wrap_angle_kernel(state[PSI] - psi_sp)


@kernel
def inner_step(
    controller: int,
    state: np.ndarray,
    reference: np.ndarray,
    hosmc_integrals: np.ndarray,
    hosmc_gains: np.ndarray,
    pid_state: np.ndarray,
    pid_gains: np.ndarray,
    thrust_ff_n: float,
    dt_s: float,
    controls_out: np.ndarray,
    aux_out: np.ndarray,
) -> None:
    """The inner loop the world loop and the SITL call: ``hosmc_step`` for
    CONTROLLER_HOSMC (sigmas in ``aux_out``), ``pid_step`` for CONTROLLER_PID (errors).
    The other controller's state is left untouched."""
    if controller == CONTROLLER_PID:
        pid_step(state, reference, pid_state, pid_gains, thrust_ff_n, dt_s, controls_out,
                 aux_out)  # fmt: skip
    else:
        hosmc_step(state, reference, hosmc_integrals, hosmc_gains, thrust_ff_n, dt_s,
                   controls_out, aux_out)  # fmt: skip


class Pid:
    """The cascade with its state held, for Python callers (tests, tools)."""

    __slots__ = ("gains", "_gain_array", "state", "controls", "errors", "thrust_ff_n")

    def __init__(self, gains: PidGains = PAPER_PID_GAINS, *, thrust_ff_n: float = 0.0) -> None:
        self.gains = gains
        self._gain_array = gains.as_array()
        self.state = new_pid_state()
        """Integrators, filters and saturation flags (``S_*`` slots)."""
        self.controls = np.zeros(4)
        """Last U1..U4."""
        self.errors = np.zeros(4)
        """Last channel errors (z, phi, theta, psi) = state - reference."""
        self.thrust_ff_n = thrust_ff_n
        """Hover thrust, N (0: the gains' MPC_THR_HOVER)."""

    @property
    def gain_array(self) -> np.ndarray:
        return self._gain_array

    def update(self, state: np.ndarray, reference: np.ndarray, dt_s: float) -> np.ndarray:
        """U1..U4 for ``state`` tracking ``reference`` (both 12-vectors); advances by dt_s."""
        if state.shape != (STATE_SIZE,) or reference.shape != (STATE_SIZE,):
            raise ValueError("state and reference must be 12-vectors (paper eq. 2.34)")
        pid_step(state, reference, self.state, self._gain_array, self.thrust_ff_n, dt_s,
                 self.controls, self.errors)  # fmt: skip
        return self.controls

    def reset(self) -> None:
        self.state[:] = 0.0
        self.controls[:] = 0.0
        self.errors[:] = 0.0
