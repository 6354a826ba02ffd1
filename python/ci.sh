#!/usr/bin/env bash
# CI of the Python package: a fresh virtualenv with maturin, numpy, gymnasium and pytest (no
# torch: its tests skip), the qsac CLI (the agreement tests compare against it), the wheel
# built by maturin and installed, then pytest on python/tests. Exits non-zero on any failure
# (pytest's exit 5, "no tests ran", included); pytest's summary line is the last line printed.
#
# Needs: the Rust toolchain, Python 3.9+ with pip and venv, PyPI and crates.io.
# Environment: QSAC_CI_VENV (default /tmp/qsac-ci-venv), PYTHON (default python3).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
venv=${QSAC_CI_VENV:-/tmp/qsac-ci-venv}
python=${PYTHON:-python3}
start=$(date +%s)

echo "python/ci.sh: virtualenv $venv"
"$python" -m venv --clear "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "maturin>=1.9.4,<2" numpy gymnasium pytest

echo "python/ci.sh: the qsac CLI (for the agreement tests)"
cargo build --release --bin qsac

echo "python/ci.sh: the wheel"
wheels="$venv/wheels"
"$venv/bin/maturin" build --release --manifest-path python/Cargo.toml --out "$wheels" \
    --interpreter "$venv/bin/python"
wheel=$(ls "$wheels"/qsac-*.whl)
case "$wheel" in
    *abi3*) ;;
    *) echo "python/ci.sh: $wheel is not an abi3 wheel" >&2; exit 1 ;;
esac
"$venv/bin/python" -m pip install --quiet --force-reinstall --no-deps "$wheel"
"$venv/bin/python" -m pip install --quiet "$wheel"

echo "python/ci.sh: pytest ($(( $(date +%s) - start )) s so far)"
cd python
QSAC_BIN="$root/target/release/qsac" QSAC_REQUIRE_CLI=1 \
    exec "$venv/bin/python" -m pytest tests -q -rs -p no:cacheprovider
