"""quadlink robustness: seeds, aggregation and the JSON document, on synthetic runs."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from studies.robustness.engine import (
    LATE_Z_FIELD,
    RUN_FIELDS,
    ChunkOutcome,
    late_z_error,
    make_chunks,
)
from studies.robustness.seeds import run_seeds
from studies.robustness.summary import METRICS, scenario_summary, success, summarise


def _runs(n: int, **overrides: np.ndarray) -> dict[str, np.ndarray]:
    """n healthy runs (every field set to a harmless value), some fields overridden."""
    runs = {f: np.zeros(n) for f in (*RUN_FIELDS, LATE_Z_FIELD)}
    runs["finite"] = np.ones(n, dtype=bool)
    runs["ground_contact"] = np.zeros(n, dtype=bool)
    runs.update(overrides)
    return runs


def test_seeds_depend_on_seed_world_and_run_only():
    whole = run_seeds(7, "calm", 0, 10)
    assert whole.dtype == np.int64 and np.all(whole >= 0)
    assert len(set(whole.tolist())) == 10
    np.testing.assert_array_equal(run_seeds(7, "calm", 3, 4), whole[3:7])  # any chunking
    assert not np.intersect1d(whole, run_seeds(7, "const_wind", 0, 10)).size
    assert not np.intersect1d(whole, run_seeds(8, "calm", 0, 10)).size


def test_controllers_of_a_world_fly_the_same_seeds_whatever_the_chunks():
    worlds = [("calm", None), ("const_wind", None)]
    def seeds_of(chunk_runs: int, controllers: list[str]) -> dict[tuple[str, str], list[int]]:
        out: dict[tuple[str, str], list[int]] = {}
        for c in make_chunks(worlds, controllers, 10, 3, chunk_runs=chunk_runs, duration_s=1.0,
                             dt_s=0.001, mc_params=False, record=True):  # fmt: skip
            out.setdefault((c.world_name, c.controller), []).extend(c.seeds.tolist())
            assert c.record_run == (0 if c.start == 0 else None)
        return out
    a = seeds_of(3, ["hosmc", "pid"])
    assert a[("calm", "hosmc")] == a[("calm", "pid")]
    assert a[("calm", "hosmc")] != a[("const_wind", "hosmc")]
    assert a == seeds_of(10, ["pid", "hosmc"])


def test_success_rule_each_failure_alone():
    # Reference §5.2: tilt < 60 deg, no ground contact, |e_z| < 0.5 m after 10 s, finite.
    n = 6
    runs = _runs(
        n,
        max_tilt_rad=np.array([0.1, math.radians(61), 0.1, 0.1, 0.1, math.radians(59)]),
        ground_contact=np.array([False, False, True, False, False, False]),
        max_abs_ez_after_10s_m=np.array([0.49, 0.1, 0.1, 0.51, 0.1, 0.1]),
        finite=np.array([True, True, True, True, False, True]),
    )  # fmt: skip
    np.testing.assert_array_equal(success(runs), [True, False, False, False, False, True])


def test_late_z_error_reads_the_true_z_from_10_s_on():
    t = np.arange(1, 2001) * 0.01  # 0.01 .. 20 s
    state = np.zeros((t.size, 12))
    state[:, 4] = 6.0 + np.where(t < 10.0, 3.0, 0.2 * np.sin(t))  # big error only before 10 s
    assert late_z_error(SimpleNamespace(time_s=t, state=state), 6.0) == pytest.approx(0.2, rel=1e-3)
    state[-1, 4] = np.nan  # a run that blew up has no late window
    assert math.isnan(late_z_error(SimpleNamespace(time_s=t, state=state), 6.0))


def test_percentiles_censoring_and_nan_runs():
    values = np.arange(1.0, 101.0)  # 1..100: linear P50 = 50.5, P95 = 95.05 (by hand)
    settle = values / 10.0  # 0.1 .. 10 s
    settle[40:] = np.nan  # 60 runs never settled: each counted as the run length, 30 s
    rms = values.copy()
    rms[-1] = np.nan  # a diverged run has no RMS: left out of the percentiles
    s = scenario_summary(_runs(100, rms_z_m=rms, settle_z_s=settle, peak_thrust_n=values), 30.0)
    assert s["metrics"]["peak_thrust_n"] == {"p50": 50.5, "p95": pytest.approx(95.05)}
    # 40 settled runs below 30 s and 60 at 30 s: the median is 30 s, not the 2 s a
    # percentile of the settled runs alone would say.
    assert s["metrics"]["settle_z_s"] == {"p50": 30.0, "p95": 30.0}
    assert s["metrics"]["rms_z_m"]["p50"] == pytest.approx(50.0)  # median of 1..99
    assert s["success_rate"] == 1.0


def test_json_document_shape_and_order_independence():
    rng = np.random.default_rng(0)
    outcomes = []
    for world in ("calm", "light_turb"):
        for ctrl in ("hosmc", "pid"):
            for start in (0, 4):
                arrays = {f: rng.uniform(0, 1, 4) for f in (*RUN_FIELDS, LATE_Z_FIELD)}
                arrays["finite"] = np.ones(4, dtype=bool)
                arrays["ground_contact"] = np.zeros(4, dtype=bool)
                outcomes.append(ChunkOutcome(world, ctrl, start, arrays, None))
    kw = dict(seed=5, engine="local", runs=8, worlds=["calm", "light_turb"],
              controllers=["hosmc", "pid"], duration_s=30.0)  # fmt: skip
    doc = summarise(outcomes, **kw)
    assert set(doc) == {"seed", "engine", "runs", "scenarios"}
    assert (doc["seed"], doc["engine"], doc["runs"]) == (5, "local", 8)
    for by_ctrl in doc["scenarios"].values():
        for s in by_ctrl.values():
            assert set(s) == {"success_rate", "metrics"}
            assert set(s["metrics"]) >= {"settle_z_s", "rms_z_m", "rms_attitude_rad",
                                         "peak_thrust_n", "chatter_tv_per_s",
                                         "saturation_fraction"}  # fmt: skip
            assert set(s["metrics"]) == set(METRICS)
            assert all(set(q) == {"p50", "p95"} for q in s["metrics"].values())
    # Chunks arriving in another order (another engine) give the same document.
    assert summarise(list(reversed(outcomes)), **kw) == doc
    # The p50 of a scenario is the median of its 8 runs, in run order.
    calm_pid = np.concatenate([o.arrays["rms_z_m"] for o in outcomes
                               if (o.world_name, o.controller) == ("calm", "pid")])
    assert doc["scenarios"]["calm"]["pid"]["metrics"]["rms_z_m"]["p50"] == float(
        np.median(calm_pid))
