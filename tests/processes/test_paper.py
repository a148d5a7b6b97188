"""``quadlink paper``: the reproduction's key figures and its command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from studies.paper.paper import VARIANTS, run_variant

CHANNELS = ("z", "phi", "theta", "psi")
#: What the paper reports (Section IV, Fig. 4-11), written from the paper itself: the
#: 2 % settling times of z, phi, theta, psi and the peaks of U2..U4.
PAPER_SETTLE_S = {"z": 140.0, "phi": 2.0, "theta": 3.2, "psi": 1.7}
PAPER_PEAK_ABS = {"U2": 0.6, "U3": 0.45, "U4": 0.12}


@pytest.fixture(scope="module")
def results() -> dict[str, dict]:  # type: ignore[type-arg]
    return {name: run_variant(v).metrics for name, v in VARIANTS.items()}


def test_paper_variant_reproduces_the_reported_altitude_time(results) -> None:  # type: ignore[no-untyped-def]
    z = results["paper"]["settle_2pct_s"]["z"]
    assert z == pytest.approx(PAPER_SETTLE_S["z"], rel=0.10)
    assert results["paper"]["peak_abs"]["U1"] < 50.0, "inside the paper's 0-50 N region"


def test_plain_reading_settles_altitude_in_seconds_not_minutes(results) -> None:  # type: ignore[no-untyped-def]
    assert results["literal"]["settle_2pct_s"]["z"] < 5.0
    assert results["literal"]["peak_abs"]["U1"] > 100.0  # -lambda sqrt(19) at t = 0


def test_every_variant_regulates_every_channel(results) -> None:  # type: ignore[no-untyped-def]
    for name, metrics in results.items():
        for ch in CHANNELS:
            assert metrics["settle_2pct_s"][ch] is not None, (name, ch)
            assert metrics["settle_band_s"][ch] is not None, (name, ch)
        assert metrics["settle_2pct_s"]["phi"] < 5.0, name


def test_realizable_variant_needs_more_than_the_rotors_give(results) -> None:  # type: ignore[no-untyped-def]
    real = results["realizable"]
    assert real["rotor_feasible"] is False
    assert real["peak_abs_applied"]["U1"] <= 4 * 2.984e-5 * (3000 * 2 * 3.14159265 / 60) ** 2 + 1e-6
    assert real["min_z_m"] >= 0.0


def test_channel_that_never_settles_reports_null() -> None:
    short = run_variant(VARIANTS["paper"], duration_s=5.0).metrics
    assert short["settle_2pct_s"]["z"] is None
    assert short["chatter_tv_per_s"]["U1"] is None


def _quadlink(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "quadlink.cli", *args], capture_output=True,
                          text=True, timeout=300)  # fmt: skip


def test_json_follows_the_schema() -> None:
    proc = _quadlink("paper", "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert set(doc["variants"]) >= {"literal", "realizable", "paper"}
    assert doc["reported"] == {"settle_s": PAPER_SETTLE_S, "peak_abs": PAPER_PEAK_ABS}
    for v in doc["variants"].values():
        for key in ("settle_2pct_s", "settle_band_s"):
            assert set(v[key]) == set(CHANNELS)
        for key in ("peak_abs", "chatter_tv_per_s"):
            assert set(v[key]) == {"U1", "U2", "U3", "U4"}
        assert isinstance(v["rotor_feasible"], bool)
        assert v["steps"] == 200_000 and v["sim_s"] == pytest.approx(200.0) and v["wall_s"] > 0


def test_plots_are_written(tmp_path: Path) -> None:
    proc = _quadlink("paper", "--variant", "paper", "--duration", "20", "--plots", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(pngs) == 8 and pngs[0] == "fig04_altitude.png"
    assert all((tmp_path / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


@pytest.mark.parametrize("args,needle", [
    (["paper", "--duration", "-3"], "--duration"),
    (["paper", "--variant", "nope"], "invalid choice"),
    (["fly-me"], "unknown command"),
])  # fmt: skip
def test_user_mistakes_get_one_line_not_a_traceback(args: list[str], needle: str) -> None:
    proc = _quadlink(*args)
    assert proc.returncode == 2
    assert needle in proc.stderr and "Traceback" not in proc.stderr


def test_help_lists_the_subcommands() -> None:
    proc = _quadlink("--help")
    assert proc.returncode == 0
    assert "paper" in proc.stdout and "sitl" in proc.stdout
