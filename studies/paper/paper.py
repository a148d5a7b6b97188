"""``quadlink paper``: reproduce Section IV of the paper, in three readings of it.

Initial conditions eq. 3.17, gains Table I, parameters Table II, Euler (ode1) at 1 ms,
regulation of z, phi, theta, psi to zero. The variants differ only in how the paper is
read; docs/paper.md explains each choice and every gap to the reported figures.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from quadlink.analysis import settling_time, settling_time_relative, total_variation_rate
from quadlink.cliutil import ArgumentParser, run_main
from quadlink.control.hosmc import (
    CHANNEL_NAMES,
    CHANNEL_STATE_INDEX,
    PAPER_GAINS,
    HosmcGains,
    actuator_limited_gains,
)
from quadlink.control.supertwisting import SaturationOn
from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS, QuadParams
from sitl.plant.closed_loop import Trajectory, simulate
from sitl.plant.dynamics import INTEGRATORS
from sitl.plant.quadrotor import ModelOptions

CONTROL_NAMES = ("U1", "U2", "U3", "U4")
#: Fixed settling bands: 0.01 m for z, 0.01 rad for the angles (the issue's definition).
FIXED_BAND = (0.01, 0.01, 0.01, 0.01)
#: The paper's 'practical regions' of Section IV-C-5 (Fig. 8-11 text): 50 N for U1,
#: 5 N m for U2, 3 N m for U3 and U4. Used as U_M by the ``paper`` variant.
PAPER_PRACTICAL_LIMITS = (50.0, 5.0, 3.0, 3.0)

#: What the paper reports (Section IV-C): settling times read off Fig. 4-7 and the
#: peak controls of Fig. 9-11 (Fig. 8 gives only a 0-50 N region for U1).
REPORTED: dict[str, dict[str, float]] = {
    "settle_s": {"z": 140.0, "phi": 2.0, "theta": 3.2, "psi": 1.7},
    "peak_abs": {"U2": 0.6, "U3": 0.45, "U4": 0.12},
}

IntegralStart = Literal["zero", "trim"]


@dataclass(frozen=True, slots=True)
class PaperVariant:
    """One reading of the paper: model options, integral-term start, U_M."""

    name: str
    summary: str
    options: ModelOptions
    integral_start: IntegralStart = "zero"
    """'zero': u(0) = 0 (eq. 3.3 read plainly). 'trim': u(0) set so the first control
    equals the trim (hover thrust, zero torques): a bumpless start."""
    gains: HosmcGains = field(default_factory=lambda: PAPER_GAINS)


VARIANTS: dict[str, PaperVariant] = {
    "literal": PaperVariant(
        "literal",
        "equations as printed, no rotor limits, no ground, u(0) = 0",
        ModelOptions(literal_equations=True, rotor_saturation=False, ground_plane=False),
    ),
    "realizable": PaperVariant(
        "realizable",
        "corrected equations, rotors clamped to [0, 3000 rpm], ground at z = 0, u(0) = 0",
        ModelOptions(literal_equations=False, rotor_saturation=True, ground_plane=True),
    ),
    "paper": PaperVariant(
        "paper",
        "as printed, bumpless start u(0) = trim + lambda sqrt|sigma0|, Levant's |U| > U_M "
        "with the paper's practical limits",
        ModelOptions(literal_equations=True, rotor_saturation=False, ground_plane=False),
        integral_start="trim",
        gains=PAPER_GAINS.with_saturation(PAPER_PRACTICAL_LIMITS, SaturationOn.TOTAL),
    ),
    "vehicle": PaperVariant(
        "vehicle",
        "realizable with U_M at the rotors' limits (anti-windup), as the SITL's inner loop",
        ModelOptions(literal_equations=False, rotor_saturation=True, ground_plane=True),
        gains=actuator_limited_gains(PAPER_PARAMS),
    ),
    "paper-realizable": PaperVariant(
        "paper-realizable",
        "the paper's reading on the corrected, saturated model with ground",
        ModelOptions(literal_equations=False, rotor_saturation=True, ground_plane=True),
        integral_start="trim",
        gains=PAPER_GAINS.with_saturation(PAPER_PRACTICAL_LIMITS, SaturationOn.TOTAL),
    ),
}


def initial_integrals(variant: PaperVariant, state: np.ndarray, params: QuadParams) -> np.ndarray:
    """The integral terms u(0) of the four loops for this variant's reading."""
    integrals = np.zeros(4)
    if variant.integral_start == "zero":
        return integrals
    trim = (params.hover_thrust_n, 0.0, 0.0, 0.0)
    for ch, gains in enumerate(variant.gains.channels()):
        i = CHANNEL_STATE_INDEX[ch]
        sigma0 = gains.surface_c_per_s * state[i] + state[i + 1]
        integrals[ch] = trim[ch] + gains.lam * math.sqrt(abs(sigma0)) * math.copysign(1.0, sigma0)
    return integrals


@dataclass(frozen=True, slots=True)
class VariantResult:
    variant: PaperVariant
    trajectory: Trajectory
    wall_s: float
    metrics: dict[str, Any]


def run_variant(
    variant: PaperVariant,
    *,
    duration_s: float = 200.0,
    dt_s: float = 0.001,
    params: QuadParams = PAPER_PARAMS,
) -> VariantResult:
    """Simulate one variant from eq. 3.17 and compute the Section IV figures."""
    x0 = np.array(PAPER_INITIAL_STATE, dtype=np.float64)
    n_steps = int(round(duration_s / dt_s))
    opts = variant.options
    started = time.perf_counter()
    traj = simulate(
        x0, params.as_array(), variant.gains.as_array(),
        integrals0=initial_integrals(variant, x0, params), reference=np.zeros(12), dt_s=dt_s,
        n_steps=n_steps, integrator=INTEGRATORS[opts.integrator],
        literal=opts.literal_equations, saturate=opts.rotor_saturation, ground=opts.ground_plane,
    )  # fmt: skip
    wall_s = time.perf_counter() - started
    return VariantResult(variant, traj, wall_s, _metrics(traj, n_steps, dt_s, wall_s))


def _metrics(traj: Trajectory, n_steps: int, dt_s: float, wall_s: float) -> dict[str, Any]:
    t = traj.time_s
    settle_2pct: dict[str, float | None] = {}
    settle_band: dict[str, float | None] = {}
    for ch, name in enumerate(CHANNEL_NAMES):
        y = traj.states[:, CHANNEL_STATE_INDEX[ch]]
        settle_2pct[name] = settling_time_relative(t, y, 0.0, 0.02)
        settle_band[name] = settling_time(t, y, 0.0, FIXED_BAND[ch])
    t_ctrl = t[:-1]
    peak = {u: float(np.abs(traj.commanded[:, i]).max()) for i, u in enumerate(CONTROL_NAMES)}
    peak_applied = {u: float(np.abs(traj.applied[:, i]).max()) for i, u in enumerate(CONTROL_NAMES)}
    chatter = {
        u: total_variation_rate(t_ctrl, traj.commanded[:, i], settle_2pct[CHANNEL_NAMES[i]])
        for i, u in enumerate(CONTROL_NAMES)
    }
    infeasible = ~traj.feasible
    return {
        "settle_2pct_s": settle_2pct,
        "settle_band_s": settle_band,
        "peak_abs": peak,
        "peak_abs_applied": peak_applied,
        "chatter_tv_per_s": chatter,
        "rotor_feasible": bool(not infeasible.any()),
        "rotor_infeasible_s": float(infeasible.sum() * dt_s),
        "min_z_m": float(traj.states[:, 4].min()),
        "sim_s": n_steps * dt_s,
        "steps": n_steps,
        "wall_s": wall_s,
        "steps_per_s": n_steps / wall_s if wall_s > 0 else math.inf,
    }


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "never"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) < 1e4 else f"{value:.3e}"
    return str(value)


def format_table(results: Sequence[VariantResult]) -> str:
    """The Section IV comparison as a plain-text table, ours beside the paper's."""
    names = [r.variant.name for r in results]
    rows: list[tuple[str, list[str], str]] = []
    for key, label, unit in (("settle_2pct_s", "settle 2%", "s"),
                             ("settle_band_s", "settle 0.01", "s")):  # fmt: skip
        for ch in CHANNEL_NAMES:
            reported = REPORTED["settle_s"].get(ch) if key == "settle_2pct_s" else None
            rows.append((f"{label} {ch} [{unit}]", [_fmt(r.metrics[key][ch]) for r in results],
                         _fmt(reported) if reported is not None else ""))  # fmt: skip
    for u in CONTROL_NAMES:
        rep = REPORTED["peak_abs"].get(u)
        paper = _fmt(rep) if rep is not None else ("0..50 N" if u == "U1" else "")
        rows.append((f"peak |{u}| commanded", [_fmt(r.metrics["peak_abs"][u]) for r in results],
                     paper))  # fmt: skip
        # What the rotors produced (after the mixer's saturation; the literal variant runs
        # rotors backwards and so delivers the command).
        rows.append((f"peak |{u}| delivered",
                     [_fmt(r.metrics["peak_abs_applied"][u]) for r in results], ""))  # fmt: skip
    for u in CONTROL_NAMES:
        cells = [_fmt(r.metrics["chatter_tv_per_s"][u]) for r in results]
        rows.append((f"chatter TV/s {u}", cells, ""))
    rows.append(("rotors realisable", [_fmt(r.metrics["rotor_feasible"]) for r in results], ""))
    rows.append(("min z [m]", [_fmt(r.metrics["min_z_m"]) for r in results], ""))
    rows.append(("steps/s", [f"{r.metrics['steps_per_s']:,.0f}" for r in results], ""))
    header = ("metric", names, "paper")
    widths = [max(len(header[0]), *(len(r[0]) for r in rows))]
    for i, name in enumerate(names):
        widths.append(max(len(name), *(len(r[1][i]) for r in rows)))
    widths.append(max(len("paper"), *(len(r[2]) for r in rows)))

    def line(label: str, cells: list[str], paper: str) -> str:
        parts = [label.ljust(widths[0])]
        parts += [c.rjust(w) for c, w in zip(cells, widths[1:-1], strict=True)]
        parts.append(paper.rjust(widths[-1]))
        return "  ".join(parts)

    out = [line(*header), line("-" * widths[0], ["-" * w for w in widths[1:-1]], "-" * widths[-1])]
    out += [line(*row) for row in rows]
    return "\n".join(out)


def to_json(results: Sequence[VariantResult]) -> dict[str, Any]:
    return {
        "variants": {r.variant.name: {"summary": r.variant.summary, **r.metrics} for r in results},
        "reported": REPORTED,
    }


def _parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = ArgumentParser(
        prog="quadlink paper",
        description="Reproduce the paper's Section IV regulation results (eq. 3.17, Table I/II, "
        "Euler at 1 ms).",
    )
    parser.add_argument("--variant", action="append", choices=sorted(VARIANTS),
                        help="run only this variant (repeatable; default: all)")  # fmt: skip
    parser.add_argument("--duration", type=float, default=200.0, metavar="S",
                        help="simulated seconds (default 200, past the paper's 140 s)")  # fmt: skip
    parser.add_argument("--dt", type=float, default=0.001, metavar="S",
                        help="fixed step (default 0.001, the paper's ode1 step)")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print one JSON object instead")
    parser.add_argument("--plots", type=Path, metavar="DIR",
                        help="write PNG figures like the paper's Fig. 4-11 to DIR")  # fmt: skip
    args = parser.parse_args(argv)
    if not (math.isfinite(args.duration) and args.duration > 0):
        parser.error("--duration must be a positive number of seconds")
    if not (math.isfinite(args.dt) and 0 < args.dt <= 0.1):
        parser.error("--dt must be in (0, 0.1] seconds")
    if args.duration / args.dt > 5e7:
        parser.error("--duration/--dt is over 50 million steps; that would not fit in memory")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("quadlink paper", lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    args = _parse_args(argv)
    names = args.variant or list(VARIANTS)
    # Compile once before timing, so wall_s measures the simulation, not numba.
    run_variant(VARIANTS[names[0]], duration_s=0.01, dt_s=args.dt)
    results = [run_variant(VARIANTS[n], duration_s=args.duration, dt_s=args.dt) for n in names]
    if args.plots is not None:
        from studies.paper.plots import write_figures

        try:
            written = write_figures(results, args.plots)
        except OSError as exc:
            print(f"quadlink paper: cannot write plots to {args.plots}: {exc.strerror}",
                  file=sys.stderr)  # fmt: skip
            return 1
        if not args.json:
            print(f"wrote {len(written)} figures to {args.plots}")
    if args.json:
        print(json.dumps(to_json(results), indent=2))
    else:
        print(format_table(results))
        print()
        for r in results:
            print(f"{r.variant.name}: {r.variant.summary}")
    return 0
