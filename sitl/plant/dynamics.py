"""The paper's Lagrange model (eq. 2.28-2.37) and its fixed-step integrators.

Pure, compiled functions of explicit arrays: no clocks, no I/O. The state is the 12-
vector of eq. 2.34 in the paper frame (NWU world, FLU body, z up); the input is four
rotor speeds; the parameter vector is ``QuadParams.as_array()``.

Two readings of the equations are kept (``literal``):
- corrected (False): the thrust line is the true third column of R (eq. 2.4), and the
  friction moments of eq. 2.18 oppose the motion, -k phi' |phi'|;
- as printed (True): the y force row of eq. 2.29 with s(theta) c(psi), and -k phi'^2,
  which speeds a negative rate up instead of slowing it.
Everything else is the same in both: body gyroscopic moments (eq. 2.15), propeller
gyroscopic moments with Omega_r (eq. 2.16-2.17) and translational drag (eq. 2.26), on
the airspeed xi' - w when a world supplies a wind (``rates_in_air``, ``step_in_air``).

The ground is a plane at z = 0 that the vehicle rests on: it cannot pass below it, and
while pressed onto it, sticking friction holds it in place horizontally. Attitude is
left free (a point contact under the centre of mass, no tipping model).
"""

from __future__ import annotations

import numpy as np

from quadlink.frames import thrust_direction
from quadlink.jit import inline_kernel, kernel
from quadlink.model import (
    PARAM_G,
    PARAM_IXX,
    PARAM_IYY,
    PARAM_IZZ,
    PARAM_JR,
    PARAM_K1,
    PARAM_K2,
    PARAM_K3,
    PARAM_K4,
    PARAM_K5,
    PARAM_K6,
    PARAM_MASS,
    PHI,
    PSI,
    THETA,
    VX,
    VY,
    VZ,
    Z,
)
from sitl.plant.mixer import controls_kernel, rotor_controls

EULER = 0
RK4 = 1
INTEGRATORS = {"euler": EULER, "rk4": RK4}


@inline_kernel
def rates_in_air(
    x: np.ndarray, u1: float, u2: float, u3: float, u4: float, omega_r: float, p: np.ndarray,
    literal: bool, wind_x: float, wind_y: float, wind_z: float, accel_z: float,
) -> tuple[float, ...]:  # fmt: skip
    """X' = f(X, U) of eq. 2.37 for virtual controls U1..U4 and residual speed Omega_r,
    with the translational drag of eq. 2.26 on the airspeed xi' - w.

    ``wind_*`` is the air velocity w (paper frame NWU, m/s; ``quadlink.frames`` maps it
    from NED) and ``accel_z`` an extra matched acceleration on z (m/s^2, the world's
    probe disturbance). With all four 0.0 this is the calm model bit for bit: v - 0.0 is
    v and g - 0.0 is g in IEEE arithmetic.

    Returned as a tuple, not written to an array: every array view a kernel makes costs
    an atomic reference-count increment and decrement, and the integrator steps of a
    batch of 10 000 vehicles spent more time on those than on the arithmetic.
    """
    m = p[PARAM_MASS]
    ixx, iyy, izz = p[PARAM_IXX], p[PARAM_IYY], p[PARAM_IZZ]
    jr = p[PARAM_JR]
    phi_rate, theta_rate, psi_rate = x[7], x[9], x[11]
    ux, uy, uz = thrust_direction(x[PHI], x[THETA], x[PSI], literal)
    thrust_per_mass = u1 / m
    if literal:
        friction_phi = phi_rate * phi_rate
        friction_theta = theta_rate * theta_rate
        friction_psi = psi_rate * psi_rate
    else:
        friction_phi = phi_rate * abs(phi_rate)
        friction_theta = theta_rate * abs(theta_rate)
        friction_psi = psi_rate * abs(psi_rate)
    return (
        x[VX],
        ux * thrust_per_mass - p[PARAM_K1] / m * (x[VX] - wind_x),  # eq. 2.28
        x[VY],
        uy * thrust_per_mass - p[PARAM_K2] / m * (x[VY] - wind_y),  # eq. 2.29
        x[VZ],
        uz * thrust_per_mass - p[PARAM_K3] / m * (x[VZ] - wind_z) - (p[PARAM_G] - accel_z),
        phi_rate,  # (the line above: eq. 2.30)
        (u2 - jr * omega_r * theta_rate - (izz - iyy) * theta_rate * psi_rate
         - p[PARAM_K4] * friction_phi) / ixx,  # eq. 2.31
        theta_rate,
        (u3 + jr * omega_r * phi_rate - (ixx - izz) * phi_rate * psi_rate
         - p[PARAM_K5] * friction_theta) / iyy,  # eq. 2.32
        psi_rate,
        (u4 - (iyy - ixx) * theta_rate * phi_rate - p[PARAM_K6] * friction_psi) / izz,  # eq. 2.33
    )  # fmt: skip


@inline_kernel
def rates(
    x: np.ndarray, u1: float, u2: float, u3: float, u4: float, omega_r: float, p: np.ndarray,
    literal: bool,
) -> tuple[float, ...]:  # fmt: skip
    """``rates_in_air`` in still air with no extra force: the calm plant."""
    return rates_in_air(x, u1, u2, u3, u4, omega_r, p, literal, 0.0, 0.0, 0.0, 0.0)


@kernel
def derivatives_from_controls(
    x: np.ndarray, controls: np.ndarray, omega_r: float, p: np.ndarray, literal: bool,
    out: np.ndarray,
) -> None:  # fmt: skip
    """``rates`` written into ``out`` (the array form, for callers outside the kernels)."""
    d = rates(x, controls[0], controls[1], controls[2], controls[3], omega_r, p, literal)
    for i in range(12):
        out[i] = d[i]


@kernel
def derivatives(
    x: np.ndarray, speeds: np.ndarray, p: np.ndarray, literal: bool, out: np.ndarray
) -> None:
    """X' = f(X, w) for rotor speeds w (rad/s); the model's input as a vehicle sees it."""
    controls = np.empty(4)
    omega_r = controls_kernel(speeds, p, controls)
    derivatives_from_controls(x, controls, omega_r, p, literal, out)


@kernel
def apply_ground(x: np.ndarray) -> bool:
    """Project the state onto z >= 0; returns True while resting on the ground."""
    if x[Z] > 0.0 or (x[Z] == 0.0 and x[VZ] > 0.0):
        return False
    x[Z] = 0.0
    if x[VZ] < 0.0:
        x[VZ] = 0.0
    x[VX] = 0.0
    x[VY] = 0.0
    return True


#: Rows of the scratch array ``step`` works in (allocated once by the caller: numba
#: allocations in a 1 kHz inner loop cost more than the arithmetic).
WORK_ROWS = 6


def new_work() -> np.ndarray:
    """Scratch space for ``step``."""
    return np.empty((WORK_ROWS, 12))


@inline_kernel
def advance(
    x: np.ndarray, u1: float, u2: float, u3: float, u4: float, omega_r: float, p: np.ndarray,
    dt_s: float, integrator: int, literal: bool, ground: bool, work: np.ndarray,
    wind_x: float, wind_y: float, wind_z: float, accel_z: float,
) -> bool:  # fmt: skip
    """One integrator step of ``rates_in_air`` with U, the air velocity and the extra z
    acceleration held over the step; returns 'on the ground'. The single integrator body
    of ``step`` (calm) and ``step_in_air`` (the world's plant step)."""
    k1 = rates_in_air(x, u1, u2, u3, u4, omega_r, p, literal, wind_x, wind_y, wind_z, accel_z)
    if integrator == EULER:
        for i in range(12):
            x[i] += dt_s * k1[i]
    else:
        tmp = work[4]
        for i in range(12):
            tmp[i] = x[i] + 0.5 * dt_s * k1[i]
        k2 = rates_in_air(tmp, u1, u2, u3, u4, omega_r, p, literal, wind_x, wind_y, wind_z,
                          accel_z)  # fmt: skip
        for i in range(12):
            tmp[i] = x[i] + 0.5 * dt_s * k2[i]
        k3 = rates_in_air(tmp, u1, u2, u3, u4, omega_r, p, literal, wind_x, wind_y, wind_z,
                          accel_z)  # fmt: skip
        for i in range(12):
            tmp[i] = x[i] + dt_s * k3[i]
        k4 = rates_in_air(tmp, u1, u2, u3, u4, omega_r, p, literal, wind_x, wind_y, wind_z,
                          accel_z)  # fmt: skip
        for i in range(12):
            x[i] += dt_s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    if ground:
        return apply_ground(x)
    return False


@kernel
def step(
    x: np.ndarray, speeds: np.ndarray, p: np.ndarray, dt_s: float, integrator: int,
    literal: bool, ground: bool, work: np.ndarray,
) -> bool:  # fmt: skip
    """Advance ``x`` in place by dt with rotor speeds held; returns 'on the ground'.

    ``integrator`` is EULER (the paper's ode1) or RK4 (classic fourth order); ``work`` is
    ``new_work()`` scratch space (RK4's intermediate state; Euler needs none).
    """
    u1, u2, u3, u4, omega_r = rotor_controls(speeds, p)
    return advance(x, u1, u2, u3, u4, omega_r, p, dt_s, integrator, literal, ground, work,
                   0.0, 0.0, 0.0, 0.0)  # fmt: skip


@kernel
def step_in_air(
    x: np.ndarray, u1: float, u2: float, u3: float, u4: float, omega_r: float, p: np.ndarray,
    dt_s: float, integrator: int, literal: bool, ground: bool, work: np.ndarray,
    wind_x: float, wind_y: float, wind_z: float, accel_z: float,
) -> bool:  # fmt: skip
    """``step`` from the virtual controls the rotors give (eq. 2.21-2.24, possibly with
    weakened rotors), in air moving at ``wind_*`` (NWU, m/s) and with an extra matched z
    acceleration ``accel_z`` (m/s^2). Used by ``sitl.world``."""
    return advance(x, u1, u2, u3, u4, omega_r, p, dt_s, integrator, literal, ground, work,
                   wind_x, wind_y, wind_z, accel_z)  # fmt: skip
