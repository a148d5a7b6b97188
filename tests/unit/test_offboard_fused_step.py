"""The offboard HOSMC step, now one compiled call, against the paper's equations written
out here by hand: the sliding surface (eq. 3.6), the super-twisting law (eq. 3.3) with
its boundary layer and U_M, the tilt-compensated hover feed-forward, the 0..1 clamp and
the Z-Y-X quaternion of the attitude sent (checked by rotating a vector both ways)."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from quadlink.offboard import scenarios
from quadlink.offboard.controller import Estimate, OffboardController
from quadlink.offboard.scenarios import Target

RATE_HZ = 250.0


def _sign(x: float) -> float:
    return (x > 0) - (x < 0)


def _super_twisting(sigma: float, u: float, lam: float, alpha: float, u_max: float,
                    w: float, dt: float) -> tuple[float, float]:  # fmt: skip
    """Eq. 3.3 on |U| (Levant), linear inside |sigma| < w: (U, next u)."""
    if abs(sigma) < w:
        control = -lam * sigma / math.sqrt(w) + u
        switch = sigma / w
    else:
        control = -lam * math.sqrt(abs(sigma)) * _sign(sigma) + u
        switch = _sign(sigma)
    rate = -u if abs(control) > u_max else -alpha * switch
    return control, u + dt * rate


def _rotation(q: tuple[float, float, float, float]) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def _zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))  # fmt: skip
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def test_each_step_follows_the_papers_z_law_and_the_clamp() -> None:
    ctrl = OffboardController(sample_period_s=1.0 / RATE_HZ)
    gains, vehicle = ctrl.z_loop.gains, ctrl.vehicle
    rng = random.Random(3)
    u = 0.0
    target = Target(0.0, 0.0, 2.5, 0.0, hold_position=False)
    for _ in range(2000):
        est = Estimate(0.0, 0.0, -rng.uniform(0.0, 5.0), 0.0, 0.0, rng.uniform(-3.0, 3.0),
                       rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-3, 3))
        dt = 1.0 / RATE_HZ
        sp = ctrl.update(est, target, dt)
        sigma = gains.surface_c_per_s * (-est.down_m - 2.5) + (-est.v_down_m_s)
        control, u = _super_twisting(sigma, u, gains.lam, gains.alpha, gains.u_max,
                                     gains.boundary_layer, dt)  # fmt: skip
        tilt = max(math.cos(est.roll_rad) * math.cos(est.pitch_rad), 0.5)
        thrust = control + vehicle.mass_kg * vehicle.gravity_m_s2 / tilt
        assert sp.sigma_z == pytest.approx(sigma, rel=1e-12, abs=1e-12)
        assert sp.thrust_n == pytest.approx(thrust, rel=1e-12)
        assert sp.thrust_norm == pytest.approx(min(1.0, max(0.0, thrust / vehicle.max_thrust_n)),
                                               rel=1e-12, abs=1e-15)  # fmt: skip
        assert ctrl.z_loop.integral == pytest.approx(u, rel=1e-12, abs=1e-12)
        assert (sp.roll_rad, sp.pitch_rad) == (0.0, 0.0)  # no x/y loop asked for


@pytest.mark.parametrize("yaw_deg", [0.0, 45.0, 179.0, -135.0, 400.0])
def test_the_quaternion_sent_is_the_attitude_asked_for(yaw_deg: float) -> None:
    """Far from the target, the tilt is at its limit; the quaternion must rotate as the
    Z-Y-X Euler angles it carries (and be the target's heading, wrapped to +-pi)."""
    ctrl = OffboardController()
    yaw = math.radians(yaw_deg)
    est = Estimate(0.0, 0.0, -2.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3)
    for _ in range(3):
        sp = ctrl.update(est, Target(30.0, -20.0, 2.5, yaw), 0.01)
        assert math.hypot(sp.roll_rad, sp.pitch_rad) == pytest.approx(
            ctrl.position_gains.max_tilt_rad, rel=1e-9)
        assert -math.pi <= sp.yaw_rad < math.pi
        assert math.cos(sp.yaw_rad - yaw) == pytest.approx(1.0, abs=1e-12)
        q = sp.quaternion
        assert sum(c * c for c in q) == pytest.approx(1.0, abs=1e-12)
        assert _rotation(q) == pytest.approx(_zyx(sp.roll_rad, sp.pitch_rad, sp.yaw_rad),
                                             abs=1e-12)  # fmt: skip


def test_a_controller_built_again_flies_the_same_bits() -> None:
    """The kernel is loaded at construction with a throw-away step: nothing of it stays."""
    est = Estimate(0.1, -0.2, -1.0, 0.0, 0.1, -0.5, 0.05, -0.02, 0.1)
    target = scenarios.hover(2.5).target(0.0)
    first = [OffboardController().update(est, target, 0.004) for _ in range(2)]
    again = OffboardController()
    assert again.z_loop.integral == 0.0 and again.z_loop.sigma == 0.0
    assert again.update(est, target, 0.004) == first[0]
