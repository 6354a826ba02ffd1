#!/usr/bin/env bash
# CI of the Python package: a fresh virtualenv with maturin, numpy, gymnasium, pytest, torch,
# stable-baselines3 and tensorboard, the qsac CLI (the agreement tests compare against it), the
# wheel built by maturin and installed, then pytest on python/tests with every test run: a skip
# is a failure here (QSAC_ALLOW_SKIPS=1 allows them). Exits non-zero on any failure (pytest's
# exit 5, "no tests ran", included); pytest's summary line is the last line printed.
#
# torch comes from the CPU-only wheel index when it answers (a 200 MB wheel) and from PyPI
# otherwise (about 5 GB with its CUDA wheels, which torch loads but never uses here). The
# wheels go to a wheelhouse that outlives the venv (QSAC_CI_WHEELS, default
# ~/.cache/qsac-ci-wheels): the first run on a machine downloads them, later runs install from
# it without the network. pip's own HTTP cache is not enough here: the registry's responses
# are not cached by pip (`pip cache info` stays at 0 files).
#
# Needs: the Rust toolchain, Python 3.9+ with pip and venv, PyPI and crates.io.
# Environment: QSAC_CI_VENV (default /tmp/qsac-ci-venv), PYTHON (default python3),
# QSAC_CI_WHEELS (the wheelhouse), QSAC_CI_NO_TORCH=1 (skip torch, SB3 and tensorboard, and
# allow their tests to skip).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
venv=${QSAC_CI_VENV:-/tmp/qsac-ci-venv}
python=${PYTHON:-python3}
start=$(date +%s)
stamp() { echo "python/ci.sh: $1 ($(( $(date +%s) - start )) s so far)"; }

stamp "virtualenv $venv"
"$python" -m venv --clear "$venv"
pip=("$venv/bin/python" -m pip)
"${pip[@]}" install --quiet --upgrade pip
"${pip[@]}" install --quiet "maturin>=1.9.4,<2" numpy gymnasium pytest

if [ "${QSAC_CI_NO_TORCH:-0}" = 1 ]; then
    stamp "no torch (QSAC_CI_NO_TORCH=1): its tests may skip"
    QSAC_ALLOW_SKIPS=1
else
    wheelhouse=${QSAC_CI_WHEELS:-$HOME/.cache/qsac-ci-wheels}
    extras=(torch "stable-baselines3>=2.3" tensorboard)
    mkdir -p "$wheelhouse"
    stamp "torch, stable-baselines3, tensorboard from the wheelhouse $wheelhouse"
    if ! "${pip[@]}" install --quiet --no-index --find-links "$wheelhouse" "${extras[@]}" 2>/dev/null; then
        stamp "the wheelhouse lacks them: downloading (once per machine)"
        # The CPU index first, with no retries: where it cannot be reached pip fails at once.
        if "${pip[@]}" download --quiet --retries 0 --timeout 15 -d "$wheelhouse" torch \
            --index-url https://download.pytorch.org/whl/cpu 2>/dev/null; then
            "${pip[@]}" download --quiet -d "$wheelhouse" --find-links "$wheelhouse" "${extras[@]}"
        else
            echo "python/ci.sh: the CPU wheel index did not answer; torch from the default index"
            "${pip[@]}" download --quiet -d "$wheelhouse" "${extras[@]}"
        fi
        "${pip[@]}" install --quiet --no-index --find-links "$wheelhouse" "${extras[@]}"
    fi
    "$venv/bin/python" -c 'import torch, stable_baselines3, tensorboard; print("python/ci.sh: torch", torch.__version__, "stable-baselines3", stable_baselines3.__version__, "tensorboard", tensorboard.__version__)'
fi

stamp "the qsac CLI (for the agreement tests)"
# --workspace: the features of the workspace build that .ci/run has just made (building the
# one package would unify them otherwise and rebuild every dependency).
cargo build --workspace --release --bin qsac

stamp "the wheel"
wheels="$venv/wheels"
"$venv/bin/maturin" build --release --manifest-path python/Cargo.toml --out "$wheels" \
    --interpreter "$venv/bin/python"
wheel=$(ls "$wheels"/qsac-*.whl)
case "$wheel" in
    *abi3*) ;;
    *) echo "python/ci.sh: $wheel is not an abi3 wheel" >&2; exit 1 ;;
esac
"${pip[@]}" install --quiet --force-reinstall --no-deps "$wheel"
"${pip[@]}" install --quiet "$wheel"

stamp "pytest"
cd python
set +e
QSAC_BIN="$root/target/release/qsac" QSAC_REQUIRE_CLI=1 \
    "$venv/bin/python" -m pytest tests -q -rs -p no:cacheprovider | tee "$venv/pytest.log"
status=${PIPESTATUS[0]}
set -e
stamp "pytest exited $status"
if [ "$status" = 0 ] && [ "${QSAC_ALLOW_SKIPS:-0}" != 1 ] && grep -qE '[0-9]+ skipped' "$venv/pytest.log"; then
    echo "python/ci.sh: tests were skipped (see the SKIPPED lines above); every test must run here" >&2
    status=1
fi
# The summary line last, for the CI runner that reads it.
tail -n 1 "$venv/pytest.log"
exit "$status"
