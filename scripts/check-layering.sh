#!/usr/bin/env bash
# The onboard crates must not link OpenCV: rigs and runtime stay small enough for an ARM
# flight computer, and so does the onboard build of the binary (`--no-default-features`:
# run, record, info, convert, devices, latency fit/bench with a DVS128, sim, eval).
# Fails if `cargo tree` of any of them mentions opencv, or if the onboard binary does not build.
# The runtime must not compile the simulator: rigs' `sim` feature stays off in its normal tree.
set -euo pipefail
cd "$(dirname "$0")/.."
check() {
  local what="$1" edges="$2"
  shift 2
  if cargo tree "$@" --locked --edges "$edges" 2>/dev/null | grep -i opencv; then
    echo "layering: $what depends on opencv" >&2
    exit 1
  fi
  # A failing cargo tree must not pass silently.
  cargo tree "$@" --locked >/dev/null
  echo "layering: $what has no opencv"
}
for crate in evade-rigs evade-runtime; do
  check "$crate" normal,build,dev -p "$crate"
done
check "the onboard evade (--no-default-features)" normal,build -p evade --no-default-features
check "evade-latency without its opencv feature" normal,build -p evade-latency --no-default-features
cargo build --locked --profile test --no-default-features --bin evade
echo "layering: the onboard evade builds"

# The runtime must not compile the simulator: rigs' `sim` feature stays off in its normal tree.
if cargo tree -p evade-runtime --locked -e normal -f '{p} {f}' | grep -E 'evade-rigs v[^ ]+ \([^)]*\) ([^ ]*,)?sim(,|$)'; then
  echo "layering: evade-runtime compiles the simulator (rigs' sim feature)" >&2
  exit 1
fi
cargo tree -p evade-runtime --locked -e normal >/dev/null
echo "layering: evade-runtime does not compile the simulator"
# ... and builds that way on its own (rigs without `sim`).
cargo check --locked -p evade-runtime --lib
echo "layering: evade-runtime builds without the simulator"
