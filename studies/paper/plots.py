"""PNG figures in the layout of the paper's Fig. 4-11 (responses, then control signals).

Kept apart from ``studies.paper.paper`` so matplotlib is imported only when figures are asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

from quadlink.analysis import decimate_min_max
from quadlink.plotting import pyplot
from sitl.plant.closed_loop import Trajectory


class _Named(Protocol):
    @property
    def name(self) -> str: ...


class PlottedRun(Protocol):
    """What a figure needs of one run (``studies.paper.paper.VariantResult`` is one): its
    reading's name and its trajectory. A protocol, so this module needs not import the
    one that calls it."""

    @property
    def variant(self) -> _Named: ...

    @property
    def trajectory(self) -> Trajectory: ...


#: (file stem, title, what to plot, y label, time window in s or None for the whole run)
FIGURES = (
    ("fig04_altitude", "Fig. 4  Altitude regulation", ("state", 4), "z [m]", None),
    ("fig05_phi", "Fig. 5  Pitch (phi) regulation", ("state", 6), "phi [rad]", 10.0),
    ("fig06_theta", "Fig. 6  Roll (theta) regulation", ("state", 8), "theta [rad]", 10.0),
    ("fig07_psi", "Fig. 7  Yaw (psi) regulation", ("state", 10), "psi [rad]", 10.0),
    ("fig08_u1", "Fig. 8  Altitude control signal U1", ("control", 0), "U1 [N]", None),
    ("fig09_u2", "Fig. 9  Pitch control signal U2", ("control", 1), "U2 [N m]", 10.0),
    ("fig10_u3", "Fig. 10  Roll control signal U3", ("control", 2), "U3 [N m]", 10.0),
    ("fig11_u4", "Fig. 11  Yaw control signal U4", ("control", 3), "U4 [N m]", 10.0),
)


def write_figures(results: Sequence[PlottedRun], out_dir: Path) -> list[Path]:
    """Write one PNG per paper figure, every variant overlaid; returns the paths."""
    plt = pyplot()

    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for stem, title, (kind, index), ylabel, window in FIGURES:
        # One panel per variant, stacked on a shared time axis: chattering bands of one
        # reading would hide the others' curves if overlaid.
        fig, axes = plt.subplots(len(results), 1, sharex=True, squeeze=False,
                                 figsize=(7.0, 1.2 + 1.6 * len(results)), dpi=110)  # fmt: skip
        for ax, r in zip(axes[:, 0], results, strict=True):
            traj = r.trajectory
            if kind == "state":
                t, y = traj.time_s, traj.states[:, index]
            else:
                t, y = traj.time_s[:-1], traj.commanded[:, index]
            if window is not None:
                keep = t <= window
                t, y = t[keep], y[keep]
            ax.plot(*decimate_min_max(t, y), linewidth=0.8)
            ax.set_ylabel(ylabel, fontsize=8)
            ax.set_title(r.variant.name, fontsize=8, loc="right")
            ax.grid(True, alpha=0.3)
        axes[0, 0].set_title(title, loc="left")
        axes[-1, 0].set_xlabel("time [s]")
        fig.tight_layout()
        path = out_dir / f"{stem}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written
