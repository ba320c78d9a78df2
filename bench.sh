#!/usr/bin/env bash
# Latency benchmark of the pipeline, per hop and end to end, against the bare transport, in one run (about
# 6.5 minutes on 2 cores). Builds the release binaries, then runs target/release/selforg-bench, which:
#
#   1. measures the limits: a cross-process ping-pong with the pipeline's 120-byte RawSample over raw iceoryx2,
#      over the protocol crate (a pipeline hop), and over a Unix domain socket, each blocking and busy-poll,
#      back to back with ping and pong on different CPUs (and on one CPU, the best case), blocking paced at
#      each pipeline load (waking an idle process costs more), and with raw's fan-out of 3 receivers;
#   2. runs the pipeline through ./launch.sh, open loop at 100 Hz, 1 kHz and 10 kHz (sensor-sim sends each
#      sample at its intended time; raw_to_nav_intended counts from that time, so there is no coordinated
#      omission) and as fast as possible, for four wait settings: blocking, blocking-pinned (launch.sh --pin:
#      sensor-sim, compensator, recorder on CPU 0, the others on CPU 1; open loop only), busy-poll-path (the
#      compensator and the recorder spin), busy-poll-all (launch.sh --busy-poll, 1 kHz only);
#   3. finds the throughput: the as-fast-as-possible rate with zero loss, and open-loop runs at 25k ... 250k
#      samples/s until one loses a sample or cannot keep its rate (twice);
#   4. writes bench/latency.json and bench/latency.svg (run directories and histograms stay in bench/out).
#
#   ./bench.sh [selforg-bench options]      e.g. ./bench.sh --rates-hz 1000 --waits blocking
#   target/release/selforg-bench --help     every option; --show RUN_DIR prints a run's hop percentiles
#
# bench/latency.json (µs; every percentile object is {p50, p90, p99, p999, max, count}):
#   machine      {commit, cpus, cpu_model, virtualized, kernel, memory_gib, load_at_start, load_at_end}
#   settings     what was run
#   limits       {iceoryx2|bus|uds: {blocking|busy-poll: {one_way_us (RTT/2), forward_us, back_us, rtt_us,
#                 round_trips_per_s}}}: back to back, ping on CPU 0, pong on CPU 1
#   limits_same_core {iceoryx2|bus|uds: {blocking: the same with both on CPU 0}}
#   limits_paced {iceoryx2|uds: {blocking: {LOAD: the same, one round trip per period}}}
#   limits_fanout {transport, wait, subscribers: 3, back_to_back, paced {LOAD}}: iceoryx2 with raw's fan-out
#   pipeline     {blocking|blocking-pinned|busy-poll-path|busy-poll-all: {100hz|1000hz|10000hz|afap: {load, rate_hz, samples,
#                 busy_poll, published_rate_hz, complete, zero_loss, loss{...}, wall_s, load_1min_before, run_dir,
#                 machine_timer_lateness_us (how late a bench thread's 5 ms timer woke: the machine's own stalls),
#                 paths_us {raw_to_nav, raw_to_nav_steady (after the first 0.25 s), raw_to_nav_intended,
#                           raw_to_compensator, nav_to_recorder,
#                           raw_to_estimator, raw_to_recorder, estimate_to_compensator, estimate_to_supervisor,
#                           mode_to_estimator},
#                 p50_over_hop_limit {PATH: p50 / sum of its hops' back-to-back limits},
#                 raw_to_nav_vs_limit {hops, limit_p50_us, ratio_p50, adds_pct, uds_limit_p50_us,
#                                      paced_limit_p50_us, ratio_p50_paced, fanout_limit_p50_us,
#                                      ratio_p50_fanout, paced_two_hop_p999_us, steady_p999_over_paced_two_hop_p999,
#                                      same_core_limit_p50_us, ratio_p50_same_core},
#                 cpu_us_per_sample {sensor-sim, estimator, supervisor, compensator, recorder, total: CPU time
#                                    (user + kernel, from DIR/stats/NAME.json) per published sample}}}
#   throughput   {max_zero_loss_samples_per_s, afap_samples_per_s, afap_zero_loss, open_loop_max_sustained_hz,
#                 open_loop [{rate_hz, published_rate_hz, zero_loss, loss, sustained, raw_to_nav_intended_us}]}
#   comparison   {iceoryx2_vs_uds {WAIT: {iceoryx2_one_way_p50_us, uds_one_way_p50_us, uds_over_iceoryx2}},
#                 bus_over_iceoryx2_one_way_p50 {WAIT: ratio}, pipeline_adds_pct_raw_to_nav_p50 {WAIT/LOAD: %}}
#   targets      [{target, setting, measured, bound, met}]
# The full description is in the bench crate's docs (bench/src/lib.rs).
#
# The machine is shared: other work adds noise (machine.load_at_start/load_at_end say how busy it was).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
cd "$ROOT"
cargo build --release --quiet --bins
exec "$ROOT/target/release/selforg-bench" --root "$ROOT" --bin-dir "$ROOT/target/release" \
  --work "$ROOT/bench/out" --json "$ROOT/bench/latency.json" --svg "$ROOT/bench/latency.svg" "$@"
