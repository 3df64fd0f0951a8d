#!/usr/bin/env bash
# One thread against two on the training steps: the 512×288 gaze step (`gaze_step` example) and the
# planner's SFT and GRPO steps (`plan_step` example, the demo's shapes), interleaved round by round
# (1 thread, 2 threads, 1, 2, ...), each step's median wall and CPU time (user + system, all threads)
# per round, and the 2-thread / 1-thread ratio of the medians over the rounds.
#
# Run from the repository root, in a quiet window (the figures are the machine's, not the code's,
# when other work shares the cores: the load average is printed before and after):
#   cargo build --release -p focusdrive-cli
#   cargo build --release -p focusdrive-train --example gaze_step --example plan_step
#   tools/bench/threads.sh [ROUNDS] [STEPS]        # defaults: 5 rounds of 20 steps
# Environment: WORLD=DIR reuses a `focusdrive world generate` output instead of writing a fresh one
# (10 scenes) under a temporary folder; OUT=DIR keeps the examples' outputs there.
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=${1:-5}
steps=${2:-20}
. tools/bench/common.sh
require_binaries threads.sh focusdrive examples/gaze_step examples/plan_step
setup_runs

echo "load before: $(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || uptime)"
declare -A wall cpu
for r in $(seq 1 "$rounds"); do
    for t in 1 2; do
        g=$(RAYON_NUM_THREADS=$t "$bin/examples/gaze_step" --data "$world/w3da" \
            --out "$out/gaze-$t" --steps "$steps" | grep '^rust:' | figures)
        p=$(RAYON_NUM_THREADS=$t "$bin/examples/plan_step" --data "$world" \
            --out "$out/plan-$t" --steps "$steps")
        s=$(grep '^rust sft:' <<<"$p" | figures)
        q=$(grep '^rust grpo:' <<<"$p" | figures)
        for pair in "gaze:$g" "sft:$s" "grpo:$q"; do
            k=${pair%%:*}
            read -r w c <<<"${pair#*:}"
            wall[$k,$t]+="$w "
            cpu[$k,$t]+="$c "
        done
        echo "round $r, $t thread(s): gaze $g | sft $s | grpo $q (wall CPU, ms)" >&2
    done
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || uptime)"

median() { tr ' ' '\n' | grep -v '^$' | sort -g | awk '{v[NR]=$1} END {print v[int(NR/2)+1]}'; }
echo
echo "| step | threads | wall per round (ms) | CPU per round (ms) | median wall | median CPU |"
echo "|---|---|---|---|---|---|"
for k in gaze sft grpo; do
    for t in 1 2; do
        echo "| $k | $t | ${wall[$k,$t]% } | ${cpu[$k,$t]% } | $(median <<<"${wall[$k,$t]}") | $(median <<<"${cpu[$k,$t]}") |"
    done
done
echo
echo "| step | 2-thread / 1-thread wall | 2-thread / 1-thread CPU |"
echo "|---|---|---|"
for k in gaze sft grpo; do
    w1=$(median <<<"${wall[$k,1]}") w2=$(median <<<"${wall[$k,2]}")
    c1=$(median <<<"${cpu[$k,1]}") c2=$(median <<<"${cpu[$k,2]}")
    echo "| $k | $(awk -v a="$w2" -v b="$w1" 'BEGIN {printf "%.2f", a / b}') | $(awk -v a="$c2" -v b="$c1" 'BEGIN {printf "%.2f", a / b}') |"
done
