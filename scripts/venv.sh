# Sourced by demo.sh and test.sh: create .venv once, install quadlink into it, activate it.
# PYTHON picks the interpreter (default python3, which must be 3.11 or newer).
PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
        || { echo "quadlink needs Python 3.11 or newer; set PYTHON=python3.11" >&2; exit 1; }
    "$PYTHON" -m venv .venv
    # The pip that Python 3.11 bundles (23.2) spends most of the install judging the
    # index's ~63 600 files against the platform's tags (20 of 50 profiled seconds,
    # against 3 for pip 26.3): the whole install below took 23.8 s with it, 15.5 s after
    # this 1.3 s upgrade (2026-12-17, same hour). Once, when the venv is made.
    .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-compile \
        --upgrade "pip>=25"
    # The kernels' own dependencies first (the project's pins), then compile the kernels
    # (quadlink/apps/precompile.py) on the core pip leaves idle while it installs the rest:
    # a fresh machine's first test run or demo otherwise pays it inside the run. If
    # precompile fails or is cut short, nothing is lost: a kernel it did not compile
    # compiles on first use.
    .venv/bin/python -m pip install --quiet --disable-pip-version-check \
        ${QUADLINK_NO_COMPILE:+--no-compile} $(.venv/bin/python -c 'import tomllib
deps = tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"]
print(" ".join(d for d in deps if d.startswith(("numpy", "numba", "pymavlink"))))')
    .venv/bin/python -m quadlink.apps.precompile > .venv/precompile.log 2>&1 &
    # It dies with the script that sourced this (die_with_parent); the trap stops it
    # when that script ends first.
    trap "kill $! 2>/dev/null || true" EXIT
fi
. .venv/bin/activate
extras="${QUADLINK_EXTRAS:+[$QUADLINK_EXTRAS]}"
# QUADLINK_NO_COMPILE=1: leave the bytecode to the first import of each module instead of
# pip compiling every file of every package (51 500 files against the 1 800 the suite
# imports: 37 s against 20 s for this install on 2026-12-17); only where bytecode may be
# written (scripts/test.sh unsets PYTHONDONTWRITEBYTECODE).
python -m pip install --quiet --disable-pip-version-check \
    ${QUADLINK_NO_COMPILE:+--no-compile} -e ".${extras}"
