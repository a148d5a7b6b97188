"""A ``gcs.loadgen`` flood for the GCS load tests (tests/processes/test_gcs_*load.py)."""

from __future__ import annotations

import resource
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sitl_harness import free_udp_port

REPO = Path(__file__).resolve().parents[1]


@contextmanager
def loadgen(*args: str) -> Iterator[int]:
    """``python -m gcs.loadgen --to udpout:127.0.0.1:PORT ARGS`` until the block ends;
    yields PORT once the generator says READY."""
    port = free_udp_port()
    proc = subprocess.Popen([sys.executable, "-m", "gcs.loadgen", "--to",
                             f"udpout:127.0.0.1:{port}", *args],
                            cwd=REPO, stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stdout.readline().startswith("READY")
        yield port
    finally:
        proc.terminate()
        proc.communicate(timeout=10)


def cpu_s() -> float:
    """This process's CPU time so far (user + system), s."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime
