"""quadlink robustness as a process: bad input is one line and exit 2; seeds reproduce."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from sitl_harness import REPO

# Not in the "wall-clock" xdist group: the study is CPU-bound and in-process on simulated
# time (seeded), so a busy host makes it slower, never different.

SHORT = ["--runs", "3", "--duration", "11", "--worlds", "light_turb,noisy_sensors"]


def _run(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "quadlink.cli", "robustness", *args],
                          capture_output=True, text=True, timeout=timeout_s, env=env, cwd=REPO)


@pytest.mark.parametrize("args", [
    ["--worlds", "no_such_world"],
    ["--worlds", "/nonexistent/world.toml"],
    ["--controllers", "lqr"],
    ["--controllers", "hosmc,hosmc"],
    ["--runs", "0"],
    ["--runs", "many"],
    ["--duration", "-1"],
    ["--dt", "nan"],
    ["--workers", "0"],
    ["--seed", "-1"],
    ["--worlds", ""],
    ["--worlds", "calm,,const_wind"],
    ["--out", "README.md"],  # a file (the command runs in the repository)
    ["--duration", "5"],
    ["--cluster", "127.0.0.1:8786"],
    ["--cluster", "tcp://127.0.0.1:1", "--workers", "2"],
])  # fmt: skip
def test_bad_input_one_line_exit_2(args):
    result = _run(*args, timeout_s=60.0)
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""


def test_bad_world_file_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[wind]\nmean_ned_m_s = "fast"\n')
    result = _run("--worlds", str(bad), timeout_s=60.0)
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


def test_unreachable_cluster_one_line_exit_2():
    # Port 1 on loopback: nothing listens there (privileged, never a Dask scheduler).
    result = _run(*SHORT, "--cluster", "tcp://127.0.0.1:1", timeout_s=60.0)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]
    assert "tcp://127.0.0.1:1" in result.stderr


def test_same_seed_same_json_other_seed_differs():
    a = _run(*SHORT, "--seed", "11", "--json")
    b = _run(*SHORT, "--seed", "11", "--json", "--chunk-runs", "1")
    c = _run(*SHORT, "--seed", "12", "--json")
    d = _run(*SHORT, "--seed", "11", "--json", "--controllers", "pid,hosmc")
    for r in (a, b, c, d):
        assert r.returncode == 0, r.stderr
    assert a.stdout == b.stdout  # chunking changes nothing
    assert json.loads(d.stdout) == json.loads(a.stdout)  # nor the controllers' order
    doc, other = json.loads(a.stdout), json.loads(c.stdout)
    assert doc["engine"] == "local" and doc["runs"] == 3 and doc["seed"] == 11
    assert doc["scenarios"] != other["scenarios"]


def test_studies_never_import_the_ground_station():
    code = ("import sys, studies.robustness.cli, studies.robustness.plots, "
            "studies.robustness.chatter, studies.robustness.bench; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('gcs', 'textual')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_chatter_mode_prints_the_study():
    result = _run("--chatter", "--json")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    laws = {(c["law"], c["lag_s"] > 0) for c in doc["cases"]}
    assert laws == {("sign", False), ("sign", True), ("boundary", False), ("boundary", True)}
    assert 3.0 <= doc["checks"]["tau_ratio"]["z"] <= 5.0  # reference §6.4: 4 +- 1
