"""The offboard control law flown in-process as the SITL flies OFFBOARD: the vehicle's
inner HOSMC tracks the attitude setpoint and the normalised thrust times the maximum
thrust is U1 (shared by the HOSMC and PID offboard tests)."""

from __future__ import annotations

import numpy as np

from quadlink.control.hosmc import PAPER_GAINS, Hosmc
from quadlink.frames import euler_ned_to_nwu, euler_nwu_to_ned, vector_nwu_to_ned
from quadlink.model import PAPER_PARAMS, PHI, PSI, THETA, initial_state
from quadlink.offboard import scenarios
from quadlink.offboard.controller import Estimate, OffboardController
from sitl.plant.quadrotor import Quadrotor

PHYSICS_DT = 0.001
STEPS_PER_SETPOINT = 10  # 100 Hz setpoints over 1 kHz physics, as over MAVLink


def estimate_of(state: np.ndarray) -> Estimate:
    """The paper-frame state as the offboard program reads it from telemetry (NED/FRD)."""
    n, e, d = vector_nwu_to_ned(state[0], state[2], state[4])
    vn, ve, vd = vector_nwu_to_ned(state[1], state[3], state[5])
    roll, pitch, yaw = euler_nwu_to_ned(state[PHI], state[THETA], state[PSI])
    return Estimate(n, e, d, vn, ve, vd, roll, pitch, yaw)


def fly(scenario: scenarios.Scenario, seconds: float, ctrl: OffboardController,
        start: tuple[float, ...] | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(states after each setpoint period, normalised thrust of each setpoint)."""
    quad = Quadrotor(state=initial_state(start))
    inner = Hosmc(PAPER_GAINS)
    reference = np.zeros(12)
    states, thrusts = [], []
    dt = PHYSICS_DT * STEPS_PER_SETPOINT
    for k in range(int(round(seconds / dt))):
        sp = ctrl.update(estimate_of(quad.state), scenario.target(k * dt), dt)
        reference[PHI], reference[THETA], reference[PSI] = euler_ned_to_nwu(
            sp.roll_rad, sp.pitch_rad, sp.yaw_rad
        )
        for _ in range(STEPS_PER_SETPOINT):
            controls = inner.update(quad.state, reference, PHYSICS_DT)
            controls[0] = sp.thrust_norm * PAPER_PARAMS.max_thrust_n
            quad.apply_controls(controls, PHYSICS_DT)
        states.append(quad.state.copy())
        thrusts.append(sp.thrust_norm)
    return np.array(states), np.array(thrusts)
