#!/usr/bin/env bash
# Slurm array job: task i runs line i of the train-agent lines of `sfa-icac plan` (the file
# $PLAN). scripts/slurm_submit.sh submits it, chained between the frames-and-SFA job and eval:
#
#   scripts/slurm_submit.sh configs/paper.toml runs/paper      # 60 tasks, a run each
#
# By hand (the same thing, one step at a time):
#
#   B=$PWD/target/release/sfa-icac
#   $B plan --config configs/paper.toml --out $PWD/runs --runs-per-process 1 > plan.txt
#   $B reproduce --config configs/paper.toml --out $PWD/runs --until sfa   # frames and SFA
#   grep ' train-agent ' plan.txt > agents.txt
#   sbatch --array=1-$(wc -l < agents.txt)%16 scripts/slurm_array.sh       # %16: 16 at once
#   tail -n 1 plan.txt | bash                                             # eval, when all are done
#
# Resubmitting is safe: every plan line passes --resume, so a task run again continues its runs
# from their checkpoints, leaves finished ones ("already complete") and starts the others.
#
# Time limits: --signal=B:TERM@120 below asks Slurm for SIGTERM to this script 120 s before the
# limit (Slurm may send it up to 60 s earlier still). The script execs the run line, so the
# signal reaches sfa-icac, which ends each run's current episode, writes a checkpoint and
# closes its log: nothing is lost. 120 s covers that with room (a paper-size episode is under a
# second) and is longer than one checkpoint interval (agent.checkpoint_every = 100 episodes, a
# tenth of a run: under 90 s), so even a task killed without the warning loses less than one
# interval.
#
# Resources: a run is one core; a paper-size icac or cacla run (1000 episodes) takes minutes
# to a quarter of an hour, random runs far less. With `plan --runs-per-process K` a task is a
# lock-step group of K runs: give it the cores (it uses them all) and ~1 GB per 32 runs.
# Needs a filesystem that the login node and the compute nodes share (the binary, the config,
# OUT). Each task's console (progress, one summary line per run) is its --output file.
#SBATCH --job-name=sfa-icac
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time=02:00:00
#SBATCH --signal=B:TERM@120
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
