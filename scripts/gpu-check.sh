#!/usr/bin/env bash
# The check for a machine with an NVIDIA GPU: one command, one summary table (also in target/gpu-check/summary.md).
#
#   scripts/gpu-check.sh                      # on cuda:0, every GPU of the machine for the launch row
#   GPU_CHECK_DEVICE=cpu scripts/gpu-check.sh # the same steps on the CPU, small (what CI-less machines can check)
#
# Steps (each a row: status, seconds, peak memory — GPU memory from nvidia-smi, or the CPU's peak RSS):
#   build      `cargo build --release --workspace --features focusdrive-cli/cuda` (the toolchain from
#              scripts/cuda-toolchain.sh unless CUDA_HOME is set; CUDA_COMPUTE_CAP from nvidia-smi)
#   golden     the Qwen3-VL golden tests (processor, vision tower, prefill logits, greedy decoding against the
#              transformers fixtures) with the model on the device, tolerance 1e-3 there
#   gaze       3 gaze training steps of a tiny model at the paper's 1920×1088 frame, 2 × 2 examples a step in
#              padded micro-batches, bf16 compute over f32 weights on the GPU (f32 on the CPU)
#   sft        3 planning SFT steps of a tiny planner, 2 × 2 examples a step, padded, bf16 on the GPU
#   grpo       one GRPO step: a G = 16 sampling round and its update (bf16 on the GPU)
#   prefill    a Qwen3-VL-2B-shaped model (random weights) on one 1920×1088 frame: prefill and 32 decode steps
#   launch     2+ GPUs only: the gaze steps data parallel over every GPU (`focusdrive launch`, NCCL)
#   launch-grpo 2+ GPUs only: the GRPO step with its G = 16 completions spread over every GPU
# Logs of every step are in target/gpu-check/<step>.log.
set -uo pipefail
cd "$(dirname "$0")/.."
device="${GPU_CHECK_DEVICE:-cuda:0}"
out="$PWD/target/gpu-check"
rm -rf "$out" && mkdir -p "$out"
features=()
gpus=0
if [ "$device" != cpu ]; then
    command -v nvidia-smi >/dev/null || { echo "gpu-check: nvidia-smi not found (GPU_CHECK_DEVICE=cpu runs the CPU check)" >&2; exit 1; }
    [ -n "${CUDA_HOME:-}" ] || eval "$(scripts/cuda-toolchain.sh)"
    export CUDA_COMPUTE_CAP="${CUDA_COMPUTE_CAP:-$(nvidia-smi --query-gpu=compute_cap --format=csv,noheader | head -1 | tr -d .)}"
    features=(--features focusdrive-cli/cuda)
    gpus=$(nvidia-smi -L | wc -l)
fi
bin="${CARGO_TARGET_DIR:-$PWD/target}/release/focusdrive"
rows=()
failed=0

# step NAME COMMAND...: runs the command, logging to NAME.log, and records its row.
step() {
    local name=$1
    shift
    local log="$out/$name.log" peak="" sampler=""
    if [ "$device" != cpu ]; then
        nvidia-smi --query-gpu=memory.used --format=csv,noheader,nounits -lms 200 >"$out/$name.mem" &
        sampler=$!
    fi
    local start status
    start=$(date +%s.%N)
    /usr/bin/time -f '%M' -o "$out/$name.rss" "$@" >"$log" 2>&1
    status=$?
    local seconds
    seconds=$(echo "$(date +%s.%N) - $start" | bc)
    if [ -n "$sampler" ]; then
        kill "$sampler" 2>/dev/null
        wait "$sampler" 2>/dev/null
        peak="$(sort -n "$out/$name.mem" | tail -1) MiB GPU"
    else
        peak="$(($(tail -1 "$out/$name.rss") / 1024)) MiB RSS"
    fi
    local result=ok
    if [ $status -ne 0 ]; then
        result="FAILED ($status; $name.log)"
        failed=1
    fi
    rows+=("| $name | $result | $(printf '%.1f' "$seconds") | $peak |")
    echo "gpu-check: $name: $result" >&2
}

step build cargo build --release --workspace "${features[@]}"
FOCUSDRIVE_TEST_DEVICE="$device" step golden cargo test --release --workspace "${features[@]}" --test model -- \
    qwen3vl::processor_levels qwen3vl::vision_embeddings qwen3vl::prefill_logits qwen3vl::greedy_continuation

"$bin" world generate --scenes 24 --seed 3 --out "$out/world" >"$out/world.log" 2>&1
frame=1920x1088
[ "$device" = cpu ] && frame=384x192
# The paper's per-GPU setting (App. A.3.3): 2 examples per micro-batch (one padded forward), 2 accumulation steps,
# bf16 compute with f32 master weights on a GPU.
precision=()
[ "$device" != cpu ] && precision=(--bf16)
per_gpu=(--batch-size 2 --grad-accum 2 --padded-batches "${precision[@]}")
# (no --device in the arrays: a launched rank says cuda:0, its one visible GPU, and clap refuses a repeated flag)
gaze=(gaze train --data "$out/world/w3da" --model tiny --max-steps 3 --frame "$frame"
    "${per_gpu[@]}" --eval-split none --save-every 1000)
step gaze "$bin" "${gaze[@]}" --device "$device" --out "$out/gaze"
step sft "$bin" plan sft --data "$out/world" --model tiny --device "$device" --steps 3 "${per_gpu[@]}" \
    --eval-split none --out "$out/sft"
grpo=(plan grpo --data "$out/world" --model "$out/sft/model" --steps 1 --batch-size 1
    --grad-accum 1 --group 16 --eval-split none --train-eval-scenes 0 "${precision[@]}")
step grpo "$bin" "${grpo[@]}" --device "$device" --out "$out/grpo"
if [ "$device" != cpu ]; then
    FOCUSDRIVE_BENCH_DEVICE="$device" step prefill cargo bench --workspace "${features[@]}" --bench qwen3vl -- 2b
    if [ "$gpus" -ge 2 ]; then
        step launch "$bin" launch --gpus "$gpus" -- "$bin" "${gaze[@]}" --device cuda:0 --out "$out/launch"
        step launch-grpo "$bin" launch --gpus "$gpus" -- "$bin" "${grpo[@]}" --device cuda:0 --out "$out/launch-grpo"
    fi
fi

{
    echo "GPU check, $(date -u +%Y-%m-%d), device $device$([ "$gpus" -gt 0 ] && echo ", $(nvidia-smi --query-gpu=name --format=csv,noheader | head -1) × $gpus")"
    echo
    echo "| step | result | seconds | peak memory |"
    echo "|---|---|---|---|"
    printf '%s\n' "${rows[@]}"
    grep -h "prefill" "$out/prefill.log" 2>/dev/null | grep "^2b:" | sed 's/^/\n/'
} | tee "$out/summary.md"
exit $failed
