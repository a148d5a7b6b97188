"""Throughput of the robustness study: the full world against the calm batch, same run.

``bench_robustness(quick)`` returns ``quadlink bench`` figures (value, unit, baseline,
ratio, note). The value is the world loop (``sitl.world.simulate_world_runs``) with the
heaviest world of the suite: Dryden moderate + mean wind + 1-cosine gust, noisy
sensors with the estimator, rotor lag. The baseline is ``sitl.batch.simulate_batch``
(the calm paper loop, no world) on the same number of vehicles and steps, timed in the
same process minutes apart. Issue 13's target: the world costs at most 3x, i.e. a
ratio >= 0.33. Both sides are compiled before timing (warm-up runs not counted).
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

Figure = dict[str, Any]

#: Issue 13: "the world may cost at most 3x" the calm batch.
MAX_SLOWDOWN = 3.0


def full_world() -> Any:
    """mod_turb_gust with noisy_sensors' sensors and actuator_lag's rotors."""
    from sitl.world import named_world

    return replace(named_world("mod_turb_gust"), name="full_world",
                   sensors=named_world("noisy_sensors").sensors,
                   actuators=named_world("actuator_lag").actuators)  # fmt: skip


def _median_time(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def _figure(value: float, unit: str, baseline: float, note: str) -> Figure:
    ratio = value / baseline if baseline and math.isfinite(baseline) else math.nan
    return {"value": value, "unit": unit, "baseline": baseline, "ratio": ratio, "note": note}


def bench_robustness(quick: bool) -> dict[str, Figure]:
    """Runs/s and vehicle-steps/s of the full world vs the calm batch (see the module)."""
    from quadlink.control.hosmc import PAPER_GAINS
    from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS
    from sitl.batch import simulate_batch
    from sitl.world import simulate_world_runs
    from studies.robustness.seeds import run_seeds

    runs, duration_s, dt_s, repeats = (8, 2.0, 0.001, 3) if quick else (32, 5.0, 0.001, 3)
    n_steps = int(round(duration_s / dt_s))
    world = full_world()
    seeds = run_seeds(1, world.name, 0, runs)
    states = np.tile(np.asarray(PAPER_INITIAL_STATE), (runs, 1))
    integrals = np.zeros((runs, 4))
    bands = np.full((runs, 4), 0.01)

    def calm(steps: int = n_steps) -> None:
        simulate_batch(states, PAPER_PARAMS.as_array(), PAPER_GAINS.as_array(),
                       integrals0=integrals, bands=bands, dt_s=dt_s, n_steps=steps)  # fmt: skip

    def full(seconds: float = duration_s) -> None:
        simulate_world_runs(world, "hosmc", seeds, duration_s=seconds, dt_s=dt_s)

    calm(10)  # compile (or load from the cache) before timing
    full(0.01)
    calm_s = _median_time(calm, repeats)
    world_s = _median_time(full, repeats)
    steps = runs * n_steps
    note = (f"{runs} runs x {duration_s:g} s at {dt_s * 1e3:g} ms, HOSMC; baseline: the calm "
            f"batch (sitl.batch) on the same runs; target ratio >= {1 / MAX_SLOWDOWN:.2f}")
    return {
        "robustness_world_runs_per_s": _figure(runs / world_s, "runs/s", runs / calm_s, note),
        "robustness_world_vehicle_steps_per_s": _figure(
            steps / world_s, "vehicle-steps/s", steps / calm_s, note),
    }


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(bench_robustness("--quick" in sys.argv), indent=2))
