#!/bin/bash
# Slurm job array: each task runs `svm-insert batch` on a deterministic 1/N of the manifest's
# rows (`--shard I/N`, rows I, I+N, I+2N, …), into one shared output folder; a final job joins
# the shard reports with `svm-insert merge-reports`.
#
#   sbatch --array=0-15 examples/slurm/batch.sbatch manifest.jsonl /shared/out
#   sbatch --dependency=afterany:<JOBID> --wrap \
#     'svm-insert merge-reports /shared/out/report-*-of-16.jsonl -o /shared/out/report.jsonl'
#
# Re-submitting the same array after a failure or preemption redoes only the rows whose output
# is missing or incomplete (outputs are written atomically; --force redoes everything).
#SBATCH --job-name=svm-insert-batch
#SBATCH --cpus-per-task=8
#SBATCH --gres=gpu:1
#SBATCH --mem=16G
#SBATCH --time=02:00:00
#SBATCH --output=svm-insert-%A_%a.log
#SBATCH --requeue
set -euo pipefail

MANIFEST=${1:?usage: sbatch --array=0-(N-1) batch.sbatch MANIFEST OUTDIR [PROP] [HEIGHT]}
OUT=${2:?usage: sbatch --array=0-(N-1) batch.sbatch MANIFEST OUTDIR [PROP] [HEIGHT]}
PROP=${3:-assets/props/chair.glb}
HEIGHT=${4:-1.0}
: "${SLURM_ARRAY_TASK_ID:?run as a job array: sbatch --array=0-15 ...}"
# The number of tasks in the array (0-based indices 0 … N-1).
N=${SLURM_ARRAY_TASK_COUNT:-$((SLURM_ARRAY_TASK_MAX + 1))}

# Exit status: 0 when every row of this shard is done, 2 when some rows failed (see the
# shard's report), 1 on an internal error.
srun svm-insert batch "$MANIFEST" \
  --prop "$PROP" --height "$HEIGHT" \
  --shard "${SLURM_ARRAY_TASK_ID}/${N}" \
  --jobs "${SLURM_CPUS_PER_TASK:-$(nproc)}" \
  --progress plain \
  -o "$OUT"
