"""Common random numbers: the seed of run i of world w depends on (seed, w, i) only.

Every controller flies the same seeds, so paired differences between controllers are
differences of controllers, not of draws; and a run's seed does not depend on how the
runs are split into chunks or which engine executes them.
"""

from __future__ import annotations

import zlib

import numpy as np

#: Seeds handed to the world are non-negative int64 (what numba kernels take as an int).
_SEED_MASK = (1 << 63) - 1


def world_key(world_name: str) -> int:
    """A stable 32-bit key of a world's name (CRC-32: the same on every machine and run)."""
    return zlib.crc32(world_name.encode("utf-8"))


def run_seeds(seed: int, world_name: str, start: int, count: int) -> np.ndarray:
    """Seeds of runs ``start .. start + count - 1`` of ``world_name``, from ``SeedSequence``.

    Run i's sequence is ``SeedSequence(seed, spawn_key=(world_key, i))``: numpy's own
    construction for independent streams, so no two (world, run) pairs share a stream.
    """
    key = world_key(world_name)
    out = np.empty(count, dtype=np.int64)
    for j in range(count):
        state = np.random.SeedSequence(seed, spawn_key=(key, start + j)).generate_state(
            1, np.uint64
        )[0]
        out[j] = int(state) & _SEED_MASK
    return out
