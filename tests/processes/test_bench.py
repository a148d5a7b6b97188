"""``quadlink bench``: its baseline computes the same thing, and its JSON has the schema."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from quadlink.apps.bench import pure_python_closed_loop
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


def test_sitl_section_measures_a_flying_vehicle() -> None:
    """The SITL figure the issue's 100x target reads is of a vehicle that took off (the
    section fails if the last EXTENDED_SYS_STATE is not in the air), beside disarmed."""
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "bench", "--quick", "--only",
                           "sitl", "--json"], capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["failed"] == {}
    figures = out["figures"]
    for name in ("sitl_free_running_flying_real_time_factor", "sitl_free_running_real_time_factor"):
        assert figures[name]["value"] > 1.0 and figures[name]["baseline"] == 100.0
    assert figures["sitl_free_running_flying_messages_per_s"]["value"] > 0
