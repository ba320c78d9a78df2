#!/usr/bin/env bash
# Scale benchmark: the reference day (scenarios/default.toml, 24 h simulated, gyro step at 12 h) at 1, 10 and
# 100 Hz = 86 400, 864 000 and 8 640 000 samples, as fast as possible through ./launch.sh, one run each
# (about 2 minutes). Writes bench/scale.json: per run the launch's and the publishing's wall time, samples/s,
# ns per sample, loss, the worst hop latency, each process's max RSS, the records' bytes per sample; and the
# cost per sample of the largest run over the 864 000-sample run's.
#
#   bench/scale.sh                          1, 10, 100 Hz
#   bench/scale.sh --rates-hz 1,10,100,1000 also 86.4 M samples (about 6 minutes more, ~20 GB of records
#                                           unless the scenario records less)
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
cargo build --release --quiet --bins
exec "$ROOT/target/release/selforg-scale" --root "$ROOT" --bin-dir "$ROOT/target/release" \
  --work "$ROOT/bench/out-scale" --json "$ROOT/bench/scale.json" "$@"
