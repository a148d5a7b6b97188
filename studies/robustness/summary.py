"""Per-run metrics -> the study's summary: success rate and percentiles per scenario.

Definitions (docs/robustness.md says the same in prose):
- a run *succeeds* when its true state stayed finite, never touched the ground, never
  tilted 60 deg or more, and kept |z - z_ref| < 0.5 m from t = 10 s to the end
  (shared/reference/robustness.md §5.2);
- ``settle_z_s`` of a run that never settled is censored at the run's duration, so a
  P95 equal to the duration says at least 5 % never settled;
- percentiles are numpy's default (linear) over the runs whose value is finite; a
  metric no run has a finite value of is null.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from studies.robustness.engine import LATE_Z_FIELD, RUN_FIELDS, ChunkOutcome

#: Metrics reported per scenario, in table order.
METRICS = (
    "settle_z_s", "rms_z_m", "rms_attitude_rad", "peak_thrust_n", "chatter_tv_per_s",
    "saturation_fraction", "max_tilt_rad", "final_pos_err_m", LATE_Z_FIELD,
)  # fmt: skip

#: Success thresholds (reference §5.2, the project rule).
MAX_TILT_RAD = math.radians(60.0)
MAX_LATE_Z_ERROR_M = 0.5
PERCENTILES = (50, 95)


def join_runs(outcomes: Sequence[ChunkOutcome]) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    """Chunks back into one array per field and scenario, in run order."""
    grouped: dict[tuple[str, str], list[ChunkOutcome]] = {}
    for o in outcomes:
        grouped.setdefault((o.world_name, o.controller), []).append(o)
    joined = {}
    for key, parts in grouped.items():
        parts.sort(key=lambda o: o.start)
        joined[key] = {f: np.concatenate([p.arrays[f] for p in parts])
                       for f in (*RUN_FIELDS, LATE_Z_FIELD)}  # fmt: skip
    return joined


def success(runs: dict[str, np.ndarray]) -> np.ndarray:
    """Per-run success (see the module docstring)."""
    late = runs[LATE_Z_FIELD]
    held = np.isfinite(late) & (late < MAX_LATE_Z_ERROR_M)
    return (
        runs["finite"].astype(bool)
        & ~runs["ground_contact"].astype(bool)
        & (runs["max_tilt_rad"] < MAX_TILT_RAD)
        & held
    )  # fmt: skip


def percentiles(values: np.ndarray) -> dict[str, float | None]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {f"p{q}": None for q in PERCENTILES}
    return {f"p{q}": float(v) for q, v in zip(PERCENTILES, np.percentile(finite, PERCENTILES),
                                              strict=True)}  # fmt: skip


def scenario_summary(runs: dict[str, np.ndarray], duration_s: float) -> dict[str, Any]:
    settle = np.where(np.isnan(runs["settle_z_s"]), duration_s, runs["settle_z_s"])
    metric_values = {**{m: runs[m] for m in METRICS}, "settle_z_s": settle}
    return {
        "success_rate": float(success(runs).mean()),
        "metrics": {m: percentiles(np.asarray(metric_values[m], dtype=np.float64))
                    for m in METRICS},  # fmt: skip
    }


def summarise(outcomes: Sequence[ChunkOutcome], *, seed: int, engine: str, runs: int,
              worlds: Sequence[str], controllers: Sequence[str], duration_s: float
              ) -> dict[str, Any]:  # fmt: skip
    """The JSON document of ``quadlink robustness --json``; worlds and controllers in the
    order asked for."""
    joined = join_runs(outcomes)
    return {
        "seed": seed,
        "engine": engine,
        "runs": runs,
        "scenarios": {
            w: {c: scenario_summary(joined[(w, c)], duration_s) for c in controllers}
            for w in worlds
        },
    }


def format_table(summary: dict[str, Any]) -> str:
    """The terminal table: one row per world x controller, P50/P95 of each metric."""
    short = {"settle_z_s": "settle z s", "rms_z_m": "rms z m", "rms_attitude_rad": "rms att rad",
             "peak_thrust_n": "peak U1 cmd N", "chatter_tv_per_s": "TV(U)/s",
             "saturation_fraction": "sat frac", "max_tilt_rad": "max tilt rad",
             "final_pos_err_m": "final err m", LATE_Z_FIELD: "max|ez| t>10"}  # fmt: skip

    def cell(q: dict[str, float | None]) -> str:
        return "/".join("-" if v is None else f"{v:.3g}" for v in q.values())

    header = ["world", "ctrl", "success", *(short[m] for m in METRICS)]
    rows = [header]
    for world, by_ctrl in summary["scenarios"].items():
        for ctrl, s in by_ctrl.items():
            rows.append([world, ctrl, f"{s['success_rate']:.0%}",
                         *(cell(s["metrics"][m]) for m in METRICS)])  # fmt: skip
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = [f"{summary['runs']} runs per scenario, seed {summary['seed']}, "
             f"engine {summary['engine']}; cells are P50/P95"]  # fmt: skip
    for k, r in enumerate(rows):
        lines.append("  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)
