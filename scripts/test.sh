#!/usr/bin/env bash
# Set up .venv with the test extras and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
# Let Python cache the bytecode of what it compiles (in __pycache__, git-ignored), even
# where PYTHONDONTWRITEBYTECODE is set (Debian's and Docker's Python images set it): the
# suite starts about 300 SITL, offboard and tool processes, and each one compiling the
# project's sources afresh cost 0.3 CPU-s (1.05 against 0.72 s to import the SITL and the
# offboard program, measured 2026-12-17), a tenth of the suite's CPU. So the install can
# leave the bytecode to the first import too (QUADLINK_NO_COMPILE, scripts/venv.sh).
unset PYTHONDONTWRITEBYTECODE
QUADLINK_EXTRAS=test QUADLINK_NO_COMPILE=1 . scripts/venv.sh
# MAVProxy for the interoperability test, without its GUI dependencies (opencv, vtk,
# wxPython: about 1 GB); headless it needs only pymavlink and pyserial.
python -m pip install --quiet --disable-pip-version-check --no-compile --no-deps \
    "MAVProxy==1.8.75"
# The browser test of `quadlink gcs --serve` needs Debian's chromium; this script never
# installs system packages, so without it that test is skipped, and said so here (under
# CI=true a missing Chromium fails the run instead: .ci/run installs it).
if ! command -v chromium >/dev/null 2>&1 && ! command -v chromium-browser >/dev/null 2>&1; then
    echo "scripts/test.sh: Chromium not found: NOT running tests/processes/test_gcs_serve.py" \
         "(the GCS in a browser); install it with: sudo apt-get install chromium" >&2
fi
# Four workers on two cores: most process tests wait on sockets, children and READY
# lines, so with three the cores still idled an eighth of the run (docs/testing.md has the
# timings). "--dist loadgroup" keeps the tests paced by the wall clock (xdist_group
# "wall-clock") on one worker, in turn. "-n 0" runs serially.
python -m pytest -n 4 --dist loadgroup "$@"
