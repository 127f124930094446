#!/usr/bin/env bash
# Exploration-noise sweep on the sparse task with the true joint angles as state
# (`--observation joints`: no rendering, no SFA, ~4,000 steps/s): CACLA against ICAC with the
# paper's two intrinsic terms (our default weights) and ICAC with the perception error
# (novelty) alone, at several exploration noises sigma. It asks where ICAC's intrinsic reward
# helps CACLA explore when the state is perfect (docs/EXPERIMENTS.md "When the intrinsic reward helps").
#
#   bash scripts/noise_sweep.sh [OUT]          # default OUT = runs/noise_sweep
#   SEEDS=6 SIGMAS="0.3 0.5 1.0 1.7189" EPISODES=1000 JOBS=2 bash scripts/noise_sweep.sh
#   SETS="agent.standardize_goal=false" bash scripts/noise_sweep.sh runs/noise_sweep_metres
#
# SETS: extra config overrides (KEY=VALUE, space-separated) applied to every run, on top of
# the sweep's own; use a separate OUT for each SETS, since finished runs are kept by name.
#
# Measured here (2 cores, the defaults): about 40 minutes. Finished runs are kept: rerunning
# the same command only runs what is missing, then prints the table again.
set -euo pipefail
cd "$(dirname "$0")/.."

OUT=${1:-runs/noise_sweep}
SEEDS=${SEEDS:-6}
SIGMAS=${SIGMAS:-"0.3 0.5 1.0 1.7189"}
EPISODES=${EPISODES:-1000}
JOBS=${JOBS:-$(nproc)}
SETS=${SETS:-}
B=target/release/sfa-icac

cargo build --release --quiet
mkdir -p "$OUT"

# Every run: sparse reward, true joint angles. The ITM runs on the 3-D joint state (scaled to
# unit variance), so e_max is 0.5 instead of the 2.0 chosen for the 16 slow features: it gives
# 25-140 nodes here, as 2.0 gives 100-230 on the features.
run_one() { # sigma seed learner
  local sigma=$1 seed=$2 name=$3 agent=icac extra=() kv
  for kv in $SETS; do extra+=(--set "$kv"); done
  case $name in
    cacla) agent=cacla ;;
    icac_novelty) extra+=(--set agent.icac.w_lp=0 --set agent.icac.w_per=1) ;;
  esac
  local log="$OUT/sigma_$sigma/${name}_s$seed"
  # An interrupted run (checkpoint and log) continues; a checkpoint without its log cannot.
  if [[ -f "$log.mcap.ckpt" && -f "$log.mcap" ]]; then
    extra+=(--resume)
  else
    rm -f "$log.mcap.ckpt"
  fi
  "$B" train-agent --agent "$agent" --reward sparse --observation joints \
    --episodes "$EPISODES" --set agent.itm.e_max=0.5 --set "agent.cacla.sigma=$sigma" \
    "${extra[@]}" --seed "$seed" --out "$log.mcap" >"$log.log" 2>&1
  echo "  sigma $sigma $name seed $seed: $(tail -n 1 "$log.log" | sed 's/.*last [0-9]* episodes: //; s/ -> .*//')"
}
export -f run_one
export OUT EPISODES B SETS

jobs=()
for sigma in $SIGMAS; do
  mkdir -p "$OUT/sigma_$sigma"
  for ((s = 0; s < SEEDS; s++)); do
    for name in cacla icac icac_novelty; do
      # Done = a log without a checkpoint beside it (an interrupted run keeps its checkpoint
      # and is resumed by run_one).
      f="$OUT/sigma_$sigma/${name}_s$s.mcap"
      [[ -f "$f" && ! -f "$f.ckpt" ]] || jobs+=("$sigma $s $name")
    done
  done
done
echo "noise_sweep: ${#jobs[@]} runs to do under $OUT ($JOBS at a time)"
if ((${#jobs[@]} > 0)); then
  printf '%s\n' "${jobs[@]}" | xargs -P "$JOBS" -L 1 bash -c 'run_one "$@"' _
fi

# The table: per sigma and learner, the mean over seeds of the steps per episode over the last
# 200 training episodes, of the test episodes' steps (no noise), and on how many seeds the
# learner took fewer final steps than CACLA with the same seed.
echo
echo "sparse task, true joint angles, last $((EPISODES < 200 ? EPISODES : 200)) of $EPISODES episodes (random baseline: ~200 steps)"
printf '%-8s %-13s %5s %12s %12s %10s  %s\n' sigma learner seeds "final steps" "test steps" "vs CACLA" "per seed (final)"
for sigma in $SIGMAS; do
  for name in cacla icac icac_novelty; do
    awk -v sigma="$sigma" -v name="$name" -v dir="$OUT/sigma_$sigma" '
      function final(file,   line, m) {
        line = ""
        while ((getline l < file) > 0) line = l
        close(file)
        if (match(line, /mean steps [0-9.]+/)) return substr(line, RSTART + 11, RLENGTH - 11) + 0
        return -1
      }
      function test(file,   line) {
        line = ""
        while ((getline l < file) > 0) line = l
        close(file)
        if (match(line, /without noise: mean steps [0-9.]+/)) return substr(line, RSTART + 26, RLENGTH - 26) + 0
        return -1
      }
      BEGIN {
        n = 0; sf = 0; st = 0; better = 0; per = ""
        for (s = 0; s < 1000; s++) {
          f = dir "/" name "_s" s ".log"
          if ((getline l < f) <= 0) break
          close(f)
          x = final(f); if (x < 0) continue
          t = test(f)
          n++; sf += x; st += t; per = per sprintf(" %.0f", x)
          if (name != "cacla") { c = final(dir "/cacla_s" s ".log"); if (c >= 0 && x < c) better++ }
        }
        if (n == 0) exit
        vs = (name == "cacla") ? "-" : sprintf("%d/%d", better, n)
        printf "%-8s %-13s %5d %12.1f %12.1f %10s %s\n", sigma, name, n, sf / n, st / n, vs, per
      }'
  done
done
