#!/usr/bin/env bash
# Set up .venv with the test extras and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
QUADLINK_EXTRAS=test . scripts/venv.sh
# MAVProxy for the interoperability test, without its GUI dependencies (opencv, vtk,
# wxPython: about 1 GB); headless it needs only pymavlink and pyserial.
python -m pip install --quiet --disable-pip-version-check --no-deps "MAVProxy==1.8.75"
# Three workers on two cores: most process tests wait on sockets and children, so a third
# keeps both cores busy (docs/testing.md has the timings). "-n 0" runs serially.
python -m pytest -n 3 "$@"
