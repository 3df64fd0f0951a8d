#!/usr/bin/env bash
# Builds the `focusdrive` wheel and runs the package's tests (pytest) in virtual environments this script
# creates (and reuses) under target/py/:
#   target/py/venv      numpy 2, pytest, maturin, mypy: every package test (golden PDM and gaze cases, bad input,
#                       the reward, the converter's offline parts), then mypy's stubtest of the stubs and modules
#                       against the built extension (crates/python/stubtest-allowlist.txt, each entry explained)
#   target/py/hf        torch, torchvision, transformers (the versions the golden fixtures were made with): the
#                       exported tiny model in transformers against `focusdrive chat`, and focusdrive.torch
#                       (tests/test_transformers.py), and stubtest of focusdrive.torch; it needs the `focusdrive`
#                       binary, target/debug/focusdrive
#                       (built by `cargo test --workspace`; built here when absent; FOCUSDRIVE_BIN overrides)
#   target/py/upstream  the upstream NAVSIM harness's pins (../shared/navsim-upstream/setup.sh: numpy 1.23.5,
#                       scipy 1.9.3, shapely 2.0.1, pandas 2.0.3) plus what NAVSIM's data loading needs: the
#                       package tests again on numpy 1, then the converter and exporter on the real upstream
#                       NAVSIM v2 and v1.1 classes (one pytest process per NAVSIM version). Skipped, saying so,
#                       when ../shared/navsim-upstream is absent.
# Usage: crates/python/run-tests.sh   (from anywhere; PYTHON=python3.11 picks the interpreter)
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT"
PYTHON=${PYTHON:-python3}
PINS=(pytest==9.2.0 maturin==1.16.0 mypy==2.4.1)
HF=(torch==2.15.0 torchvision==0.29.2 transformers==5.27.1 pillow==13.0.0 numpy==2.4.6 pytest==9.2.0 mypy==2.4.1)
LOADING=(pillow==13.0.0 pyquaternion==0.9.9 tqdm==4.70.1 aiofiles==25.1.0)
TESTS=crates/python/tests

VENV=target/py/venv
[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
"$VENV/bin/pip" install -q --disable-pip-version-check numpy==2.4.6 "${PINS[@]}"
rm -rf target/py/wheels
"$VENV/bin/maturin" build --release --quiet -m crates/python/Cargo.toml -o target/py/wheels
WHEEL=$(ls target/py/wheels/focusdrive-*.whl)
"$VENV/bin/pip" install -q --disable-pip-version-check --force-reinstall --no-deps "$WHEEL"
"$VENV/bin/python" -m pytest -q -p no:cacheprovider "$TESTS"
# The stubs (_focusdrive.pyi) and the pure-Python modules against the runtime, from a folder outside the sources
# (so that mypy sees the installed package once); focusdrive.torch needs torch and is checked in target/py/hf.
STUBTEST=(-m mypy.stubtest --mypy-config-file "$ROOT/crates/python/stubtest.ini")
(cd target/py && "$ROOT/$VENV/bin/python" "${STUBTEST[@]}" focusdrive --allowlist "$ROOT/crates/python/stubtest-allowlist.txt")

VENV=target/py/hf
[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
"$VENV/bin/pip" install -q --disable-pip-version-check "${HF[@]}"
"$VENV/bin/pip" install -q --disable-pip-version-check --force-reinstall --no-deps "$WHEEL"
export FOCUSDRIVE_BIN=${FOCUSDRIVE_BIN:-$ROOT/target/debug/focusdrive}
[ -x "$FOCUSDRIVE_BIN" ] || cargo build -q -p focusdrive-cli
"$VENV/bin/python" -m pytest -q -p no:cacheprovider "$TESTS/test_transformers.py"
(cd target/py && "$ROOT/$VENV/bin/python" "${STUBTEST[@]}" focusdrive.torch)

UPSTREAM=../shared/navsim-upstream
if [ -x "$UPSTREAM/setup.sh" ]; then
  VENV=target/py/upstream
  VENV="$ROOT/$VENV" "$UPSTREAM/setup.sh"
  "$VENV/bin/pip" install -q --disable-pip-version-check pytest==9.2.0 "${LOADING[@]}"
  "$VENV/bin/pip" install -q --disable-pip-version-check --force-reinstall --no-deps "$WHEEL"
  "$VENV/bin/python" -m pytest -q -p no:cacheprovider "$TESTS" --ignore "$TESTS/test_navsim_v1.py"
  "$VENV/bin/python" -m pytest -q -p no:cacheprovider "$TESTS/test_navsim_v1.py"
else
  echo "skipping: $UPSTREAM is absent; the converter's tests on the real upstream NAVSIM classes did not run"
fi
