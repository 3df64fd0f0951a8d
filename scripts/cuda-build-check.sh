#!/usr/bin/env bash
# The CUDA build check for machines without a GPU: `--features cuda` compiles and links, and the binary starts.
#
#   scripts/cuda-build-check.sh [--release]
#
# 1. scripts/cuda-toolchain.sh: the pinned CUDA 13.0 wheels from PyPI as a CUDA root under target/ (cached there).
# 2. `cargo build --workspace --features focusdrive-cli/cuda` — candle's CUDA backend and PTX kernels, cudarc
#    (cuBLAS, cuRAND, NVRTC, NCCL), FocusDrive's CUDA paths (`dist::NcclGroup`) — in the test profile by
#    default, so that it reuses what `cargo test --workspace` built (only candle and the crates above it are
#    rebuilt); `--release` builds the release profile instead, as a GPU machine would.
# 3. Runs the binary on the toolchain's stub driver (see cuda-toolchain.sh): `--version` works, a CPU run still
#    works, and `--device cuda:0` is refused with an error naming the device, before any work.
set -euo pipefail
cd "$(dirname "$0")/.."
profile=test
[ "${1:-}" = "--release" ] && profile=release
eval "$(scripts/cuda-toolchain.sh)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
start=$(date +%s)
cargo build --workspace --profile "$profile" --features focusdrive-cli/cuda
echo "cuda-build-check: cargo build ($profile profile, --features cuda): $(($(date +%s) - start)) s"

dir=$([ "$profile" = release ] && echo release || echo debug)
bin="$CARGO_TARGET_DIR/$dir/focusdrive"
echo "cuda-build-check: $bin links against:"
ldd "$bin" | grep -E 'libcuda|libcublas|libcurand|libnvrtc|libnccl' || true
export LD_LIBRARY_PATH="$CUDA_HOME/lib/stubs:$LD_LIBRARY_PATH"
"$bin" --version
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" world generate --scenes 2 --out "$tmp/world" >/dev/null
if "$bin" gaze train --data "$tmp/world/w3da" --model tiny --out "$tmp/run" --device cuda:0 2>"$tmp/err"; then
    echo "cuda-build-check: --device cuda:0 was accepted on the stub driver" >&2
    exit 1
fi
grep -q "CUDA device 0 is not available" "$tmp/err" || { cat "$tmp/err" >&2; exit 1; }
echo "cuda-build-check: on the stub driver --device cuda:0 is refused: $(grep -m1 "CUDA device 0" "$tmp/err")"
echo "cuda-build-check: ok"
