"""Throughput of the robustness study: the full world against the calm batch, same run.

``bench_robustness(quick)`` returns ``quadlink bench`` figures (value, unit, baseline,
ratio, note). The value is the world loop (``sitl.world_runs.simulate_world_runs``) with
``sitl.world.full_world()``: every part on at once (Dryden moderate + mean wind +
1-cosine gust, noisy sensors with the estimator, rotor lag, motor fault, payload, 50 ms
latency, probe), flown by the HOSMC and by the PID; and the same loop in ``calm``. The
baseline of every figure is ``sitl.plant.batch.simulate_batch`` (the calm paper loop, no
world) on the same number of vehicles and steps, timed in the same process. Issue 13's
target: the world costs at most 3x, i.e. a ratio >= 0.33. Everything is compiled before
timing (warm-up runs not counted).
"""

from __future__ import annotations

import statistics
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from quadlink.measure import Figure, figure, median_time

#: Issue 13: "the world may cost at most 3x" the calm batch.
MAX_SLOWDOWN = 3.0


def bench_robustness(quick: bool) -> dict[str, Figure]:
    """Runs/s and vehicle-steps/s of the full world vs the calm batch (see the module)."""
    from quadlink.control.hosmc import PAPER_GAINS
    from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS
    from sitl.plant.batch import simulate_batch
    from sitl.world import full_world, named_world
    from sitl.world_runs import simulate_world_runs
    from studies.robustness.seeds import run_seeds

    runs, duration_s, dt_s, repeats = (16, 3.0, 0.001, 3) if quick else (64, 10.0, 0.001, 7)
    n_steps = int(round(duration_s / dt_s))
    full, calm_world = full_world(), named_world("calm")
    seeds = run_seeds(1, full.name, 0, runs)
    states = np.tile(np.asarray(PAPER_INITIAL_STATE), (runs, 1))
    integrals = np.zeros((runs, 4))
    bands = np.full((runs, 4), 0.01)

    def calm(steps: int = n_steps) -> None:
        simulate_batch(states, PAPER_PARAMS.as_array(), PAPER_GAINS.as_array(),
                       integrals0=integrals, bands=bands, dt_s=dt_s, n_steps=steps)  # fmt: skip

    def world_loop(world: Any, controller: str, seconds: float = duration_s) -> None:
        simulate_world_runs(world, controller, seeds, duration_s=seconds, dt_s=dt_s)

    cases = {"robustness_full_world_hosmc": (full, "hosmc"),
             "robustness_full_world_pid": (full, "pid"),
             "robustness_calm_world_hosmc": (calm_world, "hosmc")}  # fmt: skip
    calm(10)  # compile (or load from the cache) before timing
    for world, controller in cases.values():
        world_loop(world, controller, 0.01)
    # Interleaved: each repeat times the baseline and every case back to back, so a
    # neighbour's burst of load hits both sides of a ratio alike.
    times: dict[str, list[float]] = {"calm": [], **{key: [] for key in cases}}
    jobs: dict[str, Callable[[], None]] = {"calm": calm}
    jobs.update({key: partial(world_loop, w, c) for key, (w, c) in cases.items()})
    for _ in range(repeats):
        for key, job in jobs.items():
            times[key].append(median_time(job, 1))
    seconds = {key: statistics.median(t) for key, t in times.items()}
    calm_s = seconds["calm"]
    steps = runs * n_steps
    note = (f"{runs} runs x {duration_s:g} s at {dt_s * 1e3:g} ms; baseline: the calm batch "
            f"(sitl.plant.batch, HOSMC) on as many vehicle-steps; target ratio >= "
            f"{1 / MAX_SLOWDOWN:.2f} (the world costs at most {MAX_SLOWDOWN:g}x)")
    out: dict[str, Figure] = {}
    for key in ("robustness_full_world_hosmc", "robustness_full_world_pid"):
        out[f"{key}_runs_per_s"] = figure(runs / seconds[key], "runs/s", runs / calm_s, note)
        out[f"{key}_vehicle_steps_per_s"] = figure(steps / seconds[key], "vehicle-steps/s",
                                                    steps / calm_s, note)  # fmt: skip
    # The world's own price, apart from the loop around it (measure, outer loop, metrics).
    world_calm = steps / seconds["robustness_calm_world_hosmc"]
    out["robustness_full_vs_calm_world_loop_vehicle_steps_per_s"] = figure(
        steps / seconds["robustness_full_world_hosmc"], "vehicle-steps/s", world_calm,
        f"{runs} runs x {duration_s:g} s, HOSMC; baseline: the same world loop in calm")
    return out


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(bench_robustness("--quick" in sys.argv), indent=2))
