"""``quadlink bench``: its baseline computes the same thing, and its JSON has the schema."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from quadlink.bench import pure_python_closed_loop
from sitl.paper import VARIANTS, run_variant


def test_pure_python_baseline_is_the_literal_variant() -> None:
    """A baseline that computed something else would make every ratio meaningless."""
    steps = 3000
    compiled = run_variant(VARIANTS["literal"], duration_s=steps / 1000.0).trajectory
    assert pure_python_closed_loop(steps) == pytest.approx(compiled.states[-1, 4], rel=1e-9)


def test_json_schema_of_a_quick_section() -> None:
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "bench", "--quick", "--only",
                           "codec", "--repeats", "1", "--json"], capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    figures = json.loads(proc.stdout)["figures"]
    assert "codec_decode_ATTITUDE_us" in figures
    for fig in figures.values():
        assert {"value", "unit", "baseline", "ratio"} <= set(fig)
        assert fig["value"] > 0 and fig["ratio"] == pytest.approx(fig["value"] / fig["baseline"])
