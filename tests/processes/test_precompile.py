"""``quadlink precompile`` (quadlink/apps/precompile.py) leaves the costly kernels loaded:
the ones a fresh machine's first test run and demo would otherwise compile inside the run
(scripts/venv.sh starts it while pip installs the rest). Checked in a process of its own,
where no other test has loaded a kernel."""

from __future__ import annotations

import json
import subprocess
import sys

from sitl_harness import REPO

CHECK = """
import json
from quadlink.apps.precompile import precompile
from quadlink.jit import is_loaded
from quadlink.offboard.controller import hosmc_setpoint_kernel
from sitl.autopilot.loops import hold_steps_kernel, track_steps_kernel
from sitl.autopilot.world_vehicle import world_hold_steps_kernel
from sitl.plant.batch import _batch_kernel
from sitl.plant.closed_loop import _simulate
from sitl.plant.dynamics import step
from sitl.world.plant import world_plant_step
from sitl.world.sensors import world_measure
from sitl.world_runs import _runs_kernel

kernels = {
    "robustness world loop": _runs_kernel, "world Hold": world_hold_steps_kernel,
    "world plant step": world_plant_step, "world sensors": world_measure,
    "calm plant step": step, "calm Hold": hold_steps_kernel,
    "OFFBOARD attitude tracking": track_steps_kernel, "offboard HOSMC": hosmc_setpoint_kernel,
    "paper closed loop": _simulate, "batch": _batch_kernel,
}
before = [name for name, k in kernels.items() if is_loaded(k)]
lines = []
precompile(lines.append)
after = [name for name, k in kernels.items() if not is_loaded(k)]
print(json.dumps({"before": before, "steps": lines, "not_loaded": after}))
"""


def test_precompile_loads_the_kernels_the_programs_compile_first() -> None:
    proc = subprocess.run([sys.executable, "-c", CHECK], cwd=REPO, capture_output=True,
                          text=True, timeout=240)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout.splitlines()[-1])
    assert report["before"] == []  # importing loads nothing: precompile's calls do
    steps = [line.split(" ")[1] for line in report["steps"]]
    assert steps == ["vehicles", "paper", "offboard", "world"]
    assert report["not_loaded"] == []
