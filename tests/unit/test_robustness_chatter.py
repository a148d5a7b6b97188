"""Chattering of the super-twisting z loop against the theory (reference §6.4)."""

from __future__ import annotations

import pytest

from quadlink.control.hosmc import PAPER_GAINS
from quadlink.model import PAPER_PARAMS
from studies.robustness.chatter import ChatterCase, measure


def test_sigma_z_scales_with_the_square_of_the_step():
    # Levant 1993: real 2-sliding accuracy |sigma| = O(tau^2); halving tau divides the
    # steady max|sigma| by 4 (the reference's check: 4 +- 1).
    coarse = measure(ChatterCase("sign", 0.001, 0.0))["max_abs_sigma"]["z"]
    fine = measure(ChatterCase("sign", 0.0005, 0.0))["max_abs_sigma"]["z"]
    assert 3.0 <= coarse / fine <= 5.0
    # Its size, from one Euler step of the sqrt term alone on sigma' = U1 / m: the
    # period-2 orbit +-a with 2a = tau (lambda / m) sqrt(a), a = (tau lambda / 2 m)^2.
    predicted = (0.001 * PAPER_GAINS.z.lam / (2.0 * PAPER_PARAMS.mass_kg)) ** 2
    assert coarse == pytest.approx(predicted, rel=0.4)


def test_boundary_layer_removes_the_sign_law_chattering():
    sign = measure(ChatterCase("sign", 0.001, 0.0))
    layer = measure(ChatterCase("boundary", 0.001, 0.0))
    # The sign law switches U1 by about lambda sqrt(a) every step; the layer's linear
    # zone settles to a constant control: two orders of magnitude less at least.
    assert layer["chatter_tv_per_s"] < sign["chatter_tv_per_s"] / 100.0
    assert layer["max_abs_sigma"]["z"] < sign["max_abs_sigma"]["z"]


def test_sigma_z_scales_with_the_square_of_the_rotor_lag():
    # Levant 2010, Boiko & Fridman 2005: a first-order actuator of time constant mu in
    # the loop gives self-sustained oscillations with |sigma| = O(mu^2): slope 2 on log-log.
    import numpy as np

    mus = (0.005, 0.01, 0.02)
    sig = [measure(ChatterCase("sign", 0.0005, mu))["max_abs_sigma"]["z"] for mu in mus]
    slope = np.polyfit(np.log(mus), np.log(sig), 1)[0]
    assert 1.5 <= slope <= 2.5, (sig, slope)
