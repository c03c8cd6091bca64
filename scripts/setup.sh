#!/usr/bin/env bash
# Idempotent setup for evade on Debian/Ubuntu.
#
# Installs the system packages evade builds against (OpenCV for the calibrator, clang for the
# OpenCV bindings, libudev for serial-port discovery, pkg-config; the plot font is bundled in
# rigs/assets) when they are missing, and does nothing when they are all present. As root it installs them with apt-get; otherwise it prints
# the exact command to run and fails.
set -euo pipefail

packages=(libopencv-dev clang libclang-dev libudev-dev pkg-config fontconfig fonts-dejavu-core)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo is not on PATH; install a Rust toolchain (https://rustup.rs) first" >&2
  exit 1
fi

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all system packages present (${packages[*]})"
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  echo "setup: missing system packages: ${missing[*]}" >&2
  echo "setup: run as root:  apt-get update && apt-get install -y ${missing[*]}" >&2
  exit 1
fi

echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "setup: done"
