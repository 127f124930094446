#!/usr/bin/env bash
# The test command of the README: set-up, format and lint checks, then every test.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh >/dev/null
export NODEVICE_SELECT=1
cargo fmt --check
cargo clippy --all-targets --quiet -- -D warnings
cargo test --all-targets
