#!/usr/bin/env bash
# Submits a whole experiment to Slurm as three chained jobs, from the repository root on the
# login node:
#
#   scripts/slurm_submit.sh CONFIG OUT [--set KEY=VALUE ...] [sbatch options ...]
#   scripts/slurm_submit.sh configs/paper.toml runs/paper --partition=short
#   scripts/slurm_submit.sh configs/claim.toml runs/claim --partition=short   # a sweep grid
#
# A grid file (one with [[axis]] tables) submits the whole sweep the same way: prep runs the
# plan's `reproduce --until sfa` lines (one per SFA model), the array its train-agent lines
# (every cell's runs), eval its `sweep --report-only` line (each cell's report and the claim
# table).
#
# 1. prep: `sfa-icac reproduce --until sfa`: the frames and the SFA model (skipped when they are
#    up to date, so a resubmission costs seconds here);
# 2. agents: an array job (scripts/slurm_array.sh), task i = train-agent line i of
#    `sfa-icac plan`, at most MAX_TASKS at once (`%M`), after prep succeeded (afterok);
# 3. eval: the plan's last line (OUT/report/), after every task succeeded (afterok).
#
# Every run line passes --resume, so the same command is also how to resubmit after a task was
# cut off (time limit, preemption, node failure): the frames and the model are skipped, finished
# runs are left as they are (the line says "already complete"), cut-off runs continue from their
# checkpoint, and eval runs once all are done. When a task fails, Slurm cancels the eval job
# (--kill-on-invalid-dep); the output of each task says what happened.
#
# --set KEY=VALUE (before the sbatch options) overrides the config on every line, as for
# reproduce. The sbatch options go to all three jobs (a partition, an account, a QOS).
# Environment:
#   B                 the binary (default target/release/sfa-icac; built if missing)
#   RUNS_PER_PROCESS  agent runs per array task, in lock-step (default 1: a task per run; with
#                     more, give each task more cores and memory through AGENT_SBATCH)
#   MAX_TASKS         array tasks at once (default 16)
#   PREP_SBATCH, AGENT_SBATCH, EVAL_SBATCH
#                     more sbatch options for one job, e.g. AGENT_SBATCH="--time=04:00:00"
#                     (they come after the defaults and the common options, so they win)
# Files: OUT/slurm/{plan.txt,agents.txt,eval.txt} and the jobs' output, OUT/slurm/*.out (the
# agent tasks' console: the runs' progress and one summary line per run).
# Works without slurmdbd: it watches with squeue and scontrol, never sacct.
set -euo pipefail
cd "$(dirname "$0")/.."

usage() {
  sed -n '2,7p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
}
[ $# -ge 2 ] || usage
config=$1
out=$2
shift 2
[ -f "$config" ] || { echo "slurm_submit: config $config: no such file" >&2; exit 2; }
sets=()
while [ $# -ge 2 ] && [ "$1" = --set ]; do
  sets+=(--set "$2")
  shift 2
done
for t in sbatch squeue; do
  command -v "$t" >/dev/null || { echo "slurm_submit: $t not found: run this on a Slurm login node" >&2; exit 2; }
done

B=${B:-$PWD/target/release/sfa-icac}
if [ ! -x "$B" ]; then
  echo "slurm_submit: building $B ..."
  cargo build --release
fi
B=$(realpath "$B")
mkdir -p "$out/slurm"
out=$(realpath "$out")
config=$(realpath "$config")
dir="$out/slurm"

# A second submission while the first one's jobs are still queued or running would start two
# processes on the same logs: refuse (the jobs carry OUT as their comment).
busy=$(squeue -h -o '%i %k' | awk -v o="$out" '$2 == o { print $1 }' | tr '\n' ' ')
if [ -n "$busy" ]; then
  echo "slurm_submit: jobs of $out are still queued or running: $busy" >&2
  echo "  wait for them (squeue -j ...) or cancel them (scancel ...), then submit again" >&2
  exit 1
fi

if grep -q '^\[\[axis\]\]' "$config"; then
  "$B" sweep --grid "$config" "${sets[@]}" --out "$out" --plan \
    --runs-per-process "${RUNS_PER_PROCESS:-1}" >"$dir/plan.txt.tmp"
else
  "$B" plan --config "$config" "${sets[@]}" --out "$out" --runs-per-process "${RUNS_PER_PROCESS:-1}" \
    >"$dir/plan.txt.tmp"
fi
mv "$dir/plan.txt.tmp" "$dir/plan.txt"
grep ' train-agent ' "$dir/plan.txt" >"$dir/agents.txt"
tail -n 1 "$dir/plan.txt" >"$dir/eval.txt"
n=$(wc -l <"$dir/agents.txt")
if grep -q '^\[\[axis\]\]' "$config"; then
  # The prep job: each SFA model's `reproduce --until sfa` line (skipped when up to date).
  grep ' reproduce ' "$dir/plan.txt" >"$dir/prep.txt"
  prep_cmd=$(printf '%q ' bash -e "$dir/prep.txt")
else
  # The prep job: reproduce up to the SFA model, with the config and overrides of the plan.
  prep_cmd=$(printf '%q ' "$B" reproduce --config "$config" "${sets[@]}" --out "$out" --until sfa)
fi

common=(--parsable --comment="$out")
# shellcheck disable=SC2206  # the *_SBATCH variables are word lists on purpose
prep_extra=(${PREP_SBATCH:-})
# shellcheck disable=SC2206
agent_extra=(${AGENT_SBATCH:-})
# shellcheck disable=SC2206
eval_extra=(${EVAL_SBATCH:-})
id() { cut -d';' -f1; }  # --parsable prints ID or ID;CLUSTER

prep=$(sbatch "${common[@]}" --job-name=sfa-icac-prep --cpus-per-task=4 --mem=8G \
  --time=02:00:00 --output="$dir/prep-%j.out" "$@" "${prep_extra[@]}" \
  --wrap="exec $prep_cmd" | id)
agents=$(sbatch "${common[@]}" --dependency="afterok:$prep" --kill-on-invalid-dep=yes \
  --array="1-$n%${MAX_TASKS:-16}" --export="ALL,PLAN=$dir/agents.txt" \
  --output="$dir/agent-%A_%a.out" "$@" "${agent_extra[@]}" scripts/slurm_array.sh | id)
evalj=$(sbatch "${common[@]}" --dependency="afterok:$agents" --kill-on-invalid-dep=yes \
  --job-name=sfa-icac-eval --cpus-per-task=1 --mem=4G --time=01:00:00 \
  --output="$dir/eval-%j.out" "$@" "${eval_extra[@]}" --wrap="exec $(cat "$dir/eval.txt")" | id)

cat <<EOF
slurm_submit: 3 jobs for $out
  prep   $prep    frames and the SFA model   -> $dir/prep-$prep.out
  agents $agents  $n array tasks, ${MAX_TASKS:-16} at once  -> $dir/agent-${agents}_*.out
  eval   $evalj   the report                 -> $out/report/
watch:   squeue -j $prep,$agents,$evalj      (a job's end state: scontrol show job ID)
resume:  the same command again (after a time limit, a failure, a cancel)
EOF
