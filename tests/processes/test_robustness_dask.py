"""The Dask path of quadlink robustness equals the local path, on real processes.

A real ``dask scheduler`` and ``dask worker`` (the ``dask`` command, as ``python -m
dask``) on loopback, found by their log lines; the study runs with ``--cluster`` and its
JSON is compared with the in-process run of the same seed.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading

import pytest
from sitl_harness import REPO

from quadlink.io.process import Child

STUDY = ["--worlds", "light_turb,noisy_sensors", "--controllers", "hosmc,pid", "--runs", "3",
         "--duration", "11", "--seed", "21", "--json", "--chunk-runs", "2"]  # fmt: skip


class LogWatch:
    """Waits for a regular expression on a child's stderr (where Dask logs)."""

    def __init__(self, pattern: str) -> None:
        self.pattern = re.compile(pattern)
        self.match: re.Match[str] | None = None
        self.event = threading.Event()

    def __call__(self, line: str) -> None:
        if self.match is None and (m := self.pattern.search(line)):
            self.match = m
            self.event.set()

    def wait(self, child: Child, timeout_s: float) -> re.Match[str]:
        if not self.event.wait(timeout_s) or self.match is None:
            tail = "".join(child.stderr[-5:])
            raise AssertionError(f"{child.name}: no {self.pattern.pattern!r} in its log:\n{tail}")
        return self.match


@pytest.fixture
def cluster(monkeypatch):
    """A scheduler on a free loopback port (port 0: the OS picks) and one worker."""
    monkeypatch.setenv("PYTHONPATH", str(REPO))  # the worker imports studies and sitl
    children: list[Child] = []
    try:
        ready = LogWatch(r"Scheduler at:\s+(tcp://127\.0\.0\.1:\d+)")
        scheduler = Child.start("dask-scheduler", ["scheduler", "--host", "127.0.0.1",
                                "--port", "0", "--no-dashboard"], ready, module="dask")
        children.append(scheduler)
        address = ready.wait(scheduler, 60.0).group(1)
        registered = LogWatch(r"Registered to:\s+tcp://")
        children.append(Child.start("dask-worker", [
            "worker", address, "--host", "127.0.0.1", "--nworkers", "1", "--nthreads", "1",
            "--no-dashboard"], registered, module="dask"))  # fmt: skip
        registered.wait(children[-1], 60.0)
        yield address
    finally:
        for child in reversed(children):
            child.stop()


def _study(*args: str) -> dict:
    result = subprocess.run([sys.executable, "-m", "quadlink.cli", "robustness", *args],
                            capture_output=True, text=True, timeout=180, cwd=REPO,
                            env=dict(os.environ, PYTHONPATH=str(REPO)))  # fmt: skip
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_dask_cluster_equals_local(cluster):
    from distributed import Client

    with Client(cluster, timeout="10s") as client:
        client.wait_for_workers(1, timeout=60)
    remote = _study(*STUDY, "--cluster", cluster)
    local = _study(*STUDY, "--chunk-runs", "3")
    assert remote["engine"] == "dask" and local["engine"] == "local"
    assert remote["scenarios"] == local["scenarios"]
    assert {k: remote[k] for k in ("seed", "runs")} == {"seed": 21, "runs": 3}


def test_local_dask_cluster_equals_local():
    # --workers: a LocalCluster of worker processes started (and closed) by the command.
    remote = _study(*STUDY, "--workers", "1")
    local = _study(*STUDY)
    assert remote["engine"] == "dask" and local["engine"] == "local"
    assert remote["scenarios"] == local["scenarios"]
