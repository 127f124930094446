#!/usr/bin/env bash
# Installs what a fresh Debian/Ubuntu machine lacks to build and run sfa-icac:
#   - mesa-vulkan-drivers: Mesa's software Vulkan driver (lavapipe), so wgpu finds an adapter
#     without a GPU (it pulls in libvulkan1 and LLVM);
#   - fonts-dejavu-core: the font `eval` draws PNG plot labels with (SVGs need none);
#   - parallel: GNU parallel, to spread `sfa-icac plan`'s train-agent lines over cores or hosts
#     (tests/reproduce.rs uses it).
# The Rust toolchain is expected to be there already (rustup); we only check it.
# Idempotent: does nothing where everything is present.
set -euo pipefail

if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found: install Rust (https://rustup.rs) first" >&2
  exit 1
fi

# rust-toolchain.toml pins the version CI uses. When the installed toolchain is that version
# under another name (rustup's "stable"), link it under the pinned name, so that rustup needs
# no download (CI machines reach no toolchain server). Run outside the repository, where the
# pin does not apply.
pin=$(sed -n 's/^channel *= *"\([^"]*\)".*/\1/p' "$(dirname "$0")/../rust-toolchain.toml" 2>/dev/null || true)
if [ -n "$pin" ] && command -v rustup >/dev/null 2>&1; then
  if ! (cd / && rustup toolchain list) | grep -q "^$pin-"; then
    have=$(cd / && rustc --version | awk '{print $2}')
    host=$(cd / && rustc -vV | sed -n 's/^host: //p')
    if [ "$have" = "$pin" ]; then
      ln -s "$(cd / && rustc --print sysroot)" "${RUSTUP_HOME:-$HOME/.rustup}/toolchains/$pin-$host"
      echo "setup: linked the installed Rust $have as the pinned toolchain $pin"
    else
      echo "setup: rust-toolchain.toml pins Rust $pin, this machine's default is $have: rustup will fetch $pin" >&2
    fi
  fi
fi

missing=()
if ! { ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 && ldconfig -p | grep -q libvulkan.so.1; }; then
  missing+=(mesa-vulkan-drivers)
fi
if [ ! -e /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ]; then
  missing+=(fonts-dejavu-core)
fi
if ! parallel --version 2>/dev/null | grep -q "GNU parallel"; then  # moreutils has another one
  missing+=(parallel)
fi

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: lavapipe (Mesa software Vulkan), the plot font and GNU parallel are installed"
else
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "setup: no apt-get here; install ${missing[*]} (or your system's equivalents) yourself" >&2
    exit 1
  fi
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  echo "setup: installing ${missing[*]} ..."
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || { echo "setup: lavapipe still missing after install" >&2; exit 1; }
  echo "setup: installed ${missing[*]}"
fi
# Mesa's device-select layer prints "XDG_RUNTIME_DIR is invalid" on headless machines; the
# sfa-icac binary sets NODEVICE_SELECT=1 for itself.
