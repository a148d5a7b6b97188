"""The super-twisting algorithm (paper eq. 3.3, after Levant 1993) and its gain condition.

For a relative-degree-one sliding variable sigma (eq. 3.1) the control is

    U  = -lambda |sigma|^(1/2) sign(sigma) + u
    u' = -u                 if |.| > U_M
    u' = -alpha sign(sigma) otherwise

where |.| is |u| as the paper prints it and |U| in Levant's original. Which one, the
bound U_M and the integral term's initial value are the three readings the paper leaves
open; ``SaturationOn`` and ``SuperTwisting.integral`` expose all of them.

Everything here is a plain function of explicit state: the time step is passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from quadlink.jit import kernel


class SaturationOn(IntEnum):
    """What the U_M test of eq. 3.3 looks at."""

    NONE = 0
    """No bound: the integral term always integrates -alpha sign(sigma)."""
    INTEGRAL = 1
    """|u| > U_M, the integral term alone (eq. 3.3 as printed)."""
    TOTAL = 2
    """|U| > U_M, the whole control (Levant 1993)."""


@dataclass(frozen=True, slots=True)
class SuperTwistingGains:
    """Gains of one channel: the sliding surface and the super-twisting law."""

    lam: float
    """lambda of eq. 3.3, control units per sqrt(sigma units) (Table I)."""
    alpha: float
    """alpha of eq. 3.3, control units per second (Table I)."""
    surface_c_per_s: float = 3.0
    """c of sigma = c e + e' (eq. 3.6, 3.9, 3.12, 3.15: c = 3)."""
    u_max: float = math.inf
    """U_M of eq. 3.2-3.3, in control units; inf means no bound."""
    saturation_on: SaturationOn = SaturationOn.INTEGRAL
    """Which signal the U_M test reads."""
    boundary_layer: float = 0.0
    """Width of a linear zone around sigma = 0, sigma units; 0 is the paper's pure law.
    An option against the chattering a slowly sampled loop gets from the infinite slope
    of sqrt|sigma| and the jump of sign(sigma); off by default."""

    def __post_init__(self) -> None:
        for name in ("lam", "alpha", "surface_c_per_s", "boundary_layer"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"SuperTwistingGains.{name} must be finite and >= 0, got {value}")
        if not (self.u_max > 0.0):
            raise ValueError(f"SuperTwistingGains.u_max must be > 0, got {self.u_max}")


@kernel
def _sign(value: float) -> float:
    if value > 0.0:
        return 1.0
    if value < 0.0:
        return -1.0
    return 0.0


@kernel
def super_twisting_step(
    sigma: float,
    integral: float,
    lam: float,
    alpha: float,
    u_max: float,
    saturation_on: int,
    boundary_layer: float,
    dt_s: float,
) -> tuple[float, float]:
    """One explicit-Euler step of eq. 3.3: returns (control U, next integral term u).

    U uses the integral term as it stands (ode1 semantics); the integral then advances
    by dt. With ``boundary_layer`` = w > 0, inside |sigma| < w the law is linear:
    -lambda sigma / sqrt(w) and -alpha sigma / w, continuous with the outside.
    """
    if boundary_layer > 0.0 and abs(sigma) < boundary_layer:
        # Inside the layer both terms turn linear, meeting the outside law at its edge:
        # a finite gain a sampled loop can hold without chattering.
        control = -lam * sigma / math.sqrt(boundary_layer) + integral
    else:
        control = -lam * math.sqrt(abs(sigma)) * _sign(sigma) + integral
    if saturation_on == 1:
        watched = integral
    elif saturation_on == 2:
        watched = control
    else:
        watched = 0.0
    if saturation_on != 0 and abs(watched) > u_max:
        rate = -integral
    else:
        if boundary_layer > 0.0 and abs(sigma) < boundary_layer:
            switch = sigma / boundary_layer
        else:
            switch = _sign(sigma)
        rate = -alpha * switch
    return control, integral + dt_s * rate


class SuperTwisting:
    """One super-twisting channel with its integral term as explicit, inspectable state."""

    __slots__ = ("gains", "integral", "sigma", "control")

    def __init__(self, gains: SuperTwistingGains, integral: float = 0.0) -> None:
        self.gains = gains
        self.integral = float(integral)
        """The integral term u of eq. 3.3."""
        self.sigma = 0.0
        """The last sliding variable seen (for telemetry and tests)."""
        self.control = 0.0
        """The last control U produced."""

    def surface(self, error: float, error_rate: float) -> float:
        """sigma = c e + e' (eq. 3.6 with e = x - x_ref)."""
        return self.gains.surface_c_per_s * error + error_rate

    def update(self, sigma: float, dt_s: float) -> float:
        """Advance by ``dt_s`` seconds for sliding variable ``sigma``; returns U."""
        g = self.gains
        self.sigma = sigma
        self.control, self.integral = super_twisting_step(
            sigma, self.integral, g.lam, g.alpha, g.u_max, int(g.saturation_on),
            g.boundary_layer, dt_s,
        )  # fmt: skip
        return self.control

    def track(self, error: float, error_rate: float, dt_s: float) -> float:
        """Update on the surface of a tracking error; returns U."""
        return self.update(self.surface(error, error_rate), dt_s)

    def reset(self, integral: float = 0.0) -> None:
        """Forget the history, e.g. when a flight mode hands this loop the vehicle."""
        self.integral = float(integral)
        self.sigma = 0.0
        self.control = 0.0


@dataclass(frozen=True, slots=True)
class GainCheck:
    """Result of the theorem's sufficient condition (eq. 3.4) for one channel."""

    alpha_ok: bool
    """K_m alpha > C."""
    lam_ok: bool
    """lambda above the bound (False whenever ``alpha_ok`` is False)."""
    lam_min: float
    """The bound lambda must exceed; inf where alpha fails."""
    q_ok: bool
    """0 < q < 1 and U_M > 0, as eq. 3.2 requires."""

    @property
    def satisfied(self) -> bool:
        return self.alpha_ok and self.lam_ok and self.q_ok


def lambda_bound(c_bound: float, k_min: float, k_max: float, q: float, alpha: float) -> float:
    """The lower bound on lambda of eq. 3.4.

    The typesetting of eq. 3.4 leaves the root's extent unclear; only
    sqrt(2 / (K_m alpha - C)) (K_m alpha + C) K_M (1 + q) / (K_m^2 (1 - q)) has the units
    of lambda (control per sqrt(sigma)), as in Levant (1993), so that is the reading.
    """
    margin = k_min * alpha - c_bound
    if margin <= 0.0:
        return math.inf
    return (
        math.sqrt(2.0 / margin) * (k_min * alpha + c_bound) * k_max * (1.0 + q)
        / (k_min**2 * (1.0 - q))
    )  # fmt: skip


def check_gains(
    lam: float,
    alpha: float,
    *,
    c_bound: float,
    k_min: float,
    k_max: float,
    q: float,
    u_max: float,
) -> GainCheck:
    """Whether (alpha, lambda) meet the theorem of Section III-A for the constants of eq. 3.2.

    ``c_bound`` is C (bound on |h' + U_M |g'||), ``k_min``/``k_max`` bound g(t, x), and
    q, U_M bound |h/g| < q U_M. The condition is sufficient, not necessary ("very crude").
    """
    q_ok = 0.0 < q < 1.0 and u_max > 0.0 and 0.0 < k_min <= k_max
    alpha_ok = q_ok and k_min * alpha > c_bound
    lam_min = lambda_bound(c_bound, k_min, k_max, q, alpha) if q_ok else math.inf
    return GainCheck(
        alpha_ok=alpha_ok, lam_ok=alpha_ok and lam > lam_min, lam_min=lam_min, q_ok=q_ok
    )
