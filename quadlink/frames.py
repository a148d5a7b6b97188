"""Rotations and the frame conventions between the paper and MAVLink.

Paper frame (eq. 2.3-2.4): world North-West-Up, body Forward-Left-Up, Z-Y-X Euler angles
(phi about x, theta about y, psi about z), body-to-world R = Rz(psi) Ry(theta) Rx(phi).

MAVLink frame: world NED, body FRD, the same Z-Y-X order. With F = diag(1, -1, -1),
R_ned = F R_nwu F, and F Rx(a) F = Rx(a), F Ry(a) F = Ry(-a), F Rz(a) F = Rz(-a), so
roll is shared, pitch and yaw change sign, and positions/velocities flip y and z.

The paper prints four wrong entries in eq. 2.4 (and the y row of eq. 2.26/2.29 inherits
one); ``rotation_matrix`` is the correct product, ``rotation_matrix_as_printed`` keeps
the typos for the ``literal`` reproduction variant. See docs/paper.md.
"""

from __future__ import annotations

import math

import numpy as np

from quadlink.jit import kernel


@kernel
def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body-to-world rotation Rz(psi) Ry(theta) Rx(phi) (eq. 2.4, corrected)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    out = np.empty((3, 3))
    out[0, 0] = cp * ct
    out[0, 1] = cp * st * sf - sp * cf
    out[0, 2] = cp * st * cf + sp * sf
    out[1, 0] = sp * ct
    out[1, 1] = sp * st * sf + cp * cf
    out[1, 2] = sp * st * cf - cp * sf
    out[2, 0] = -st
    out[2, 1] = ct * sf
    out[2, 2] = ct * cf
    return out


@kernel
def rotation_matrix_as_printed(phi: float, theta: float, psi: float) -> np.ndarray:
    """Eq. 2.4 exactly as printed, typos included (entries (1,2), (1,3), (2,2), (2,3))."""
    out = rotation_matrix(phi, theta, psi)
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    out[0, 1] = sf * st * cp - sp * ct
    out[0, 2] = cf * st * cp + sp * st
    out[1, 1] = sf * st * sp + cp * ct
    out[1, 2] = cf * st * sp - sp * ct
    return out


@kernel
def thrust_direction(
    phi: float, theta: float, psi: float, as_printed: bool
) -> tuple[float, float, float]:
    """World direction of the body z axis, R[:, 2]: the thrust line of eq. 2.26.

    ``as_printed`` uses the force rows of eq. 2.28-2.30 as the paper prints them: the x
    and z rows are right, the y row has s(theta) c(psi) where s(phi) c(psi) belongs.
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    ux = cf * st * cp + sp * sf
    if as_printed:
        uy = cf * st * sp - st * cp
    else:
        uy = cf * st * sp - sf * cp
    return ux, uy, ct * cf


@kernel
def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Z-Y-X Euler angles to a unit quaternion (w, x, y, z), same frames in and out."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@kernel
def quaternion_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Unit quaternion (w, x, y, z) to Z-Y-X Euler angles (roll, pitch, yaw).

    Pitch is clamped at +-pi/2 so a quaternion a rounding error off unit norm never gives NaN.
    """
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sinp = 2.0 * (w * y - z * x)
    sinp = min(1.0, max(-1.0, sinp))
    pitch = math.asin(sinp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def euler_nwu_to_ned(phi: float, theta: float, psi: float) -> tuple[float, float, float]:
    """Paper angles (NWU/FLU) to MAVLink roll, pitch, yaw (NED/FRD)."""
    return phi, -theta, -psi


def euler_ned_to_nwu(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """MAVLink roll, pitch, yaw (NED/FRD) to paper angles (NWU/FLU); its own inverse."""
    return roll, -pitch, -yaw


def vector_nwu_to_ned(x: float, y: float, z: float) -> tuple[float, float, float]:
    """A world vector (position, velocity) from NWU to NED; also the inverse map."""
    return x, -y, -z


def wrap_angle(angle_rad: float) -> float:
    """Wrap to [-pi, pi): yaw errors must take the short way round."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@kernel
def wrap_angle_kernel(angle_rad: float) -> float:
    """``wrap_angle`` for kernels (the same float modulo, so the same bits)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi
