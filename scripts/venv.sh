# Sourced by demo.sh and test.sh: create .venv once, install quadlink into it, activate it.
# PYTHON picks the interpreter (default python3, which must be 3.11 or newer).
PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
        || { echo "quadlink needs Python 3.11 or newer; set PYTHON=python3.11" >&2; exit 1; }
    "$PYTHON" -m venv .venv
fi
. .venv/bin/activate
extras="${QUADLINK_EXTRAS:+[$QUADLINK_EXTRAS]}"
python -m pip install --quiet --disable-pip-version-check -e ".${extras}"
