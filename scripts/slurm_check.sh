#!/usr/bin/env bash
# The cluster path, checked on a real single-node Slurm on this machine (needs root):
#
#   sudo bash scripts/slurm_check.sh          # ~4 min on an idle 2-core machine
#
# 1. Installs slurm-wlm and munge if they are missing (Debian's packages), starts munged,
#    slurmctld and slurmd (one node with this machine's cores; no systemd, no slurmdbd), with
#    their config, state and logs in a temporary folder.
# 2. Submits the smoke experiment with scripts/slurm_submit.sh, waits for its three jobs, and
#    compares report/table1.csv with `reproduce`'s on the same config (byte for byte); then
#    `reproduce` on the Slurm-made folder must skip every stage. Then a smoke sweep grid (two
#    cells) through the same script: claim.csv and each cell's table1.csv must equal a local
#    `sweep`'s.
# 3. Longer runs (the smoke config with 3000 episodes): the array tasks get a one-minute time
#    limit and ask for SIGTERM 20 s before it, so the learning runs are cut off. Each must leave
#    a checkpoint; the same slurm_submit.sh command then resubmits, each cut-off run must resume
#    at the episode it reached (not 0), and Table 1 must equal that of an uninterrupted
#    `reproduce`.
# 4. Stops the daemons it started, whatever happened.
# Prints PASS or FAIL lines and the wall time; exits non-zero on the first failure.
# KEEP=1 keeps the folder (the jobs' output, the daemons' logs) for a look afterwards.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
t0=$(date +%s)
[ "$(id -u)" = 0 ] || { echo "slurm_check: needs root (it installs packages and starts daemons)" >&2; exit 2; }

say() { echo "slurm_check: $*"; }
fail() { echo "slurm_check: FAIL: $*" >&2; exit 1; }
pass() { echo "slurm_check: PASS: $*"; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  say "installing slurm-wlm and munge ..."
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq slurm-wlm munge >/dev/null
fi
say "$(slurmctld -V)"

B=${B:-$root/target/release/sfa-icac}
if [ ! -x "$B" ]; then
  say "building $B ..."
  cargo build --release --quiet
fi
export B NODEVICE_SELECT=1

work=$(mktemp -d /tmp/slurm-check.XXXXXX)
started=()
cleanup() {
  local p
  for p in "${started[@]}"; do kill "$p" 2>/dev/null || true; done
  sleep 1
  for p in "${started[@]}"; do kill -9 "$p" 2>/dev/null || true; done
  if [ -n "${KEEP:-}" ]; then say "kept $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT

# munge: the key the package made, the daemon as the munge user.
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  [ -s /etc/munge/munge.key ] || mungekey --create --keyfile=/etc/munge/munge.key
  chown munge:munge /etc/munge/munge.key
  chmod 400 /etc/munge/munge.key
  mkdir -p /run/munge /var/log/munge /var/lib/munge
  chown munge:munge /run/munge /var/log/munge /var/lib/munge
  runuser -u munge -- munged
  started+=("$(cat /run/munge/munged.pid)")
  munge -n | unmunge >/dev/null || fail "munged does not answer"
fi

host=$(hostname -s)
cpus=$(nproc)
mem=$(($(free -m | awk '/^Mem:/ { print $2 }') * 9 / 10))
mkdir -p "$work/state" "$work/spool"
export SLURM_CONF=$work/slurm.conf
cat >"$SLURM_CONF" <<EOF
ClusterName=check
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SwitchType=switch/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
MinJobAge=3600
KillWait=30
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=check Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -c -f "$SLURM_CONF"
for _ in $(seq 50); do [ -s "$work/slurmctld.pid" ] && break; sleep 0.2; done
started+=("$(cat "$work/slurmctld.pid")")
slurmd -f "$SLURM_CONF"
for _ in $(seq 50); do [ -s "$work/slurmd.pid" ] && break; sleep 0.2; done
started+=("$(cat "$work/slurmd.pid")")
for _ in $(seq 60); do
  [ "$(sinfo -h -o %t 2>/dev/null)" = idle ] && break
  sleep 1
done
[ "$(sinfo -h -o %t)" = idle ] || fail "the node is not idle: $(sinfo -h)"
say "Slurm up: node $host, $cpus CPUs, $mem MB ($SLURM_CONF)"

# The job ids in slurm_submit.sh's output.
ids() { awk '$1 == "prep" || $1 == "agents" || $1 == "eval" { print $2 }' "$1"; }
wait_jobs() {  # until none of these jobs (or array tasks) is queued or running
  local pattern
  pattern=$(printf '%s\n' "$@")
  while squeue -h -o %A | grep -qxF "$pattern"; do sleep 2; done
}
states() {  # "JOB STATE" for each job and each array task (scontrol: no slurmdbd needed)
  local j
  for j in "$@"; do
    scontrol -o show job "$j" | sed -E 's/^JobId=([0-9]+) .*JobState=([A-Z_]+).*/\1 \2/'
  done
}
submit() {  # OUT [--set ...]: slurm_submit.sh on the smoke config, then wait
  local out=$1
  shift
  # One node of $cpus cores: the prep job may not ask for more.
  PREP_SBATCH="--cpus-per-task=$cpus --mem=4G" bash scripts/slurm_submit.sh configs/smoke.toml \
    "$out" "$@" | tee "$work/submit.txt"
  # shellcheck disable=SC2046
  wait_jobs $(ids "$work/submit.txt")
  # shellcheck disable=SC2046
  states $(ids "$work/submit.txt") | tee "$work/states.txt"
}
reference() {  # OUT [--set ...]: the same experiment made by reproduce
  local out=$1
  shift
  "$B" reproduce --config configs/smoke.toml "$@" --out "$out" >"$out.log" 2>&1 ||
    fail "reproduce $out: $(tail -n 5 "$out.log")"
}
same_table() {
  cmp "$1/report/table1.csv" "$2/report/table1.csv" ||
    fail "table1.csv differs: $1 vs $2"
}

# 2. The smoke experiment.
t=$(date +%s)
submit "$work/smoke"
all_completed() { [ -s "$work/states.txt" ] && awk '$2 != "COMPLETED" { bad = 1 } END { exit bad }' "$work/states.txt"; }
all_completed || fail "not every job completed: $(cat "$work/states.txt")"
n=$(grep -c ' train-agent ' "$work/smoke/slurm/plan.txt")
pass "smoke: prep, $n agent tasks and eval completed in $(($(date +%s) - t)) s"
reference "$work/smoke_ref"
same_table "$work/smoke" "$work/smoke_ref"
pass "smoke: table1.csv byte-identical to reproduce's"
"$B" reproduce --config configs/smoke.toml --out "$work/smoke" >"$work/again.log" 2>&1
grep -q 'every stage was skipped' "$work/again.log" || fail "reproduce on the Slurm folder: $(cat "$work/again.log")"
pass "smoke: reproduce on the Slurm-made folder skips every stage"

# 2b. A sweep: a smoke grid (two cells that share the frames, the model and the cacla and
# random runs) through the same slurm_submit.sh, against `sweep` run here.
grid="$work/grid.toml"
cat >"$grid" <<GRID
base = "$PWD/configs/smoke.toml"
set = ['reproduce.rewards=["sparse"]']
[[axis]]
name = "window"
key = "agent.icac.average_window"
values = [2, 20]
GRID
t=$(date +%s)
PREP_SBATCH="--cpus-per-task=$cpus --mem=4G" bash scripts/slurm_submit.sh "$grid" "$work/sweep" |
  tee "$work/submit.txt"
# shellcheck disable=SC2046
wait_jobs $(ids "$work/submit.txt")
# shellcheck disable=SC2046
states $(ids "$work/submit.txt") | tee "$work/states.txt"
all_completed || fail "sweep: not every job completed: $(cat "$work/states.txt")"
"$B" sweep --grid "$grid" --out "$work/sweep_ref" >"$work/sweep_ref.log" 2>&1 ||
  fail "sweep $work/sweep_ref: $(tail -n 5 "$work/sweep_ref.log")"
cmp "$work/sweep/report/claim.csv" "$work/sweep_ref/report/claim.csv" ||
  fail "claim.csv differs between the Slurm sweep and the local one"
for cell in window=2 window=20; do
  same_table "$work/sweep/cells/$cell" "$work/sweep_ref/cells/$cell"
done
pass "sweep: $(grep -c ' train-agent ' "$work/sweep/slurm/plan.txt") agent tasks and the report completed in $(($(date +%s) - t)) s; claim.csv and both cells' table1.csv byte-identical to a local sweep's"

# 3. Longer runs, cut off by a one-minute time limit, then resubmitted.
long=(--set agent.episodes=3000 --set agent.checkpoint_every=100)
t=$(date +%s)
AGENT_SBATCH="--time=1 --signal=B:TERM@20" submit "$work/long" "${long[@]}"
cut=$(cat "$work"/long/slurm/agent-*.out | grep -c 'interrupted: resume with --resume' || true)
[ "$cut" -ge 1 ] || fail "no task was cut off by the time limit (raise the episodes)"
ckpts=$(find "$work/long/agents" -name '*.ckpt' | wc -l)
[ "$ckpts" -ge 1 ] || fail "the cut-off runs left no checkpoint"
states "$(awk '$1 == "eval" { print $2 }' "$work/submit.txt")" | grep -q ' CANCELLED$' ||
  fail "the eval job was not cancelled after the failed tasks"
pass "long: $cut run(s) cut off by the 1-minute limit, $ckpts checkpoint(s) left, eval cancelled"
mv "$work/long/slurm" "$work/long_first"
mkdir "$work/long/slurm"
submit "$work/long" "${long[@]}"
all_completed || fail "resubmission: not every job completed: $(cat "$work/states.txt")"
grep -h '^resuming ' "$work"/long/slurm/agent-*.out | tee "$work/resumed.txt"
[ "$(wc -l <"$work/resumed.txt")" -ge "$ckpts" ] || fail "not every cut-off run resumed"
if grep -q ' at episode 0 ' "$work/resumed.txt"; then fail "a run resumed at episode 0"; fi
# Each resumed where the cut-off task said it stopped ("AGENT REWARD seed S: N episodes ...
# [interrupted").
cat "$work"/long_first/agent-*.out | grep 'interrupted: resume with' |
  sed -E 's/^train-agent: ([a-z]+) ([a-z]+) seed ([0-9]+): ([0-9]+) episodes.*/\1_\2_s\3 \4/' |
  sort >"$work/stopped.txt"
sed -E 's/^resuming .*\/([a-z]+_[a-z]+_s[0-9]+)\.mcap at episode ([0-9]+) .*/\1 \2/' "$work/resumed.txt" |
  sort >"$work/resumed_at.txt"
cmp -s "$work/stopped.txt" "$work/resumed_at.txt" ||
  fail "the runs did not resume where they stopped: $(paste "$work/stopped.txt" "$work/resumed_at.txt")"
done_n=$(cat "$work"/long/slurm/agent-*.out | grep -c 'already complete' || true)
episodes=$(sed 's/.* at episode \([0-9]*\).*/\1/' "$work/resumed.txt" | paste -sd,)
pass "long: resubmitted: $(wc -l <"$work/resumed.txt") run(s) resumed at the episode where they stopped ($episodes), $done_n finished run(s) left as they were, everything completed; both submissions took $(($(date +%s) - t)) s"
reference "$work/long_ref" "${long[@]}"
same_table "$work/long" "$work/long_ref"
pass "long: table1.csv byte-identical to an uninterrupted reproduce's"
say "all checks passed in $(($(date +%s) - t0)) s"
