"""Many vehicles at once: the paper's closed loop stepped over arrays of vehicles.

One row per vehicle in (N, 12) state arrays. Each row runs exactly the kernels of the
single-vehicle plant and controller (``hosmc_step``, ``mix_kernel``, ``dynamics.step``),
so batch and single trajectories agree to the last bit; the loop over vehicles is
compiled and spread over the cores with ``numba.prange``. What a Monte Carlo needs is
kept per vehicle on the fly (settling, peaks), not whole trajectories, so N = 10 000
runs of 200 000 steps fit in a few megabytes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from quadlink.control.hosmc import CHANNEL_STATE_INDEX, hosmc_step
from quadlink.jit import parallel_kernel
from sitl.plant.dynamics import WORK_ROWS, step
from sitl.plant.mixer import mix_kernel


@dataclass(frozen=True, slots=True)
class BatchResult:
    """Per-vehicle outcome of a batch run (rows follow the input rows)."""

    final_states: np.ndarray
    """(N, 12) states after the last step."""
    settle_s: np.ndarray
    """(N, 4) time after which z, phi, theta, psi stayed within their band; NaN if a
    channel was still outside at the end."""
    peak_abs: np.ndarray
    """(N, 4) peak |U1|..|U4| commanded."""
    rotor_feasible: np.ndarray
    """(N,) no step needed more than the rotors give."""


#: Vehicles are handed to the threads in this many contiguous chunks (enough to balance
#: any core count numba is likely to get; each chunk allocates its scratch once).
BATCH_CHUNKS = 256


@parallel_kernel
def _batch_kernel(
    states: np.ndarray, integrals: np.ndarray, p: np.ndarray, gains: np.ndarray,
    reference: np.ndarray, bands: np.ndarray, dt_s: float, n_steps: int, integrator: int,
    literal: bool, saturate: bool, ground: bool, last_out: np.ndarray, peak: np.ndarray,
    feasible: np.ndarray,
) -> None:  # fmt: skip
    n = states.shape[0]
    chunks = min(n, BATCH_CHUNKS)
    for c in numba.prange(chunks):
        # Scratch space once per chunk, not per vehicle: with 20 steps a vehicle, as in
        # the bench at N = 10 000, four allocations per vehicle were a tenth of the time.
        controls = np.empty(4)
        sigmas = np.empty(4)
        speeds = np.empty(4)
        work = np.empty((WORK_ROWS, 12))
        for v in range(c * n // chunks, (c + 1) * n // chunks):
            x = states[v]
            u = integrals[v]
            g = gains[v if gains.shape[0] > 1 else 0]  # a view: an atomic refcount pair
            ok = True
            for k in range(n_steps):
                hosmc_step(x, reference, u, g, 0.0, dt_s, controls, sigmas)
                ok = mix_kernel(controls, p, saturate, speeds) and ok
                for ch in range(4):
                    if abs(controls[ch]) > peak[v, ch]:
                        peak[v, ch] = abs(controls[ch])
                step(x, speeds, p, dt_s, integrator, literal, ground, work)
                for ch in range(4):
                    i = CHANNEL_STATE_INDEX[ch]
                    if abs(x[i] - reference[i]) > bands[v, ch]:
                        last_out[v, ch] = k + 2  # state k + 1 is out: settled from k + 2
            feasible[v] = ok


def simulate_batch(
    states0: np.ndarray,
    params: np.ndarray,
    gains: np.ndarray,
    *,
    integrals0: np.ndarray,
    bands: np.ndarray,
    dt_s: float,
    n_steps: int,
    integrator: int = 0,
    literal: bool = False,
    saturate: bool = True,
    ground: bool = True,
    reference: np.ndarray | None = None,
) -> BatchResult:
    """Regulate N vehicles to ``reference`` (default: zero) for ``n_steps`` of ``dt_s``.

    ``gains`` is one packed ``HosmcGains.as_array()`` (4, 6) for all, or (N, 4, 6) per
    vehicle. ``bands`` (N, 4) are each vehicle's settling bands for z, phi, theta, psi
    (e.g. 2 % of its own initial error); settling follows ``quadlink.analysis``.
    Inputs are not modified.
    """
    states = np.array(states0, dtype=np.float64, order="C", copy=True)
    integrals = np.array(integrals0, dtype=np.float64, order="C", copy=True)
    if states.ndim != 2 or states.shape[1] != 12 or integrals.shape != (states.shape[0], 4):
        raise ValueError("states0 must be (N, 12) and integrals0 (N, 4)")
    n = states.shape[0]
    ref = np.zeros(12) if reference is None else np.asarray(reference, dtype=np.float64)
    gains = np.asarray(gains, dtype=np.float64)
    if gains.shape == (4, 6):
        gains = gains[np.newaxis]  # one row for all vehicles: no N copies to make
    if gains.shape not in ((1, 4, 6), (n, 4, 6)):
        raise ValueError("gains must be (4, 6) or (N, 4, 6)")
    gains = np.ascontiguousarray(gains)
    bands = np.ascontiguousarray(bands, dtype=np.float64)
    channel_index = list(CHANNEL_STATE_INDEX)
    initial_out = np.abs(states[:, channel_index] - ref[channel_index]) > bands
    last_out = initial_out.astype(np.int64)
    peak = np.zeros((n, 4))
    feasible = np.ones(n, dtype=np.bool_)
    _batch_kernel(states, integrals, params, gains, ref, bands, dt_s, n_steps, integrator,
                  literal, saturate, ground, last_out, peak, feasible)  # fmt: skip
    settle = last_out * dt_s
    settle[last_out == n_steps + 1] = np.nan
    return BatchResult(states, settle.astype(np.float64), peak, feasible)
