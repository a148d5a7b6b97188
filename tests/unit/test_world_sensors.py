"""Sensors: ideal sensors are the truth; noisy ones have the reference's statistics
(robustness.md section 7 noisy_sensors: gyro N(0, 0.01 rad/s) per sample + a per-run
bias of sigma 8.7e-3 rad/s, accelerometer N(0, 0.1 m/s^2) + bias sigma 0.196 m/s^2,
baro 0.083 m at 20 Hz)."""

from __future__ import annotations

import numpy as np
import pytest

from quadlink.model import PAPER_INITIAL_STATE
from sitl.world import World, named_world, new_world_state, world_measure
from sitl.world.pack import WS_ACCEL_SAMPLE, WS_GYRO_SAMPLE, WS_POS_MEAS

DT = 0.001


def test_ideal_sensors_give_the_true_state_bit_for_bit() -> None:
    world = World()
    w, ws = world.as_array(), new_world_state(world, 1)
    x = np.random.default_rng(0).normal(size=12)
    out = np.empty(12)
    world_measure(x, w, ws, 0.0, DT, out)
    assert out.tobytes() == x.tobytes()


def _samples(seed: int, n_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw gyro, accel (every IMU sample, 250 Hz) and baro (20 Hz) of a vehicle at rest."""
    world = named_world("noisy_sensors")
    w, ws = world.as_array(), new_world_state(world, seed)
    x = np.zeros(12)
    x[4] = 6.0  # at rest, z = 6 m: true rates and acceleration 0
    out = np.empty(12)
    gyro, accel, baro = [], [], []
    for k in range(n_steps):
        world_measure(x, w, ws, k * DT, DT, out)
        if k % 4 == 0:
            gyro.append(ws[WS_GYRO_SAMPLE : WS_GYRO_SAMPLE + 3].copy())
            accel.append(ws[WS_ACCEL_SAMPLE : WS_ACCEL_SAMPLE + 3].copy())
        if k % 50 == 0:
            baro.append(ws[WS_POS_MEAS + 2])
    return np.array(gyro), np.array(accel), np.array(baro)


def test_noise_per_sample_has_the_reference_sigmas() -> None:
    gyro, accel, baro = _samples(seed=2, n_steps=100_000)  # 25 000 IMU, 2 000 baro samples
    assert gyro.std(axis=0) == pytest.approx([0.01] * 3, rel=0.03)
    assert accel.std(axis=0) == pytest.approx([0.1] * 3, rel=0.03)
    assert baro.std() == pytest.approx(0.083, rel=0.06)
    assert baro.mean() == pytest.approx(6.0, abs=4 * 0.083 / np.sqrt(baro.size))


def test_biases_are_constant_per_run_with_the_reference_spread() -> None:
    """Each run's sample mean is its bias (noise averages out over 250 samples to
    0.01/sqrt(250) = 6e-4 rad/s); over 200 seeds those means spread with the bias sigma."""
    gyro_means, accel_means = [], []
    for seed in range(200):
        gyro, accel, _ = _samples(seed, 1000)
        gyro_means.append(gyro.mean(axis=0))
        accel_means.append(accel.mean(axis=0))
    assert np.std(gyro_means) == pytest.approx(8.7e-3, rel=0.1)
    assert np.std(accel_means) == pytest.approx(0.196, rel=0.1)
    assert abs(np.mean(gyro_means)) < 3 * 8.7e-3 / np.sqrt(600)


def test_estimator_follows_a_moving_vehicle() -> None:
    """A vehicle climbing at a constant 1 m/s: the third-order filters lock on, the
    estimate is off by about the sensor noise, never the truth itself."""
    world = named_world("noisy_sensors")
    w, ws = world.as_array(), new_world_state(world, 7)
    x = np.array(PAPER_INITIAL_STATE)
    x[[7, 9, 11]] = 0.0
    out = np.empty(12)
    errors = []
    for k in range(20_000):
        x[4] = 6.0 + k * DT  # z' = 1 m/s
        world_measure(x, w, ws, k * DT, DT, out)
        if k > 10_000:
            errors.append(out - x)
    errors = np.array(errors)
    rms = np.sqrt(np.mean(errors**2, axis=0))
    assert 0.0 < rms[4] < 0.1  # z: below the baro's 0.083 m per sample after filtering
    assert rms[5] < 0.2  # z'
    assert np.all(rms[[6, 8, 10]] < 0.02)  # angles: bias x tau + reference noise
