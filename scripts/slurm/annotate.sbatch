#!/bin/bash
# annotate.sbatch — one shard of `demian annotate` per Slurm array task; `demian merge` joins them.
#
#   DEMIAN_DATASET=/data/corpus DEMIAN_MODEL=Qwen/Qwen3-VL-30B-A3B-Instruct \
#     sbatch --array=0-15 scripts/slurm/annotate.sbatch
#   demian merge all.duckdb shards/shard-*.duckdb
#
# Task I of the array annotates the I-th of N hash partitions of the segments (`--shard I/N`) into
# its own store $DEMIAN_STORE_DIR/shard-I.duckdb, against the VLM server on the node it runs on
# (endpoint per node: http://$(hostname):$DEMIAN_VLM_PORT/v1, e.g. one vLLM per GPU node). A task
# that dies (preempted, scancel, node failure) is redone by resubmitting only its index; the rerun
# skips what its store already holds:
#   DEMIAN_SHARDS=16 sbatch --array=5 scripts/slurm/annotate.sbatch
#
# Logs: Slurm writes each task's stdout and stderr (demian's progress, warnings and its summary
# JSON line) to demian-annotate-<array job id>_<index>.log in the directory sbatch runs in (or
# --chdir); `sbatch --output=PATTERN` puts them elsewhere (the directory must exist).
#
# Environment (sbatch exports the submitting shell's environment to every task):
#   DEMIAN_DATASET    dataset to annotate (required)
#   DEMIAN_STORE_DIR  where the shard stores go (default: ./shards of the working directory)
#   DEMIAN_SHARDS     N; default: the array's size when it is the full 0..N-1 (required when
#                     resubmitting a subset of the indices)
#   DEMIAN_BACKEND    openai (default) | kinematic
#   DEMIAN_MODEL      model name for --backend openai (required with it)
#   DEMIAN_ENDPOINT   server URL (default http://$(hostname):${DEMIAN_VLM_PORT:-8000}/v1)
#   DEMIAN_BIN        the demian binary (default: demian on PATH)
#   DEMIAN_ARGS       further `demian annotate` flags, e.g. "--strategy gripper --concurrency 64"
#   OPENAI_API_KEY    or the variable --api-key-env names in DEMIAN_ARGS; never logged
#SBATCH --job-name=demian-annotate
#SBATCH --output=demian-annotate-%A_%a.log
#SBATCH --cpus-per-task=1
set -euo pipefail

fail() { echo "annotate.sbatch: $*" >&2; exit 2; }
[ -n "${SLURM_ARRAY_TASK_ID:-}" ] || fail "run me as an array job: sbatch --array=0-N-1 $0"
[ -n "${DEMIAN_DATASET:-}" ] || fail "set DEMIAN_DATASET to the dataset to annotate"
index=$SLURM_ARRAY_TASK_ID
shards=${DEMIAN_SHARDS:-}
if [ -z "$shards" ]; then
  # Only a full array 0..N-1 tells N; a resubmitted subset (--array=5) does not.
  if [ "${SLURM_ARRAY_TASK_MIN:-}" = 0 ] && [ "${SLURM_ARRAY_TASK_COUNT:-}" = $((SLURM_ARRAY_TASK_MAX + 1)) ]; then
    shards=$SLURM_ARRAY_TASK_COUNT
  else
    fail "array ${SLURM_ARRAY_TASK_MIN:-?}-${SLURM_ARRAY_TASK_MAX:-?} is not 0..N-1: set DEMIAN_SHARDS=N"
  fi
fi
backend=${DEMIAN_BACKEND:-openai}
store_dir=${DEMIAN_STORE_DIR:-$PWD/shards}
mkdir -p "$store_dir"
args=(annotate "$DEMIAN_DATASET" --store "$store_dir/shard-$index.duckdb" --shard "$index/$shards"
      --backend "$backend" -q)
if [ "$backend" = openai ]; then
  [ -n "${DEMIAN_MODEL:-}" ] || fail "set DEMIAN_MODEL (the model the server serves)"
  args+=(--endpoint "${DEMIAN_ENDPOINT:-http://$(hostname):${DEMIAN_VLM_PORT:-8000}/v1}" --model "$DEMIAN_MODEL")
fi
# shellcheck disable=SC2206  # DEMIAN_ARGS is split on whitespace on purpose
args+=(${DEMIAN_ARGS:-})
echo "annotate.sbatch: job ${SLURM_ARRAY_JOB_ID:-?}_$index on $(hostname): shard $index/$shards -> $store_dir/shard-$index.duckdb" >&2
exec "${DEMIAN_BIN:-demian}" "${args[@]}"
