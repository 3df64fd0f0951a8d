#!/usr/bin/env bash
# The planner's training steps, ours against PyTorch's: one planning SFT step and one GRPO step
# (`plan_step` example vs tools/bench/plan_step.py, the same checkpoint, samples and completions),
# on the demo's tiny shape and the mid shape, at 1 and 2 threads, interleaved round by round (per
# round: tiny at 1 thread — ours then theirs —, tiny at 2, mid at 1, mid at 2), so that both sides
# see the same load. Each PyTorch run first checks its agreement with our run just before it
# (losses, log-probability sums, gradient norms) and stops the script when they differ. Printed:
# each run's median wall and CPU time (user + system, all threads) per step, the load average
# after each round, and per shape, step and thread count the medians over the rounds and the
# torch / ours ratios of the wall and of the CPU medians.
#
# Run from the repository root:
#   cargo build --release -p focusdrive-cli
#   cargo build --release -p focusdrive-train --example plan_step
#   PYTHON=.venv/bin/python tools/bench/plan_step.sh [ROUNDS] [STEPS] [MID_STEPS]
#     # defaults: 3 rounds of 10 steps (tiny) and 5 steps (mid)
# Environment: PYTHON (torch 2.15, transformers 5.27, safetensors; default `python3`); WORLD=DIR
# reuses a `focusdrive world generate` output instead of writing a fresh one (10 scenes) under a
# temporary folder; OUT=DIR keeps the runs' outputs there; CONFIGS="tiny mid" picks the shapes;
# ARGS adds options to every `plan_step` run (e.g. ARGS="--scenes 1 --group 4": a smaller GRPO
# step, which the PyTorch side follows, as it reads the rows from our dump).
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=${1:-3}
steps=${2:-10}
mid_steps=${3:-5}
python=${PYTHON:-python3}
configs=${CONFIGS:-tiny mid}
. tools/bench/common.sh
require_binaries plan_step.sh focusdrive examples/plan_step
setup_runs
load() { cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || uptime; }

echo "load before: $(load)"
declare -A wall cpu
for r in $(seq 1 "$rounds"); do
    for c in $configs; do
        n=$steps
        [ "$c" = mid ] && n=$mid_steps
        for t in 1 2; do
            dir=$out/$c-$t
            ours=$(RAYON_NUM_THREADS=$t "$bin/examples/plan_step" --data "$world" --out "$dir" \
                --config "$c" --steps "$n" ${ARGS:-})
            theirs=$(OMP_NUM_THREADS=$t "$python" tools/bench/plan_step.py "$dir" --threads "$t" \
                --steps "$n") || {
                echo "plan_step.sh: $c at $t thread(s): the PyTorch side disagrees or failed:" >&2
                echo "$theirs" >&2
                exit 1
            }
            line="round $r, $c, $t thread(s):"
            for k in sft grpo; do
                for side in rust torch; do
                    src=$ours
                    [ $side = torch ] && src=$theirs
                    read -r w u <<<"$(grep "^$side $k:" <<<"$src" | figures)"
                    wall[$c,$k,$t,$side]+="$w "
                    cpu[$c,$k,$t,$side]+="$u "
                    line+=" $k $side $w $u |"
                done
            done
            echo "$line (wall CPU, ms); $(grep '^max rel' <<<"$theirs")" >&2
        done
    done
    echo "load after round $r: $(load)"
done

median() { tr ' ' '\n' | grep -v '^$' | sort -g | awk '{v[NR]=$1} END {print v[int(NR/2)+1]}'; }
echo
echo "| shape | step | threads | ours: wall per round (ms) | ours: median wall / CPU | PyTorch: wall per round (ms) | PyTorch: median wall / CPU | PyTorch / ours, wall | CPU |"
echo "|---|---|---|---|---|---|---|---|---|"
for c in $configs; do
    for k in sft grpo; do
        for t in 1 2; do
            wr=$(median <<<"${wall[$c,$k,$t,rust]}") cr=$(median <<<"${cpu[$c,$k,$t,rust]}")
            wt=$(median <<<"${wall[$c,$k,$t,torch]}") ct=$(median <<<"${cpu[$c,$k,$t,torch]}")
            echo "| $c | $k | $t | ${wall[$c,$k,$t,rust]% } | $wr / $cr | ${wall[$c,$k,$t,torch]% } | $wt / $ct | $(awk -v a="$wt" -v b="$wr" 'BEGIN {printf "%.2f", a / b}') | $(awk -v a="$ct" -v b="$cr" 'BEGIN {printf "%.2f", a / b}') |"
        done
    done
done
