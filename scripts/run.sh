#!/usr/bin/env bash
# The main job of the README: set-up, release build, then collect -> train-sfa -> train-agent.
#   bash scripts/run.sh [CONFIG] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
CONFIG=${1:-configs/paper.toml}
OUT=${2:-runs}
bash scripts/setup.sh
cargo build --release --quiet
B=target/release/sfa-icac
mkdir -p "$OUT"
$B collect --config "$CONFIG" --out "$OUT/frames.mcap"
HELD=$(grep -E '^\s*heldout_steps' "$CONFIG" | head -1 | sed 's/.*= *//' || true)
$B collect --config "$CONFIG" --seed 1000 ${HELD:+--steps $HELD} --out "$OUT/frames_heldout.mcap"
$B train-sfa --config "$CONFIG" --frames "$OUT/frames.mcap" --heldout "$OUT/frames_heldout.mcap" --out "$OUT/sfa.model"
$B train-agent --config "$CONFIG" --agent icac --reward sparse --sfa "$OUT/sfa.model" --out "$OUT/icac_sparse_s0.mcap"
echo "run.sh: outputs in $OUT/"
