"""The world as float64 arrays for the kernels: its parameters (``pack_world``), the true
plant's parameters (``true_params``) and everything that evolves (``new_world_state``).

Layouts are the ``W_*`` and ``WS_*`` column constants; the kernels index with them.
Everything the world state holds is a float64 (the seed as two exact 32-bit halves, the
counters as exact integers below 2**53), so one array carries a run's world, can be
copied, compared and shipped between processes.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from quadlink.model import QuadParams
from sitl.world.model import World
from sitl.world.rng import STREAM_BIAS, normals, split_seed

# --- world parameters: pack_world(world) -------------------------------------------
(W_MEAN_N, W_MEAN_E, W_MEAN_D,
 W_GUST_N, W_GUST_E, W_GUST_D, W_GUST_START, W_GUST_TG, W_GUST_SHAPE,
 W_TURB_ON, W_SIGMA_U, W_SIGMA_V, W_SIGMA_W, W_LENGTH_U, W_LENGTH_V, W_LENGTH_W,
 W_TURB_RATE, W_V_MIN, W_TURB_DIR_N, W_TURB_DIR_E,
 W_TAU_UP, W_TAU_DOWN, W_FAULT_ROTOR, W_FAULT_SCALE, W_FAULT_START,
 W_ROTOR_SCALE,  # four columns: per-rotor k_eta scale (Monte Carlo spread), 1 nominal
 ) = (*range(25), 25)  # fmt: skip
(W_ROTOR_MODEL, W_SETPOINT_DELAY, W_TELEMETRY_DELAY, W_PROBE_D, W_PROBE_OMEGA,
 W_SENSORS_ON, W_IMU_RATE, W_GYRO_NOISE, W_GYRO_BIAS, W_ACCEL_NOISE, W_ACCEL_BIAS,
 W_ATT_NOISE, W_GYRO_CUTOFF, W_ATT_TAU, W_BARO_RATE, W_BARO_NOISE, W_GPS_RATE, W_GPS_NOISE,
 W_GPS_CORR, W_POS_TAU) = range(29, 49)  # fmt: skip
W_SIZE = 49
GUST_NONE, GUST_PULSE, GUST_RAMP = 0.0, 1.0, 2.0

# --- world state: new_world_state(world, seed) -------------------------------------
(WS_SEED_HI, WS_SEED_LO, WS_K_PLANT, WS_K_MEAS, WS_ROTORS_STARTED,
 WS_DRYDEN_U, WS_DRYDEN_V1, WS_DRYDEN_V2, WS_DRYDEN_W1, WS_DRYDEN_W2,
 WS_TURB_N, WS_TURB_E, WS_TURB_D,
 WS_ROTOR,  # 4: the rotor speeds the motors actually turn at, rad/s
 ) = (*range(13), 13)  # fmt: skip
(WS_DELAY_STEPS, WS_FIFO_HEAD, WS_LAG_DT, WS_LAG_UP, WS_LAG_DOWN,
 WS_GYRO_BIAS,  # 3: this run's true gyro bias, rad/s
 ) = (*range(17, 22), 22)  # fmt: skip
WS_ACCEL_BIAS = 25  # 3: true accelerometer bias, m/s^2
WS_MEAS_STARTED = 28
WS_POS_EST = 29  # 3 (NWU)
WS_VEL_EST = 32  # 3
WS_ABIAS_EST = 35  # 3: the position filters' estimate of the accelerometer bias
WS_POS_MEAS = 38  # 3: last baro (z) and GPS (x, y) position, held between samples
WS_GPS_ERR = 41  # 2: GPS position error (Gauss-Markov)
WS_ANG_EST = 43  # 3: phi, theta, psi
WS_RATE_EST = 46  # 3
WS_V_PREV = 49  # 3: velocity at the previous IMU sample (delta-velocity accelerometer)
WS_ESTIMATE = 52  # 12: the estimate as the controllers see it, held between IMU samples
WS_WIND = 64  # 3: the air velocity of the last plant step, NED m/s (for logs and telemetry)
WS_GYRO_SAMPLE = 67  # 3: the last raw gyro sample, rad/s (for logs and tests)
WS_ACCEL_SAMPLE = 70  # 3: the last raw accelerometer sample, m/s^2 (world axes, no g)
WS_FIFO = 73  # 4 per delayed step: rotor commands in flight
WS_FIXED = 73


def pack_world(world: World) -> np.ndarray:
    """The world's parameters as the float64 vector the kernels take (``W_*`` columns)."""
    w = np.zeros(W_SIZE)
    wind = world.wind
    w[W_MEAN_N : W_MEAN_D + 1] = wind.mean_ned_m_s
    if wind.gust is not None:
        w[W_GUST_N : W_GUST_D + 1] = wind.gust.amplitude_ned_m_s
        w[W_GUST_START] = wind.gust.start_s
        w[W_GUST_TG] = wind.gust.build_up_s
        w[W_GUST_SHAPE] = GUST_PULSE if wind.gust.shape == "pulse" else GUST_RAMP
    sigmas, lengths = wind.dryden_sigmas_lengths()
    w[W_TURB_ON] = float(wind.turbulence != "none")
    w[W_SIGMA_U : W_SIGMA_W + 1] = sigmas
    w[W_LENGTH_U : W_LENGTH_W + 1] = lengths
    w[W_TURB_RATE] = wind.turbulence_rate_hz
    w[W_V_MIN] = wind.min_airspeed_m_s
    # Turbulence axes: u along the mean wind's horizontal direction (north in still air).
    horizontal = math.hypot(wind.mean_ned_m_s[0], wind.mean_ned_m_s[1])
    if horizontal > 1e-9:
        w[W_TURB_DIR_N] = wind.mean_ned_m_s[0] / horizontal
        w[W_TURB_DIR_E] = wind.mean_ned_m_s[1] / horizontal
    else:
        w[W_TURB_DIR_N] = 1.0
    act = world.actuators
    w[W_TAU_UP] = act.tau_up_s
    w[W_TAU_DOWN] = act.tau_down_s
    w[W_FAULT_ROTOR] = act.fault_rotor
    w[W_FAULT_SCALE] = act.fault_scale
    w[W_FAULT_START] = act.fault_start_s
    w[W_ROTOR_SCALE : W_ROTOR_SCALE + 4] = 1.0
    refresh_rotor_model(w)
    w[W_SETPOINT_DELAY] = world.latency.setpoint_s
    w[W_TELEMETRY_DELAY] = world.latency.telemetry_s
    w[W_PROBE_D] = world.probe.amplitude_m_s2
    w[W_PROBE_OMEGA] = world.probe.omega_rad_s
    s = world.sensors
    w[W_SENSORS_ON] = float(s.enabled)
    w[W_IMU_RATE] = s.imu_rate_hz
    w[W_GYRO_NOISE] = s.gyro_noise_rad_s
    w[W_GYRO_BIAS] = s.gyro_bias_sigma_rad_s
    w[W_ACCEL_NOISE] = s.accel_noise_m_s2
    w[W_ACCEL_BIAS] = s.accel_bias_sigma_m_s2
    w[W_ATT_NOISE] = s.attitude_noise_rad
    w[W_GYRO_CUTOFF] = s.gyro_cutoff_hz
    w[W_ATT_TAU] = s.attitude_time_constant_s
    w[W_BARO_RATE] = s.baro_rate_hz
    w[W_BARO_NOISE] = s.baro_noise_m
    w[W_GPS_RATE] = s.gps_rate_hz
    w[W_GPS_NOISE] = s.gps_noise_m
    w[W_GPS_CORR] = s.gps_correlation
    w[W_POS_TAU] = s.position_time_constant_s
    return w


def refresh_rotor_model(w: np.ndarray) -> None:
    """Set ``W_ROTOR_MODEL``: 1 when a rotor's thrust differs from the nominal law (a
    fault or a per-rotor scale), so the calm path keeps the plant's exact mixer sums."""
    scaled = np.any(w[W_ROTOR_SCALE : W_ROTOR_SCALE + 4] != 1.0)
    w[W_ROTOR_MODEL] = float(bool(scaled) or (w[W_FAULT_ROTOR] > 0 and w[W_FAULT_SCALE] != 1.0))


def delay_steps(world: World, dt_s: float) -> int:
    """Physics steps of setpoint latency at ``dt_s`` (rounded to the nearest step)."""
    return int(round(world.latency.setpoint_s / dt_s))


def world_state_size(world: World, dt_s: float = 0.001) -> int:
    return WS_FIXED + 4 * delay_steps(world, dt_s)


def new_world_state(world: World, seed: int, dt_s: float = 0.001) -> np.ndarray:
    """Everything of the world that evolves, at t = 0, for one run seeded by ``seed``.

    ``dt_s`` is the physics step the run will use: it sizes the setpoint FIFO (the
    latency rounded to whole steps). The per-run sensor biases are drawn here, from the
    seed alone.
    """
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    n_delay = delay_steps(world, dt_s)
    ws = np.zeros(WS_FIXED + 4 * n_delay)
    ws[WS_SEED_HI], ws[WS_SEED_LO] = split_seed(seed)
    ws[WS_DELAY_STEPS] = n_delay
    ws[WS_LAG_DT] = -1.0  # no lag coefficients cached yet
    draws = normals(seed, STREAM_BIAS, 6)
    ws[WS_GYRO_BIAS : WS_GYRO_BIAS + 3] = world.sensors.gyro_bias_sigma_rad_s * draws[:3]
    ws[WS_ACCEL_BIAS : WS_ACCEL_BIAS + 3] = world.sensors.accel_bias_sigma_m_s2 * draws[3:]
    return ws


def true_params(world: World, nominal: QuadParams) -> QuadParams:
    """The plant's parameters: ``nominal`` (what the controllers assume) with the world's
    mismatch applied (mass x scale + payload, inertia x scale, b x scale)."""
    mm = world.mismatch
    return replace(
        nominal,
        mass_kg=nominal.mass_kg * mm.mass_scale + mm.payload_kg,
        ixx_kg_m2=nominal.ixx_kg_m2 * mm.inertia_scale[0],
        iyy_kg_m2=nominal.iyy_kg_m2 * mm.inertia_scale[1],
        izz_kg_m2=nominal.izz_kg_m2 * mm.inertia_scale[2],
        lift_coeff_n_s2=nominal.lift_coeff_n_s2 * mm.thrust_coeff_scale,
    )
