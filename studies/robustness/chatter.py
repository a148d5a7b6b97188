"""Chattering of the super-twisting loops: sign law vs boundary layer, rotor lag off/on.

Theory (shared/reference/robustness.md §6.4): with a sampling step tau the real
2-sliding accuracy is |sigma| = O(tau^2) (Levant 1993), so halving the step divides the
steady max|sigma| by about 4; with a first-order actuator of time constant mu the loop
oscillates with |sigma| = O(mu^2) (Levant 2010; Boiko & Fridman 2005). A boundary layer
(``SuperTwistingGains.boundary_layer``) trades finite-time exactness for |sigma| = O(width).

Each case regulates the paper's task (eq. 3.17 start, hold z = 6 m, hover feed-forward)
and measures, over the settled tail: the total variation of U1..U4 per second, each
normalised by its actuator limit and summed (as ``chatter_tv_per_s``), and max|sigma|
per channel; the plant is the world's (``world_plant_step``, calm, ideal sensors), so
rotor lag is the world's first-order model.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from quadlink.control.hosmc import CHANNEL_NAMES, PAPER_GAINS, HosmcGains
from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS, QuadParams, Z

HOLD_Z_M = 6.0
DURATION_S = 16.0
TAIL_S = 6.0
"""The last seconds of a run, long after the sliding modes are reached (< 2 s)."""
BASE_DT_S = 0.001
BOUNDARY_LAYER = 0.01
"""sigma units (m/s for z, rad/s for the angles); above the sign law's own chatter band
at 1 ms ((tau lambda_z / 2 m)^2 = 1.4e-3 m/s for z), so the layer's linear gain is
stable at that step."""
LAGS_S = (0.005, 0.01, 0.02, 0.04)
"""Rotor time constants mu for the lag-on cases and the mu^2 check: 5 ms to 40 ms spans
the suite's rotors (GZ 12.5/25 ms, SIH 50 ms; reference §7)."""
LAG_DT_S = BASE_DT_S / 2
"""Step of the lag cases: small against the smallest mu, so the sampling's own O(tau^2)
band stays below the lag's O(mu^2) one."""


@dataclass(frozen=True, slots=True)
class ChatterCase:
    law: str
    """'sign' (the paper's eq. 3.3) or 'boundary' (a linear zone of ``BOUNDARY_LAYER``)."""
    dt_s: float
    lag_s: float
    """First-order rotor time constant mu; 0 = rotors answer at once."""


def actuator_limits(params: QuadParams) -> np.ndarray:
    """U1..U4 limits the total variation is normalised by (N, N m, N m, N m)."""
    return np.array([params.max_thrust_n, params.max_roll_pitch_torque_n_m,
                     params.max_roll_pitch_torque_n_m, params.max_yaw_torque_at_hover_n_m])


def gains_for(law: str) -> HosmcGains:
    width = 0.0 if law == "sign" else BOUNDARY_LAYER
    return HosmcGains(*(replace(g, boundary_layer=width) for g in PAPER_GAINS.channels()))


def _tail(case: ChatterCase, duration_s: float, tail_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(U1..U4, sigmas) over the settled tail of one run: ``hosmc_step`` -> ``mix_kernel``
    -> ``world_plant_step`` (calm world; rotor lag ``case.lag_s`` up and down), stepped
    here one kernel call at a time (a few 10 000 steps: no compiled loop needed)."""
    from quadlink.control.hosmc import hosmc_step
    from sitl.plant.dynamics import EULER, WORK_ROWS
    from sitl.plant.mixer import mix_kernel
    from sitl.world import (
        Actuators,
        named_world,
        new_world_state,
        pack_world,
        true_params,
        world_plant_step,
    )

    p = PAPER_PARAMS
    world = replace(named_world("calm"), name="chatter",
                    actuators=Actuators(tau_up_s=case.lag_s, tau_down_s=case.lag_s))
    w, ws = pack_world(world), new_world_state(world, 0, case.dt_s)
    p_true, p_nom = true_params(world, p).as_array(), p.as_array()
    gains = gains_for(case.law).as_array()
    reference = np.zeros(12)
    reference[Z] = HOLD_Z_M
    x = np.array(PAPER_INITIAL_STATE)
    integrals, controls, sigmas, speeds = np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4)
    work = np.empty((WORK_ROWS, 12))
    n = int(round(duration_s / case.dt_s))
    keep = int(round(tail_s / case.dt_s))
    u_tail, s_tail = np.empty((keep, 4)), np.empty((keep, 4))
    for k in range(n):
        hosmc_step(x, reference, integrals, gains, p.hover_thrust_n, case.dt_s, controls, sigmas)
        mix_kernel(controls, p_nom, True, speeds)
        world_plant_step(x, speeds, p_true, w, ws, k * case.dt_s, case.dt_s, EULER, False, True,
                         work)  # fmt: skip
        if k >= n - keep:
            u_tail[k - n + keep] = controls
            s_tail[k - n + keep] = sigmas
    return u_tail, s_tail


def measure(case: ChatterCase, duration_s: float = DURATION_S, tail_s: float = TAIL_S
            ) -> dict[str, Any]:  # fmt: skip
    """TV(U)/s (normalised, summed) and max|sigma| per channel over the settled tail."""
    controls, sigmas = _tail(case, duration_s, tail_s)
    tv = np.abs(np.diff(controls, axis=0)).sum(axis=0) / actuator_limits(PAPER_PARAMS)
    span = (controls.shape[0] - 1) * case.dt_s
    return {
        "law": case.law, "dt_s": case.dt_s, "lag_s": case.lag_s,
        "chatter_tv_per_s": float(tv.sum() / span),
        "tv_per_s": {f"U{i + 1}": float(v / span) for i, v in enumerate(tv)},
        "max_abs_sigma": {ch: float(v) for ch, v in
                          zip(CHANNEL_NAMES, np.abs(sigmas).max(axis=0), strict=True)},
    }  # fmt: skip


def step_ratio(law: str = "sign", dt_s: float = BASE_DT_S, lag_s: float = 0.0) -> dict[str, float]:
    """max|sigma| at dt over max|sigma| at dt/2, per channel: 4 if |sigma| = O(tau^2)."""
    a = measure(ChatterCase(law, dt_s, lag_s))["max_abs_sigma"]
    b = measure(ChatterCase(law, dt_s / 2.0, lag_s))["max_abs_sigma"]
    return {ch: (a[ch] / b[ch] if b[ch] > 0.0 else math.inf) for ch in CHANNEL_NAMES}


def study() -> dict[str, Any]:
    cases = [ChatterCase(law, dt, 0.0) for law in ("sign", "boundary")
             for dt in (BASE_DT_S, BASE_DT_S / 2)]  # fmt: skip
    cases += [ChatterCase(law, LAG_DT_S, mu) for law in ("sign", "boundary") for mu in LAGS_S]
    rows = [measure(c) for c in cases]

    def sigma_of(law: str, dt: float, lag: float) -> dict[str, float]:
        return next(r["max_abs_sigma"] for r in rows
                    if (r["law"], r["dt_s"], r["lag_s"]) == (law, dt, lag))  # fmt: skip

    checks: dict[str, Any] = {"tau_ratio_expected": "4 +- 1 (sign law)"}
    a, b = sigma_of("sign", BASE_DT_S, 0.0), sigma_of("sign", BASE_DT_S / 2, 0.0)
    checks["tau_ratio"] = {ch: a[ch] / b[ch] for ch in CHANNEL_NAMES if b[ch] > 0}
    # (tau lambda g / 2)^2 with g = 1/m: the period-2 orbit of one Euler step of the
    # sqrt term on sigma' = U1/m (derived in docs/robustness.md).
    checks["sigma_z_predicted_at_1ms"] = (BASE_DT_S * PAPER_GAINS.z.lam
                                          / (2 * PAPER_PARAMS.mass_kg)) ** 2  # fmt: skip
    # |sigma| = O(mu^2): the slope of log max|sigma| against log mu is 2.
    by_mu = [sigma_of("sign", LAG_DT_S, mu) for mu in LAGS_S]
    checks["mu_exponent_expected"] = 2.0
    checks["mu_exponent"] = {
        ch: float(np.polyfit(np.log(LAGS_S), np.log([s[ch] for s in by_mu]), 1)[0])
        for ch in CHANNEL_NAMES
    }  # fmt: skip
    return {"cases": rows, "checks": checks}


def format_study(result: dict[str, Any]) -> str:
    lines = ["law       dt ms  lag ms  TV(U)/s   " + "  ".join(f"max|s_{c}|".ljust(10)
                                                          for c in CHANNEL_NAMES)]  # fmt: skip
    for r in result["cases"]:
        lines.append(f"{r['law']:<9} {r['dt_s'] * 1e3:5.2f}  {r['lag_s'] * 1e3:6.1f}  "
                     f"{r['chatter_tv_per_s']:8.3g}  "
                     + "  ".join(f"{r['max_abs_sigma'][c]:<10.3g}" for c in CHANNEL_NAMES))
    c = result["checks"]
    lines.append("")
    lines.append("sign law, max|sigma|(1 ms) / max|sigma|(0.5 ms), expected 4 +- 1: "
                 + ", ".join(f"{k} {v:.2f}" for k, v in c["tau_ratio"].items()))
    predicted = c["sigma_z_predicted_at_1ms"]
    lines.append(f"sigma_z predicted at 1 ms, (tau lambda / 2m)^2: {predicted:.3g}")
    lines.append(f"sign law at {LAG_DT_S * 1e3:g} ms, slope of log max|sigma| on log mu "
                 f"({', '.join(f'{m * 1e3:g}' for m in LAGS_S)} ms), expected 2: "
                 + ", ".join(f"{k} {v:.2f}" for k, v in c["mu_exponent"].items()))
    return "\n".join(lines)


def main_chatter(args: Any) -> int:
    result = study()
    print(json.dumps(result, indent=2) if args.json else format_study(result))
    return 0
