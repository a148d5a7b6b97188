"""``quadlink robustness``: Monte Carlo of the hover-hold task over worlds x controllers.

Each run starts from the paper's eq. 3.17 state and holds hover at 6 m in one world
(wind, turbulence, noise, lag, faults, mismatch) with one controller; every controller
flies the same seeds. The runs go in chunks to the in-process engine (default), a
local Dask cluster (``--workers N``) or an existing one (``--cluster tcp://HOST:PORT``);
the summary is the same whichever runs them.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from quadlink.cliutil import ArgumentParser, UsageError
from studies.robustness import engine
from studies.robustness.summary import format_table, summarise

PROG = "quadlink robustness"
DEFAULT_RUNS = 100
"""Reference §5.3: >= 100 runs for medians and success rates (500-1000 for P95 claims)."""
QUICK_RUNS = 8
QUICK_DURATION_S = 15.0
"""Long enough for the success rule's 'after 10 s' window."""
DEFAULT_DURATION_S = 30.0
DEFAULT_CHUNK_RUNS = 25


class ProgressBar:
    """Runs done / total on stderr: redrawn in place on a terminal, a line per tenth else."""

    def __init__(self, stream: TextIO, enabled: bool) -> None:
        self.stream = stream
        self.enabled = enabled
        self.tty = stream.isatty()
        self.started = time.perf_counter()
        self._last_tenth = -1

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        fraction = done / total if total else 1.0
        elapsed = time.perf_counter() - self.started
        bar = "#" * int(30 * fraction)
        text = f"[{bar:<30}] {done}/{total} runs  {elapsed:6.1f} s"
        if self.tty:
            self.stream.write("\r" + text + ("\n" if done >= total else ""))
        elif int(10 * fraction) > self._last_tenth:
            self._last_tenth = int(10 * fraction)
            self.stream.write(text + "\n")
        self.stream.flush()


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[1].strip())
    p.add_argument("--runs", type=int, default=None,
                   help=f"runs per world (default {DEFAULT_RUNS})")
    p.add_argument("--worlds", default=None, metavar="A,B,...",
                   help="world names or TOML files (default: the whole standard suite)")
    p.add_argument("--controllers", default="hosmc,pid", metavar="A,B",
                   help="controllers to compare (default hosmc,pid)")
    p.add_argument("--seed", type=int, default=1,
                   help="the study's seed; each run's comes from it, the world and its index")
    p.add_argument("--quick", action="store_true",
                   help=f"{QUICK_RUNS} runs of {QUICK_DURATION_S:g} s unless --runs/--duration")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help=f"simulated seconds per run (default {DEFAULT_DURATION_S:g})")
    p.add_argument("--dt", type=float, default=0.001, metavar="S", help="time step (1 ms)")
    p.add_argument("--mc-params", action="store_true",
                   help="draw mass, inertia, k_eta, drag and motor tau per run (reference §5.1)")
    p.add_argument("--chunk-runs", type=int, default=DEFAULT_CHUNK_RUNS, metavar="K",
                   help="runs per task sent to an engine (does not change the results)")
    engines = p.add_mutually_exclusive_group()
    engines.add_argument("--workers", type=int, default=None, metavar="N",
                         help="run on a local Dask cluster of N worker processes")
    engines.add_argument("--cluster", default=None, metavar="tcp://HOST:PORT",
                         help="run on an existing Dask scheduler")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write plots (distributions, one time series per world) and summary.json")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: on when stderr is a terminal)")
    p.add_argument("--chatter", action="store_true",
                   help="the chattering study instead: sign law vs boundary layer, lag off/on, "
                   "|sigma| against tau^2 and mu^2")
    return p


def _names(text: str, what: str) -> list[str]:
    names = [n.strip() for n in text.split(",")]
    if not names or any(not n for n in names):
        raise UsageError(f"--{what} wants a comma-separated list of names, got {text!r}")
    if len(set(names)) != len(names):
        raise UsageError(f"--{what} names a {what[:-1]} twice: {text!r}")
    return names


def _controller_names() -> tuple[str, ...]:
    from quadlink.control.select import CONTROLLER_NAMES

    return tuple(CONTROLLER_NAMES)  # dict keys, in the owner's order


def _resolve(args: Any) -> dict[str, Any]:
    """Validate everything before any run starts; ``UsageError`` on the first problem."""
    runs = args.runs if args.runs is not None else (QUICK_RUNS if args.quick else DEFAULT_RUNS)
    duration = (args.duration if args.duration is not None
                else QUICK_DURATION_S if args.quick else DEFAULT_DURATION_S)  # fmt: skip
    if not 1 <= runs <= 1_000_000:
        raise UsageError(f"--runs must be between 1 and 1000000, got {runs}")
    if not (math.isfinite(duration) and engine.LATE_FROM_S < duration <= 3600.0):
        raise UsageError(f"--duration must be in ({engine.LATE_FROM_S:g}, 3600] seconds (success "
                         f"is judged from t = {engine.LATE_FROM_S:g} s on), got {duration}")
    if not (math.isfinite(args.dt) and 1e-5 <= args.dt <= 0.02):
        raise UsageError(f"--dt must be in [1e-5, 0.02] seconds, got {args.dt}")
    if round(duration / args.dt) < 1:
        raise UsageError("--duration is shorter than one --dt step")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out} exists and is not a directory")
    if not 0 <= args.seed < 2**128:
        raise UsageError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.chunk_runs < 1:
        raise UsageError(f"--chunk-runs must be >= 1, got {args.chunk_runs}")
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise UsageError(f"--workers must be between 1 and 256, got {args.workers}")
    try:
        world_mod = importlib.import_module(engine.WORLD_MODULE)  # light: descriptions only
        loop_found = importlib.util.find_spec(engine.LOOP_MODULE) is not None  # not compiled yet
    except ImportError as exc:
        raise UsageError(f"the world model is not available ({exc})") from None
    if not loop_found:
        raise UsageError(f"the world model is not available (no {engine.LOOP_MODULE})")
    names = (_names(args.worlds, "worlds") if args.worlds is not None
             else list(world_mod.WORLD_NAMES))  # fmt: skip
    worlds = []
    for text in names:
        try:
            world = world_mod.world_from_arg(text)
        except world_mod.WorldError as exc:
            raise UsageError(str(exc).splitlines()[0]) from None
        worlds.append((str(world.name), world))
    seen = [n for n, _ in worlds]
    if len(set(seen)) != len(seen):
        raise UsageError(f"two of --worlds have the same name: {', '.join(seen)}")
    controllers = _names(args.controllers, "controllers")
    known = _controller_names()
    for c in controllers:
        if c not in known:
            raise UsageError(f"unknown controller {c!r}; choose from {', '.join(known)}")
    return {"runs": runs, "duration_s": duration, "worlds": worlds, "controllers": controllers}


@contextlib.contextmanager
def _engine(args: Any):  # noqa: ANN202 - yields (name, client or None)
    if args.cluster is not None:
        client = engine.connect(args.cluster)
        try:
            yield "dask", client
        finally:
            client.close()
    elif args.workers is not None:
        with contextlib.contextmanager(engine.local_cluster)(args.workers) as client:
            yield "dask", client
    else:
        yield "local", None


def run_study(args: Any, resolved: dict[str, Any], progress: Any) -> tuple[dict[str, Any], list]:
    chunks = engine.make_chunks(
        resolved["worlds"], resolved["controllers"], resolved["runs"], args.seed,
        chunk_runs=args.chunk_runs, duration_s=resolved["duration_s"], dt_s=args.dt,
        mc_params=args.mc_params, record=args.out is not None,
    )  # fmt: skip
    with _engine(args) as (name, client):
        if client is None:
            outcomes = engine.run_local(chunks, progress)
        else:
            outcomes = engine.run_dask(client, chunks, progress)
    summary = summarise(
        outcomes, seed=args.seed, engine=name, runs=resolved["runs"],
        worlds=[n for n, _ in resolved["worlds"]], controllers=resolved["controllers"],
        duration_s=resolved["duration_s"],
    )  # fmt: skip
    return summary, outcomes


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
        if args.chatter:
            from studies.robustness.chatter import main_chatter

            return main_chatter(args)
        resolved = _resolve(args)
        progress = ProgressBar(sys.stderr, sys.stderr.isatty() if args.progress is None
                               else args.progress)  # fmt: skip
        summary, outcomes = run_study(args, resolved, progress)
    except (UsageError, engine.ClusterError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    if args.out is not None:
        from studies.robustness.plots import write_plots

        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        write_plots(outcomes, summary, args.out)
    print(json.dumps(summary, indent=2) if args.json else format_table(summary))
    return 0
