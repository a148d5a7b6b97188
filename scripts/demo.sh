#!/usr/bin/env bash
# The main job on a fresh machine: set up .venv, then fly the headless demo (SITL +
# HOSMC offboard controller: the paper's regulation, then waypoints), recorded, plotted
# and judged. It prints where the log, plots and summary went.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
quadlink demo --headless "$@"
