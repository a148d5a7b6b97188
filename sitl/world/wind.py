"""Wind kernels: the 1-cosine gust and Dryden turbulence (MIL-F-8785C), NED m/s.

Dryden forming filters (robustness.md 1.3), T = L/V with V = max(|w-bar - v|, V_min):
    H_u(s) = sigma_u sqrt(2 L_u/(pi V)) / (1 + T_u s)
    H_v(s) = sigma_v sqrt(L_v/(pi V)) (1 + sqrt(3) T_v s) / (1 + T_v s)^2   (w alike)
driven by white noise of intensity pi, which gives each output the RMS sigma. The u
filter is stepped as its exact discretisation (a first-order Gauss-Markov process of
variance sigma_u^2); H_v and H_w as two cascaded first-order lags x1 = n/(1+Ts),
x2 = x1/(1+Ts), the first exact, the second with x1 held over the step, and the output
K (sqrt(3) x1 + (1 - sqrt(3)) x2) from (1 + sqrt(3) T s)/(1 + T s) = sqrt(3) +
(1 - sqrt(3))/(1 + T s).
"""

from __future__ import annotations

import math

import numpy as np

from quadlink.jit import inline_kernel, kernel
from sitl.world.pack import (
    GUST_PULSE,
    W_GUST_D,
    W_GUST_E,
    W_GUST_N,
    W_GUST_SHAPE,
    W_GUST_START,
    W_GUST_TG,
    W_LENGTH_U,
    W_LENGTH_V,
    W_LENGTH_W,
    W_MEAN_D,
    W_MEAN_E,
    W_MEAN_N,
    W_SIGMA_U,
    W_SIGMA_V,
    W_SIGMA_W,
    W_TURB_DIR_E,
    W_TURB_DIR_N,
    W_TURB_ON,
    W_TURB_RATE,
    W_V_MIN,
    WS_DRYDEN_U,
    WS_DRYDEN_V1,
    WS_DRYDEN_V2,
    WS_DRYDEN_W1,
    WS_DRYDEN_W2,
    WS_SEED_HI,
    WS_SEED_LO,
    WS_TURB_D,
    WS_TURB_E,
    WS_TURB_N,
)
from sitl.world.rng import STREAM_TURBULENCE, normal_pair, seed_key

SQRT3 = math.sqrt(3.0)


@inline_kernel
def gust_factor(t_s: float, start_s: float, build_up_s: float, shape: float) -> float:
    """(1 - cos(pi (t - t0)/T_g))/2 of the 1-cosine gust, 0 before t0; a 'pulse' falls
    back to 0 at t0 + 2 T_g, a 'ramp' holds 1 after t0 + T_g."""
    tau = t_s - start_s
    if tau <= 0.0:
        return 0.0
    if shape == GUST_PULSE:
        if tau >= 2.0 * build_up_s:
            return 0.0
    elif tau >= build_up_s:
        return 1.0
    return 0.5 * (1.0 - math.cos(math.pi * tau / build_up_s))


@inline_kernel
def _second_order(x1: float, x2: float, a: float, drive: float) -> tuple[float, float]:
    """One step of x1 = n/(1+Ts), x2 = x1/(1+Ts): x2 from the old x1, then x1."""
    return a * x1 + drive, a * x2 + (1.0 - a) * x1


@kernel
def dryden_update(w: np.ndarray, ws: np.ndarray, vel_ned: tuple[float, float, float],
                  k: int, h_s: float) -> None:  # fmt: skip
    """Advance the Dryden filters by ``h_s`` (update number ``k``) and store the
    turbulence (NED) in ``ws[WS_TURB_*]``; ``vel_ned`` is the vehicle's velocity."""
    rn = w[W_MEAN_N] - vel_ned[0]
    re = w[W_MEAN_E] - vel_ned[1]
    rd = w[W_MEAN_D] - vel_ned[2]
    v = max(math.sqrt(rn * rn + re * re + rd * rd), w[W_V_MIN])
    key = seed_key(ws[WS_SEED_HI], ws[WS_SEED_LO])
    n1, n2 = normal_pair(key, STREAM_TURBULENCE, 2 * k)
    n3, _ = normal_pair(key, STREAM_TURBULENCE, 2 * k + 1)
    # u: exact first-order Gauss-Markov of variance 1, scaled by sigma_u.
    a = math.exp(-h_s * v / w[W_LENGTH_U])
    ws[WS_DRYDEN_U] = a * ws[WS_DRYDEN_U] + math.sqrt(1.0 - a * a) * n1
    turb_u = w[W_SIGMA_U] * ws[WS_DRYDEN_U]
    # v and w: the two-lag form; x1 has variance pi/(2T) under intensity-pi noise.
    t_v = w[W_LENGTH_V] / v
    a = math.exp(-h_s / t_v)
    ws[WS_DRYDEN_V1], ws[WS_DRYDEN_V2] = _second_order(
        ws[WS_DRYDEN_V1], ws[WS_DRYDEN_V2], a, math.sqrt(math.pi / (2.0 * t_v) * (1.0 - a * a)) * n2
    )
    gain = w[W_SIGMA_V] * math.sqrt(w[W_LENGTH_V] / (math.pi * v))
    turb_v = gain * (SQRT3 * ws[WS_DRYDEN_V1] + (1.0 - SQRT3) * ws[WS_DRYDEN_V2])
    t_w = w[W_LENGTH_W] / v
    a = math.exp(-h_s / t_w)
    ws[WS_DRYDEN_W1], ws[WS_DRYDEN_W2] = _second_order(
        ws[WS_DRYDEN_W1], ws[WS_DRYDEN_W2], a, math.sqrt(math.pi / (2.0 * t_w) * (1.0 - a * a)) * n3
    )
    gain = w[W_SIGMA_W] * math.sqrt(w[W_LENGTH_W] / (math.pi * v))
    turb_w = gain * (SQRT3 * ws[WS_DRYDEN_W1] + (1.0 - SQRT3) * ws[WS_DRYDEN_W2])
    # Axes: u along the mean wind (horizontal), v to its right, w down.
    dn, de = w[W_TURB_DIR_N], w[W_TURB_DIR_E]
    ws[WS_TURB_N] = turb_u * dn - turb_v * de
    ws[WS_TURB_E] = turb_u * de + turb_v * dn
    ws[WS_TURB_D] = turb_w


@inline_kernel
def wind_at(w: np.ndarray, ws: np.ndarray, t_s: float, vel_ned: tuple[float, float, float],
            k_plant: int, dt_s: float) -> tuple[float, float, float]:  # fmt: skip
    """The air velocity (NED m/s) at plant step ``k_plant`` (time ``t_s``): mean + gust +
    turbulence, the Dryden filters stepped every 1/turbulence_rate (held between)."""
    wn, we, wd = w[W_MEAN_N], w[W_MEAN_E], w[W_MEAN_D]
    if w[W_GUST_SHAPE] != 0.0:
        f = gust_factor(t_s, w[W_GUST_START], w[W_GUST_TG], w[W_GUST_SHAPE])
        wn += f * w[W_GUST_N]
        we += f * w[W_GUST_E]
        wd += f * w[W_GUST_D]
    if w[W_TURB_ON] != 0.0:
        every = max(1, int(round(1.0 / (w[W_TURB_RATE] * dt_s))))
        if k_plant % every == 0:
            dryden_update(w, ws, vel_ned, k_plant // every, every * dt_s)
        wn += ws[WS_TURB_N]
        we += ws[WS_TURB_E]
        wd += ws[WS_TURB_D]
    return wn, we, wd


@kernel
def wind_series(w: np.ndarray, ws: np.ndarray, vel_ned: np.ndarray, dt_s: float,
                out: np.ndarray) -> None:  # fmt: skip
    """``wind_at`` for steps 0..len(out)-1 seen by a vehicle at constant ``vel_ned``,
    into ``out`` (n, 3): the wind model alone, for tests and plots."""
    v = (vel_ned[0], vel_ned[1], vel_ned[2])
    for k in range(out.shape[0]):
        wn, we, wd = wind_at(w, ws, k * dt_s, v, k, dt_s)
        out[k, 0] = wn
        out[k, 1] = we
        out[k, 2] = wd
