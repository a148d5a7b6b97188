"""Batch simulation agrees with the single-vehicle loop; the sweep command reports it."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from quadlink.analysis import settling_time
from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS
from sitl.plant.batch import simulate_batch
from sitl.plant.closed_loop import simulate
from studies.paper.paper import FIXED_BAND, VARIANTS, initial_integrals
from studies.paper.sweep import draw

STEPS = 6000
DT = 0.001


@pytest.mark.parametrize("variant", ["literal", "realizable", "paper"])
def test_batch_rows_follow_the_single_vehicle_trajectory(variant: str) -> None:
    v = VARIANTS[variant]
    draws = draw(v, 3, seed=5)
    integrals = np.array([initial_integrals(v, x, PAPER_PARAMS) for x in draws.states0])
    bands = np.tile(np.asarray(FIXED_BAND), (3, 1))
    opts = v.options
    kw = dict(dt_s=DT, n_steps=STEPS, integrator=0, literal=opts.literal_equations,
              saturate=opts.rotor_saturation, ground=opts.ground_plane)  # fmt: skip
    batch = simulate_batch(draws.states0, PAPER_PARAMS.as_array(), v.gains.as_array(),
                           integrals0=integrals, bands=bands, **kw)  # fmt: skip
    for row in range(3):
        single = simulate(draws.states0[row], PAPER_PARAMS.as_array(), v.gains.as_array(),
                          integrals0=integrals[row], reference=np.zeros(12), **kw)  # fmt: skip
        assert np.array_equal(batch.final_states[row], single.states[-1])
        assert np.array_equal(batch.peak_abs[row], np.abs(single.commanded).max(axis=0))
        for ch, i in enumerate((4, 6, 8, 10)):
            expected = settling_time(single.time_s, single.states[:, i], 0.0, FIXED_BAND[ch])
            got = batch.settle_s[row, ch]
            assert (np.isnan(got) and expected is None) or got == pytest.approx(expected)
        assert batch.rotor_feasible[row] == single.feasible.all()


def test_each_row_has_its_own_gains() -> None:
    v = VARIANTS["literal"]
    x0 = np.tile(np.asarray(PAPER_INITIAL_STATE), (2, 1))
    gains = np.tile(v.gains.as_array(), (2, 1, 1))
    gains[1, 0, 0] *= 2.0  # double lambda_z in row 1
    result = simulate_batch(x0, PAPER_PARAMS.as_array(), gains, integrals0=np.zeros((2, 4)),
                            bands=np.full((2, 4), 0.01), dt_s=DT, n_steps=100, literal=True,
                            saturate=False, ground=False)  # fmt: skip
    assert result.peak_abs[1, 0] == pytest.approx(2.0 * result.peak_abs[0, 0])


def test_batch_rejects_wrong_shapes() -> None:
    with pytest.raises(ValueError, match=r"\(N, 12\)"):
        simulate_batch(
            np.zeros((2, 6)), PAPER_PARAMS.as_array(), VARIANTS["paper"].gains.as_array(),
            integrals0=np.zeros((2, 4)), bands=np.zeros((2, 4)), dt_s=DT, n_steps=1,
        )  # fmt: skip


def _sweep(*args: str) -> dict:  # type: ignore[type-arg]
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "sweep", *args, "--json"],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_sweep_reports_distributions_and_is_reproducible() -> None:
    first = _sweep("--runs", "64", "--duration", "6", "--seed", "3")
    again = _sweep("--runs", "64", "--duration", "6", "--seed", "3")
    for key in ("converged_fraction", "settle_band_s", "peak_abs"):
        assert first[key] == again[key]
    assert first["runs"] == 64 and 0.0 < first["converged_fraction"] <= 1.0
    assert set(first["settle_band_s"]) == {"z", "phi", "theta", "psi"}
    assert sum(r["runs"] for r in first["converged_by_initial_tilt_rad"]) == 64
    q = first["peak_abs"]["U1"]
    assert q["p5"] <= q["p50"] <= q["p95"]


def test_sweep_rejects_bad_arguments() -> None:
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "sweep", "--runs", "0"],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 2 and "--runs" in proc.stderr and "Traceback" not in proc.stderr
