#!/usr/bin/env bash
# Creates .venv-bench (gitignored) with Brian2, Cython and the project (editable), so that
# benchmarks/lif_vs_brian2.py measures Worminator and Brian2 in one process on one machine.
#
#   bash benchmarks/setup_env.sh            # then: .venv-bench/bin/python benchmarks/lif_vs_brian2.py
#
# PYTHON selects the interpreter (default: python3.11, else python3). Brian2's cython and
# cpp_standalone devices need a C++ compiler (g++); the script says so when there is none.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv-bench"
python="${PYTHON:-$(command -v python3.11 || command -v python3)}"
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
# brian2 2.9 supports numpy 2; cython for its cython runtime target; the project's own
# dependencies come with the editable install.
"$venv/bin/python" -m pip install --quiet "brian2>=2.9" "cython>=3" "setuptools>=68"
"$venv/bin/python" -m pip install --quiet -e "$root"
command -v g++ >/dev/null || echo "warning: no g++ on PATH: Brian2's cython and cpp_standalone modes will fail" >&2
"$venv/bin/python" - <<'PY'
import brian2, numpy, numba, worminator
print(f"ok: brian2 {brian2.__version__}, numpy {numpy.__version__}, numba {numba.__version__}, worminator from {worminator.__file__}")
PY
