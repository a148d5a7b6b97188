"""The SITL's flight control stack: outer position/altitude loops over the inner loop.

The inner loop tracks z and the three Euler angles: the paper's four-channel super-
twisting controller (``Hosmc``, the default) or the PX4-style PID baseline, chosen by a
controller code and dispatched by ``quadlink.control.pid.inner_step`` (one place decides
which controller runs, for the SITL and the batch loops alike). The outer loops here
only shape its references, PX4-style: a P position loop gives a velocity setpoint, a PI
velocity loop (plus drag feed-forward) gives an acceleration, and the acceleration
becomes roll/pitch through the thrust direction of eq. 2.26. The velocity integrator
(PX4's MPC_XY_VEL_I_ACC) is what holds position against a steady wind: with drag on the
airspeed (eq. 2.26 with xi' - w) a P loop alone settles downwind of the setpoint. Vertical
moves are rate-limited ramps of the z reference, so the z channel always sees a
reachable target.

Plain objects with explicit state and ``dt_s``: no clocks, no I/O. All in the paper
frame (NWU world, FLU body).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadlink.control.cascade import tilt_for_acceleration_kernel
from quadlink.control.hosmc import Hosmc, HosmcGains, hosmc_step
from quadlink.control.pid import (
    CONTROLLER_HOSMC,
    CONTROLLER_PID,
    S_Z_INT,
    PidGains,
    inner_step,
    new_pid_state,
    pid_gains_for,
)  # fmt: skip
from quadlink.frames import wrap_angle, wrap_angle_kernel
from quadlink.jit import kernel
from quadlink.model import PHI, PSI, THETA, VX, VY, VZ, QuadParams, X, Y, Z
from sitl.plant.quadrotor import Quadrotor, mix_and_step


@dataclass(frozen=True, slots=True)
class OuterLoopGains:
    """Outer-loop shaping; names and defaults follow PX4's MPC_* parameters where they exist.

    The velocity loop is kept slower than the HOSMC attitude surfaces (c = 3 /s) so the
    cascade stays separated in time scale.
    """

    pos_p_per_s: float = 0.8
    """MPC_XY_P: velocity setpoint per metre of position error."""
    vel_p_per_s: float = 1.2
    """MPC_XY_VEL_P_ACC: acceleration per m/s of velocity error."""
    max_speed_xy_m_s: float = 5.0
    """MPC_XY_VEL_MAX (lowered): horizontal speed limit of the position loop."""
    max_tilt_rad: float = math.radians(35.0)
    """MPC_TILTMAX_AIR: tilt limit of every mode the vehicle flies itself."""
    climb_speed_m_s: float = 1.5
    """MPC_Z_VEL_MAX_UP / MPC_TKO_SPEED: how fast the z reference may rise."""
    descent_speed_m_s: float = 1.0
    """MPC_Z_VEL_MAX_DN: how fast the z reference may fall."""
    idle_thrust_fraction: float = 0.05
    """MPC_THR_MIN: spinning-on-the-ground thrust, as a fraction of the maximum."""
    vel_i_per_s2: float = 0.4
    """MPC_XY_VEL_I_ACC (PX4 default 0.4): acceleration per m/s of velocity error
    integrated over a second. 0 turns the integrator off (the P loop of before)."""


@kernel
def ramp_kernel(
    z_m: float, target_m: float, up_m_s: float, down_m_s: float, dt_s: float
) -> tuple[float, float]:
    """One step of a z reference toward ``target_m`` at bounded speeds: (z, vz)."""
    gap = target_m - z_m
    step = min(max(gap, -down_m_s * dt_s), up_m_s * dt_s)
    return z_m + step, (step / dt_s if dt_s > 0.0 else 0.0)


class ZReference:
    """A rate-limited z reference: moves toward a target at a bounded speed."""

    __slots__ = ("z_m", "vz_m_s", "target_m")

    def __init__(self, z_m: float = 0.0) -> None:
        self.z_m = z_m
        self.vz_m_s = 0.0
        self.target_m = z_m

    def reset(self, z_m: float, target_m: float | None = None) -> None:
        self.z_m = z_m
        self.vz_m_s = 0.0
        self.target_m = z_m if target_m is None else target_m

    def advance(self, up_m_s: float, down_m_s: float, dt_s: float) -> None:
        self.z_m, self.vz_m_s = ramp_kernel(self.z_m, self.target_m, up_m_s, down_m_s, dt_s)

    @property
    def settled(self) -> bool:
        return self.z_m == self.target_m


@kernel
def fill_reference(
    reference: np.ndarray, phi: float, theta: float, psi: float, phi_rate: float,
    theta_rate: float, psi_rate: float, z: float, vz: float,
) -> None:  # fmt: skip
    """The inner loop's 12-vector target: the three angles and z with their rates."""
    reference[PHI] = phi
    reference[PHI + 1] = phi_rate
    reference[THETA] = theta
    reference[THETA + 1] = theta_rate
    reference[PSI] = psi
    reference[PSI + 1] = psi_rate
    reference[Z] = z
    reference[VZ] = vz


@kernel
def track_kernel(
    state: np.ndarray, reference: np.ndarray, phi: float, theta: float, psi: float,
    phi_rate: float, theta_rate: float, psi_rate: float, z: float, vz: float,
    integrals: np.ndarray, gains: np.ndarray, thrust_ff_n: float, dt_s: float,
    override_thrust: bool, thrust_n: float, controls: np.ndarray, sigmas: np.ndarray,
    out: np.ndarray,
) -> float:  # fmt: skip
    """``Autopilot.track`` with the HOSMC in one compiled call: fill the reference, run
    ``hosmc_step``, apply a thrust override; returns U1. Kept with this signature for
    callers that fly the HOSMC only; the vehicle flies ``track_inner_kernel``."""
    fill_reference(reference, phi, theta, psi, phi_rate, theta_rate, psi_rate, z, vz)
    hosmc_step(state, reference, integrals, gains, thrust_ff_n, dt_s, controls, sigmas)
    for i in range(4):
        out[i] = controls[i]
    if override_thrust:
        # The z loop is not in charge: keep its integral from winding up meanwhile.
        integrals[0] = 0.0
        out[0] = thrust_n
    return out[0]


@kernel
def track_inner_kernel(
    state: np.ndarray, reference: np.ndarray, phi: float, theta: float, psi: float,
    phi_rate: float, theta_rate: float, psi_rate: float, z: float, vz: float,
    controller: int, integrals: np.ndarray, gains: np.ndarray, pid_state: np.ndarray,
    pid_gains: np.ndarray, thrust_ff_n: float, dt_s: float, override_thrust: bool,
    thrust_n: float, controls: np.ndarray, sigmas: np.ndarray, out: np.ndarray,
) -> float:  # fmt: skip
    """``Autopilot.track`` in one compiled call: fill the reference, run the inner loop
    ``controller`` (``inner_step``), apply a thrust override; returns U1. The SITL calls
    it every physics step, where the Python around the controller cost more than the
    controller itself. With the HOSMC it is ``track_kernel`` to the bit."""
    fill_reference(reference, phi, theta, psi, phi_rate, theta_rate, psi_rate, z, vz)
    inner_step(controller, state, reference, integrals, gains, pid_state, pid_gains,
               thrust_ff_n, dt_s, controls, sigmas)  # fmt: skip
    for i in range(4):
        out[i] = controls[i]
    if override_thrust:
        # The z loop is not in charge: keep its integral from winding up meanwhile.
        if controller == CONTROLLER_PID:
            pid_state[S_Z_INT] = 0.0
        else:
            integrals[0] = 0.0
        out[0] = thrust_n
    return out[0]


#: Columns of the packed outer-loop array the kernels take (``Autopilot.outer_array``).
OUTER_POS_P, OUTER_VEL_P, OUTER_MAX_SPEED, OUTER_MAX_TILT, OUTER_DRAG_X, OUTER_DRAG_Y, OUTER_G = (
    range(7)
)
#: Velocity integrator gain and its limit (m/s^2: g tan(tilt limit), what the tilt can give).
OUTER_VEL_I, OUTER_VEL_I_MAX = 7, 8
OUTER_SIZE = 9


@kernel
def velocity_to_tilt_kernel(
    state: np.ndarray, vx_sp: float, vy_sp: float, psi_rad: float, outer: np.ndarray
) -> tuple[float, float]:
    """P velocity loop plus drag feed-forward, then the tilt for that acceleration."""
    kv = outer[OUTER_VEL_P]
    ax = kv * (vx_sp - state[VX]) + outer[OUTER_DRAG_X] * vx_sp
    ay = kv * (vy_sp - state[VY]) + outer[OUTER_DRAG_Y] * vy_sp
    return tilt_for_acceleration_kernel(ax, ay, psi_rad, outer[OUTER_G], outer[OUTER_MAX_TILT])


@kernel
def velocity_pi_to_tilt_kernel(
    state: np.ndarray, vx_sp: float, vy_sp: float, psi_rad: float, outer: np.ndarray,
    integral: np.ndarray, dt_s: float,
) -> tuple[float, float]:  # fmt: skip
    """``velocity_to_tilt_kernel`` with PX4's velocity integrator (MPC_XY_VEL_I_ACC) in
    ``integral`` (ax, ay, m/s^2), clamped to what the tilt limit can give. With the gain
    0 it is ``velocity_to_tilt_kernel`` to the bit."""
    kv = outer[OUTER_VEL_P]
    ex = vx_sp - state[VX]
    ey = vy_sp - state[VY]
    ax = kv * ex + outer[OUTER_DRAG_X] * vx_sp
    ay = kv * ey + outer[OUTER_DRAG_Y] * vy_sp
    ki = outer[OUTER_VEL_I]
    if ki > 0.0:
        limit = outer[OUTER_VEL_I_MAX]
        integral[0] = min(max(integral[0] + ki * ex * dt_s, -limit), limit)
        integral[1] = min(max(integral[1] + ki * ey * dt_s, -limit), limit)
        ax += integral[0]
        ay += integral[1]
    return tilt_for_acceleration_kernel(ax, ay, psi_rad, outer[OUTER_G], outer[OUTER_MAX_TILT])


@kernel
def position_to_velocity_kernel(
    state: np.ndarray, x_sp: float, y_sp: float, kp: float, limit: float
) -> tuple[float, float]:
    """Velocity setpoint of the P position loop, limited in magnitude."""
    vx, vy = kp * (x_sp - state[X]), kp * (y_sp - state[Y])
    speed = math.hypot(vx, vy)
    if speed > limit:
        vx *= limit / speed
        vy *= limit / speed
    return vx, vy


@kernel
def hold_control_kernel(
    state: np.ndarray, reference: np.ndarray, integrals: np.ndarray, gains: np.ndarray,
    controls: np.ndarray, sigmas: np.ndarray, out: np.ndarray, outer: np.ndarray,
    vel_integral: np.ndarray, controller: int, pid_state: np.ndarray, pid_gains: np.ndarray,
    hold_x: float, hold_y: float, psi: float, z_m: float, z_target_m: float, up_m_s: float,
    down_m_s: float, thrust_ff_n: float, dt_s: float,
) -> tuple[float, float, float]:  # fmt: skip
    """The controls of one step of a position-holding mode, U1..U4 into ``out``: z ramp
    (``ZReference.advance``), position and velocity loops, ``track_inner_kernel``.
    ``state`` is what the controllers see (the estimate). Returns (z_ref, vz_ref, U1)."""
    z_m, vz = ramp_kernel(z_m, z_target_m, up_m_s, down_m_s, dt_s)
    vx, vy = position_to_velocity_kernel(state, hold_x, hold_y, outer[OUTER_POS_P],
                                         outer[OUTER_MAX_SPEED])  # fmt: skip
    phi, theta = velocity_pi_to_tilt_kernel(state, vx, vy, psi, outer, vel_integral, dt_s)
    thrust = track_inner_kernel(state, reference, phi, theta, wrap_angle_kernel(psi), 0.0, 0.0,
                                0.0, z_m, vz, controller, integrals, gains, pid_state,
                                pid_gains, thrust_ff_n, dt_s, False, 0.0, controls, sigmas,
                                out)  # fmt: skip
    return z_m, vz, thrust


@kernel
def hold_step_kernel(
    state: np.ndarray, reference: np.ndarray, integrals: np.ndarray, gains: np.ndarray,
    controls: np.ndarray, sigmas: np.ndarray, out: np.ndarray, outer: np.ndarray,
    vel_integral: np.ndarray, controller: int, pid_state: np.ndarray, pid_gains: np.ndarray,
    p: np.ndarray, speeds: np.ndarray, work: np.ndarray, hold_x: float, hold_y: float,
    psi: float, z_m: float, z_target_m: float, up_m_s: float, down_m_s: float,
    thrust_ff_n: float, dt_s: float, integrator: int, literal: bool, saturate: bool,
    ground: bool,
) -> tuple[float, float, float, bool, bool]:  # fmt: skip
    """One physics step of a position-holding mode in one compiled call:
    ``hold_control_kernel``, then mixer and plant. Returns (z_ref, vz_ref, U1, feasible,
    on_ground). The calm world only: the controllers see the plant's state itself.

    Takeoff, Hold and Land fly this every step; as separate calls, the Python between
    the kernels and the argument passing cost more than the arithmetic.
    """
    z_m, vz, thrust = hold_control_kernel(
        state, reference, integrals, gains, controls, sigmas, out, outer, vel_integral,
        controller, pid_state, pid_gains, hold_x, hold_y, psi, z_m, z_target_m, up_m_s,
        down_m_s, thrust_ff_n, dt_s,
    )  # fmt: skip
    feasible, on_ground = mix_and_step(out, p, saturate, speeds, state, dt_s, integrator,
                                       literal, ground, work)  # fmt: skip
    return z_m, vz, thrust, feasible, on_ground


@kernel
def hold_steps_kernel(
    state: np.ndarray, reference: np.ndarray, integrals: np.ndarray, gains: np.ndarray,
    controls: np.ndarray, sigmas: np.ndarray, out: np.ndarray, outer: np.ndarray,
    vel_integral: np.ndarray, controller: int, pid_state: np.ndarray, pid_gains: np.ndarray,
    p: np.ndarray, speeds: np.ndarray, work: np.ndarray, hold_x: float, hold_y: float,
    psi: float, z_m: float, z_target_m: float, up_m_s: float, down_m_s: float,
    thrust_ff_n: float, dt_s: float, integrator: int, literal: bool, saturate: bool,
    ground: bool, n_steps: int,
) -> tuple[int, float, float, float, bool, bool, float, float, float]:  # fmt: skip
    """``hold_step_kernel`` ``n_steps`` times, or until a step ends on the ground.

    Returns (steps run, z_ref, vz_ref, U1, feasible, on_ground) of the last step and the
    velocity (vx, vy, vz) before it, which the vehicle differences into an acceleration.
    """
    vz = thrust = 0.0
    feasible = True
    on_ground = False
    prev_vx, prev_vy, prev_vz = state[VX], state[VY], state[VZ]
    done = 0
    while done < n_steps:
        prev_vx, prev_vy, prev_vz = state[VX], state[VY], state[VZ]
        z_m, vz, thrust, feasible, on_ground = hold_step_kernel(
            state, reference, integrals, gains, controls, sigmas, out, outer, vel_integral,
            controller, pid_state, pid_gains, p, speeds, work, hold_x, hold_y, psi, z_m,
            z_target_m, up_m_s, down_m_s, thrust_ff_n, dt_s, integrator, literal, saturate,
            ground,
        )  # fmt: skip
        done += 1
        if on_ground:
            break
    return done, z_m, vz, thrust, feasible, on_ground, prev_vx, prev_vy, prev_vz


def pack_outer(outer: OuterLoopGains, params: QuadParams) -> np.ndarray:
    """``outer`` packed for the kernels (columns ``OUTER_*``), with the drag feed-forward
    k/m and g of ``params`` (the controllers' nominal model)."""
    g = params.gravity_m_s2
    return np.array([outer.pos_p_per_s, outer.vel_p_per_s, outer.max_speed_xy_m_s,
                     outer.max_tilt_rad, params.trans_drag_n_s_m[0] / params.mass_kg,
                     params.trans_drag_n_s_m[1] / params.mass_kg, g, outer.vel_i_per_s2,
                     g * math.tan(outer.max_tilt_rad)])  # fmt: skip


class Autopilot:
    """Produces U1..U4 for each way the vehicle can be flown.

    ``controller`` picks the inner loop (``quadlink.control.pid`` codes: HOSMC or PID);
    both keep their state here, the one not flying stays at rest.
    """

    def __init__(
        self, params: QuadParams, gains: HosmcGains, outer: OuterLoopGains,
        controller: int = CONTROLLER_HOSMC, pid_gains: PidGains | None = None,
    ) -> None:  # fmt: skip
        self.params = params
        self._outer = outer
        self.hosmc = Hosmc(gains, thrust_ff_n=params.hover_thrust_n)
        self.controller = int(controller)
        """Inner-loop code (``CONTROLLER_HOSMC`` or ``CONTROLLER_PID``)."""
        self.pid_gains = pid_gains_for(params) if pid_gains is None else pid_gains
        self.pid_gain_array = self.pid_gains.as_array()
        self.pid_state = new_pid_state()
        """The PID's integrators and filter states (``pid_step``)."""
        self.vel_integral = np.zeros(2)
        """The velocity loop's integral term (ax, ay), m/s^2, paper frame."""
        self.reference = np.zeros(12)
        """The 12-vector the inner loop tracked last (published as ATTITUDE_TARGET)."""
        self.thrust_n = 0.0
        """Collective thrust asked for last (U1 after any override)."""
        self.outer_array = np.zeros(OUTER_SIZE)
        """``outer`` packed for the kernels (columns ``OUTER_*``); kept in step by its setter."""
        self._controls = np.zeros(4)
        self._stopped = False
        """``off()`` ran and nothing ran the loops since: the next ``off()`` has nothing to
        clear (a disarmed vehicle calls it every physics step)."""
        self.outer = outer

    @property
    def outer(self) -> OuterLoopGains:
        return self._outer

    @outer.setter
    def outer(self, outer: OuterLoopGains) -> None:
        self._outer = outer
        self.outer_array[:] = pack_outer(outer, self.params)

    @property
    def sigmas(self) -> np.ndarray:
        """The inner loop's four channel variables (HOSMC: sigma; PID: the errors)."""
        return self.hosmc.sigmas

    def set_gains(self, gains: HosmcGains) -> None:
        self.hosmc.set_gains(gains)

    def reset(self) -> None:
        """Forget the integral terms: a new phase of flight starts from no history."""
        self._stopped = False
        self._forget()

    def _forget(self) -> None:
        self.hosmc.reset()
        self.pid_state[:] = 0.0
        self.vel_integral[:] = 0.0

    # --- outer loops -----------------------------------------------------------

    def tilt_for_acceleration(
        self, ax_m_s2: float, ay_m_s2: float, psi_rad: float
    ) -> tuple[float, float]:
        """(phi, theta) whose thrust line gives this horizontal acceleration at hover
        (``quadlink.control.cascade.tilt_for_acceleration_kernel``)."""
        return tilt_for_acceleration_kernel(ax_m_s2, ay_m_s2, psi_rad, self.params.gravity_m_s2,
                                            self._outer.max_tilt_rad)  # fmt: skip

    def velocity_to_tilt(
        self, state: np.ndarray, vx_sp: float, vy_sp: float, psi_rad: float, dt_s: float
    ) -> tuple[float, float]:
        """Attitude that drives the horizontal velocity to (vx_sp, vy_sp), NWU; advances
        the velocity integrator by ``dt_s``."""
        return velocity_pi_to_tilt_kernel(state, vx_sp, vy_sp, psi_rad, self.outer_array,
                                          self.vel_integral, dt_s)  # fmt: skip

    def position_to_velocity(
        self, state: np.ndarray, x_sp: float, y_sp: float, speed_limit_m_s: float | None = None
    ) -> tuple[float, float]:
        """Velocity setpoint of the P position loop, limited in magnitude."""
        outer = self._outer
        limit = outer.max_speed_xy_m_s if speed_limit_m_s is None else speed_limit_m_s
        return position_to_velocity_kernel(state, x_sp, y_sp, outer.pos_p_per_s, limit)

    # --- what the modes call -----------------------------------------------------

    def track(
        self,
        state: np.ndarray,
        phi_rad: float,
        theta_rad: float,
        psi_rad: float,
        dt_s: float,
        *,
        z_ref: ZReference | None = None,
        thrust_n: float | None = None,
        rates_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> np.ndarray:
        """U1..U4 tracking an attitude, with either the z channel on ``z_ref`` or a fixed
        collective thrust (``thrust_n``, which then replaces U1)."""
        if z_ref is not None:
            z, vz = z_ref.z_m, z_ref.vz_m_s
        else:
            z, vz = state[Z], state[VZ]
        hosmc = self.hosmc
        self._stopped = False
        self.thrust_n = track_inner_kernel(
            state, self.reference, phi_rad, theta_rad, wrap_angle(psi_rad), rates_rad_s[0],
            rates_rad_s[1], rates_rad_s[2], z, vz, self.controller, hosmc.integrals,
            hosmc.gain_matrix, self.pid_state, self.pid_gain_array, hosmc.thrust_ff_n, dt_s,
            thrust_n is not None, 0.0 if thrust_n is None else thrust_n, hosmc.controls,
            hosmc.sigmas, self._controls,
        )  # fmt: skip
        return self._controls

    def hold_controls(
        self, state: np.ndarray, hold_xy: tuple[float, float], psi_rad: float,
        z_ref: ZReference, up_m_s: float, down_m_s: float, dt_s: float,
    ) -> np.ndarray:  # fmt: skip
        """U1..U4 holding (x, y) and heading with z on a ramp, seen from ``state``, without
        stepping a plant (``hold_steps`` does both for the calm world)."""
        hosmc = self.hosmc
        self._stopped = False
        z_ref.z_m, z_ref.vz_m_s, self.thrust_n = hold_control_kernel(
            state, self.reference, hosmc.integrals, hosmc.gain_matrix, hosmc.controls,
            hosmc.sigmas, self._controls, self.outer_array, self.vel_integral, self.controller,
            self.pid_state, self.pid_gain_array, hold_xy[0], hold_xy[1], psi_rad, z_ref.z_m,
            z_ref.target_m, up_m_s, down_m_s, hosmc.thrust_ff_n, dt_s,
        )  # fmt: skip
        return self._controls

    def hold_steps(
        self, plant: Quadrotor, hold_xy: tuple[float, float], psi_rad: float, z_ref: ZReference,
        up_m_s: float, down_m_s: float, dt_s: float, n_steps: int = 1,
    ) -> tuple[int, bool, list[float]]:  # fmt: skip
        """Hold (x, y) and heading with z on a ramp, and step the plant: ``hold_controls``
        and ``plant.apply_controls`` in one compiled call, ``n_steps`` times or until the
        plant is on the ground. Returns (steps run, whether the last U was realisable,
        the velocity before the last step)."""
        hosmc = self.hosmc
        options = plant.options
        self._stopped = False
        (done, z_ref.z_m, z_ref.vz_m_s, self.thrust_n, feasible, plant.on_ground, pvx, pvy,
         pvz) = hold_steps_kernel(
            plant.state, self.reference, hosmc.integrals, hosmc.gain_matrix, hosmc.controls,
            hosmc.sigmas, self._controls, self.outer_array, self.vel_integral, self.controller,
            self.pid_state, self.pid_gain_array, plant.param_array, plant.rotor_speeds_rad_s,
            plant.work, hold_xy[0], hold_xy[1], psi_rad, z_ref.z_m, z_ref.target_m, up_m_s,
            down_m_s, hosmc.thrust_ff_n, dt_s, plant.integrator_code, options.literal_equations,
            options.rotor_saturation, options.ground_plane, n_steps,
        )  # fmt: skip
        return done, feasible, [pvx, pvy, pvz]

    @property
    def controls_out(self) -> np.ndarray:
        """The U1..U4 array the kernels write (for callers fusing the loops in a kernel);
        using it marks the loops as running."""
        self._stopped = False
        return self._controls

    def idle(self) -> np.ndarray:
        """Rotors spinning at idle on the ground, no torque; the loops forget their past."""
        self._stopped = False
        self._forget()
        out = self._controls
        out[:] = 0.0
        out[0] = self.outer.idle_thrust_fraction * self.params.max_thrust_n
        self.thrust_n = float(out[0])
        return out

    def off(self) -> np.ndarray:
        """Motors stopped (disarmed)."""
        if not self._stopped:
            self._forget()
            self._controls[:] = 0.0
            self.thrust_n = 0.0
            self._stopped = True
        return self._controls
