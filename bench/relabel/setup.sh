#!/usr/bin/env bash
# Creates the Python environment of the Python side of the relabelling throughput comparison:
# a virtual environment (default bench/relabel/.venv, or the first argument) with the exact
# versions of requirements.txt installed from PyPI.
#
#   bash bench/relabel/setup.sh [VENV_DIR]
#
# Needs python3 3.10 or newer with venv; PYTHON=... picks another interpreter.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="${1:-$here/.venv}"
python="${PYTHON:-python3}"

if ! "$python" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 10) else 1)'; then
    echo "setup.sh: $python is $("$python" --version 2>&1); Python 3.10 or newer is needed" >&2
    exit 1
fi
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --upgrade pip
"$venv/bin/python" -m pip install -r "$here/requirements.txt"
"$venv/bin/python" - <<'PY'
import mcap, numpy, PIL, pyarrow
print(f"mcap {mcap.__version__}, pyarrow {pyarrow.__version__}, pillow {PIL.__version__}, "
      f"numpy {numpy.__version__}")
PY
echo "ready: $venv/bin/python bench/relabel/relabel.py --logs DIR --out bench/relabel/results.json"
