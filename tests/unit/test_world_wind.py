"""Wind: the 1-cosine gust's shape and slope, Dryden RMS against MIL-F-8785C's sigma, seeding.

Expected values come from shared/reference/robustness.md (sections 1.2 and 1.3: the MIL
table at h = 6 m and the gust's largest slope pi V_m / (2 T_g)), not from the module.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.world import Gust, Wind, World, new_world_state
from sitl.world.wind import wind_series

#: robustness.md 1.3, h = 6 m: (sigma_u = sigma_v, sigma_w) m/s; L_u = L_v 43.2 m, L_w 6.0 m.
MIL_TABLE_6M = {"light": (1.49, 0.77), "moderate": (2.98, 1.54), "severe": (4.47, 2.31)}


def _series(world: World, seed: int, n: int, dt_s: float,
            vel_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:  # fmt: skip
    out = np.empty((n, 3))
    wind_series(world.as_array(), new_world_state(world, seed, dt_s), np.array(vel_ned), dt_s, out)
    return out


@pytest.mark.parametrize("severity", list(MIL_TABLE_6M))
def test_dryden_tables_match_the_reference(severity: str) -> None:
    sigmas, lengths = Wind(turbulence=severity, altitude_m=6.0).dryden_sigmas_lengths()
    sigma_uv, sigma_w = MIL_TABLE_6M[severity]
    assert sigmas == pytest.approx((sigma_uv, sigma_uv, sigma_w), abs=0.006)
    assert lengths == pytest.approx((43.2, 43.2, 6.0), abs=0.06)


@pytest.mark.parametrize("severity", ["light", "severe"])
def test_dryden_rms_is_sigma_on_every_axis(severity: str) -> None:
    """Over ~9000 correlation times of the slowest axis the RMS is within 10 % of sigma.

    The vehicle flies at 20 m/s through still air (V = 20 m/s, T_u = 2.2 s, T_w = 0.3 s)
    so a long run in correlation times is short in steps; the filters are stepped at
    100 Hz, every step.
    """
    world = World(wind=Wind(turbulence=severity, turbulence_rate_hz=100.0))
    wind = _series(world, seed=11, n=2_000_000, dt_s=0.01, vel_ned=(20.0, 0.0, 0.0))
    sigma_uv, sigma_w = MIL_TABLE_6M[severity]
    rms = np.sqrt(np.mean(wind**2, axis=0))
    assert rms == pytest.approx((sigma_uv, sigma_uv, sigma_w), rel=0.10)
    assert np.abs(wind.mean(axis=0)) == pytest.approx(0.0, abs=0.1 * sigma_uv)


def test_dryden_at_hover_floors_the_airspeed_and_keeps_its_rms() -> None:
    """Hovering in still air, V = 1 m/s (the floor): T_w = L_w / V = 6 s; the vertical RMS
    over 4000 s (~700 T_w) is still sigma_w."""
    world = World(wind=Wind(turbulence="light", turbulence_rate_hz=100.0))
    wind = _series(world, seed=3, n=400_000, dt_s=0.01)
    assert math.sqrt(np.mean(wind[:, 2] ** 2)) == pytest.approx(MIL_TABLE_6M["light"][1], rel=0.10)


def test_turbulence_is_seeded() -> None:
    world = World(wind=Wind(mean_ned_m_s=(2.0, 1.0, 0.0), turbulence="moderate"))
    a = _series(world, 5, 20_000, 0.001)
    b = _series(world, 5, 20_000, 0.001)
    c = _series(world, 6, 20_000, 0.001)
    assert a.tobytes() == b.tobytes()
    assert not np.allclose(a, c)
    assert a[:, 0].mean() == pytest.approx(2.0, abs=2.0)  # the mean wind is in the total


@pytest.mark.parametrize("shape", ["pulse", "ramp"])
def test_gust_shape_and_largest_slope(shape: str) -> None:
    amplitude, t0, tg, dt = 3.0, 10.0, 1.0, 0.001
    world = World(wind=Wind(gust=Gust(amplitude_ned_m_s=(0.0, 0.0, amplitude), start_s=t0,
                                      build_up_s=tg, shape=shape)))  # fmt: skip
    down = _series(world, 1, 14_000, dt)[:, 2]
    at = lambda t: down[int(round(t / dt))]  # noqa: E731
    assert at(t0 - 0.5) == 0.0 and at(t0) == 0.0
    assert at(t0 + 0.5 * tg) == pytest.approx(amplitude / 2.0, rel=1e-9)
    assert at(t0 + tg) == pytest.approx(amplitude, rel=1e-9)
    assert at(t0 + 2.0 * tg) == pytest.approx(0.0 if shape == "pulse" else amplitude, abs=1e-9)
    assert at(t0 + 3.0 * tg) == (0.0 if shape == "pulse" else amplitude)
    slope = np.abs(np.diff(down)).max() / dt
    assert slope == pytest.approx(math.pi * amplitude / (2.0 * tg), rel=1e-3)  # 4.71 m/s^2
