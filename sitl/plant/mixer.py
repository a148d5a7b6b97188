"""Rotor mixing (paper eq. 2.21-2.24) and rotor-speed saturation.

Rotor layout, plus configuration, in the FLU body frame: the torque equations fix it.
A thrust F at (x, y, 0) gives a torque (yF, -xF, 0), so U2 = l(F4 - F2) puts rotor 4
left and 2 right, and U3 = l(F3 - F1) puts rotor 1 in front and 3 behind. Rotors 1, 3
spin one way and 2, 4 the other (Fig. 2), hence U4 = d(w1^2 - w2^2 + w3^2 - w4^2) and
the residual speed Omega_r = w1 - w2 + w3 - w4 of eq. 2.17.

A real rotor cannot spin backwards or past its top speed. ``mix`` with ``saturate``
keeps every rotor in [0, w_max] with PX4's priorities (roll/pitch, then thrust, then
yaw; see ``mix_kernel``), and always reports whether the command was realisable, so a
command the vehicle cannot produce is never silently applied. Without it (the
paper's ``literal`` variant) a negative w_i^2 becomes a signed speed -sqrt(-w_i^2), a
rotor run in reverse, so that the plant reproduces U exactly.
"""

from __future__ import annotations

import math

import numpy as np

from quadlink.jit import inline_kernel, kernel
from quadlink.model import PARAM_ARM, PARAM_B, PARAM_D, PARAM_WMAX, QuadParams

#: Relative slack before a clamped rotor counts as infeasible (float round-off only).
FEASIBILITY_TOLERANCE = 1e-9


@kernel
def mix_kernel(controls: np.ndarray, p: np.ndarray, saturate: bool, speeds_out: np.ndarray) -> bool:
    """Rotor speeds (rad/s, signed if not saturating) for U1..U4; returns feasibility.

    Saturating, it follows PX4's sequential desaturation with airmode off: collective
    thrust is clamped to what the rotors give and only ever reduced, roll/pitch torque
    is scaled down where it does not fit, and yaw, the weakest axis (d << b l), gets
    what room is left. Every w_i^2 ends in [0, w_max^2].
    """
    b = p[PARAM_B]
    lb = p[PARAM_ARM] * b
    d = p[PARAM_D]
    top = p[PARAM_WMAX] * p[PARAM_WMAX]
    collective = 0.25 * controls[0] / b
    # w_i^2 = collective + roll/pitch part + yaw part (inverse of eq. 2.21-2.24).
    rp = (-0.5 * controls[2] / lb, -0.5 * controls[1] / lb,
          0.5 * controls[2] / lb, 0.5 * controls[1] / lb)  # fmt: skip
    yaw_share = 0.25 * controls[3] / d
    yaw = (yaw_share, -yaw_share, yaw_share, -yaw_share)
    feasible = True
    for i in range(4):
        s = collective + rp[i] + yaw[i]
        if s < -FEASIBILITY_TOLERANCE * top or s > top * (1.0 + FEASIBILITY_TOLERANCE):
            feasible = False
        if not saturate:
            speeds_out[i] = math.copysign(math.sqrt(abs(s)), s)
    if not saturate:
        return feasible
    rp_max = max(rp)
    rp_min = min(rp)
    c = min(top, max(0.0, collective))
    k_rp = 1.0 if rp_max - rp_min <= top else top / (rp_max - rp_min)
    if c + k_rp * rp_max > top:
        c = top - k_rp * rp_max  # give up thrust at the top, never roll/pitch first
    if c + k_rp * rp_min < 0.0:
        k_rp = c / -rp_min  # at the bottom, thrust is not raised: roll/pitch shrink
    k_yaw = 1.0
    for i in range(4):
        base = c + k_rp * rp[i]
        if yaw[i] > 0.0:
            k_yaw = min(k_yaw, (top - base) / yaw[i])
        elif yaw[i] < 0.0:
            k_yaw = min(k_yaw, base / -yaw[i])
    k_yaw = max(0.0, k_yaw)
    for i in range(4):
        s = c + k_rp * rp[i] + k_yaw * yaw[i]
        speeds_out[i] = math.sqrt(min(top, max(0.0, s)))
    return feasible


@kernel
def rotor_controls(speeds: np.ndarray, p: np.ndarray) -> tuple[float, float, float, float, float]:
    """U1..U4 produced by rotor speeds (eq. 2.21-2.24) and Omega_r (eq. 2.17), as a tuple.

    A negative speed is a reversed rotor: its thrust is b w|w|, negative.
    """
    return scaled_rotor_controls(speeds, p, 1.0, 1.0, 1.0, 1.0)


@inline_kernel
def scaled_rotor_controls(
    speeds: np.ndarray, p: np.ndarray, k1: float, k2: float, k3: float, k4: float
) -> tuple[float, float, float, float, float]:
    """``rotor_controls`` with rotor i's thrust and reaction torque scaled by k_i (a weak
    or failed motor, ``sitl.world``); 1.0 is the nominal rotor, to the bit (x * 1.0 = x)."""
    b = p[PARAM_B]
    s1 = k1 * speeds[0] * abs(speeds[0])
    s2 = k2 * speeds[1] * abs(speeds[1])
    s3 = k3 * speeds[2] * abs(speeds[2])
    s4 = k4 * speeds[3] * abs(speeds[3])
    return (
        b * (s1 + s2 + s3 + s4),
        p[PARAM_ARM] * b * (s4 - s2),
        p[PARAM_ARM] * b * (s3 - s1),
        p[PARAM_D] * (s1 - s2 + s3 - s4),
        speeds[0] - speeds[1] + speeds[2] - speeds[3],
    )


@kernel
def controls_kernel(speeds: np.ndarray, p: np.ndarray, controls_out: np.ndarray) -> float:
    """``rotor_controls`` with U1..U4 written into ``controls_out``; returns Omega_r."""
    u1, u2, u3, u4, omega_r = rotor_controls(speeds, p)
    controls_out[0] = u1
    controls_out[1] = u2
    controls_out[2] = u3
    controls_out[3] = u4
    return omega_r


def mix(controls: np.ndarray, params: QuadParams, saturate: bool = True) -> tuple[np.ndarray, bool]:
    """Rotor speeds for U1..U4 and whether the vehicle can produce them unclamped."""
    speeds = np.empty(4)
    feasible = mix_kernel(np.asarray(controls, dtype=np.float64), params.as_array(), saturate,
                          speeds)  # fmt: skip
    return speeds, bool(feasible)


def controls_from_rotor_speeds(speeds: np.ndarray, params: QuadParams) -> np.ndarray:
    """U1..U4 (N, N m, N m, N m) that rotor speeds produce."""
    controls = np.empty(4)
    controls_kernel(np.asarray(speeds, dtype=np.float64), params.as_array(), controls)
    return controls
