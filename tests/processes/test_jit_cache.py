"""Processes that need the same kernel at the same time compile it once (quadlink/jit.py):
the others wait for it and load it from numba's on-disk cache.

Three processes import the kernel into one empty cache folder, say READY, and all call
it when told to: without the lock each would miss the cache and compile its own (about
0.7 CPU-s here for ``hosmc_step``, far longer than the three "go" lines take to send).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from sitl_harness import REPO

_CHILD = """
import json, sys
import numpy as np
from quadlink.control.hosmc import hosmc_step
print("READY", flush=True)
sys.stdin.readline()
z = np.zeros(12)
hosmc_step(z, z, np.zeros(4), np.ones((4, 6)), 10.0, 0.004, np.zeros(4), np.zeros(4))
print(json.dumps({"misses": sum(hosmc_step._cache_misses.values()),
                  "hits": sum(hosmc_step._cache_hits.values())}), flush=True)
"""

PROCESSES = 3


def test_processes_needing_one_kernel_at_once_compile_it_once(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    children = [subprocess.Popen([sys.executable, "-c", _CHILD], cwd=REPO, env=env, text=True,
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE)
                for _ in range(PROCESSES)]  # fmt: skip
    try:
        for child in children:
            assert child.stdout is not None and child.stdout.readline().strip() == "READY"
        for child in children:  # all at once: each finds the cache empty
            assert child.stdin is not None
            child.stdin.write("go\n")
            child.stdin.flush()
        counts = [json.loads(child.communicate(timeout=120)[0]) for child in children]
    finally:
        for child in children:
            if child.poll() is None:
                child.kill()
                child.communicate()
    assert sum(c["misses"] for c in counts) == 1, counts  # one compiled ...
    assert sum(c["hits"] for c in counts) == PROCESSES - 1, counts  # ... the others loaded
