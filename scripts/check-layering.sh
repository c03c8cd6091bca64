#!/usr/bin/env bash
# The onboard crates must not link OpenCV: rigs and runtime stay small enough for an ARM
# flight computer. Fails if `cargo tree` of either mentions opencv.
set -euo pipefail
cd "$(dirname "$0")/.."
for crate in evade-rigs evade-runtime; do
  if cargo tree -p "$crate" --locked --edges normal,build,dev 2>/dev/null | grep -i opencv; then
    echo "layering: $crate depends on opencv" >&2
    exit 1
  fi
  # A failing cargo tree must not pass silently.
  cargo tree -p "$crate" --locked >/dev/null
  echo "layering: $crate has no opencv"
done
