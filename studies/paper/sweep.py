"""``quadlink sweep``: Monte Carlo of the paper's regulation task over initial states and gains.

Each run draws an initial state around eq. 3.17 and scales the Table I gains, then
regulates z, phi, theta, psi to zero with one of ``quadlink paper``'s readings; all runs
go through ``sitl.plant.batch`` at once. The report gives the distribution of settling times
and peak controls, and where the controller converges (the fraction that settles, by
initial tilt and by gain scale).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from quadlink.cliutil import ArgumentParser, run_main
from quadlink.control.hosmc import CHANNEL_NAMES, GAIN_ALPHA, GAIN_LAM
from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS
from quadlink.plotting import pyplot
from sitl.plant.batch import BatchResult, simulate_batch
from sitl.plant.dynamics import INTEGRATORS
from studies.paper.paper import CONTROL_NAMES, FIXED_BAND, VARIANTS, PaperVariant, initial_integrals


@dataclass(frozen=True, slots=True)
class SweepSpace:
    """How far the draws go from the paper's case (uniform, except gains: log-uniform)."""

    z0_m: tuple[float, float] = (1.0, 10.0)
    vz0_m_s: tuple[float, float] = (-2.0, 2.0)
    angle0_rad: tuple[float, float] = (-0.5, 0.5)
    """phi, theta, psi each (the paper: 0.174)."""
    rate0_rad_s: tuple[float, float] = (-1.0, 1.0)
    gain_scale: tuple[float, float] = (0.5, 2.0)
    """Factor on lambda and alpha of every channel, drawn per run and per gain."""


@dataclass(frozen=True, slots=True)
class Draws:
    states0: np.ndarray
    """(N, 12)"""
    gains: np.ndarray
    """(N, 4, 6) packed gains."""
    scales: np.ndarray
    """(N, 4, 2) lambda and alpha factors."""


def draw(variant: PaperVariant, runs: int, seed: int, space: SweepSpace = SweepSpace()) -> Draws:
    """Initial states and gains for ``runs`` runs, reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    states = np.tile(np.asarray(PAPER_INITIAL_STATE), (runs, 1))
    states[:, 4] = rng.uniform(*space.z0_m, runs)
    states[:, 5] = rng.uniform(*space.vz0_m_s, runs)
    for i in (6, 8, 10):
        states[:, i] = rng.uniform(*space.angle0_rad, runs)
        states[:, i + 1] = rng.uniform(*space.rate0_rad_s, runs)
    lo, hi = np.log(space.gain_scale[0]), np.log(space.gain_scale[1])
    scales = np.exp(rng.uniform(lo, hi, (runs, 4, 2)))
    gains = np.tile(variant.gains.as_array(), (runs, 1, 1))
    gains[:, :, GAIN_LAM] *= scales[:, :, 0]
    gains[:, :, GAIN_ALPHA] *= scales[:, :, 1]
    return Draws(states, gains, scales)


def run_sweep(variant: PaperVariant, draws: Draws, duration_s: float, dt_s: float = 0.001
              ) -> tuple[BatchResult, float]:  # fmt: skip
    """All runs at once; returns the batch result and the wall time."""
    runs = draws.states0.shape[0]
    integrals = np.empty((runs, 4))
    for r in range(runs):  # the variant's u(0) depends on each run's own lambda
        lam_scaled = _with_gains(variant, draws.gains[r])
        integrals[r] = initial_integrals(lam_scaled, draws.states0[r], PAPER_PARAMS)
    bands = np.tile(np.asarray(FIXED_BAND), (runs, 1))
    opts = variant.options
    started = time.perf_counter()
    result = simulate_batch(
        draws.states0, PAPER_PARAMS.as_array(), draws.gains, integrals0=integrals, bands=bands,
        dt_s=dt_s, n_steps=int(round(duration_s / dt_s)), integrator=INTEGRATORS[opts.integrator],
        literal=opts.literal_equations, saturate=opts.rotor_saturation, ground=opts.ground_plane,
    )  # fmt: skip
    return result, time.perf_counter() - started


def _with_gains(variant: PaperVariant, packed: np.ndarray) -> PaperVariant:
    channels = [replace(g, lam=float(packed[i, GAIN_LAM]), alpha=float(packed[i, GAIN_ALPHA]))
                for i, g in enumerate(variant.gains.channels())]  # fmt: skip
    return replace(variant, gains=type(variant.gains)(*channels))


def _quantiles(values: np.ndarray) -> dict[str, float | None]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {"p5": None, "p50": None, "p95": None}
    p5, p50, p95 = np.percentile(finite, [5, 50, 95])
    return {"p5": float(p5), "p50": float(p50), "p95": float(p95)}


def summarise(draws: Draws, result: BatchResult, wall_s: float, duration_s: float,
              dt_s: float) -> dict[str, Any]:  # fmt: skip
    runs = draws.states0.shape[0]
    converged = np.all(np.isfinite(result.settle_s), axis=1)
    tilt0 = np.hypot(draws.states0[:, 6], draws.states0[:, 8])
    tilt_edges = np.linspace(0.0, 0.71, 6)
    scale = np.exp(np.log(draws.scales).mean(axis=(1, 2)))  # geometric mean gain factor
    scale_edges = np.geomspace(0.5, 2.0, 5)

    def region(values: np.ndarray, edges: np.ndarray) -> list[dict[str, float]]:
        rows = []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            inside = (values >= lo) & (values < hi)
            if inside.any():
                rows.append({"from": float(lo), "to": float(hi), "runs": int(inside.sum()),
                             "converged": float(converged[inside].mean())})  # fmt: skip
        return rows

    return {
        "runs": runs,
        "sim_s": duration_s,
        "converged_fraction": float(converged.mean()),
        "rotor_feasible_fraction": float(result.rotor_feasible.mean()),
        "settle_band_s": {
            ch: _quantiles(result.settle_s[:, i]) for i, ch in enumerate(CHANNEL_NAMES)
        },  # fmt: skip
        "peak_abs": {u: _quantiles(result.peak_abs[:, i]) for i, u in enumerate(CONTROL_NAMES)},
        "converged_by_initial_tilt_rad": region(tilt0, tilt_edges),
        "converged_by_gain_scale": region(scale, scale_edges),
        "wall_s": wall_s,
        "vehicle_steps_per_s": runs * duration_s / dt_s / wall_s if wall_s > 0 else math.inf,
    }


def format_report(summary: dict[str, Any], variant: str) -> str:
    def f(v: float | None) -> str:
        return "   -   " if v is None else f"{v:7.3g}"

    lines = [f"sweep of '{variant}': {summary['runs']} runs x {summary['sim_s']:g} s, "
             f"{summary['vehicle_steps_per_s']:,.0f} vehicle-steps/s",  # fmt: skip
             f"converged (all four within 0.01 by the end): {summary['converged_fraction']:.1%}; "
             f"rotors realisable throughout: {summary['rotor_feasible_fraction']:.1%}", "",
             "                      p5      p50      p95"]  # fmt: skip
    for ch, q in summary["settle_band_s"].items():
        lines.append(f"settle {ch:<6} [s]  {f(q['p5'])}  {f(q['p50'])}  {f(q['p95'])}")
    for u, q in summary["peak_abs"].items():
        lines.append(f"peak |{u}|          {f(q['p5'])}  {f(q['p50'])}  {f(q['p95'])}")
    lines += ["", "converged by initial tilt |(phi, theta)| [rad]:"]
    lines += [f"  {r['from']:.2f}-{r['to']:.2f}: {r['converged']:.1%} of {r['runs']}"
              for r in summary["converged_by_initial_tilt_rad"]]  # fmt: skip
    lines += ["converged by gain scale (geometric mean of the lambda, alpha factors):"]
    lines += [f"  {r['from']:.2f}-{r['to']:.2f}: {r['converged']:.1%} of {r['runs']}"
              for r in summary["converged_by_gain_scale"]]  # fmt: skip
    return "\n".join(lines)


def write_plot(draws: Draws, result: BatchResult, path: Path) -> None:
    """Settling-time histograms and the convergence region as one PNG."""
    plt = pyplot()

    converged = np.all(np.isfinite(result.settle_s), axis=1)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), dpi=110)
    for i, ch in enumerate(CHANNEL_NAMES):
        values = result.settle_s[:, i]
        axes[0].hist(values[np.isfinite(values)], bins=50, histtype="step", label=ch)
    axes[0].set_xlabel("settling time (0.01 band) [s]")
    axes[0].legend(fontsize=8)
    axes[1].hist(result.peak_abs[:, 0], bins=50)
    axes[1].set_xlabel("peak |U1| [N]")
    tilt0 = np.hypot(draws.states0[:, 6], draws.states0[:, 8])
    axes[2].scatter(draws.states0[:, 4], tilt0, s=2, c=np.where(converged, "tab:green", "tab:red"))
    axes[2].set_xlabel("z(0) [m]")
    axes[2].set_ylabel("|tilt(0)| [rad]")
    axes[2].set_title("converged (green) / not (red)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("quadlink sweep", lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    p = ArgumentParser(prog="quadlink sweep", description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=10_000)
    p.add_argument("--variant", choices=sorted(VARIANTS), default="realizable")
    p.add_argument("--duration", type=float, default=20.0, metavar="S")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", type=Path, metavar="PNG", help="write the distributions to PNG")
    args = p.parse_args(argv)
    if not 1 <= args.runs <= 1_000_000:
        p.error("--runs must be between 1 and 1 000 000")
    if not (math.isfinite(args.duration) and 0 < args.duration <= 1000):
        p.error("--duration must be in (0, 1000] seconds")
    variant = VARIANTS[args.variant]
    draws = draw(variant, args.runs, args.seed)
    run_sweep(variant, Draws(draws.states0[:1], draws.gains[:1], draws.scales[:1]), 0.01)
    result, wall_s = run_sweep(variant, draws, args.duration)
    summary = summarise(draws, result, wall_s, args.duration, 0.001)
    if args.plot is not None:
        write_plot(draws, result, args.plot)
    print(json.dumps(summary, indent=2) if args.json else format_report(summary, args.variant))
    return 0
