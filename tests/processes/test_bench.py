"""``quadlink bench``: its baseline computes the same thing, and its JSON has the schema."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from quadlink.apps.bench import pure_python_closed_loop
from studies.paper.paper import VARIANTS, run_variant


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
    # No speed is asserted here (targets live in the bench's own verdict); what is checked
    # is that the two figures measure the same run: datagrams the GCS side counted per wall
    # second, over simulated seconds per wall second, is the vehicle's telemetry per
    # simulated second, which is PX4's NORMAL stream set on the GCS link (mavlink_main.cpp
    # streams_mode_normal: HEARTBEAT 1 Hz, SYS_STATUS 1, EXTENDED_SYS_STATE 1, ATTITUDE 15,
    # ATTITUDE_QUATERNION 10, LOCAL_POSITION_NED 1, GLOBAL_POSITION_INT 5, GPS_RAW_INT 5,
    # BATTERY_STATUS 0.5, HOME_POSITION 0.5, SERVO_OUTPUT_RAW 1, ATTITUDE_TARGET 2, VFR_HUD 4;
    # and quadlink's NAMED_VALUE_FLOAT sliding variables at 4: 51 per second in all).
    for state in ("flying_", ""):
        factor = figures[f"sitl_free_running_{state}real_time_factor"]
        rate = figures[f"sitl_free_running_{state}messages_per_s"]["value"]
        assert factor["baseline"] == 100.0 and factor["value"] > 0
        assert rate / factor["value"] == pytest.approx(51.0, rel=0.05), (rate, factor)
