#!/usr/bin/env bash
# Ensemble throughput: wall time of `tanglekit ensemble run` with --jobs 1 and
# --jobs J, RUNS times each in fresh directories, medians and their ratio; plus the
# median over members of each member's own vertex-steps/s (summary.json).
#
#   bash examples/ensemble_throughput.sh [PLAN] [RUNS] [J] [extra ensemble-run args]
#   bash examples/ensemble_throughput.sh examples/plans/throughput.toml 3 2 --shard 0/3
set -euo pipefail
cd "$(dirname "$0")/.."
PLAN=${1:-examples/plans/throughput.toml}
RUNS=${2:-3}
J=${3:-2}
shift $(($# < 3 ? $# : 3))
BIN=target/release/tanglekit
[ -x "$BIN" ] || cargo build --release --locked --quiet
WORK=$(mktemp -d /tmp/tanglekit-throughput.XXXXXX)
trap 'rm -rf "$WORK"' EXIT
median() { sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}'; }
declare -A MED
for jobs in 1 "$J"; do
  : > "$WORK/times"
  : > "$WORK/vps"
  : > "$WORK/cpu"
  for r in $(seq "$RUNS"); do
    out=$WORK/run-$jobs-$r
    /usr/bin/time -f '%e %U %S' -o "$WORK/t" \
      "$BIN" ensemble run "$PLAN" --out "$out" --jobs "$jobs" "$@" >/dev/null 2>&1
    read -r wall user sys < "$WORK/t"
    echo "$wall" >> "$WORK/times"
    echo "$user + $sys" | bc -l >> "$WORK/cpu"
    grep -h '"vertex_steps_per_second"' "$out"/members/*/summary.json \
      | sed 's/.*: *\([0-9.eE+-]*\).*/\1/' >> "$WORK/vps"
    members=$(ls "$out/members" | wc -l)
    rm -rf "$out"
  done
  MED[$jobs]=$(median < "$WORK/times")
  printf 'jobs %s: %s members, wall %s s (median of %s: %s), CPU %s s (median), member vertex-steps/s median %.3g; load average %s\n' \
    "$jobs" "$members" "${MED[$jobs]}" "$RUNS" "$(sort -g "$WORK/times" | tr '\n' ' ')" \
    "$(median < "$WORK/cpu")" "$(median < "$WORK/vps")" "$(cut -d' ' -f1-3 /proc/loadavg)"
done
printf 'speed-up jobs %s over jobs 1: %.2fx\n' "$J" "$(echo "${MED[1]} / ${MED[$J]}" | bc -l)"
