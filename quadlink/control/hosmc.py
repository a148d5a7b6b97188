"""The paper's four-channel HOSMC: super-twisting loops on z, phi, theta and psi.

Each channel slides on sigma = c e + e' (eq. 3.6, 3.9, 3.12, 3.15) with e = x - x_ref,
so the same law regulates to zero (the paper) and tracks a setpoint (the SITL's inner
loop, the offboard program). Outputs are the paper's virtual controls U1..U4 (eq. 2.21-
2.24): collective thrust in N and body torques about x, y, z in N m, paper frame.

The loops are decoupled as in the paper: U1 does not divide by cos(phi) cos(theta)
unless a thrust feed-forward is asked for, which the vehicle modes use to hover from the
first step instead of waiting for the integral term to learn the weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from quadlink.control.supertwisting import SaturationOn, SuperTwistingGains, super_twisting_step
from quadlink.jit import kernel
from quadlink.model import PHI, PSI, STATE_SIZE, THETA, QuadParams, Z

#: State index of each channel's controlled coordinate; its rate is the next index.
CHANNEL_STATE_INDEX = (Z, PHI, THETA, PSI)
CHANNEL_NAMES = ("z", "phi", "theta", "psi")
#: Columns of the packed gain matrix the kernels take.
GAIN_LAM, GAIN_ALPHA, GAIN_C, GAIN_UMAX, GAIN_SAT_ON, GAIN_BOUNDARY = range(6)


@dataclass(frozen=True, slots=True)
class HosmcGains:
    """Gains of the four loops; defaults are the paper's Table I (c = 3 everywhere)."""

    z: SuperTwistingGains = field(default_factory=lambda: SuperTwistingGains(lam=38.0, alpha=1.0))
    phi: SuperTwistingGains = field(default_factory=lambda: SuperTwistingGains(lam=0.5, alpha=1.0))
    theta: SuperTwistingGains = field(
        default_factory=lambda: SuperTwistingGains(lam=1.0, alpha=1.0)
    )
    psi: SuperTwistingGains = field(default_factory=lambda: SuperTwistingGains(lam=1.0, alpha=1.0))

    def channels(self) -> tuple[SuperTwistingGains, ...]:
        return (self.z, self.phi, self.theta, self.psi)

    def as_array(self) -> np.ndarray:
        """Pack into the (4, 6) float64 matrix of ``hosmc_step`` (columns ``GAIN_*``)."""
        return np.array(
            [
                [g.lam, g.alpha, g.surface_c_per_s, g.u_max, float(g.saturation_on),
                 g.boundary_layer]
                for g in self.channels()
            ],
            dtype=np.float64,
        )  # fmt: skip

    def with_saturation(
        self, u_max: tuple[float, float, float, float], saturation_on: SaturationOn
    ) -> HosmcGains:
        """The same gains with U_M per channel (z, phi, theta, psi) and a saturation reading."""
        return HosmcGains(*(
            replace(g, u_max=limit, saturation_on=saturation_on)
            for g, limit in zip(self.channels(), u_max, strict=True)
        ))  # fmt: skip


#: Table I of the paper.
PAPER_GAINS = HosmcGains()


def actuator_limited_gains(params: QuadParams, gains: HosmcGains = PAPER_GAINS) -> HosmcGains:
    """Table I gains with U_M set to what the rotors can give (Levant's |U| > U_M rule).

    Eq. 3.3's U_M bounds the control; set to the actuator limit it is an anti-windup:
    while the rotors cannot deliver U the integral term bleeds off instead of winding up.
    Without it the psi loop (alpha = 1 N m/s against at most 0.054 N m of yaw torque)
    overshoots a 90 deg turn into a limit cycle. U1 is bounded by the thrust margin
    above the hover feed-forward the flight modes add.
    """
    limits = (
        params.max_thrust_n - params.hover_thrust_n,
        params.max_roll_pitch_torque_n_m,
        params.max_roll_pitch_torque_n_m,
        params.max_yaw_torque_at_hover_n_m,
    )
    return gains.with_saturation(limits, SaturationOn.TOTAL)


@kernel
def _wrap(angle: float) -> float:
    """``angle`` in [-pi, pi). Inside that range already (nearly always) the float modulo
    returns its argument unchanged, so skipping it (an fmod call) is the same bits."""
    shifted = angle + math.pi
    if 0.0 <= shifted < 2.0 * math.pi:
        return shifted - math.pi
    return shifted % (2.0 * math.pi) - math.pi


@kernel
def hosmc_step(
    state: np.ndarray,
    reference: np.ndarray,
    integrals: np.ndarray,
    gains: np.ndarray,
    thrust_ff_n: float,
    dt_s: float,
    controls_out: np.ndarray,
    sigmas_out: np.ndarray,
) -> None:
    """One step of all four loops; updates ``integrals`` in place, writes U1..U4 and sigma.

    ``state`` and ``reference`` are 12-vectors in the paper's layout (eq. 2.34); the yaw
    error is wrapped so a setpoint across +-pi turns the short way. ``thrust_ff_n`` > 0
    adds thrust_ff / (cos phi cos theta) to U1 (tilt-compensated hover thrust).
    """
    for ch in range(4):
        i = CHANNEL_STATE_INDEX[ch]
        error = state[i] - reference[i]
        if i == PSI:
            error = _wrap(error)
        sigma = gains[ch, GAIN_C] * error + (state[i + 1] - reference[i + 1])
        control, integrals[ch] = super_twisting_step(
            sigma, integrals[ch], gains[ch, GAIN_LAM], gains[ch, GAIN_ALPHA],
            gains[ch, GAIN_UMAX], int(gains[ch, GAIN_SAT_ON]), gains[ch, GAIN_BOUNDARY], dt_s,
        )  # fmt: skip
        controls_out[ch] = control
        sigmas_out[ch] = sigma
    if thrust_ff_n > 0.0:
        tilt = math.cos(state[PHI]) * math.cos(state[THETA])
        controls_out[0] += thrust_ff_n / max(tilt, 0.5)


class Hosmc:
    """The four loops with their integral terms and last sigmas as explicit state."""

    __slots__ = ("gains", "_gain_matrix", "integrals", "sigmas", "controls", "thrust_ff_n")

    def __init__(
        self,
        gains: HosmcGains = PAPER_GAINS,
        *,
        integrals: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
        thrust_ff_n: float = 0.0,
    ) -> None:
        self.gains = gains
        self._gain_matrix = gains.as_array()
        self.integrals = np.array(integrals, dtype=np.float64)
        """Integral terms u of eq. 3.3 for z, phi, theta, psi."""
        self.sigmas = np.zeros(4)
        """Last sliding variables (what the vehicle publishes for the GCS)."""
        self.controls = np.zeros(4)
        """Last U1..U4."""
        self.thrust_ff_n = thrust_ff_n
        """Hover thrust fed forward into U1 (0: the paper's pure loop)."""

    @property
    def gain_matrix(self) -> np.ndarray:
        """The packed (4, 6) gains ``hosmc_step`` takes (for callers fusing it in a kernel)."""
        return self._gain_matrix

    def set_gains(self, gains: HosmcGains) -> None:
        """Swap gains in flight (a PARAM_SET), keeping the integral terms."""
        self.gains = gains
        self._gain_matrix = gains.as_array()

    def update(self, state: np.ndarray, reference: np.ndarray, dt_s: float) -> np.ndarray:
        """U1..U4 for ``state`` tracking ``reference`` (both 12-vectors); advances by dt_s."""
        if state.shape != (STATE_SIZE,) or reference.shape != (STATE_SIZE,):
            raise ValueError("state and reference must be 12-vectors (paper eq. 2.34)")
        hosmc_step(
            state, reference, self.integrals, self._gain_matrix, self.thrust_ff_n, dt_s,
            self.controls, self.sigmas,
        )  # fmt: skip
        return self.controls

    def reset(self, integrals: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        self.integrals[:] = integrals
        self.sigmas[:] = 0.0
        self.controls[:] = 0.0
