#!/usr/bin/env bash
# Runs one pipeline (by default recorder, estimator, compensator, supervisor and sensor-sim under one iceoryx2
# prefix), waits for the scenario to end, stops everything cleanly and prints a summary. The launcher is the
# Rust program `selforg launch` (crate launcher/); this script builds it if needed and hands over.
#
#   ./launch.sh [--scenario FILE] [--out DIR] [--prefix P] [--pipeline FILE] [--busy-poll] [--pin] [--speed S]
#               [--no-respawn] [--max-restarts N] [--stable-s S] [--no-build] [--resume] [--progress auto|never]
#               [--kill NAME@WHEN]... [--stall NAME@WHEN:DURATION_S]... [--fault PARAM@AT_S:STEP[:RAMP_PER_S[:UNTIL_S]]]...
#               [--meter-fault METER@AT_S:KIND[:FACTOR[:UNTIL_S]]]...
#
# WHEN: SECONDS (wall seconds after sensor-sim's first sample), sim=SECONDS or cycle-end=N. Exit codes: 0 done,
# 1 failure, 2 configuration error (nothing started), 3 done but the estimation loop never closed (no cycle
# solved), 130/143 stopped by SIGINT/SIGTERM. More: --help of the launcher (this script passes it on) and
# docs/running.md. SELFORG_BIN_DIR picks the processes' binaries (tests).
#
# It builds what it runs: the launcher and the default pipeline's processes (pipelines/default.toml), not the
# bridge (zenoh, tokio) or the benchmarks; with --pipeline FILE, which may name any binary of the workspace, all
# of them. Binaries are picked by name (--bin), not by package (-p), so that cargo resolves features over the
# whole workspace: each crate is the same build as the tests' and is not compiled a second time for them.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
BUILD=1
BINS=(--bin selforg --bin compensator --bin estimator --bin recorder --bin supervisor --bin sensor-sim)
for arg in "$@"; do
  [[ $arg == --no-build ]] && BUILD=0
  [[ $arg == --pipeline || $arg == --pipeline=* ]] && BINS=(--workspace --bins)
done
if [[ $BUILD -eq 1 && -z "${SELFORG_BIN_DIR:-}" ]]; then
  (cd "$ROOT" && cargo build --release --quiet "${BINS[@]}") || { echo "launch.sh: build failed" >&2; exit 1; }
fi
SELFORG="${SELFORG_BIN_DIR:-${CARGO_TARGET_DIR:-$ROOT/target}/release}/selforg"
[[ -x $SELFORG ]] || SELFORG="${CARGO_TARGET_DIR:-$ROOT/target}/release/selforg"
[[ -x $SELFORG ]] || { echo "launch.sh: $SELFORG is missing: build with 'cargo build --release'" >&2; exit 2; }
export SELFORG_ROOT="$ROOT"
exec "$SELFORG" launch "$@"
