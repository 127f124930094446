#!/usr/bin/env bash
# The test command of the README: set-up, format and lint checks, then every test.
#
# Lints and tests share one compilation: clippy's driver compiles our crate (every target)
# with its lints as errors and with code generation, so the test binaries are what it built;
# dependencies are compiled once, by rustc. (`cargo clippy` would compile everything a second
# time, in check mode, ~3 min on 2 cores.) The lints are those of
# `cargo clippy --all-targets -- -D warnings`, which stays the command to run by hand.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh >/dev/null
export NODEVICE_SELECT=1
cargo fmt --check
driver="$(rustc --print sysroot)/bin/clippy-driver"
if [ -x "$driver" ]; then
  # CLIPPY_ARGS is how `cargo clippy` passes `-- -D warnings` to the driver.
  RUSTC_WORKSPACE_WRAPPER="$driver" CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__" \
    cargo test --all-targets
else
  cargo clippy --all-targets --quiet -- -D warnings
  cargo test --all-targets
fi
