#!/usr/bin/env bash
# The project's two commands (see README.md):
#   bash run.sh study   - set up, then reproduce the paper's study into results/ (report.md)
#   bash run.sh test    - set up, then run the whole test suite
# Set-up is automatic: a virtual environment in .venv with the project and everything it
# needs, re-installed whenever pyproject.toml changes.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
VENV=.venv
stamp="$VENV/.installed-$(sha256sum pyproject.toml | cut -c1-16)"
if [ ! -f "$stamp" ]; then
    rm -rf "$VENV"
    "$PY" -m venv "$VENV"
    "$VENV/bin/python" -m pip install --quiet --upgrade pip
    "$VENV/bin/python" -m pip install --quiet -e ".[test]"
    touch "$stamp"
fi
export OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1}
case "${1:-}" in
    study)
        shift
        exec "$VENV/bin/building-sway" reproduce --out "${OUT:-results}" "$@"
        ;;
    test)
        shift
        # on every core (pytest-xdist); give -n 0 after "test" for one process
        exec "$VENV/bin/python" -m pytest -q -n auto "$@"
        ;;
    *)
        echo "usage: bash run.sh study|test [extra arguments]" >&2
        exit 2
        ;;
esac
