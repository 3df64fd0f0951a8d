# Shared set-up of the step benchmarks (sourced by threads.sh and plan_step.sh from the repository root):
# `require_binaries SCRIPT BIN...` stops unless each release binary exists; `setup_runs` sets `out` and
# `world` (OUT / WORLD from the environment, else a temporary folder removed on exit, with a fresh 10-scene
# world); `figures` turns `... median W ms wall (...), C ms CPU per step ...` lines into `W C`.
bin=target/release

require_binaries() {
    local script=$1
    shift
    for b in "$@"; do
        [ -x "$bin/$b" ] || {
            echo "$script: $bin/$b is missing; build it first (see the header)" >&2
            exit 1
        }
    done
}

setup_runs() {
    tmp=$(mktemp -d)
    trap 'rm -rf "$tmp"' EXIT
    out=${OUT:-$tmp/out}
    world=${WORLD:-$tmp/world}
    if [ -z "${WORLD:-}" ]; then
        "$bin/focusdrive" world generate --scenes 10 --out "$world" >/dev/null
    fi
}

figures() { sed -n 's/.*median \([0-9.]*\) ms wall.*, \([0-9.]*\) ms CPU per step.*/\1 \2/p'; }
