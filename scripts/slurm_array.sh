#!/usr/bin/env bash
# Slurm array job: task i runs line i of the train-agent lines of `sfa-icac plan`. With
# `plan --runs-per-process 1` (below) each (agent, reward, seed) run of [reproduce] is one array
# task; with the default each line is a lock-step group of up to 32 runs (give such a task more
# memory, ~1 GB per 32 paper-size runs, and the cores: it uses them all). Needs a filesystem that the login
# node and the compute nodes share (the binary, the config, OUT/sfa.model and OUT/agents/).
#
# How to submit, from the repository root on the login node:
#
#   cargo build --release
#   B=$PWD/target/release/sfa-icac
#   $B plan --config configs/paper.toml --out runs --runs-per-process 1 > plan.txt
#   # collect, held-out collect and train-sfa first (lines 1-3; minutes, one node):
#   sed -n 1,3p plan.txt | bash
#   grep ' train-agent ' plan.txt > agents.txt
#   sbatch --array=1-$(wc -l < agents.txt) scripts/slurm_array.sh       # 60 tasks for the paper
#   # when all tasks are done, the last line of the plan makes the report:
#   tail -n 1 plan.txt | bash
#
# PLAN selects another list of lines (default agents.txt in the submit directory), e.g.
#   sbatch --array=1-18%8 --export=ALL,PLAN=quick_agents.txt scripts/slurm_array.sh
# (%8: at most 8 tasks at once). A task that was cut off (time limit, preemption) leaves a
# checkpoint, and every plan line passes --resume: the same task run again (a requeue, or
# `sbatch --array=I` for the task that stopped) continues its runs from their checkpoints and
# leaves finished ones; so does `sfa-icac reproduce` with the same config and --out.
#
# One run is one core: a paper-size icac or cacla run (1000 episodes, ~200K-1M steps at ~1,000
# steps/s, release build) takes minutes to a quarter of an hour; random runs far less.
#SBATCH --job-name=sfa-icac
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time=02:00:00
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail

PLAN="${PLAN:-agents.txt}"
: "${SLURM_ARRAY_TASK_ID:?run this with sbatch --array=1-N (see the comments at the top)}"
line="$(sed -n "${SLURM_ARRAY_TASK_ID}p" "$PLAN")"
if [ -z "$line" ]; then
  echo "slurm_array: $PLAN has no line ${SLURM_ARRAY_TASK_ID}" >&2
  exit 1
fi
echo "slurm_array: task ${SLURM_ARRAY_TASK_ID}: $line"
exec bash -c "$line"
