"""``quadlink plot FILE.tlog``: altitude, attitude and controls as PNG; every message as CSV.

Curves are drawn against the vehicle's own clock (time_boot_ms / time_usec), so a log of
a lockstep flight, recorded ten times faster than real time, still reads in flight
seconds. The style is ``studies/paper/plots.py``'s.

CSV (``--csv FILE``): one row per message of the log, at full rate, in file order:
``stamp_s`` (the record stamp, s since the epoch), ``vehicle_time_s`` (empty if the
message has none), ``type``, ``sysid``, ``compid``, ``fields`` (the message's fields as
one JSON object, arrays as lists).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadlink.analysis import decimate_min_max
from quadlink.cliutil import ArgumentParser, InputError, run_main
from quadlink.logs.tlogfile import Record, TlogError, read_tlog, vehicle_time_s
from quadlink.plotting import pyplot


@dataclass(slots=True)
class Series:
    """One curve: vehicle time and values, appended as the log is read."""

    t: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)

    def add(self, t: float, y: float) -> None:
        self.t.append(t)
        self.y.append(y)


def _quat_to_euler_deg(q: Sequence[float]) -> tuple[float, float, float]:
    """Roll, pitch, yaw (deg) of an NED/FRD quaternion w, x, y, z (ATTITUDE_TARGET.q)."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


def collect(records: Sequence[Record], system_id: int | None = None) -> dict[str, Series]:
    """The plotted curves of one vehicle (the first heard unless ``system_id``)."""
    out: dict[str, Series] = {}

    def add(name: str, t: float, y: float) -> None:
        out.setdefault(name, Series()).add(t, y)

    for rec in records:
        msg = rec.msg
        if msg.get_srcComponent() != 1:
            continue  # our own GCS heartbeats and requests, if recorded both ways
        if system_id is None:
            system_id = msg.get_srcSystem()
        if msg.get_srcSystem() != system_id:
            continue
        t = vehicle_time_s(msg)
        kind = msg.get_type()
        if t is None:
            continue
        if kind == "LOCAL_POSITION_NED":
            add("altitude_m", t, -msg.z)
            add("north_m", t, msg.x)
            add("east_m", t, msg.y)
        elif kind == "ATTITUDE":
            add("roll_deg", t, math.degrees(msg.roll))
            add("pitch_deg", t, math.degrees(msg.pitch))
            add("yaw_deg", t, math.degrees(msg.yaw))
        elif kind == "ATTITUDE_TARGET":
            roll, pitch, yaw = _quat_to_euler_deg(msg.q)
            add("roll_sp_deg", t, roll)
            add("pitch_sp_deg", t, pitch)
            add("yaw_sp_deg", t, yaw)
            add("thrust_sp", t, msg.thrust)
        elif kind == "SERVO_OUTPUT_RAW":
            for i in range(1, 5):
                add(f"servo{i}_us", t, getattr(msg, f"servo{i}_raw"))
        elif kind == "ACTUATOR_OUTPUT_STATUS" and "servo1_us" not in out:
            for i in range(4):
                add(f"actuator{i + 1}", t, msg.actuator[i])
    return out


#: (file stem, title, [(curve, label, style)], y label)
FIGURES = (
    ("altitude", "Altitude", [("altitude_m", "z (LOCAL_POSITION_NED)", "-")], "z [m]"),
    ("position", "Horizontal position",
     [("north_m", "north", "-"), ("east_m", "east", "-")], "[m]"),
    ("attitude", "Attitude (ATTITUDE) and setpoint (ATTITUDE_TARGET)",
     [("roll_deg", "roll", "-"), ("roll_sp_deg", "roll setpoint", "--"),
      ("pitch_deg", "pitch", "-"), ("pitch_sp_deg", "pitch setpoint", "--"),
      ("yaw_deg", "yaw", "-"), ("yaw_sp_deg", "yaw setpoint", "--")], "[deg]"),
    ("controls", "Rotor outputs and thrust setpoint",
     [("servo1_us", "servo 1", "-"), ("servo2_us", "servo 2", "-"),
      ("servo3_us", "servo 3", "-"), ("servo4_us", "servo 4", "-"),
      ("actuator1", "actuator 1", "-"), ("actuator2", "actuator 2", "-"),
      ("actuator3", "actuator 3", "-"), ("actuator4", "actuator 4", "-")], "PWM [us]"),
)  # fmt: skip


def write_plots(records: Sequence[Record], out_dir: Path) -> list[Path]:
    """One PNG per figure that has data; returns the paths written."""
    plt = pyplot()

    curves = collect(records)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for stem, title, lines, ylabel in FIGURES:
        present = [(c, label, style) for c, label, style in lines if c in curves]
        if not present:
            continue
        extra = stem == "controls" and "thrust_sp" in curves
        fig, axes = plt.subplots(2 if extra else 1, 1, sharex=True, squeeze=False,
                                 figsize=(7.0, 4.4 if extra else 2.8), dpi=110)  # fmt: skip
        ax = axes[0, 0]
        for name, label, style in present:
            s = curves[name]
            ax.plot(*decimate_min_max(np.asarray(s.t), np.asarray(s.y)), style, linewidth=0.8,
                    label=label)  # fmt: skip
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6, loc="upper right", ncol=2)
        ax.set_title(title, loc="left")
        if extra:
            s = curves["thrust_sp"]
            axes[1, 0].plot(*decimate_min_max(np.asarray(s.t), np.asarray(s.y)), linewidth=0.8)
            axes[1, 0].set_ylabel("thrust setpoint [0..1]", fontsize=8)
            axes[1, 0].grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel("vehicle time [s]")
        fig.tight_layout()
        path = out_dir / f"{stem}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written


def _jsonable(value: Any) -> Any:
    if isinstance(value, bytes | bytearray):
        return value.decode("latin-1").rstrip("\x00")
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def write_csv(records: Sequence[Record], path: Path) -> int:
    """Every message, one row each (columns in the module docstring); returns the rows."""
    with path.open("w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["stamp_s", "vehicle_time_s", "type", "sysid", "compid", "fields"])
        for rec in records:
            msg = rec.msg
            t = vehicle_time_s(msg)
            fields = {name: _jsonable(getattr(msg, name)) for name in msg.get_fieldnames()}
            out.writerow([f"{rec.stamp_s:.6f}", "" if t is None else f"{t:.6f}", msg.get_type(),
                          msg.get_srcSystem(), msg.get_srcComponent(),
                          json.dumps(fields, separators=(",", ":"))])  # fmt: skip
    return len(records)


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("quadlink plot", lambda: _main(argv), exit_statuses={TlogError: 2})


def _main(argv: Sequence[str] | None) -> int:
    p = ArgumentParser(prog="quadlink plot", description=(
        "Plot a .tlog (altitude, position, attitude with setpoints, rotor outputs and "
        "thrust setpoint) as PNG files, and optionally export every message to CSV."))  # fmt: skip
    p.add_argument("tlog", type=Path, metavar="FILE.tlog")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder for the PNGs (default: FILE's name without .tlog, beside it)",
    )
    p.add_argument(
        "--csv",
        type=Path,
        default=None,
        metavar="FILE",
        help="also write every message, one row each, to this CSV",
    )
    p.add_argument("--no-png", action="store_true", help="only the CSV")
    args = p.parse_args(argv)
    records = read_tlog(args.tlog)
    if args.csv is not None:
        try:
            rows = write_csv(records, args.csv)
        except OSError as exc:
            raise InputError(f"cannot write {args.csv}: {exc.strerror}") from None
        print(f"{args.csv}: {rows} messages")
    if not args.no_png:
        out = args.out if args.out is not None else args.tlog.with_suffix("")
        try:
            paths = write_plots(records, out)
        except OSError as exc:
            raise InputError(f"cannot write to {out}: {exc.strerror}") from None
        if not paths:
            raise InputError(f"{args.tlog}: no vehicle telemetry to plot")
        for path in paths:
            print(path)
    return 0
