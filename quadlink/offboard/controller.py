"""The offboard control law: an altitude loop (super-twisting or PX4's PID) plus an x/y cascade.

It sees what a companion computer sees over MAVLink (LOCAL_POSITION_NED, ATTITUDE) and
produces what PX4 accepts in OFFBOARD (SET_ATTITUDE_TARGET: attitude quaternion and
normalised collective thrust). The vehicle's own inner loop tracks the attitude.

- z, ``controller="hosmc"`` (default): the paper's super-twisting loop (eq. 3.3, 3.6) on
  altitude, giving thrust in N, normalised by the vehicle's maximum thrust
  (``VehicleModel.max_thrust_n``).
- z, ``controller="pid"``: PX4's vertical cascade (``quadlink.control.pid.z_chain``:
  altitude P -> velocity PID in m/s^2 -> thrust normalised by the hover thrust
  m g / max_thrust), the same thrust output in 0..1; the baseline of issue 13.
- x/y: PX4's cascade (position P -> velocity P -> acceleration -> tilt through the
  thrust line of eq. 2.26), because the paper regulates attitude only and a companion
  program must also hold and move to a position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal, NamedTuple

from quadlink.control.cascade import tilt_for_acceleration_kernel
from quadlink.control.hosmc import PAPER_GAINS
from quadlink.control.pid import PAPER_PID_GAINS, PidGains, new_pid_state, z_chain
from quadlink.control.select import CONTROLLER_NAMES
from quadlink.control.supertwisting import (
    SaturationOn,
    SuperTwisting,
    SuperTwistingGains,
    super_twisting_step,
)
from quadlink.frames import euler_to_quaternion, wrap_angle, wrap_angle_kernel
from quadlink.jit import kernel
from quadlink.model import PAPER_PARAMS
from quadlink.offboard.scenarios import Target

ZStart = Literal["feedforward", "bumpless"]
ControllerName = Literal["hosmc", "pid"]


@dataclass(frozen=True, slots=True)
class VehicleModel:
    """What the controller must know of the vehicle; defaults are quadlink's SITL (Table II)."""

    mass_kg: float = PAPER_PARAMS.mass_kg
    max_thrust_n: float = PAPER_PARAMS.max_thrust_n
    """Collective thrust at normalised thrust 1.0 (the SITL documents 4 b w_max^2)."""
    gravity_m_s2: float = PAPER_PARAMS.gravity_m_s2

    def __post_init__(self) -> None:
        for name in ("mass_kg", "max_thrust_n", "gravity_m_s2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"VehicleModel.{name} must be a positive number, got {value}")

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2


@dataclass(frozen=True, slots=True)
class PositionGains:
    """The x/y cascade; defaults are PX4's multicopter position controller parameters."""

    pos_p_per_s: float = 0.95
    """MPC_XY_P: velocity setpoint per metre of position error."""
    vel_p_per_s: float = 1.8
    """MPC_XY_VEL_P_ACC: acceleration per m/s of velocity error."""
    max_speed_m_s: float = 5.0
    """MPC_XY_VEL_MAX (lowered from 12 m/s for a 0.5 kg vehicle)."""
    max_tilt_rad: float = math.radians(35.0)
    """MPC_TILTMAX_AIR."""


class Estimate(NamedTuple):
    """The vehicle's state as telemetry gives it (NED/FRD, SI). A named tuple, not a
    frozen dataclass: one is made every lockstep step, and a tuple is made in a third
    of the time."""

    north_m: float
    east_m: float
    down_m: float
    v_north_m_s: float
    v_east_m_s: float
    v_down_m_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float

    def is_finite(self) -> bool:
        return all(map(math.isfinite, self))


class Setpoint(NamedTuple):
    """One SET_ATTITUDE_TARGET worth of command (a named tuple, as ``Estimate``)."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    thrust_n: float
    """Collective thrust the altitude loop asked for (before the 0..1 clamp)."""
    thrust_norm: float
    """thrust_n / max_thrust_n, clamped to the 0..1 the vehicle accepts."""
    sigma_z: float
    """Altitude sliding variable (eq. 3.6), for logs and plots; with the PID, the
    altitude error (altitude - target, m), which plays the same part."""
    q: tuple[float, float, float, float] | None = None
    """The attitude as a quaternion if the step already computed it (the fused kernel
    does); None: ``quaternion`` computes it from the angles."""

    @property
    def quaternion(self) -> tuple[float, float, float, float]:
        """(w, x, y, z), NED/FRD: the attitude field of SET_ATTITUDE_TARGET."""
        q = self.q
        if q is not None:
            return q
        return euler_to_quaternion(self.roll_rad, self.pitch_rad, self.yaw_rad)


def practical_z_gains(
    gains: SuperTwistingGains, vehicle: VehicleModel, sample_period_s: float
) -> SuperTwistingGains:
    """The paper's z gains made fit for a sampled loop on a real vehicle.

    - U_M = the thrust margin above the fed-forward hover (Levant's |U| > U_M rule as
      anti-windup), unless the gains already set one.
    - A boundary layer w = (lambda T / m)^2: inside it the law is linear with gain
      lambda / sqrt(w) = m / T, so one sample of sigma' = U / m closes the gap once,
      no more. Without it lambda = 38 sampled at 100 Hz chatters bang-bang between 0
      and full thrust; with it the thrust holds hover within 0.5 % and a 1.5 m step
      settles as fast (in-process, 100 Hz and 250 Hz).
    """
    if math.isinf(gains.u_max):
        margin = vehicle.max_thrust_n - vehicle.hover_thrust_n
        gains = replace(gains, u_max=margin, saturation_on=SaturationOn.TOTAL)
    if gains.boundary_layer == 0.0:
        width = (gains.lam * sample_period_s / vehicle.mass_kg) ** 2
        gains = replace(gains, boundary_layer=width)
    return gains


def pid_gains_for_vehicle(vehicle: VehicleModel, gains: PidGains = PAPER_PID_GAINS) -> PidGains:
    """PX4's vertical gains on what the offboard program knows of a vehicle: normalised
    thrust 1 is ``max_thrust_n`` and MPC_THR_HOVER = m g / max_thrust_n."""
    return replace(
        gains,
        max_thrust_n=vehicle.max_thrust_n,
        mpc_thr_hover=vehicle.hover_thrust_n / vehicle.max_thrust_n,
        gravity_m_s2=vehicle.gravity_m_s2,
    )


@kernel
def xy_tilt_kernel(
    vn: float, ve: float, speed: float, v_north: float, v_east: float, vel_p: float,
    max_speed: float, gravity: float, max_tilt: float, yaw_rad: float,
) -> tuple[float, float]:
    """(roll, pitch), FRD, of PX4's x/y cascade below the position loop: the velocity
    demand (``vn``, ``ve``, of norm ``speed``) limited to ``max_speed``, the velocity P
    loop, and the tilt whose thrust line gives that acceleration."""
    if speed > max_speed:
        vn, ve = vn * max_speed / speed, ve * max_speed / speed
    an = vel_p * (vn - v_north)
    ae = vel_p * (ve - v_east)
    # The SITL's own tilt equation, in the paper's frame: NED -> NWU is west = -east
    # and psi = -yaw; back to FRD, roll is shared and pitch negated (quadlink/frames.py).
    phi, theta = tilt_for_acceleration_kernel(an, -ae, -yaw_rad, gravity, max_tilt)
    return phi, -theta


@kernel
def hosmc_setpoint_kernel(
    altitude_m: float, climb_m_s: float, target_alt_m: float, integral: float,
    lam: float, alpha: float, surface_c: float, u_max: float, saturation_on: int,
    boundary_layer: float, dt_s: float, feedforward: bool, hover_thrust_n: float,
    roll_rad: float, pitch_rad: float, yaw_rad: float, max_thrust_n: float,
    hold: bool, vn: float, ve: float, speed: float, v_north: float, v_east: float,
    vel_p: float, max_speed: float, gravity: float, max_tilt: float, target_yaw: float,
) -> tuple[float, float, float, float, float, float, float, float, float, float, float,
           float]:  # fmt: skip
    """One step of the HOSMC offboard law in one compiled call (a lockstep step makes one
    a setpoint, and the Python around four small kernels cost more than their maths):
    the z loop (sigma = c e + e', eq. 3.6; eq. 3.3 by ``super_twisting_step``), the
    tilt-compensated hover feed-forward, the x/y cascade's velocity limit and tilt
    (``tilt_for_acceleration_kernel``), the 0..1 thrust clamp and the attitude
    quaternion (``quadlink.frames.euler_to_quaternion``'s equations, the same operations
    in the same order, so the same bits). ``vn``, ``ve`` and their ``speed`` (Python's
    ``math.hypot``, which rounds differently from the compiled one) come in computed.

    Returns (roll, pitch, yaw, thrust N, thrust 0..1, sigma, next integral, U, qw, qx,
    qy, qz)."""
    sigma = surface_c * (altitude_m - target_alt_m) + climb_m_s
    control, next_integral = super_twisting_step(
        sigma, integral, lam, alpha, u_max, saturation_on, boundary_layer, dt_s)
    thrust = control
    if feedforward:
        tilt = math.cos(roll_rad) * math.cos(pitch_rad)
        thrust += hover_thrust_n / max(tilt, 0.5)
    if hold:
        roll, pitch = xy_tilt_kernel(vn, ve, speed, v_north, v_east, vel_p, max_speed,
                                     gravity, max_tilt, yaw_rad)  # fmt: skip
    else:
        roll, pitch = 0.0, 0.0
    yaw = wrap_angle_kernel(target_yaw)
    thrust_norm = min(1.0, max(0.0, thrust / max_thrust_n))
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (roll, pitch, yaw, thrust, thrust_norm, sigma, next_integral, control,
            cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)  # fmt: skip


class OffboardController:
    """Altitude loop + x/y cascade, with the altitude loop's memory as explicit state."""

    def __init__(
        self,
        vehicle: VehicleModel = VehicleModel(),
        z_gains: SuperTwistingGains = PAPER_GAINS.z,
        position_gains: PositionGains = PositionGains(),
        z_start: ZStart = "feedforward",
        sample_period_s: float = 0.01,
        controller: ControllerName = "hosmc",
        pid_gains: PidGains | None = None,
    ) -> None:
        if controller not in CONTROLLER_NAMES:
            raise ValueError(f"controller must be one of {', '.join(CONTROLLER_NAMES)}, "
                             f"got {controller!r}")  # fmt: skip
        self.vehicle = vehicle
        self.position_gains = position_gains
        self.controller = controller
        """'hosmc': the super-twisting z loop; 'pid': PX4's vertical cascade."""
        self.z_start = z_start
        """'feedforward': hover thrust fed forward, integral from 0 (normal flight).
        'bumpless': no feed-forward, integral set so the first thrust is the hover
        thrust: the paper's reading that gives its 140 s (docs/paper.md). The PID
        normalises by the hover thrust from its first step and ignores this."""
        if z_start == "feedforward":
            z_gains = practical_z_gains(z_gains, vehicle, sample_period_s)
        self.z_loop = SuperTwisting(z_gains)
        self.pid_gains = pid_gains_for_vehicle(vehicle) if pid_gains is None else pid_gains
        """The PID's gains (``controller='pid'``); thrust normalised by the vehicle's."""
        self._pid_gain_array = self.pid_gains.as_array()
        self.pid_state = new_pid_state()
        """The PID's integrator and filters (``quadlink.control.pid`` S_* slots)."""
        self._started = False
        z = self.z_loop.gains
        g = position_gains
        self._z_constants = (z.lam, z.alpha, z.surface_c_per_s, z.u_max, int(z.saturation_on),
                             z.boundary_layer)  # fmt: skip
        self._xy_constants = (g.vel_p_per_s, g.max_speed_m_s, vehicle.gravity_m_s2,
                              g.max_tilt_rad)  # fmt: skip
        self._feedforward = (z_start == "feedforward", vehicle.hover_thrust_n)
        """The fused kernel's constants, unpacked once (gains and vehicle are frozen)."""
        # Load (or compile) the kernel now, not at the first setpoint: a cache load takes
        # tens of milliseconds, a stall the vehicle would see at take-off.
        if controller == "hosmc":
            self._update_fused(Estimate(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                               Target(0.0, 0.0, 0.0, 0.0), sample_period_s)
            self.z_loop.reset()

    def reset(self) -> None:
        self.z_loop.reset()
        self.pid_state[:] = 0.0
        self._started = False

    def update(self, estimate: Estimate, target: Target, dt_s: float) -> Setpoint:
        """The setpoint for this estimate and target, advancing the z loop by ``dt_s``."""
        if self.controller == "pid":
            return self._update_pid(estimate, target, dt_s)
        if not self._started:
            self._started = True
            if self.z_start == "bumpless":
                # The paper's reading (docs/paper.md): the integral starts where the first
                # thrust is the hover thrust.
                sigma = self.z_loop.surface(-estimate.down_m - target.altitude_m,
                                            -estimate.v_down_m_s)  # fmt: skip
                lam = self.z_loop.gains.lam
                first = lam * math.sqrt(abs(sigma)) * math.copysign(1.0, sigma)
                self.z_loop.reset(self.vehicle.hover_thrust_n + first)
        return self._update_fused(estimate, target, dt_s)

    def _update_fused(self, est: Estimate, target: Target, dt_s: float) -> Setpoint:
        """The HOSMC step as one kernel call (``hosmc_setpoint_kernel``)."""
        hold = target.hold_position and not target.land
        vn, ve, speed = self._velocity_demand(est, target) if hold else (0.0, 0.0, 0.0)
        z_loop = self.z_loop
        (roll, pitch, yaw, thrust, thrust_norm, sigma, integral, control,
         qw, qx, qy, qz) = hosmc_setpoint_kernel(
            -est.down_m, -est.v_down_m_s, target.altitude_m, z_loop.integral,
            *self._z_constants, dt_s, *self._feedforward, est.roll_rad, est.pitch_rad,
            est.yaw_rad, self.vehicle.max_thrust_n, hold, vn, ve, speed, est.v_north_m_s,
            est.v_east_m_s, *self._xy_constants, target.yaw_rad,
        )  # fmt: skip
        z_loop.sigma, z_loop.control, z_loop.integral = sigma, control, integral
        return Setpoint(roll, pitch, yaw, thrust, thrust_norm, sigma, (qw, qx, qy, qz))

    def _update_pid(self, estimate: Estimate, target: Target, dt_s: float) -> Setpoint:
        """PX4's order: the tilt first, then the collective thrust projected on it."""
        if target.hold_position and not target.land:
            roll, pitch = self._tilt_for_position(estimate, target)
        else:
            roll, pitch = 0.0, 0.0
        altitude = -estimate.down_m
        thrust_norm = z_chain(
            altitude, -estimate.v_down_m_s, target.altitude_m, 0.0,
            math.cos(roll) * math.cos(pitch), self.pid_gains.mpc_thr_hover, self.pid_state,
            self._pid_gain_array, dt_s,
        )  # fmt: skip
        return Setpoint(
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=wrap_angle(target.yaw_rad),
            thrust_n=thrust_norm * self.pid_gains.max_thrust_n,
            thrust_norm=min(1.0, max(0.0, thrust_norm)),
            sigma_z=altitude - target.altitude_m,
        )

    def _velocity_demand(self, est: Estimate, target: Target) -> tuple[float, float, float]:
        """The position P loop's velocity demand (north, east) and its norm, in Python:
        ``math.hypot`` here and in a kernel round differently, and the limit reads it."""
        pos_p = self.position_gains.pos_p_per_s
        vn = pos_p * (target.north_m - est.north_m)
        ve = pos_p * (target.east_m - est.east_m)
        return vn, ve, math.hypot(vn, ve)

    def _tilt_for_position(self, est: Estimate, target: Target) -> tuple[float, float]:
        vn, ve, speed = self._velocity_demand(est, target)
        return xy_tilt_kernel(vn, ve, speed, est.v_north_m_s, est.v_east_m_s,
                              *self._xy_constants, est.yaw_rad)  # fmt: skip
