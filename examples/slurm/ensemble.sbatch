#!/bin/bash
# One task of a tanglekit ensemble as a SLURM job array. Each array task runs the
# members whose index is (task id - first task id) mod (number of tasks): tanglekit
# reads SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_COUNT / _MIN / _MAX itself, so the
# same command works for any --array range. The last task to finish merges.
#
#   sbatch --array=0-3 examples/slurm/ensemble.sbatch PLAN.toml OUT_DIR
#
# OUT_DIR must be on a file system every node sees. A task that is killed (time
# limit, preemption) leaves its members' checkpoints in OUT_DIR/partial/; submitting
# the same array again resumes them and skips the finished ones. With
# --cpus-per-task=C each task runs C members at once.
#SBATCH --job-name=tanglekit-ensemble
#SBATCH --array=0-3
#SBATCH --cpus-per-task=1
#SBATCH --output=tanglekit-ensemble-%A_%a.out
set -euo pipefail
if [ $# -ne 2 ]; then
  echo "usage: sbatch --array=0-(N-1) $0 PLAN.toml OUT_DIR" >&2
  exit 2
fi
TANGLEKIT=${TANGLEKIT:-tanglekit}
exec "$TANGLEKIT" ensemble run "$1" --out "$2" --jobs "${SLURM_CPUS_PER_TASK:-1}"
