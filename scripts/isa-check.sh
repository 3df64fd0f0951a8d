#!/usr/bin/env bash
# Same bits on every x86-64 CPU with AVX2: a short gaze training, run at two SIMD levels and on two
# cache geometries, must write byte-identical models and evaluation reports.
#
#   scripts/isa-check.sh [BIN]        # BIN: a built `focusdrive` (default: builds the test profile's)
#
# What runs (each a `gaze train --model tiny` of a few steps on a tiny generated world, then `gaze eval`):
#   native        the host as it is (AVX-512 where the CPU has it)
#   avx2          under `qemu-x86_64 -cpu Haswell-v4` (Debian's qemu-user): AVX2 + FMA, no AVX-512, so every
#                 run-time dispatch (gemm's kernels, `focusdrive_simd::wide_fn!`, glibc's libm) takes its
#                 AVX2 branch
#   threads-1     native with one thread (RAYON_NUM_THREADS=1; the others use 2)
#   l1-32k        native with the cache geometry of an AVX2-era CPU (32 KiB 8-way L1d, 512 KiB L2) shown to
#                 gemm, which sizes its blocks from /sys/devices/system/cpu/*/cache (a 48 KiB 12-way L1d gave
#                 1024-wide k blocks, this one 512-wide, until candle-core's matmul split k itself:
#                 patches/candle-core/PATCH.md); needs root and `unshare` (skipped otherwise, and said so)
# and compares the trained weights, the checkpoint's optimiser state, the training log (loss terms, gradient
# norms) and the evaluation report byte for byte against the native run. What it is not: a check of the
# planner's training (SFT, GRPO: the same matmuls and fused ops, not run here) or of a CPU without FMA (gemm
# then runs its scalar kernels, other sums).
#
# The AVX-512 side needs a host with AVX-512 (qemu 7.2's TCG emulates none): on a host without it the check
# cannot compare AVX-512 with AVX2, says so and exits 77 (`|| [ $? = 77 ]` in CI to accept that).
# Exit 0: every run matched; 1: a mismatch (the differing files are named); 77: the AVX-512 side was not run.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ $# -ge 1 ]; then
    bin=$1
else
    cargo build --profile test -p focusdrive-cli
    bin=target/debug/focusdrive
fi
command -v qemu-x86_64 >/dev/null || {
    echo "isa-check: qemu-x86_64 not found (Debian: apt-get install qemu-user)" >&2
    exit 1
}
host_avx512=no
grep -qw avx512f /proc/cpuinfo && host_avx512=yes

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" world generate --scenes 6 --seed 3 --log-share 0 --out "$tmp/world" >/dev/null

# Runs one level: NAME, then the launcher words (may be none).
run_level() {
    local name=$1
    shift
    local out="$tmp/$name"
    local start
    start=$(date +%s)
    "$@" "$bin" gaze train --data "$tmp/world/w3da" --model tiny --out "$out/run" --frame 256x144 \
        --max-steps 3 --save-every 3 --warmup-steps 0 --lr-vlm 1e-3 --lr-adapter 3e-3 --eval-split none --seed 5 \
        >/dev/null 2>"$out.err" ||
        { cat "$out.err" >&2; exit 1; }
    "$@" "$bin" gaze eval --data "$tmp/world/w3da" --model "$out/run/model" --json "$out/eval.json" \
        --per-map "$out/per_map.jsonl" >/dev/null 2>>"$out.err" || { cat "$out.err" >&2; exit 1; }
    echo "isa-check: $name: trained and evaluated in $(($(date +%s) - start)) s"
}

# A copy of /sys/devices/system/cpu whose caches read as a 32 KiB 8-way L1d, 512 KiB 8-way L2 and 32 MiB
# 16-way L3 (an AVX2-era EPYC's), for gemm's block sizes; the rest (online, possible, ...) as the host's.
fake_cpu_dir() {
    local dir=$1 cpu idx
    mkdir -p "$dir"
    for f in online possible present; do cp /sys/devices/system/cpu/$f "$dir/$f"; done
    for cpu in /sys/devices/system/cpu/cpu[0-9]*; do
        cpu=$(basename "$cpu")
        for idx in 0 1 2; do
            local d="$dir/$cpu/cache/index$idx"
            mkdir -p "$d"
            echo 64 >"$d/coherency_line_size"
            case $idx in
                0) echo 1 >"$d/level"; echo Data >"$d/type"; echo 32K >"$d/size"; echo 8 >"$d/ways_of_associativity"
                   echo "${cpu#cpu}" >"$d/shared_cpu_list" ;;
                1) echo 2 >"$d/level"; echo Unified >"$d/type"; echo 512K >"$d/size"; echo 8 >"$d/ways_of_associativity"
                   echo "${cpu#cpu}" >"$d/shared_cpu_list" ;;
                2) echo 3 >"$d/level"; echo Unified >"$d/type"; echo 32768K >"$d/size"; echo 16 >"$d/ways_of_associativity"
                   cat /sys/devices/system/cpu/online >"$d/shared_cpu_list" ;;
            esac
        done
    done
}

# `DIR`'s files that carry the result: the model's tensors and config, the checkpoint (weights, AdamW
# moments, the trainer's state less its timestamp and the folders its files were read from, which
# differ per run and are recorded, not compared, by a resume too), the training log (per step: the loss terms, the gradient norm) and the evaluation (means and per
# frame).
digest() {
    local dir=$1
    (
        cd "$dir"
        find run/model run/checkpoint-* -type f ! -name state.json | LC_ALL=C sort | xargs sha256sum
        for f in run/checkpoint-*/state.json; do echo "$(grep -v -e '"timestamp"' -e '"root"' "$f" | sha256sum) $f"; done
        sha256sum run/log.jsonl eval.json per_map.jsonl
    )
}

export RAYON_NUM_THREADS=2
echo "isa-check: host AVX-512: $host_avx512; gemm, the fused ops and the metrics run at the widest level the CPU has"
run_level native
run_level avx2 qemu-x86_64 -cpu Haswell-v4
RAYON_NUM_THREADS=1 run_level threads-1
levels="avx2 threads-1"
if [ "$(id -u)" = 0 ] && unshare -m true 2>/dev/null; then
    fake_cpu_dir "$tmp/sys-cpu"
    run_level l1-32k unshare -m sh -c 'mount --bind "$0" /sys/devices/system/cpu && exec "$@"' "$tmp/sys-cpu"
    levels="$levels l1-32k"
else
    echo "isa-check: l1-32k: skipped (needs root and unshare to show gemm another cache geometry)"
fi

digest "$tmp/native" >"$tmp/native.sum"
status=0
for level in $levels; do
    digest "$tmp/$level" >"$tmp/$level.sum"
    if cmp -s "$tmp/native.sum" "$tmp/$level.sum"; then
        echo "isa-check: $level: the same bits as native ($(wc -l <"$tmp/native.sum") files)"
    else
        echo "isa-check: $level: DIFFERS from native:" >&2
        diff "$tmp/native.sum" "$tmp/$level.sum" | sed 's/^/    /' >&2 || true
        for run in native "$level"; do
            echo "    $run: $(grep -m1 -o '"cc": [^,]*' "$tmp/$run/eval.json")" >&2
        done
        status=1
    fi
done
[ $status = 0 ] || exit 1
if [ "$host_avx512" = no ]; then
    echo "isa-check: this host has no AVX-512, so the AVX-512 level was not compared (run it on one that has)" >&2
    exit 77
fi
echo "isa-check: ok"
