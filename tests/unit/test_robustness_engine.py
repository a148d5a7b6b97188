"""The engine's chunks on the real world loop: the per-run path changes no number."""

from __future__ import annotations

import numpy as np

from quadlink.model import Z
from sitl.world import named_world
from sitl.world_runs import HOLD_Z_M, simulate_world_runs
from studies.robustness.engine import LATE_Z_FIELD, RUN_FIELDS, make_chunks, run_chunk


def test_chunk_equals_one_batched_call_and_reads_the_late_window():
    world = named_world("light_turb")
    chunk, = make_chunks([(world.name, world)], ["pid"], 3, 5, chunk_runs=3, duration_s=10.5,
                         dt_s=0.001, mc_params=True, record=True)  # fmt: skip
    outcome = run_chunk(chunk)
    batched = simulate_world_runs(world, "pid", chunk.seeds, duration_s=10.5, mc_params=True,
                                  record_run=2)  # fmt: skip
    for field in RUN_FIELDS:
        np.testing.assert_array_equal(outcome.arrays[field], getattr(batched, field))
    # The late window of run 2, straight from its recorded true z (t >= 10 s).
    tr = batched.trajectory
    expected = np.abs(tr.state[tr.time_s >= 10.0, Z] - HOLD_Z_M).max()
    assert outcome.arrays[LATE_Z_FIELD][2] == expected
    assert outcome.record is not None and outcome.record.state.shape == (10500, 12)
