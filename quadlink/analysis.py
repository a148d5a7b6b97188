"""Response metrics of the paper's Section IV, for any recorded run (in-process or MAVLink)."""

from __future__ import annotations

import numpy as np


def settling_time(
    time_s: np.ndarray, values: np.ndarray, target: float, band: float
) -> float | None:
    """First time after which ``values`` stays within ``band`` of ``target`` to the end.

    None if the last sample is outside the band: a run that never settles must not
    report a made-up number. 0.0 if it never left the band.
    """
    outside = np.abs(np.asarray(values) - target) > band
    if outside.size == 0 or outside[-1]:
        return None
    last_out = np.flatnonzero(outside)
    if last_out.size == 0:
        return 0.0
    return float(time_s[last_out[-1] + 1])


def settling_time_relative(
    time_s: np.ndarray, values: np.ndarray, target: float, fraction: float = 0.02
) -> float | None:
    """Settling into ``fraction`` of the initial error (the classic 2 % criterion)."""
    initial_error = abs(float(values[0]) - target)
    if initial_error == 0.0:
        return 0.0
    return settling_time(time_s, values, target, fraction * initial_error)


def total_variation_rate(
    time_s: np.ndarray, signal: np.ndarray, after_s: float | None
) -> float | None:
    """Sum of |dU| per second over t >= ``after_s``: how much a settled control still moves.

    A smooth settled control scores near 0; chattering scores its amplitude times its
    switching frequency. None when there is no settled stretch to measure.
    """
    if after_s is None:
        return None
    mask = time_s >= after_s
    if mask.sum() < 2:
        return None
    segment = np.asarray(signal)[mask]
    span = float(time_s[mask][-1] - time_s[mask][0])
    if span <= 0.0:
        return None
    return float(np.abs(np.diff(segment)).sum() / span)


def decimate_min_max(
    t: np.ndarray, y: np.ndarray, max_points: int = 20_000
) -> tuple[np.ndarray, np.ndarray]:
    """Thin a curve for drawing, keeping each bucket's min and max so chattering and
    spikes stay visible (plain striding would alias them away)."""
    if t.size <= max_points:
        return t, y
    edges = np.linspace(0, t.size, max_points // 2 + 1, dtype=int)
    keep: list[int] = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        seg = y[lo:hi]
        keep.extend(sorted((lo + int(seg.argmin()), lo + int(seg.argmax()))))
    index = np.asarray(keep)
    return t[index], y[index]
