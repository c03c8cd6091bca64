#!/usr/bin/env bash
# Side-by-side decoding speed: evade's readers against the widely used Python readers of each
# format (numpy for AEDAT 2.0, dv-processing's EventStore and faery for AEDAT 4.0, faery for text,
# expelliarmus and faery for EVT 2.0 / 3.0 and DAT, rosbags for bags, mcap with
# mcap-ros2-support for MCAP), one core, into memory.
#
#   scripts/bench-peers.sh [N_EVENTS] [REPEATS]     (default 5000000 events, best of 3 repeats)
#
# evade's side is `read_speed read`: `EventReader::read_all` into one batch, the file opened and
# read inside the timed span, as each peer's call opens and reads its file.
#
# Installs the peers from PyPI into a virtual environment (target/bench-peers/venv), writes the
# same N synthetic DVS128 events in every format with evade (`read_speed gen`), and prints a
# markdown table of CPU seconds (user + sys, best of REPEATS; CPU time rather than wall time so
# that other work on the machine inflates it less). Each format is measured in three rounds of
# evade's reader, `evade info` and every peer, each side's best round counting, so that a slow
# phase of the machine falls on both sides (one round where the peers take seconds). Run it on
# an idle machine for final figures.
#
# Both sides ask for transparent huge pages on their large buffers: numpy advises them for every
# array of 4 MiB or more (madvise MADV_HUGEPAGE), and so does evade for its event vectors
# (`recording::bulk`). The glibc tunable below gives every other large malloc of every process
# here (the peers' own buffers) the same. BENCH_HUGEPAGES=0 measures with glibc's default
# instead.
set -euo pipefail
cd "$(dirname "$0")/.."
n="${1:-5000000}"
repeats="${2:-3}"
target="${CARGO_TARGET_DIR:-target}"
work="$target/bench-peers"
mkdir -p "$work"
if [ ! -x "$work/venv/bin/python" ]; then
  python3 -m venv "$work/venv"
fi
"$work/venv/bin/pip" install -q numpy dv-processing faery expelliarmus rosbags mcap mcap-ros2-support
cargo build --release -q -p evade-rigs --example read_speed
# BENCH_BASELINE=path/to/an/older/read_speed also times that build's readers (printed to
# stderr), for a before/after in the same run.
# BENCH_INFO=0 leaves out the `evade info` column (and the long release build of the binary).
# BENCH_EVADE=path/to/evade times that binary's `evade info` (for example the onboard build,
# `cargo build --release --no-default-features`) instead of building the default one.
evade_bin="-"
if [ -n "${BENCH_EVADE:-}" ]; then
  evade_bin="$BENCH_EVADE"
elif [ "${BENCH_INFO:-1}" != 0 ]; then
  cargo build --release -q --bin evade
  evade_bin="$target/release/evade"
fi
example="$target/release/examples/read_speed"
if [ ! -f "$work/data/events.bag" ] || [ "$(cat "$work/data/n" 2>/dev/null)" != "$n" ]; then
  "$example" gen "$work/data" "$n"
  echo "$n" > "$work/data/n"
fi
if [ "${BENCH_HUGEPAGES:-1}" != 0 ]; then
  export GLIBC_TUNABLES=glibc.malloc.hugetlb=1
fi
echo "load: $(uptime)"
taskset -c 0 "$work/venv/bin/python" scripts/bench_peers.py table "$work/data" "$example" \
  "$evade_bin" "$repeats"
