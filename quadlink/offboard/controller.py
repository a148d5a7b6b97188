"""The offboard control law: super-twisting altitude loop plus a cascaded x/y loop.

It sees what a companion computer sees over MAVLink (LOCAL_POSITION_NED, ATTITUDE) and
produces what PX4 accepts in OFFBOARD (SET_ATTITUDE_TARGET: attitude quaternion and
normalised collective thrust). The vehicle's own inner loop tracks the attitude.

- z: the paper's super-twisting loop (eq. 3.3, 3.6) on altitude, giving thrust in N,
  normalised by the vehicle's maximum thrust (``VehicleModel.max_thrust_n``).
- x/y: PX4's cascade (position P -> velocity P -> acceleration -> tilt through the
  thrust line of eq. 2.26), because the paper regulates attitude only and a companion
  program must also hold and move to a position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

from quadlink.control.cascade import tilt_for_acceleration_kernel
from quadlink.control.hosmc import PAPER_GAINS
from quadlink.control.supertwisting import SaturationOn, SuperTwisting, SuperTwistingGains
from quadlink.frames import euler_to_quaternion, wrap_angle
from quadlink.model import PAPER_PARAMS
from quadlink.offboard.scenarios import Target

ZStart = Literal["feedforward", "bumpless"]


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


@dataclass(frozen=True, slots=True)
class Estimate:
    """The vehicle's state as telemetry gives it (NED/FRD, SI)."""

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
        return all(math.isfinite(getattr(self, name)) for name in self.__slots__)


@dataclass(frozen=True, slots=True)
class Setpoint:
    """One SET_ATTITUDE_TARGET worth of command."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    thrust_n: float
    """Collective thrust the altitude loop asked for (before the 0..1 clamp)."""
    thrust_norm: float
    """thrust_n / max_thrust_n, clamped to the 0..1 the vehicle accepts."""
    sigma_z: float
    """Altitude sliding variable (eq. 3.6), for logs and plots."""

    @property
    def quaternion(self) -> tuple[float, float, float, float]:
        """(w, x, y, z), NED/FRD: the attitude field of SET_ATTITUDE_TARGET."""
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


class OffboardController:
    """Altitude super-twisting + x/y cascade, with the integral term as explicit state."""

    def __init__(
        self,
        vehicle: VehicleModel = VehicleModel(),
        z_gains: SuperTwistingGains = PAPER_GAINS.z,
        position_gains: PositionGains = PositionGains(),
        z_start: ZStart = "feedforward",
        sample_period_s: float = 0.01,
    ) -> None:
        self.vehicle = vehicle
        self.position_gains = position_gains
        self.z_start = z_start
        """'feedforward': hover thrust fed forward, integral from 0 (normal flight).
        'bumpless': no feed-forward, integral set so the first thrust is the hover
        thrust: the paper's reading that gives its 140 s (docs/paper.md)."""
        if z_start == "feedforward":
            z_gains = practical_z_gains(z_gains, vehicle, sample_period_s)
        self.z_loop = SuperTwisting(z_gains)
        self._started = False

    def reset(self) -> None:
        self.z_loop.reset()
        self._started = False

    def update(self, estimate: Estimate, target: Target, dt_s: float) -> Setpoint:
        """The setpoint for this estimate and target, advancing the z loop by ``dt_s``."""
        altitude = -estimate.down_m
        climb = -estimate.v_down_m_s
        sigma = self.z_loop.surface(altitude - target.altitude_m, climb)
        if not self._started:
            self._started = True
            if self.z_start == "bumpless":
                lam = self.z_loop.gains.lam
                first = lam * math.sqrt(abs(sigma)) * math.copysign(1.0, sigma)
                self.z_loop.reset(self.vehicle.hover_thrust_n + first)
        thrust = self.z_loop.update(sigma, dt_s)
        if self.z_start == "feedforward":
            tilt = math.cos(estimate.roll_rad) * math.cos(estimate.pitch_rad)
            thrust += self.vehicle.hover_thrust_n / max(tilt, 0.5)
        if target.hold_position and not target.land:
            roll, pitch = self._tilt_for_position(estimate, target)
        else:
            roll, pitch = 0.0, 0.0
        return Setpoint(
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=wrap_angle(target.yaw_rad),
            thrust_n=thrust,
            thrust_norm=min(1.0, max(0.0, thrust / self.vehicle.max_thrust_n)),
            sigma_z=sigma,
        )

    def _tilt_for_position(self, est: Estimate, target: Target) -> tuple[float, float]:
        g = self.position_gains
        vn = g.pos_p_per_s * (target.north_m - est.north_m)
        ve = g.pos_p_per_s * (target.east_m - est.east_m)
        speed = math.hypot(vn, ve)
        if speed > g.max_speed_m_s:
            vn, ve = vn * g.max_speed_m_s / speed, ve * g.max_speed_m_s / speed
        an = g.vel_p_per_s * (vn - est.v_north_m_s)
        ae = g.vel_p_per_s * (ve - est.v_east_m_s)
        # The SITL's own tilt equation, in the paper's frame: NED -> NWU is west = -east
        # and psi = -yaw; back to FRD, roll is shared and pitch negated (quadlink/frames.py).
        gravity = self.vehicle.gravity_m_s2
        phi, theta = tilt_for_acceleration_kernel(an, -ae, -est.yaw_rad, gravity, g.max_tilt_rad)
        return phi, -theta
