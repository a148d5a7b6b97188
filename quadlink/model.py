"""Physical description of the quadrotor, shared by the plant (sitl) and the controllers.

All values are SI. The default preset is the paper's Table II; where the paper is silent
or self-contradictory the choice is documented on the field and in ``docs/paper.md``.

Frames: the paper's inertial frame has z up (gravity is ``-g`` in eq. 2.30). quadlink
takes it as North-West-Up (x north, y west, z up) with a Forward-Left-Up body, so the
MAVLink NED/FRD views are a sign flip of y and z (see ``quadlink.frames``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

RPM_TO_RAD_S = 2.0 * math.pi / 60.0

# Indices into the paper's 12-state vector X (eq. 2.34): x, xdot, y, ydot, z, zdot,
# phi, phidot, theta, thetadot, psi, psidot.
X, VX, Y, VY, Z, VZ, PHI, P, THETA, Q, PSI, R = range(12)
STATE_SIZE = 12


@dataclass(frozen=True, slots=True)
class QuadParams:
    """Rigid-body and rotor constants of the quadrotor (paper Table II)."""

    mass_kg: float = 0.5
    """Total mass m (Table II)."""
    arm_length_m: float = 0.5
    """Rotor arm length l, centre to rotor axis (Table II)."""
    ixx_kg_m2: float = 0.005
    """Moment of inertia about body x (Table II, diag(0.005, 0.005, 0.01))."""
    iyy_kg_m2: float = 0.005
    """Moment of inertia about body y (Table II)."""
    izz_kg_m2: float = 0.01
    """Moment of inertia about body z (Table II)."""
    rotor_inertia_kg_m2: float = 2.8385e-5
    """Rotor + propeller inertia J_r about its spin axis (Table II, printed as N.m/rad/s^2)."""
    lift_coeff_n_s2: float = 2.984e-5
    """Thrust coefficient b: F_i = b w_i^2 (eq. 2.21; Table II 'lift coefficient')."""
    yaw_drag_coeff_n_m_s2: float = 3.3e-7
    """Rotor drag-torque coefficient d: Q_i = d w_i^2. The paper's yaw constant 'c' of
    eq. 2.10/2.24 is undefined; as a torque per w^2 it can only be d (Table II)."""
    trans_drag_n_s_m: tuple[float, float, float] = (0.3729, 0.3729, 0.3729)
    """Translational drag k1..k3, force per velocity (eq. 2.26). Table II swaps the labels:
    it calls 0.3729 'aerodynamic friction (K1,2,3)'; k1..k3 multiply velocities in eq. 2.26."""
    rot_friction_n_m_s2: tuple[float, float, float] = (5.56e-4, 5.56e-4, 5.56e-4)
    """Aerodynamic friction moment k4..k6, torque per (rad/s)^2 (eq. 2.18-2.20)."""
    gravity_m_s2: float = 9.81
    """Gravitational acceleration g (Table II)."""
    max_rotor_speed_rad_s: float = 3000.0 * RPM_TO_RAD_S
    """Highest rotor speed the motors reach. The paper's Section IV-C-5 calls 3000 rpm the
    motors' practical speed; it is not in Table II. Gives a thrust-to-weight of 2.4."""

    def __post_init__(self) -> None:
        scalars = {
            "mass_kg": self.mass_kg,
            "arm_length_m": self.arm_length_m,
            "ixx_kg_m2": self.ixx_kg_m2,
            "iyy_kg_m2": self.iyy_kg_m2,
            "izz_kg_m2": self.izz_kg_m2,
            "lift_coeff_n_s2": self.lift_coeff_n_s2,
            "yaw_drag_coeff_n_m_s2": self.yaw_drag_coeff_n_m_s2,
            "gravity_m_s2": self.gravity_m_s2,
            "max_rotor_speed_rad_s": self.max_rotor_speed_rad_s,
        }
        for name, value in scalars.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"QuadParams.{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.rotor_inertia_kg_m2) and self.rotor_inertia_kg_m2 >= 0.0):
            raise ValueError("QuadParams.rotor_inertia_kg_m2 must be finite and >= 0")
        for name in ("trans_drag_n_s_m", "rot_friction_n_m_s2"):
            values = getattr(self, name)
            if len(values) != 3 or not all(math.isfinite(v) and v >= 0.0 for v in values):
                raise ValueError(f"QuadParams.{name} must be three finite values >= 0")

    @property
    def max_rotor_thrust_n(self) -> float:
        """Thrust of one rotor at full speed, b w_max^2."""
        return self.lift_coeff_n_s2 * self.max_rotor_speed_rad_s**2

    @property
    def max_thrust_n(self) -> float:
        """Collective thrust at full speed on all four rotors: the value that a normalised
        thrust of 1.0 stands for in SET_ATTITUDE_TARGET."""
        return 4.0 * self.max_rotor_thrust_n

    @property
    def max_roll_pitch_torque_n_m(self) -> float:
        """Torque about x or y with one rotor at full speed and its opposite stopped:
        l b w_max^2 (eq. 2.22-2.23)."""
        return self.arm_length_m * self.max_rotor_thrust_n

    @property
    def max_yaw_torque_at_hover_n_m(self) -> float:
        """Yaw torque available while holding hover thrust: one rotor pair carries all of
        it, the other stops, so U4 = d (sum w^2) = d m g / b (eq. 2.21, 2.24)."""
        return self.yaw_drag_coeff_n_m_s2 * self.hover_thrust_n / self.lift_coeff_n_s2

    @property
    def hover_thrust_n(self) -> float:
        """Collective thrust that balances gravity when level, m g."""
        return self.mass_kg * self.gravity_m_s2

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        """Rotor speed at which four equal rotors hold the vehicle level and still."""
        return math.sqrt(self.hover_thrust_n / (4.0 * self.lift_coeff_n_s2))

    def as_array(self) -> np.ndarray:
        """Pack into the float64 vector the compiled kernels take (order: ``PARAM_*``)."""
        return np.array(
            [
                self.mass_kg,
                self.arm_length_m,
                self.ixx_kg_m2,
                self.iyy_kg_m2,
                self.izz_kg_m2,
                self.rotor_inertia_kg_m2,
                self.lift_coeff_n_s2,
                self.yaw_drag_coeff_n_m_s2,
                *self.trans_drag_n_s_m,
                *self.rot_friction_n_m_s2,
                self.gravity_m_s2,
                self.max_rotor_speed_rad_s,
            ],
            dtype=np.float64,
        )

    def with_(self, **changes: object) -> QuadParams:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]


# Positions in QuadParams.as_array(); the kernels index with these.
(
    PARAM_MASS,
    PARAM_ARM,
    PARAM_IXX,
    PARAM_IYY,
    PARAM_IZZ,
    PARAM_JR,
    PARAM_B,
    PARAM_D,
    PARAM_K1,
    PARAM_K2,
    PARAM_K3,
    PARAM_K4,
    PARAM_K5,
    PARAM_K6,
    PARAM_G,
    PARAM_WMAX,
) = range(16)

#: The paper's Table II.
PAPER_PARAMS = QuadParams()

#: Paper eq. 3.17: z = 6 m rising at 1 m/s, every angle 0.174 rad (10 deg) turning at
#: 1.74e-3 rad/s. x and y are not given; they start at rest at the origin.
PAPER_INITIAL_STATE: tuple[float, ...] = (
    0.0, 0.0, 0.0, 0.0, 6.0, 1.0, 0.174, 1.74e-3, 0.174, 1.74e-3, 0.174, 1.74e-3,
)  # fmt: skip


def initial_state(values: tuple[float, ...] | None = None) -> np.ndarray:
    """A fresh 12-state vector (float64), at rest at the origin unless ``values`` given."""
    state = np.zeros(STATE_SIZE, dtype=np.float64)
    if values is not None:
        if len(values) != STATE_SIZE:
            raise ValueError(f"a state has {STATE_SIZE} entries, got {len(values)}")
        state[:] = values
    return state
