#!/usr/bin/env bash
# The main job of the README: set-up, a release build, then the whole experiment with
# `sfa-icac reproduce` (frames -> SFA -> every agent run -> Table 1 and Fig. 2).
#
#   bash scripts/run.sh                       # the quick experiment (configs/quick.toml) -> runs/quick
#   bash scripts/run.sh configs/paper.toml    # the paper's size -> runs/paper
#   bash scripts/run.sh CONFIG OUT            # any config, any folder
#
# Run it again with the same arguments to continue after a stop (Ctrl-C, a crash, a reboot):
# finished steps are skipped, interrupted runs resume. It ends with Table 1 and the report's path.
set -euo pipefail
cd "$(dirname "$0")/.."
CONFIG=${1:-configs/quick.toml}
name=$(basename "$CONFIG" .toml)
OUT=${2:-runs/$name}
[ -f "$CONFIG" ] || { echo "run.sh: config $CONFIG: no such file" >&2; exit 2; }
bash scripts/setup.sh
echo "run.sh: building the release binary (the first build took 3.5 min on 2 cores, plus the crates' download) ..."
cargo build --release
B=target/release/sfa-icac
echo "run.sh: $B reproduce --config $CONFIG --out $OUT"
exec "$B" reproduce --config "$CONFIG" --out "$OUT"
