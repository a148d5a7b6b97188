"""Chattering of the super-twisting loops: sign law vs boundary layer, rotor lag off/on.

Theory (shared/reference/robustness.md §6.4): with a sampling step tau the real
2-sliding accuracy is |sigma| = O(tau^2) (Levant 1993), so halving the step divides the
steady max|sigma| by about 4; with a first-order actuator of time constant mu the loop
oscillates with |sigma| = O(mu^2) (Levant 2010; Boiko & Fridman 2005). A boundary layer
(``SuperTwistingGains.boundary_layer``) trades finite-time exactness for |sigma| = O(width).

Each case regulates the paper's task (eq. 3.17 start, hold z = 6 m, hover feed-forward)
and measures, over the settled tail: the total variation of U1..U4 per second, each
normalised by its actuator limit and summed (as ``chatter_tv_per_s``), and max|sigma|
per channel. Lag off runs on ``sitl.closed_loop``; lag on on the world loop.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from quadlink.control.hosmc import CHANNEL_NAMES, PAPER_GAINS, HosmcGains
from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS, Z, QuadParams

HOLD_Z_M = 6.0
DURATION_S = 12.0
TAIL_S = 4.0
"""The last seconds of a run, long after the sliding modes are reached (< 2 s)."""
BASE_DT_S = 0.001
BOUNDARY_LAYER = 0.01
"""sigma units (m/s for z, rad/s for the angles); above the sign law's own chatter band
at 1 ms ((tau lambda_z / 2 m)^2 = 1.4e-3 m/s for z), so the layer's linear gain is
stable at that step."""
LAGS_S = (0.005, 0.01)
"""Rotor time constants mu for the lag-on cases and the mu^2 check."""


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


def _closed_loop_tail(case: ChatterCase, duration_s: float, tail_s: float
                      ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(U1..U4, sigmas) of the settled tail of a lag-free run."""
    from sitl.closed_loop import simulate

    p = PAPER_PARAMS
    reference = np.zeros(12)
    reference[Z] = HOLD_Z_M
    n = int(round(duration_s / case.dt_s))
    tr = simulate(np.array(PAPER_INITIAL_STATE), p.as_array(), gains_for(case.law).as_array(),
                  integrals0=np.zeros(4), reference=reference, dt_s=case.dt_s, n_steps=n,
                  integrator=0, literal=False, saturate=True, ground=True,
                  thrust_ff_n=p.hover_thrust_n)  # fmt: skip
    tail = slice(n - int(round(tail_s / case.dt_s)), None)
    return tr.commanded[tail], tr.sigmas[tail]


def _lagged_tail(case: ChatterCase, duration_s: float, tail_s: float
                 ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    raise NotImplementedError("rotor lag needs the world loop (sitl.world)")


def measure(case: ChatterCase, duration_s: float = DURATION_S, tail_s: float = TAIL_S
            ) -> dict[str, Any]:  # fmt: skip
    """TV(U)/s (normalised, summed) and max|sigma| per channel over the settled tail."""
    run = _closed_loop_tail if case.lag_s == 0.0 else _lagged_tail
    controls, sigmas = run(case, duration_s, tail_s)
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


def study(lag_available: bool) -> dict[str, Any]:
    cases = [ChatterCase(law, dt, 0.0) for law in ("sign", "boundary")
             for dt in (BASE_DT_S, BASE_DT_S / 2)]  # fmt: skip
    if lag_available:
        cases += [ChatterCase(law, BASE_DT_S / 2, mu) for law in ("sign", "boundary")
                  for mu in LAGS_S]  # fmt: skip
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
    if lag_available:
        lo, hi = sigma_of("sign", BASE_DT_S / 2, LAGS_S[0]), sigma_of("sign", BASE_DT_S / 2, LAGS_S[1])
        checks["mu_ratio_expected"] = f"{(LAGS_S[1] / LAGS_S[0]) ** 2:g} (|sigma| ~ mu^2)"
        checks["mu_ratio"] = {ch: hi[ch] / lo[ch] for ch in CHANNEL_NAMES if lo[ch] > 0}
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
    lines.append(f"sigma_z predicted at 1 ms, (tau lambda / 2m)^2: {c['sigma_z_predicted_at_1ms']:.3g}")
    if "mu_ratio" in c:
        lines.append(f"sign law, max|sigma|(mu {LAGS_S[1] * 1e3:g} ms) / (mu {LAGS_S[0] * 1e3:g} ms), "
                     f"expected {c['mu_ratio_expected']}: "
                     + ", ".join(f"{k} {v:.2f}" for k, v in c["mu_ratio"].items()))
    return "\n".join(lines)


def main_chatter(args: Any) -> int:
    result = study(lag_available=_lag_available())
    print(json.dumps(result, indent=2) if args.json else format_study(result))
    return 0


def _lag_available() -> bool:
    try:
        _lagged_tail(ChatterCase("sign", BASE_DT_S, LAGS_S[0]), 0.01, 0.005)
    except NotImplementedError:
        print("rotor lag: not available without sitl.world; lag-off cases only",
              file=sys.stderr)
        return False
    return True
