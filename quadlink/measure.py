"""A speed figure beside its baseline: the one record every ``quadlink bench`` section
returns (``quadlink.apps.bench``, ``gcs.bench``)."""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from typing import Any

Figure = dict[str, Any]
"""``{"value", "unit", "baseline", "ratio", "note"}``: JSON as ``quadlink bench --json``
prints it."""


def figure(value: float, unit: str, baseline: float, note: str) -> Figure:
    """A measured ``value`` and its ``baseline`` (measured in the same run); ratio NaN when
    there is no finite, non-zero baseline."""
    ratio = value / baseline if baseline and math.isfinite(baseline) else math.nan
    return {"value": value, "unit": unit, "baseline": baseline, "ratio": ratio, "note": note}


def median_time(fn: Callable[[], object], repeats: int) -> float:
    """Median wall seconds of ``repeats`` calls of ``fn`` (the median: one stall of a
    shared machine must not move a figure)."""
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return statistics.median(times)
