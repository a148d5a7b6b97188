"""The quadrotor plant as a plain object: state, parameters, and a step you call.

No clocks, no threads: the caller passes ``dt_s``. The equations live in
``sitl.plant.dynamics`` and the rotor mixing in ``sitl.plant.mixer``; this class only holds the
state and the options together.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from quadlink.jit import kernel
from quadlink.model import PAPER_PARAMS, VX, VY, VZ, QuadParams, initial_state
from sitl.plant import dynamics
from sitl.plant.mixer import mix_kernel

Integrator = Literal["euler", "rk4"]


@dataclass(frozen=True, slots=True)
class ModelOptions:
    """Which reading of the paper's model to simulate."""

    literal_equations: bool = False
    """True: eq. 2.29 and 2.18 as printed (see sitl.plant.dynamics); False: corrected."""
    rotor_saturation: bool = True
    """Clamp rotor speeds to [0, w_max]; False lets the mixer run rotors in reverse."""
    ground_plane: bool = True
    """A ground at z = 0 the vehicle rests on."""
    integrator: Integrator = "euler"
    """'euler' (the paper's ode1) or 'rk4'."""

    def __post_init__(self) -> None:
        if self.integrator not in dynamics.INTEGRATORS:
            raise ValueError(f"integrator must be 'euler' or 'rk4', got {self.integrator!r}")


@kernel
def mix_and_step(
    controls: np.ndarray, p: np.ndarray, saturate: bool, speeds: np.ndarray, x: np.ndarray,
    dt_s: float, integrator: int, literal: bool, ground: bool, work: np.ndarray,
) -> tuple[bool, bool]:  # fmt: skip
    """``mix_kernel`` then ``dynamics.step`` in one compiled call: (feasible, on ground).
    One call instead of two and the Python between them, every physics step."""
    feasible = mix_kernel(controls, p, saturate, speeds)
    on_ground = dynamics.step(x, speeds, p, dt_s, integrator, literal, ground, work)
    return feasible, on_ground


@kernel
def steps_kernel(
    x: np.ndarray, speeds: np.ndarray, p: np.ndarray, dt_s: float, integrator: int,
    literal: bool, ground: bool, work: np.ndarray, n_steps: int, on_ground: bool,
) -> tuple[int, bool, float, float, float]:  # fmt: skip
    """``dynamics.step`` ``n_steps`` times with the rotor speeds held, or until the ground
    contact differs from ``on_ground``. Returns (steps run, on ground, velocity before
    the last step)."""
    before = on_ground
    prev_vx, prev_vy, prev_vz = x[VX], x[VY], x[VZ]
    done = 0
    while done < n_steps:
        prev_vx, prev_vy, prev_vz = x[VX], x[VY], x[VZ]
        on_ground = dynamics.step(x, speeds, p, dt_s, integrator, literal, ground, work)
        done += 1
        if on_ground != before:
            break
    return done, on_ground, prev_vx, prev_vy, prev_vz


class Quadrotor:
    """One simulated quadrotor."""

    __slots__ = ("params", "options", "state", "rotor_speeds_rad_s", "on_ground",
                 "_p", "_integrator", "_work")  # fmt: skip

    def __init__(
        self,
        params: QuadParams = PAPER_PARAMS,
        options: ModelOptions = ModelOptions(),
        state: np.ndarray | tuple[float, ...] | None = None,
    ) -> None:
        self.params = params
        self.options = options
        self.state = initial_state(None if state is None else tuple(state))
        """The 12-state vector of eq. 2.34, paper frame (NWU, z up)."""
        self.rotor_speeds_rad_s = np.zeros(4)
        """Rotor speeds applied during the last step."""
        self.on_ground = bool(options.ground_plane and self.state[4] <= 0.0)
        """Resting on the ground plane after the last step."""
        self._p = params.as_array()
        self._integrator = dynamics.INTEGRATORS[options.integrator]
        self._work = dynamics.new_work()

    @property
    def param_array(self) -> np.ndarray:
        """``params.as_array()``, for callers that fuse ``mix_and_step`` into a kernel."""
        return self._p

    @property
    def integrator_code(self) -> int:
        """``dynamics.INTEGRATORS[options.integrator]``."""
        return self._integrator

    @property
    def work(self) -> np.ndarray:
        """The scratch space of ``dynamics.step``."""
        return self._work

    def step(self, rotor_speeds_rad_s: np.ndarray, dt_s: float) -> None:
        """Advance by ``dt_s`` seconds with these rotor speeds held."""
        self.rotor_speeds_rad_s[:] = rotor_speeds_rad_s
        self.on_ground = dynamics.step(
            self.state, self.rotor_speeds_rad_s, self._p, dt_s, self._integrator,
            self.options.literal_equations, self.options.ground_plane, self._work,
        )  # fmt: skip

    def steps(self, rotor_speeds_rad_s: np.ndarray, dt_s: float, n_steps: int
              ) -> tuple[int, list[float]]:  # fmt: skip
        """``step`` up to ``n_steps`` times in one compiled call, stopping after a step that
        makes or breaks ground contact. Returns (steps run, velocity before the last)."""
        self.rotor_speeds_rad_s[:] = rotor_speeds_rad_s
        options = self.options
        done, self.on_ground, pvx, pvy, pvz = steps_kernel(
            self.state, self.rotor_speeds_rad_s, self._p, dt_s, self._integrator,
            options.literal_equations, options.ground_plane, self._work, n_steps,
            self.on_ground,
        )  # fmt: skip
        return done, [pvx, pvy, pvz]

    def apply_controls(self, controls: np.ndarray, dt_s: float) -> bool:
        """Mix U1..U4 to rotor speeds and step; returns whether U was realisable."""
        options = self.options
        feasible, self.on_ground = mix_and_step(
            np.asarray(controls, dtype=np.float64), self._p, options.rotor_saturation,
            self.rotor_speeds_rad_s, self.state, dt_s, self._integrator,
            options.literal_equations, options.ground_plane, self._work,
        )  # fmt: skip
        return feasible

    def derivatives(self) -> np.ndarray:
        """X' at the current state and rotor speeds (accelerations for an IMU model)."""
        out = np.empty(12)
        dynamics.derivatives(self.state, self.rotor_speeds_rad_s, self._p,
                             self.options.literal_equations, out)  # fmt: skip
        return out
