#!/usr/bin/env bash
# Set up .venv with the test extras and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
QUADLINK_EXTRAS=test . scripts/venv.sh
python -m pytest "$@"
