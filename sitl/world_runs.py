"""The in-process robust closed loop: many seeded runs of "hold hover at the paper's
altitude" in a world, compiled and spread over the cores (numba prange, as sitl/plant/batch.py).

Each run starts from the paper's eq. 3.17 state (z 6 m rising at 1 m/s, 10 deg on every
angle) with the hold set-point (0, 0, 6 m, yaw 0), and every physics step runs

    world_measure -> the SITL's outer position loop (sitl/autopilot/loops.py kernels) on the
    estimate -> inner_step(controller) -> the mixer (nominal parameters: the flight
    controller's allocation) -> world_plant_step (latency, rotor lag, faults, wind,
    the true, mismatched plant).

Metrics are computed on the TRUE state, per run, on the fly (no trajectories kept but
the one asked for). Each run depends on its own seed only: a row's numbers do not change
with the batch size, the row order or the thread that ran it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numba
import numpy as np

from quadlink.control.hosmc import actuator_limited_gains
from quadlink.control.pid import PID_STATE_SIZE, inner_step, pid_gains_for
from quadlink.control.select import controller_code
from quadlink.jit import parallel_kernel
from quadlink.model import (
    PAPER_INITIAL_STATE,
    PAPER_PARAMS,
    PARAM_WMAX,
    PHI,
    PSI,
    THETA,
    VZ,
    QuadParams,
    X,
    Y,
    Z,
)
from sitl.autopilot.loops import (
    OUTER_MAX_SPEED,
    OUTER_POS_P,
    OuterLoopGains,
    pack_outer,
    position_to_velocity_kernel,
    ramp_kernel,
    velocity_pi_to_tilt_kernel,
)
from sitl.plant.dynamics import EULER, WORK_ROWS
from sitl.plant.mixer import mix_kernel
from sitl.world.model import World, WorldError
from sitl.world.pack import (
    W_ROTOR_SCALE,
    W_TAU_DOWN,
    W_TAU_UP,
    WS_ROTOR,
    WS_WIND,
    new_world_state,
    pack_world,
    refresh_rotor_model,
    true_params,
)
from sitl.world.plant import world_plant_step
from sitl.world.rng import STREAM_PARAMS, uniforms
from sitl.world.sensors import world_measure

#: The hold set-point: the paper's altitude over the origin, yaw 0 (eq. 3.17's z).
HOLD_Z_M = 6.0
#: settle_z_s band: 2 % of the hold altitude (robustness.md 5.2's +-2 %).
SETTLE_BAND_M = 0.02 * HOLD_Z_M
#: Monte Carlo spread of robustness.md 5.1 (uniform): mass +-20 %, I +-30 % per axis,
#: k_eta +-10 % per rotor, drag k1..k6 x U(0.5, 1.5), rotor tau x U(0.5, 2).
MC_MASS, MC_INERTIA, MC_K_ETA = 0.2, 0.3, 0.1
MC_DRAG = (0.5, 1.5)
MC_TAU = (0.5, 2.0)
METRICS = ("settle_z_s", "rms_z_m", "rms_attitude_rad", "peak_thrust_n", "chatter_tv_per_s",
           "saturation_fraction", "max_tilt_rad", "final_pos_err_m")  # fmt: skip


@dataclass(frozen=True, slots=True)
class WorldTrajectory:
    """One run, every physics step (row k: after step k)."""

    time_s: np.ndarray
    """(n,) time at the end of each step."""
    state: np.ndarray
    """(n, 12) true state, paper frame."""
    estimate: np.ndarray
    """(n, 12) the state the controller saw for that step."""
    controls: np.ndarray
    """(n, 4) U1..U4 commanded (N, N m)."""
    rotor_speeds: np.ndarray
    """(n, 4) speeds the motors turned at (after latency and lag), rad/s."""
    aux: np.ndarray
    """(n, 4) the controller's aux output: HOSMC sigmas, PID channel errors."""
    integrals: np.ndarray
    """(n, 4) the HOSMC's super-twisting integrators v (its disturbance estimate)."""
    wind_ned: np.ndarray
    """(n, 3) air velocity, NED m/s."""


@dataclass(frozen=True, slots=True)
class WorldRunResult:
    """Per-run metrics on the true state (rows follow ``seeds``)."""

    world: str
    controller: str
    seeds: np.ndarray
    duration_s: float
    dt_s: float
    settle_z_s: np.ndarray
    """Time after which |z - 6 m| stayed within 2 % of 6 m (0.12 m); NaN if outside at the end."""
    rms_z_m: np.ndarray
    """RMS of z - 6 m over the whole run."""
    rms_attitude_rad: np.ndarray
    """sqrt(mean(e_phi^2 + e_theta^2 + e_psi^2)): the attitude against the reference the
    outer loop asked for, over the whole run."""
    peak_thrust_n: np.ndarray
    """Largest U1 commanded."""
    chatter_tv_per_s: np.ndarray
    """Total variation of U1..U4, each over its actuator limit (max thrust, l b w_max^2,
    d m g / b), summed over the channels, per second."""
    saturation_fraction: np.ndarray
    """Share of steps with a commanded rotor at 0 or w_max."""
    max_tilt_rad: np.ndarray
    """Largest tilt acos(cos phi cos theta)."""
    final_pos_err_m: np.ndarray
    """|(x, y, z) - (0, 0, 6 m)| at the end."""
    ground_contact: np.ndarray
    """(bool) the vehicle touched the ground."""
    finite: np.ndarray
    """(bool) the state stayed finite (a run stops at the first non-finite state)."""
    trajectory: WorldTrajectory | None = None
    """``record_run``'s time series, if asked."""

    def metrics(self) -> dict[str, np.ndarray]:
        """The ``METRICS`` arrays by name."""
        return {name: getattr(self, name) for name in METRICS}


@parallel_kernel
def _runs_kernel(
    controller: int, x0: np.ndarray, p_true: np.ndarray, w_rows: np.ndarray, ws_rows: np.ndarray,
    p_nom: np.ndarray, hosmc_gains: np.ndarray, pid_gains: np.ndarray, outer: np.ndarray,
    climb: float, descent: float, thrust_ff_n: float, limits: np.ndarray, dt_s: float,
    n_steps: int, integrator: int, literal: bool, ground: bool, record_row: int,
    rec_x: np.ndarray, rec_est: np.ndarray, rec_u: np.ndarray, rec_speed: np.ndarray,
    rec_aux: np.ndarray, rec_int: np.ndarray, rec_wind: np.ndarray, out: np.ndarray,
    flags: np.ndarray,
) -> None:  # fmt: skip
    n = ws_rows.shape[0]
    w_max = p_nom[PARAM_WMAX]
    for v in numba.prange(n):
        pt = p_true[0] if p_true.shape[0] == 1 else p_true[v]  # one row: shared by all
        w = w_rows[0] if w_rows.shape[0] == 1 else w_rows[v]
        ws = ws_rows[v]
        x = x0.copy()
        est = np.empty(12)
        ref = np.zeros(12)
        integrals = np.zeros(4)
        pid_state = np.zeros(PID_STATE_SIZE)
        vel_integral = np.zeros(2)
        controls = np.zeros(4)
        prev = np.zeros(4)
        aux = np.zeros(4)
        speeds = np.empty(4)
        work = np.empty((WORK_ROWS, 12))
        z_ref = HOLD_Z_M
        last_out = -1
        sum_z2 = sum_att2 = peak = tv = 0.0
        min_cos_tilt = 1.0
        saturated = 0
        touched = False
        done = 0
        for k in range(n_steps):
            t = k * dt_s
            world_measure(x, w, ws, t, dt_s, est)
            z_ref, vz_ref = ramp_kernel(z_ref, HOLD_Z_M, climb, descent, dt_s)
            vx, vy = position_to_velocity_kernel(est, 0.0, 0.0, outer[OUTER_POS_P],
                                                 outer[OUTER_MAX_SPEED])  # fmt: skip
            phi_sp, theta_sp = velocity_pi_to_tilt_kernel(est, vx, vy, 0.0, outer, vel_integral,
                                                          dt_s)  # fmt: skip
            ref[PHI] = phi_sp
            ref[THETA] = theta_sp
            ref[Z] = z_ref
            ref[VZ] = vz_ref
            inner_step(controller, est, ref, integrals, hosmc_gains, pid_state, pid_gains,
                       thrust_ff_n, dt_s, controls, aux)  # fmt: skip
            mix_kernel(controls, p_nom, True, speeds)
            on_ground = world_plant_step(x, speeds, pt, w, ws, t, dt_s, integrator, literal,
                                         ground, work)  # fmt: skip
            done = k + 1
            # --- metrics on the true state after the step
            e_z = x[Z] - HOLD_Z_M
            if abs(e_z) > SETTLE_BAND_M:
                last_out = k
            sum_z2 += e_z * e_z
            e_psi = x[PSI]
            if not -math.pi <= e_psi < math.pi:
                e_psi = (e_psi + math.pi) % (2.0 * math.pi) - math.pi
            sum_att2 += (x[PHI] - phi_sp) ** 2 + (x[THETA] - theta_sp) ** 2 + e_psi * e_psi
            if controls[0] > peak:
                peak = controls[0]
            if k > 0:
                for ch in range(4):
                    tv += abs(controls[ch] - prev[ch]) / limits[ch]
            for ch in range(4):
                prev[ch] = controls[ch]
            for i in range(4):
                if speeds[i] <= 0.0 or speeds[i] >= w_max * (1.0 - 1e-12):
                    saturated += 1
                    break
            cos_tilt = math.cos(x[PHI]) * math.cos(x[THETA])
            if cos_tilt < min_cos_tilt:
                min_cos_tilt = cos_tilt
            touched = touched or on_ground
            if v == record_row:
                for i in range(12):
                    rec_x[k, i] = x[i]
                    rec_est[k, i] = est[i]
                for i in range(4):
                    rec_u[k, i] = controls[i]
                    rec_speed[k, i] = ws[WS_ROTOR + i]
                    rec_aux[k, i] = aux[i]
                    rec_int[k, i] = integrals[i]
                for i in range(3):
                    rec_wind[k, i] = ws[WS_WIND + i]
            total = 0.0
            for i in range(12):
                total += x[i]
            if not math.isfinite(total):  # any NaN or inf makes the sum non-finite
                break
        duration = done * dt_s
        if last_out == done - 1:
            out[v, 0] = math.nan  # outside the band at the end: never settled
        else:
            out[v, 0] = (last_out + 2) * dt_s if last_out >= 0 else 0.0
        out[v, 1] = math.sqrt(sum_z2 / done)
        out[v, 2] = math.sqrt(sum_att2 / done)
        out[v, 3] = peak
        out[v, 4] = tv / duration
        out[v, 5] = saturated / done
        out[v, 6] = math.acos(min(1.0, max(-1.0, min_cos_tilt)))
        out[v, 7] = math.sqrt(x[X] ** 2 + x[Y] ** 2 + (x[Z] - HOLD_Z_M) ** 2)
        flags[v, 0] = touched
        flags[v, 1] = done == n_steps and math.isfinite(out[v, 7])


def mc_sample(world: World, nominal: QuadParams, seed: int) -> tuple[QuadParams, np.ndarray]:
    """The true plant and world vector of one Monte Carlo run (robustness.md 5.1), drawn
    from ``seed`` alone: the world's own mismatch, then mass +-20 %, I +-30 % per axis,
    drag k1..k6 x U(0.5, 1.5), per-rotor k_eta +-10 %, rotor tau x U(0.5, 2) (a world
    without rotor lag stays without)."""
    u = uniforms(seed, STREAM_PARAMS, 15)
    base = true_params(world, nominal)
    p = replace(
        base,
        mass_kg=base.mass_kg * (1.0 + MC_MASS * (2.0 * u[0] - 1.0)),
        ixx_kg_m2=base.ixx_kg_m2 * (1.0 + MC_INERTIA * (2.0 * u[1] - 1.0)),
        iyy_kg_m2=base.iyy_kg_m2 * (1.0 + MC_INERTIA * (2.0 * u[2] - 1.0)),
        izz_kg_m2=base.izz_kg_m2 * (1.0 + MC_INERTIA * (2.0 * u[3] - 1.0)),
        trans_drag_n_s_m=tuple(k * (MC_DRAG[0] + (MC_DRAG[1] - MC_DRAG[0]) * u[4 + i])
                               for i, k in enumerate(base.trans_drag_n_s_m)),
        rot_friction_n_m_s2=tuple(k * (MC_DRAG[0] + (MC_DRAG[1] - MC_DRAG[0]) * u[7 + i])
                                  for i, k in enumerate(base.rot_friction_n_m_s2)),
    )  # fmt: skip
    w = pack_world(world)
    w[W_ROTOR_SCALE : W_ROTOR_SCALE + 4] = 1.0 + MC_K_ETA * (2.0 * u[10:14] - 1.0)
    tau_scale = MC_TAU[0] + (MC_TAU[1] - MC_TAU[0]) * u[14]
    w[W_TAU_UP] *= tau_scale
    w[W_TAU_DOWN] *= tau_scale
    refresh_rotor_model(w)
    return p, w


def simulate_world_runs(
    world: World,
    controller: str,
    seeds: np.ndarray,
    *,
    duration_s: float = 30.0,
    dt_s: float = 0.001,
    mc_params: bool = False,
    record_run: int | None = None,
    nominal: QuadParams = PAPER_PARAMS,
    integrator: str = "euler",
) -> WorldRunResult:
    """Fly "hold hover at 6 m" in ``world`` with ``controller`` ('hosmc' or 'pid') once per
    seed. ``mc_params``: each run's plant is also drawn from the robustness.md 5.1 spread
    (``mc_sample``) from its own seed. ``record_run``: index into ``seeds`` whose whole
    time series is kept (``WorldRunResult.trajectory``). ``nominal`` is what the
    controllers assume (gains, mixer, hover feed-forward); the plant is
    ``true_params(world, nominal)``. Bad arguments raise ``WorldError`` (one line).
    """
    try:
        code = controller_code(controller)
    except ValueError as error:
        raise WorldError(str(error)) from None
    seeds = np.asarray(seeds)
    if seeds.ndim != 1 or seeds.size == 0 or not np.issubdtype(seeds.dtype, np.integer):
        raise WorldError("seeds must be a non-empty 1-D array of integers")
    if np.any(seeds < 0):
        raise WorldError("seeds must be >= 0")
    if not (math.isfinite(duration_s) and duration_s > 0.0 and math.isfinite(dt_s)
            and 0.0 < dt_s <= 0.02):  # fmt: skip
        raise WorldError("duration_s must be > 0 and dt_s in (0, 0.02] s")
    if integrator not in ("euler", "rk4"):
        raise WorldError(f"integrator must be 'euler' or 'rk4', got {integrator!r}")
    n = seeds.size
    if record_run is not None and not 0 <= record_run < n:
        raise WorldError(f"record_run must index the seeds (0..{n - 1}), got {record_run}")
    n_steps = int(round(duration_s / dt_s))
    ws_rows = np.stack([new_world_state(world, int(s), dt_s) for s in seeds])
    if mc_params:
        draws = [mc_sample(world, nominal, int(s)) for s in seeds]
        p_true = np.stack([p.as_array() for p, _ in draws])
        w_rows = np.stack([w for _, w in draws])
    else:
        p_true = true_params(world, nominal).as_array()[np.newaxis]
        w_rows = pack_world(world)[np.newaxis]
    outer_gains = OuterLoopGains()
    outer = pack_outer(outer_gains, nominal)  # Autopilot.outer_array's layout
    limits = np.array(
        [
            nominal.max_thrust_n,
            nominal.max_roll_pitch_torque_n_m,
            nominal.max_roll_pitch_torque_n_m,
            nominal.max_yaw_torque_at_hover_n_m,
        ]
    )
    rec_n = n_steps if record_run is not None else 1
    rec_x, rec_est, rec_u, rec_speed, rec_aux, rec_int, rec_wind = (
        np.zeros((rec_n, c)) for c in (12, 12, 4, 4, 4, 4, 3))
    out = np.full((n, 8), np.nan)
    flags = np.zeros((n, 2), dtype=np.bool_)
    _runs_kernel(code, np.array(PAPER_INITIAL_STATE), p_true, w_rows, ws_rows,
                 nominal.as_array(), actuator_limited_gains(nominal).as_array(),
                 pid_gains_for(nominal).as_array(), outer, outer_gains.climb_speed_m_s,
                 outer_gains.descent_speed_m_s, nominal.hover_thrust_n, limits, dt_s, n_steps,
                 EULER if integrator == "euler" else 1, False, True,
                 -1 if record_run is None else record_run, rec_x, rec_est, rec_u,
                 rec_speed, rec_aux, rec_int, rec_wind, out, flags)  # fmt: skip
    trajectory = None
    if record_run is not None:
        trajectory = WorldTrajectory(dt_s * np.arange(1, n_steps + 1), rec_x, rec_est, rec_u,
                                     rec_speed, rec_aux, rec_int, rec_wind)
    metrics = {name: out[:, i].copy() for i, name in enumerate(METRICS)}  # kernel's columns
    return WorldRunResult(world=world.name, controller=controller, seeds=seeds.copy(),
                          duration_s=duration_s, dt_s=dt_s, ground_contact=flags[:, 0].copy(),
                          finite=flags[:, 1].copy(), trajectory=trajectory,
                          **metrics)  # fmt: skip


__all__ = ["METRICS", "WorldRunResult", "WorldTrajectory", "mc_sample", "simulate_world_runs"]
