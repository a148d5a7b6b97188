"""A STAND-IN for ``sitl.world``: calm world, HOSMC only, on ``sitl.closed_loop``.

Not the robustness study's simulation. It exists so the engine, the aggregation and
the Dask path can be tested before the world engineer's ``sitl.world`` lands, and it
speaks the same interface (``WORLD_NAMES``, ``WorldError``, ``world_from_arg``,
``simulate_world_runs``). Its numbers mean nothing about robustness: a seed only
perturbs the initial state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from quadlink.control.hosmc import PAPER_GAINS
from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS, PHI, PSI, THETA, X, Y, Z
from sitl.closed_loop import simulate

WORLD_NAMES = ("calm",)
HOLD_Z_M = 6.0


class WorldError(ValueError):
    """A world name or file that cannot be used (one-line message)."""


@dataclass(frozen=True, slots=True)
class StandinWorld:
    name: str


def world_from_arg(text: str) -> StandinWorld:
    if text not in WORLD_NAMES:
        raise WorldError(f"unknown world {text!r} (the stand-in knows only 'calm')")
    return StandinWorld(text)


def simulate_world_runs(
    world: StandinWorld, controller: str, seeds: np.ndarray, *, duration_s: float = 30.0,
    dt_s: float = 0.001, mc_params: bool = False, record_run: int | None = None,
) -> SimpleNamespace:  # fmt: skip
    if controller != "hosmc":
        raise WorldError(f"the stand-in flies only 'hosmc', not {controller!r}")
    p = PAPER_PARAMS
    n_steps = int(round(duration_s / dt_s))
    ref = np.zeros(12)
    ref[Z] = HOLD_Z_M
    names = ("settle_z_s", "rms_z_m", "rms_attitude_rad", "peak_thrust_n", "chatter_tv_per_s",
             "saturation_fraction", "max_tilt_rad", "final_pos_err_m", "max_abs_ez_after_10s_m")
    out = {n: np.empty(len(seeds)) for n in names}
    ground = np.zeros(len(seeds), dtype=np.bool_)
    finite = np.zeros(len(seeds), dtype=np.bool_)
    record = None
    limits = np.array([p.max_thrust_n, p.max_roll_pitch_torque_n_m,
                       p.max_roll_pitch_torque_n_m, p.max_yaw_torque_at_hover_n_m])
    for r, seed in enumerate(seeds):
        rng = np.random.default_rng(int(seed))
        x0 = np.array(PAPER_INITIAL_STATE)
        x0[Z] += rng.uniform(-0.5, 0.5)
        for i in (PHI, THETA, PSI):
            x0[i] += rng.uniform(-0.05, 0.05)
        tr = simulate(x0, p.as_array(), PAPER_GAINS.as_array(), integrals0=np.zeros(4),
                      reference=ref, dt_s=dt_s, n_steps=n_steps, integrator=0, literal=False,
                      saturate=True, ground=True, thrust_ff_n=p.hover_thrust_n)  # fmt: skip
        ez = tr.states[:, Z] - HOLD_Z_M
        out_band = np.flatnonzero(np.abs(ez) > 0.05)
        out["settle_z_s"][r] = tr.time_s[out_band[-1] + 1] if out_band.size else 0.0
        if out_band.size and out_band[-1] == n_steps:
            out["settle_z_s"][r] = math.nan
        out["rms_z_m"][r] = math.sqrt(float(np.mean(ez**2)))
        tilt = np.hypot(tr.states[:, PHI], tr.states[:, THETA])
        out["rms_attitude_rad"][r] = math.sqrt(float(np.mean(tilt**2)))
        out["peak_thrust_n"][r] = float(np.abs(tr.commanded[:, 0]).max())
        tv = np.abs(np.diff(tr.commanded, axis=0)) / limits
        out["chatter_tv_per_s"][r] = float(tv.sum() / duration_s)
        w = tr.rotor_speeds_rad_s
        out["saturation_fraction"][r] = float(np.mean(np.any((w <= 0.0) | (w >= p.max_rotor_speed_rad_s), axis=1)))
        out["max_tilt_rad"][r] = float(tilt.max())
        out["final_pos_err_m"][r] = float(np.hypot(np.hypot(tr.states[-1, X], tr.states[-1, Y]), ez[-1]))
        late = tr.time_s >= 10.0
        out["max_abs_ez_after_10s_m"][r] = float(np.abs(ez[late]).max()) if late.any() else math.nan
        ground[r] = bool(np.any(tr.states[:, Z] <= 0.0))
        finite[r] = bool(np.all(np.isfinite(tr.states)))
        if record_run == r:
            record = SimpleNamespace(time_s=tr.time_s, states=tr.states, estimates=tr.states,
                                     controls=tr.commanded, rotor_speeds=w, aux=tr.sigmas)
    return SimpleNamespace(**out, ground_contact=ground, finite=finite, record=record)
