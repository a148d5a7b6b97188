"""Rotation matrices and frame conversions: orthonormality and round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadlink import frames

ANGLES = [(0.0, 0.0, 0.0), (0.174, 0.174, 0.174), (-0.9, 0.4, 2.8), (1.2, -1.3, -3.0)]


def _rx(a: float) -> np.ndarray:
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def _ry(a: float) -> np.ndarray:
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def _rz(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


@pytest.mark.parametrize("phi,theta,psi", ANGLES)
def test_rotation_matrix_is_the_product_of_eq_2_3(phi: float, theta: float, psi: float) -> None:
    r = frames.rotation_matrix(phi, theta, psi)
    assert np.allclose(r, _rz(psi) @ _ry(theta) @ _rx(phi), atol=1e-14)
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert np.allclose(frames.thrust_direction(phi, theta, psi, False), r[:, 2])


def test_printed_rotation_matrix_is_not_a_rotation() -> None:
    r = frames.rotation_matrix_as_printed(0.3, 0.2, 0.5)
    assert not np.allclose(r @ r.T, np.eye(3), atol=1e-3)


@pytest.mark.parametrize("phi,theta,psi", ANGLES[:3])
def test_euler_quaternion_round_trip(phi: float, theta: float, psi: float) -> None:
    q = frames.euler_to_quaternion(phi, theta, psi)
    assert sum(c * c for c in q) == pytest.approx(1.0)
    assert np.allclose(frames.quaternion_to_euler(*q), (phi, theta, psi), atol=1e-12)


def test_quaternion_matches_rotation_matrix() -> None:
    w, x, y, z = frames.euler_to_quaternion(0.3, -0.4, 1.1)
    from_q = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    assert np.allclose(from_q, frames.rotation_matrix(0.3, -0.4, 1.1), atol=1e-12)


@pytest.mark.parametrize("phi,theta,psi", ANGLES)
def test_nwu_ned_is_the_flip_conjugation(phi: float, theta: float, psi: float) -> None:
    flip = np.diag([1.0, -1.0, -1.0])
    r_ned = flip @ frames.rotation_matrix(phi, theta, psi) @ flip
    roll, pitch, yaw = frames.euler_nwu_to_ned(phi, theta, psi)
    assert np.allclose(frames.rotation_matrix(roll, pitch, yaw), r_ned, atol=1e-12)
    assert frames.euler_ned_to_nwu(roll, pitch, yaw) == (phi, theta, psi)
    assert frames.vector_nwu_to_ned(*frames.vector_nwu_to_ned(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)


def test_wrap_angle_takes_the_short_way() -> None:
    assert frames.wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert frames.wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    assert frames.wrap_angle(0.5) == pytest.approx(0.5)
