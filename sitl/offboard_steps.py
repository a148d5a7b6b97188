"""OFFBOARD's attitude setpoint flown for several physics steps in one compiled call.

A lockstep setpoint advances the vehicle by one period (4 ms: four physics steps at
1 kHz), and every step of OFFBOARD with an attitude setpoint is the same arithmetic:
the inner loop on the setpoint's angles with the collective thrust overridden, the
mixer, the plant. Run as four ``Vehicle.step`` calls, the Python around the kernels
(argument passing, detectors, timers and the telemetry scheduler each step) cost
several times the arithmetic, and it was most of the vehicle's share of a lockstep
round trip. ``track_steps_kernel`` runs those steps in one call, exactly as
``Autopilot.track`` + ``Quadrotor.apply_controls`` would one by one, stopping after a
step that makes or breaks ground contact; the vehicle decides when the steps in
between have nothing else to do (``Vehicle._quiet_steps``).
"""

from __future__ import annotations

import numpy as np

from quadlink.jit import kernel
from quadlink.model import VX, VY, VZ, Z
from sitl.autopilot import Autopilot, track_inner_kernel
from sitl.plant import Quadrotor, mix_and_step


@kernel
def track_steps_kernel(
    state: np.ndarray, reference: np.ndarray, phi: float, theta: float, psi: float,
    phi_rate: float, theta_rate: float, psi_rate: float, controller: int,
    integrals: np.ndarray, gains: np.ndarray, pid_state: np.ndarray, pid_gains: np.ndarray,
    thrust_ff_n: float, dt_s: float, thrust_n: float, controls: np.ndarray,
    sigmas: np.ndarray, out: np.ndarray, p: np.ndarray, speeds: np.ndarray, work: np.ndarray,
    integrator: int, literal: bool, saturate: bool, ground: bool, n_steps: int,
    on_ground: bool,
) -> tuple[int, float, bool, bool, float, float, float]:  # fmt: skip
    """``track_inner_kernel`` (z from the state, thrust overridden) then ``mix_and_step``,
    ``n_steps`` times or until the ground contact differs from ``on_ground``. Returns
    (steps run, U1, feasible, on ground) of the last step and the velocity before it."""
    before = on_ground
    prev_vx, prev_vy, prev_vz = state[VX], state[VY], state[VZ]
    thrust = 0.0
    feasible = True
    done = 0
    while done < n_steps:
        prev_vx, prev_vy, prev_vz = state[VX], state[VY], state[VZ]
        thrust = track_inner_kernel(state, reference, phi, theta, psi, phi_rate, theta_rate,
                                    psi_rate, state[Z], state[VZ], controller, integrals, gains,
                                    pid_state, pid_gains, thrust_ff_n, dt_s, True, thrust_n,
                                    controls, sigmas, out)  # fmt: skip
        feasible, on_ground = mix_and_step(out, p, saturate, speeds, state, dt_s, integrator,
                                           literal, ground, work)  # fmt: skip
        done += 1
        if on_ground != before:
            break
    return done, thrust, feasible, on_ground, prev_vx, prev_vy, prev_vz


def track_steps(
    autopilot: Autopilot, plant: Quadrotor, angles_rad: tuple[float, float, float],
    rates_rad_s: tuple[float, float, float], thrust_n: float, dt_s: float, n_steps: int,
) -> tuple[int, bool, list[float]]:  # fmt: skip
    """``autopilot.track(plant.state, *angles_rad, dt_s, thrust_n=..., rates_rad_s=...)``
    and ``plant.apply_controls`` ``n_steps`` times (``angles_rad[2]`` already wrapped).
    Returns (steps run, whether the last U was realisable, the velocity before it)."""
    hosmc = autopilot.hosmc
    options = plant.options
    phi, theta, psi = angles_rad
    done, autopilot.thrust_n, feasible, plant.on_ground, pvx, pvy, pvz = track_steps_kernel(
        plant.state, autopilot.reference, phi, theta, psi, rates_rad_s[0], rates_rad_s[1],
        rates_rad_s[2], autopilot.controller, hosmc.integrals, hosmc.gain_matrix,
        autopilot.pid_state, autopilot.pid_gain_array, hosmc.thrust_ff_n, dt_s, thrust_n,
        hosmc.controls, hosmc.sigmas, autopilot.controls_out, plant.param_array,
        plant.rotor_speeds_rad_s, plant.work, plant.integrator_code, options.literal_equations,
        options.rotor_saturation, options.ground_plane, n_steps, plant.on_ground,
    )  # fmt: skip
    return done, feasible, [pvx, pvy, pvz]
