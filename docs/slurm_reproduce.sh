#!/usr/bin/env bash
# Example: the paper-scale identification grid as a Slurm job array, then one merge job.
#
#   sbatch --array=0-7 docs/slurm_reproduce.sh        # 8 shards of the grid, 2 cores each
#   sbatch --dependency=afterok:<array job id> --export=MERGE=1 docs/slurm_reproduce.sh
#
# Each array task trains a deterministic share of the plan's trainings (`--shard i/n`: the
# grid, selection and fidelity units at positions i, i + n, ... of OUT/plan.json) into its own
# results directory. The merge job checks and copies every finished unit into results/full
# and runs reproduce-paper there, which finds the trainings done, runs the stages after them
# and writes docs/results.md and docs/figures/.
#SBATCH --job-name=dhs-reproduce
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=02:00:00
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-.}"
n_shards=8
if [ "${MERGE:-0}" = "1" ]; then
  shards=()
  for i in $(seq 0 $((n_shards - 1))); do shards+=("results/shard-$i"); done
  cargo xtask merge --out results/full "${shards[@]}"
  cargo xtask reproduce-paper --out results/full
else
  i="${SLURM_ARRAY_TASK_ID:?run as an array job}"
  cargo xtask reproduce-paper --shard "$i/$n_shards" --out "results/shard-$i"
fi
