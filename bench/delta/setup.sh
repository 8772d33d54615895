#!/usr/bin/env bash
# Creates the Python environment of the Delta pool's readers and Spark driver: a virtual
# environment (default bench/delta/.venv, or the first argument) with the exact versions of
# requirements.txt installed from PyPI. PySpark needs a Java runtime (17 or newer) on PATH.
#
#   bash bench/delta/setup.sh [VENV_DIR]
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
import deltalake, polars, pyarrow, pyspark
print(f"deltalake {deltalake.__version__}, polars {polars.__version__}, "
      f"pyarrow {pyarrow.__version__}, pyspark {pyspark.__version__}")
PY
command -v java >/dev/null || echo "setup.sh: no java on PATH: PySpark will not start" >&2
echo "ready: bash bench/delta/run.sh  (VENV=$venv)"
