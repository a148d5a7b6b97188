#!/usr/bin/env bash
# The main job on a fresh machine: set up .venv, then run quadlink's main program.
# Until `quadlink demo` exists that is the paper reproduction, with its figures in out/paper.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
quadlink paper --plots out/paper "$@"
