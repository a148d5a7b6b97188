"""Plots of a study: per world, each metric's distribution per controller; one recorded
run per world and controller as time series (true z, tilt, U1, sigma_z)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quadlink.analysis import decimate_min_max
from quadlink.model import PHI, THETA, Z
from quadlink.plotting import pyplot
from studies.robustness.engine import ChunkOutcome
from studies.robustness.summary import METRICS, join_runs

UNITS = {"settle_z_s": "s", "rms_z_m": "m", "rms_attitude_rad": "rad", "peak_thrust_n": "N",
         "chatter_tv_per_s": "1/s", "saturation_fraction": "", "max_tilt_rad": "rad",
         "final_pos_err_m": "m", "max_abs_ez_after_10s_m": "m"}  # fmt: skip


def write_plots(outcomes: Sequence[ChunkOutcome], summary: dict[str, Any], out: Path) -> list[Path]:
    """``distributions_WORLD.png`` and ``timeseries_WORLD.png`` into ``out``; their paths."""
    plt = pyplot()

    joined = join_runs(outcomes)
    records = {(o.world_name, o.controller): o.record for o in outcomes if o.record is not None}
    written = []
    for world, by_ctrl in summary["scenarios"].items():
        controllers = list(by_ctrl)
        fig, axes = plt.subplots(3, 3, figsize=(14, 9), dpi=100)
        for ax, metric in zip(axes.flat, METRICS, strict=False):
            data = []
            for c in controllers:
                v = np.asarray(joined[(world, c)][metric], dtype=np.float64)
                data.append(v[np.isfinite(v)])
            ax.boxplot(data, showfliers=True)
            ax.set_xticks(range(1, len(controllers) + 1), controllers)
            for k, v in enumerate(data, start=1):  # every run as a dot beside its box
                ax.plot(np.full(v.size, k + 0.25), v, ".", ms=3, alpha=0.5)
            ax.set_title(f"{metric} [{UNITS[metric]}]" if UNITS[metric] else metric, fontsize=9)
        fig.suptitle(f"{world}: {summary['runs']} runs per controller (seed {summary['seed']})")
        fig.tight_layout()
        path = out / f"distributions_{world}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
        recorded = [(c, records[(world, c)]) for c in controllers if (world, c) in records]
        if not recorded:
            continue
        fig, axes = plt.subplots(4, 1, figsize=(10, 9), dpi=100, sharex=True)
        for c, rec in recorded:
            t = np.asarray(rec.time_s)
            states = np.asarray(rec.state)
            n = min(t.size, states.shape[0])
            axes[0].plot(*decimate_min_max(t[:n], states[:n, Z]), lw=0.8, label=c)
            tilt = np.degrees(np.hypot(states[:n, PHI], states[:n, THETA]))
            axes[1].plot(*decimate_min_max(t[:n], tilt), lw=0.8, label=c)
            u = np.asarray(rec.controls)
            axes[2].plot(*decimate_min_max(t[: u.shape[0]], u[:, 0]), lw=0.6, label=c)
            aux = np.asarray(rec.aux)
            axes[3].plot(*decimate_min_max(t[: aux.shape[0]], aux[:, 0]), lw=0.6, label=c)
        labels = ("true z [m]", "true tilt [deg]", "U1 [N]", "aux z: sigma_z (HOSMC) / e_z (PID)")
        for ax, label in zip(axes, labels, strict=True):
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("t [s]")
        fig.suptitle(f"{world}: run 0 (the same seed for every controller)")
        fig.tight_layout()
        path = out / f"timeseries_{world}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written
