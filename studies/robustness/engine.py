"""Execution of a study: runs split into chunks, each chunk one ``simulate_world_runs`` call.

The same ``Chunk`` objects go to every engine: ``run_local`` calls ``run_chunk`` on them
in this process, ``run_dask`` hands them to a Dask distributed client with
``client.map`` (a ``LocalCluster`` of worker processes for ``--workers N``, or an
existing scheduler for ``--cluster``). Results are put back in run order before they
are aggregated, so the outcome does not depend on the engine or the chunking.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadlink.model import Z
from studies.robustness.seeds import run_seeds

#: The module that names and parses worlds (the world engineer's contract:
#: ``WORLD_NAMES``, ``WorldError``, ``world_from_arg``) and the one with their loop
#: (``simulate_world_runs``; separate because it pulls in the controllers).
WORLD_MODULE = "sitl.world"
LOOP_MODULE = "sitl.world_runs"

#: Per-run arrays the study reads from ``simulate_world_runs`` (contract §2).
RUN_FIELDS = (
    "settle_z_s", "rms_z_m", "rms_attitude_rad", "peak_thrust_n", "chatter_tv_per_s",
    "saturation_fraction", "max_tilt_rad", "final_pos_err_m", "ground_contact", "finite",
)  # fmt: skip
#: max |z - z_ref| from t = ``LATE_FROM_S`` on: the success rule's late window
#: (``summary.success``); read from the loop when it reports it, else measured here.
LATE_Z_FIELD = "max_abs_ez_after_10s_m"
LATE_FROM_S = 10.0

ProgressFn = Callable[[int, int], None]
"""Called with (runs done, runs in total) after each chunk."""


@dataclass(frozen=True, slots=True)
class Chunk:
    """One unit of work: consecutive runs of one world with one controller."""

    world: Any
    """The world object of ``module`` (picklable frozen dataclass)."""
    world_name: str
    controller: str
    start: int
    """Index of the first run in this chunk (of the world's runs 0 .. N - 1)."""
    seeds: np.ndarray
    duration_s: float
    dt_s: float
    mc_params: bool
    record_run: int | None
    """Index into ``seeds`` whose trajectory to keep, or None."""
    module: str = LOOP_MODULE
    """The module whose ``simulate_world_runs`` runs this chunk."""


@dataclass(frozen=True, slots=True)
class ChunkOutcome:
    world_name: str
    controller: str
    start: int
    arrays: dict[str, np.ndarray]
    record: Any
    """The recorded trajectory of ``record_run`` (None when none was asked for)."""


def run_chunk(chunk: Chunk) -> ChunkOutcome:
    """Simulate one chunk (this runs on a Dask worker or in-process alike).

    One ``simulate_world_runs`` call for the chunk's seeds when the loop reports the
    success rule's late window (``LATE_Z_FIELD``). A loop that does not is called once
    per seed with that run recorded, and the window is read off the true z: the same
    per-run numbers (each run depends on its own seed only), at about twice the cost.
    """
    loop = importlib.import_module(chunk.module)
    kwargs = {"duration_s": chunk.duration_s, "dt_s": chunk.dt_s, "mc_params": chunk.mc_params}
    if reports_late_window(loop):
        result = loop.simulate_world_runs(chunk.world, chunk.controller, chunk.seeds,
                                          record_run=chunk.record_run, **kwargs)  # fmt: skip
        arrays = {f: np.asarray(getattr(result, f)).copy() for f in (*RUN_FIELDS, LATE_Z_FIELD)}
        record = result.trajectory if chunk.record_run is not None else None
        return ChunkOutcome(chunk.world_name, chunk.controller, chunk.start, arrays, record)
    parts = [loop.simulate_world_runs(chunk.world, chunk.controller, chunk.seeds[i:i + 1],
                                      record_run=0, **kwargs)
             for i in range(len(chunk.seeds))]  # fmt: skip
    arrays = {f: np.concatenate([np.asarray(getattr(r, f)) for r in parts]) for f in RUN_FIELDS}
    arrays[LATE_Z_FIELD] = np.array([late_z_error(r.trajectory, loop.HOLD_Z_M) for r in parts])
    record = parts[chunk.record_run].trajectory if chunk.record_run is not None else None
    return ChunkOutcome(chunk.world_name, chunk.controller, chunk.start, arrays, record)


def reports_late_window(loop: Any) -> bool:
    """Whether the loop module's ``WorldRunResult`` carries ``LATE_Z_FIELD``."""
    result_type = getattr(loop, "WorldRunResult", None)
    return result_type is not None and LATE_Z_FIELD in {
        f.name for f in dataclasses.fields(result_type)}


def late_z_error(trajectory: Any, hold_z_m: float, from_s: float = LATE_FROM_S) -> float:
    """max |z - hold| over t >= ``from_s`` of a recorded run (NaN: no such sample, or the
    run stopped on a non-finite state before the end)."""
    late = np.asarray(trajectory.time_s) >= from_s
    z = np.asarray(trajectory.state)[late, Z]
    if z.size == 0 or not np.all(np.isfinite(z)):
        return math.nan
    return float(np.abs(z - hold_z_m).max())


def make_chunks(
    worlds: Sequence[tuple[str, Any]], controllers: Sequence[str], runs: int, seed: int, *,
    chunk_runs: int, duration_s: float, dt_s: float, mc_params: bool, record: bool,
    module: str = LOOP_MODULE,
) -> list[Chunk]:  # fmt: skip
    """Every (world, controller) cut into chunks of at most ``chunk_runs`` runs.

    Seeds come from (seed, world name, run index) only: the controllers of a world get
    the same seeds, and a different ``chunk_runs`` gives the same runs. With ``record``
    the first run of each (world, controller) keeps its trajectory.
    """
    chunks = []
    for name, world in worlds:
        for controller in controllers:
            for start in range(0, runs, chunk_runs):
                count = min(chunk_runs, runs - start)
                chunks.append(Chunk(
                    world, name, controller, start, run_seeds(seed, name, start, count),
                    duration_s, dt_s, mc_params, 0 if (record and start == 0) else None,
                    module,
                ))  # fmt: skip
    return chunks


def run_local(chunks: Sequence[Chunk], progress: ProgressFn | None = None) -> list[ChunkOutcome]:
    """Run every chunk in this process, one after the other (numba spreads each over cores)."""
    total = sum(len(c.seeds) for c in chunks)
    done = 0
    outcomes = []
    for chunk in chunks:
        outcomes.append(run_chunk(chunk))
        done += len(chunk.seeds)
        if progress is not None:
            progress(done, total)
    return outcomes


def run_dask(client: Any, chunks: Sequence[Chunk], progress: ProgressFn | None = None
             ) -> list[ChunkOutcome]:  # fmt: skip
    """Map the chunks onto a Dask distributed ``client``; gather in submission order."""
    from distributed import as_completed

    futures = client.map(run_chunk, list(chunks), pure=False)
    sizes = {f.key: len(c.seeds) for f, c in zip(futures, chunks, strict=True)}
    total = sum(sizes.values())
    done = 0
    for future in as_completed(futures, loop=client.loop):
        done += sizes[future.key]
        if progress is not None:
            progress(done, total)
    return list(client.gather(futures))


class ClusterError(Exception):
    """No cluster to run on (unreachable address, bad address): one line for the user."""


#: Seconds to wait for a scheduler to answer before giving up on ``--cluster``.
CONNECT_TIMEOUT_S = 5.0


def connect(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> Any:
    """A client of the scheduler at ``address`` (tcp://HOST:PORT), or ``ClusterError``."""
    if not address.startswith("tcp://") or ":" not in address[len("tcp://"):]:
        raise ClusterError(f"--cluster wants tcp://HOST:PORT, got {address!r}")
    from distributed import Client

    try:
        return Client(address, timeout=f"{timeout_s}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ClusterError(f"cannot reach the Dask scheduler at {address}: {reason}") from None


def local_cluster(workers: int) -> Iterator[Any]:
    """A loopback ``LocalCluster`` of ``workers`` single-threaded processes and its client;
    a generator so ``contextlib.contextmanager`` closes both whatever happens."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=None,
    )  # fmt: skip
    client = Client(cluster, set_as_default=False)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
