"""Sensors and a small estimator: the 12-vector the controllers see (``world_measure``).

Ideal sensors (``Sensors.enabled`` False) give the true state bit for bit. Otherwise,
sampled at the IMU rate and held between samples (a real autopilot's estimate is a
sampled signal too):
- gyro = true Euler rates + per-run bias + white noise. The paper's state holds Euler
  rates, not body rates; near hover they differ by second-order terms, and a constant
  bias and white noise do not care which they sit on. Rate estimate: the gyro through a
  first-order low-pass at IMU_GYRO_CUTOFF;
- attitude: a complementary filter, gyro integrated below 1/tau, an attitude reference
  (true attitude + noise, standing in for an AHRS's gravity/magnetometer correction)
  above; a gyro bias b leaves an angle error of about b tau;
- accelerometer = true acceleration (the velocity change over the IMU interval, as an
  integrating IMU reports it, world frame NWU) + per-run bias + white noise; bias and
  noise are put on the world axes, not the body axes (near hover the same thing);
- position and velocity: per axis a third-order complementary filter (accelerometer +
  baro for z, + GPS for x, y), the AP_InertialNav structure: with e = p_meas - p,
  b' = -k3 e, v' = a_meas - b + k2 e, p' = v + k1 e, k1 = 3/tau, k2 = 3/tau^2,
  k3 = 1/tau^3 (all three poles at -1/tau), so a constant accelerometer bias is learnt;
- baro: z + white noise at 20 Hz; GPS: x, y + a Gauss-Markov error (SIH) at 8 Hz.
"""

from __future__ import annotations

import math

import numpy as np

from quadlink.jit import inline_kernel, kernel
from sitl.world.pack import (
    W_ACCEL_NOISE,
    W_ATT_NOISE,
    W_ATT_TAU,
    W_BARO_NOISE,
    W_BARO_RATE,
    W_GPS_CORR,
    W_GPS_NOISE,
    W_GPS_RATE,
    W_GYRO_CUTOFF,
    W_GYRO_NOISE,
    W_IMU_RATE,
    W_POS_TAU,
    W_SENSORS_ON,
    WS_ABIAS_EST,
    WS_ACCEL_BIAS,
    WS_ACCEL_SAMPLE,
    WS_ANG_EST,
    WS_ESTIMATE,
    WS_GPS_ERR,
    WS_GYRO_BIAS,
    WS_GYRO_SAMPLE,
    WS_K_MEAS,
    WS_MEAS_STARTED,
    WS_POS_EST,
    WS_POS_MEAS,
    WS_RATE_EST,
    WS_SEED_HI,
    WS_SEED_LO,
    WS_V_PREV,
    WS_VEL_EST,
)
from sitl.world.rng import STREAM_BARO, STREAM_GPS, STREAM_IMU, normal_pair, seed_key

#: Paper state index of position (x, y, z) and angle (phi, theta, psi); the rate is +1.
POSITION_INDEX = (0, 2, 4)
ANGLE_INDEX = (6, 8, 10)


@inline_kernel
def _every(rate_hz: float, dt_s: float) -> int:
    return max(1, int(round(1.0 / (rate_hz * dt_s))))


@inline_kernel
def _wrap(angle: float) -> float:
    """``angle`` in [-pi, pi); inside already (nearly always) it is returned as it is,
    saving the fmod."""
    if -math.pi <= angle < math.pi:
        return angle
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@kernel
def _start(x: np.ndarray, ws: np.ndarray) -> None:
    """The estimator starts at the truth (an autopilot aligned on the ground)."""
    for j in range(3):
        ws[WS_POS_EST + j] = x[POSITION_INDEX[j]]
        ws[WS_VEL_EST + j] = x[POSITION_INDEX[j] + 1]
        ws[WS_POS_MEAS + j] = x[POSITION_INDEX[j]]
        ws[WS_V_PREV + j] = x[POSITION_INDEX[j] + 1]
        ws[WS_ABIAS_EST + j] = 0.0
        ws[WS_ANG_EST + j] = x[ANGLE_INDEX[j]]
        ws[WS_RATE_EST + j] = x[ANGLE_INDEX[j] + 1]
    ws[WS_GPS_ERR] = 0.0
    ws[WS_GPS_ERR + 1] = 0.0
    ws[WS_MEAS_STARTED] = 1.0


@kernel
def _imu_update(x: np.ndarray, w: np.ndarray, ws: np.ndarray, k: int, h_s: float) -> None:
    """One IMU sample (number ``k``, interval ``h_s``): every filter advances by h_s."""
    key = seed_key(ws[WS_SEED_HI], ws[WS_SEED_LO])
    g1, g2 = normal_pair(key, STREAM_IMU, 5 * k)
    g3, a1 = normal_pair(key, STREAM_IMU, 5 * k + 1)
    a2, a3 = normal_pair(key, STREAM_IMU, 5 * k + 2)
    t1, t2 = normal_pair(key, STREAM_IMU, 5 * k + 3)
    t3, _ = normal_pair(key, STREAM_IMU, 5 * k + 4)
    gyro_noise = (g1, g2, g3)
    accel_noise = (a1, a2, a3)
    att_noise = (t1, t2, t3)
    # Attitude and rates.
    smooth = 1.0 - math.exp(-2.0 * math.pi * w[W_GYRO_CUTOFF] * h_s)
    blend = h_s / w[W_ATT_TAU]
    for j in range(3):
        i = ANGLE_INDEX[j]
        gyro = x[i + 1] + ws[WS_GYRO_BIAS + j] + w[W_GYRO_NOISE] * gyro_noise[j]
        ws[WS_GYRO_SAMPLE + j] = gyro
        ws[WS_RATE_EST + j] += smooth * (gyro - ws[WS_RATE_EST + j])
        reference = x[i] + w[W_ATT_NOISE] * att_noise[j]
        angle = ws[WS_ANG_EST + j] + h_s * gyro
        ws[WS_ANG_EST + j] = _wrap(angle + blend * _wrap(reference - angle))
    # Position and velocity: third-order complementary filters.
    tau = w[W_POS_TAU]
    k1, k2, k3 = 3.0 / tau, 3.0 / (tau * tau), 1.0 / (tau * tau * tau)
    for j in range(3):
        i = POSITION_INDEX[j]
        accel = (x[i + 1] - ws[WS_V_PREV + j]) / h_s
        ws[WS_V_PREV + j] = x[i + 1]
        measured = accel + ws[WS_ACCEL_BIAS + j] + w[W_ACCEL_NOISE] * accel_noise[j]
        ws[WS_ACCEL_SAMPLE + j] = measured
        error = ws[WS_POS_MEAS + j] - ws[WS_POS_EST + j]
        ws[WS_ABIAS_EST + j] -= k3 * error * h_s
        velocity = ws[WS_VEL_EST + j]
        ws[WS_VEL_EST + j] = velocity + h_s * (measured - ws[WS_ABIAS_EST + j] + k2 * error)
        ws[WS_POS_EST + j] += h_s * (velocity + k1 * error)


@inline_kernel
def world_measure(x: np.ndarray, w: np.ndarray, ws: np.ndarray, t_s: float, dt_s: float,
                  estimate_out: np.ndarray) -> None:  # fmt: skip
    """The state the controllers and the telemetry see at ``t_s``, into ``estimate_out``.

    Call once per physics step, before the controller; ``x`` is the true state. With
    ideal sensors ``estimate_out`` is a copy of ``x``.
    """
    if w[W_SENSORS_ON] == 0.0:
        for i in range(12):
            estimate_out[i] = x[i]
        return
    if ws[WS_MEAS_STARTED] == 0.0:
        _start(x, ws)
    k = int(ws[WS_K_MEAS])
    ws[WS_K_MEAS] = k + 1
    n_baro = _every(w[W_BARO_RATE], dt_s)
    if k % n_baro == 0:
        key = seed_key(ws[WS_SEED_HI], ws[WS_SEED_LO])
        noise, _ = normal_pair(key, STREAM_BARO, k // n_baro)
        ws[WS_POS_MEAS + 2] = x[4] + w[W_BARO_NOISE] * noise
    n_gps = _every(w[W_GPS_RATE], dt_s)
    if k % n_gps == 0:
        key = seed_key(ws[WS_SEED_HI], ws[WS_SEED_LO])
        nx, ny = normal_pair(key, STREAM_GPS, k // n_gps)
        rho = w[W_GPS_CORR]
        drive = w[W_GPS_NOISE] * math.sqrt(1.0 - rho * rho)
        ws[WS_GPS_ERR] = rho * ws[WS_GPS_ERR] + drive * nx
        ws[WS_GPS_ERR + 1] = rho * ws[WS_GPS_ERR + 1] + drive * ny
        ws[WS_POS_MEAS] = x[0] + ws[WS_GPS_ERR]
        ws[WS_POS_MEAS + 1] = x[2] + ws[WS_GPS_ERR + 1]
    n_imu = _every(w[W_IMU_RATE], dt_s)
    if k % n_imu == 0:
        _imu_update(x, w, ws, k // n_imu, n_imu * dt_s)
        for j in range(3):
            ws[WS_ESTIMATE + POSITION_INDEX[j]] = ws[WS_POS_EST + j]
            ws[WS_ESTIMATE + POSITION_INDEX[j] + 1] = ws[WS_VEL_EST + j]
            ws[WS_ESTIMATE + ANGLE_INDEX[j]] = ws[WS_ANG_EST + j]
            ws[WS_ESTIMATE + ANGLE_INDEX[j] + 1] = ws[WS_RATE_EST + j]
    for i in range(12):
        estimate_out[i] = ws[WS_ESTIMATE + i]
