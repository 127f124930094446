#!/usr/bin/env bash
# Installs what a fresh Debian/Ubuntu machine lacks to build and run sfa-icac:
#   - Mesa's software Vulkan driver (lavapipe), so wgpu finds an adapter without a GPU;
#   - the Rust toolchain is expected to be there already (rustup); we only check it.
# Idempotent: does nothing where everything is present.
set -euo pipefail

have_lavapipe() {
  ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 && ldconfig -p | grep -q libvulkan.so.1
}

if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found: install Rust (https://rustup.rs) first" >&2
  exit 1
fi

if have_lavapipe; then
  echo "setup: lavapipe (Mesa software Vulkan) already installed"
else
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "setup: no apt-get here; install Mesa's Vulkan drivers (lavapipe) with your package manager" >&2
    exit 1
  fi
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  echo "setup: installing mesa-vulkan-drivers (lavapipe) ..."
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
    mesa-vulkan-drivers >/dev/null
  have_lavapipe || { echo "setup: lavapipe still missing after install" >&2; exit 1; }
  echo "setup: lavapipe installed"
fi
# Mesa's device-select layer prints "XDG_RUNTIME_DIR is invalid" on headless machines.
echo "setup: done (export NODEVICE_SELECT=1 to silence Mesa's device-select warning)"
