#!/usr/bin/env bash
# Set up .venv with the test extras and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
QUADLINK_EXTRAS=test . scripts/venv.sh
# MAVProxy for the interoperability test, without its GUI dependencies (opencv, vtk,
# wxPython: about 1 GB); headless it needs only pymavlink and pyserial.
python -m pip install --quiet --disable-pip-version-check --no-deps "MAVProxy==1.8.75"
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
