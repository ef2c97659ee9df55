#!/usr/bin/env bash
# Build and test the Python package as a user would install it: a fresh virtual
# environment, `pip install ./python` (maturin compiles the extension in release mode),
# then pytest against the CLI built from the same tree, and with nibabel and pandas
# (tests/python/test_interop.py), which it installs from PyPI alongside numpy.
#
#   tests/python/run.sh            # venv in target/python-venv
#   TANGLEKIT_VENV=/tmp/v tests/python/run.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
venv="${TANGLEKIT_VENV:-$root/target/python-venv}"
python="${PYTHON:-python3}"

echo "== virtual environment $venv"
"$python" -m venv --clear "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet numpy pytest nibabel pandas

echo "== pip install ./python"
start=$(date +%s)
"$venv/bin/python" -m pip install ./python
echo "== pip install took $(( $(date +%s) - start )) s"

# The CLI the tests compare with; built after pip so that only one build runs at a time.
echo "== cargo build --release --locked --bin tanglekit"
cargo build --release --locked --bin tanglekit
export TANGLEKIT_BIN="${TANGLEKIT_BIN:-$root/target/release/tanglekit}"

echo "== pytest tests/python"
"$venv/bin/python" -m pytest -v -rs tests/python "$@"
