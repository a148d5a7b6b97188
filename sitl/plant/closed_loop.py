"""Plant + HOSMC in one compiled loop: the paper's Simulink diagram (Fig. 3) as a function.

Used by ``quadlink paper``; pure and deterministic, so the same call gives the same
trajectory every time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadlink.control.hosmc import hosmc_step
from quadlink.jit import kernel
from sitl.plant.dynamics import WORK_ROWS, step
from sitl.plant.mixer import controls_kernel, mix_kernel


@dataclass(frozen=True, slots=True)
class Trajectory:
    """A recorded closed-loop run, one row per control step (states have one more row)."""

    time_s: np.ndarray
    """Time of each state row, s (length n + 1)."""
    states: np.ndarray
    """(n + 1, 12) states, paper layout and frame."""
    commanded: np.ndarray
    """(n, 4) U1..U4 the controller asked for."""
    applied: np.ndarray
    """(n, 4) U1..U4 the rotors produced (differs from ``commanded`` when saturating)."""
    rotor_speeds_rad_s: np.ndarray
    """(n, 4) rotor speeds, signed when rotors may reverse."""
    sigmas: np.ndarray
    """(n, 4) sliding variables of z, phi, theta, psi."""
    feasible: np.ndarray
    """(n,) whether each step's command was realisable by the rotors."""


@kernel
def _simulate(
    x0: np.ndarray, p: np.ndarray, gains: np.ndarray, integrals0: np.ndarray,
    reference: np.ndarray, thrust_ff_n: float, dt_s: float, n_steps: int, integrator: int,
    literal: bool, saturate: bool, ground: bool,
    states: np.ndarray, commanded: np.ndarray, applied: np.ndarray, speeds: np.ndarray,
    sigmas: np.ndarray, feasible: np.ndarray,
) -> None:  # fmt: skip
    x = x0.copy()
    integrals = integrals0.copy()
    work = np.empty((WORK_ROWS, 12))
    states[0] = x
    for k in range(n_steps):
        hosmc_step(x, reference, integrals, gains, thrust_ff_n, dt_s, commanded[k], sigmas[k])
        feasible[k] = mix_kernel(commanded[k], p, saturate, speeds[k])
        controls_kernel(speeds[k], p, applied[k])
        step(x, speeds[k], p, dt_s, integrator, literal, ground, work)
        states[k + 1] = x


def simulate(
    x0: np.ndarray,
    params: np.ndarray,
    gains: np.ndarray,
    *,
    integrals0: np.ndarray,
    reference: np.ndarray,
    dt_s: float,
    n_steps: int,
    integrator: int,
    literal: bool,
    saturate: bool,
    ground: bool,
    thrust_ff_n: float = 0.0,
) -> Trajectory:
    """Run the closed loop for ``n_steps`` steps of ``dt_s`` and record everything."""
    states = np.empty((n_steps + 1, 12))
    commanded = np.empty((n_steps, 4))
    applied = np.empty((n_steps, 4))
    speeds = np.empty((n_steps, 4))
    sigmas = np.empty((n_steps, 4))
    feasible = np.empty(n_steps, dtype=np.bool_)
    _simulate(
        np.asarray(x0, dtype=np.float64), params, gains, np.asarray(integrals0, dtype=np.float64),
        np.asarray(reference, dtype=np.float64), thrust_ff_n, dt_s, n_steps, integrator,
        literal, saturate, ground, states, commanded, applied, speeds, sigmas, feasible,
    )  # fmt: skip
    return Trajectory(
        time_s=np.arange(n_steps + 1) * dt_s,
        states=states,
        commanded=commanded,
        applied=applied,
        rotor_speeds_rad_s=speeds,
        sigmas=sigmas,
        feasible=feasible,
    )
