//! The latency benchmark of selforg: per hop and end to end, measured against what iceoryx2 itself (and a Unix
//! domain socket) can do on the same machine, in one run. `./bench.sh` runs it; benchmarks are never timed
//! pass/fail tests (the smoke test only checks that a tiny run writes a well-formed file).
//!
//! # Layout
//!
//! | module | what lives there |
//! |---|---|
//! | [`pingpong`] | the bare limits: a cross-process ping-pong over raw iceoryx2, over the `protocol` crate, over a Unix socket; blocking or busy-poll |
//! | [`pipeline`] | scenario files per load, `launch.sh` runs per wait setting, the hops, losses and rate of a run |
//! | [`suite`] | everything in order, `latency.json` and the picture |
//! | [`latency_json`] | `latency.json`'s one type, written by [`suite`] and read by [`tables`] |
//! | [`stats`] | percentiles in µs, percentile curves |
//! | [`plot`] | `latency.svg` |
//! | [`machine`] | what the benchmark ran on, and the commit it measured |
//! | [`scale`] | the scale benchmark: the reference day from 86 400 to 8.64 M samples, `scale.json` |
//! | [`tables`] | `docs/performance.md` generated from `scale.json`, `scale-1khz.json` and `latency.json` |
//! | [`loop_check`] | whether a run closed the loop (solutions, compensation, switches against the 1 Hz run), for the scale benchmark and the tests |
//! | `bin/selforg-pingpong` | one limit measurement (`ping`), and the echo role (`pong`) it spawns |
//! | `bin/selforg-bench` | the whole benchmark |
//! | `bin/selforg-scale` | the scale benchmark (`bench/scale.sh`) |
//! | `bin/selforg-perf-tables` | writes (or `--check`s) `docs/performance.md` |
//!
//! # How it measures
//!
//! - Every latency is `receiver's CLOCK_MONOTONIC after the sample is in hand − the stamp the sender took just
//!   before sending` (`origin_ns`, `published_ns`, `decided_ns`), recorded by the receiving process into an HDR
//!   histogram (1 ns … 60 s, 3 significant digits) saved as `DIR/latency/HOP.hdr`.
//! - Open loop: sensor-sim sends sample k at its intended time (the scenario's rate, `speed = 1`) whatever the
//!   pipeline does, and stamps that time in `intended_ns`; `raw_to_nav_intended` (recorder) counts from it, so a
//!   late sender or a stalled consumer is charged in full (no coordinated omission). `raw_to_nav` counts from the
//!   actual send (`origin_ns`).
//! - The limit of a hop is the bare ping-pong's one-way latency (RTT / 2) with the same payload (120 bytes) and
//!   the same wait as the receiving process; a path's limit is the sum over its hops (raw → nav has two:
//!   sensor-sim → compensator, compensator → recorder). Ping and pong are pinned to two CPUs: left alone, the
//!   scheduler puts a back-to-back pair on one CPU or two from run to run, and a blocking hop to another
//!   (idle) CPU costs several times a local context switch. Three versions: back to back, paced
//!   at the run's rate (blocking: the receiver has been idle for a period, as in the pipeline), and with the
//!   fan-out of `raw` (forward leg into the last of 3 receivers plus the back leg). A pinned run
//!   (`blocking-pinned`) has both hops on one CPU, so it is also compared with the one-CPU limit.
//! - Warm-up: `raw_to_nav_steady` is `raw_to_nav` without the samples of the first `settings.warmup_s` wall
//!   seconds of an open-loop run (processes connecting, pages faulting in, first-time code paths), built from
//!   the recorder's per-sample `nav.csv`; the ping-pongs leave out their first `pingpong_warmup` round trips
//!   the same way. `raw_to_nav` keeps everything, and the targets list both.
//!
//! # `latency.json`
//!
//! Times are µs; every percentile object is `{p50, p90, p99, p999, max, count}`.
//!
//! ```text
//! version, generated_unix_s, duration_s
//! machine            {commit, cpus, cpu_model, virtualized, kernel, memory_gib, load_at_start, load_at_end}
//! settings           what was run (rates_hz, samples, max_seconds, afap_samples, waits, pingpong_samples, ...)
//! limits             TRANSPORT (iceoryx2 | bus | uds) → WAIT (blocking | busy-poll) →
//!                      {one_way_us, forward_us, back_us, rtt_us, round_trips_per_s}      back to back,
//!                      ping on CPU 0 and pong on CPU 1 (settings.limit_placement)
//! limits_same_core   TRANSPORT → blocking → the same with ping and pong on CPU 0 (the best case)
//! limits_paced       TRANSPORT → blocking → LOAD (e.g. 1000hz) → the same, one round trip per period
//! limits_fanout      {transport: iceoryx2, wait: blocking, subscribers: 3, back_to_back, paced {LOAD}}: the
//!                      same with the fan-out of `raw` (the pong is the last of 3 receivers of each ping)
//! limit_errors       NAME → message, for a limit that could not be measured
//! pipeline           WAIT (blocking | blocking-pinned | busy-poll-path | busy-poll-all) →
//!                    LOAD (100hz | 1000hz | ... | afap; blocking-pinned and busy-poll-all: open loop only) →
//!                      {load, rate_hz, samples, busy_poll, published, published_s, published_rate_hz, complete,
//!                       zero_loss, loss {recorder_lost, nav_missing, estimator_raw_gaps, compensator_raw_gaps},
//!                       wall_s, load_1min_before, run_dir,
//!                       machine_timer_lateness_us (a bench thread's 5 ms timer, how late it woke during the
//!                         run: the machine's own stalls, which delay the pipeline's samples too),
//!                       paths_us {raw_to_nav, raw_to_nav_steady (open loop), raw_to_nav_intended,
//!                                 raw_to_compensator, nav_to_recorder,
//!                                 raw_to_estimator, raw_to_recorder, estimate_to_compensator,
//!                                 estimate_to_supervisor, mode_to_estimator},
//!                       p50_over_hop_limit {PATH → p50 / its limit},
//!                       raw_to_nav_vs_limit {hops, limit_p50_us, ratio_p50, adds_pct, uds_limit_p50_us,
//!                                            paced_limit_p50_us, ratio_p50_paced,
//!                                            fanout_limit_p50_us, ratio_p50_fanout,
//!                                            paced_two_hop_p999_us (the paced bare round trip's p99.9:
//!                                            two hops' tail at the run's rate), steady_p999_over_paced_two_hop_p999,
//!                                            same_core_limit_p50_us, ratio_p50_same_core (pinned)},
//!                       cpu_us_per_sample {PROCESS → its CPU time (user + kernel, DIR/stats/PROCESS.json) per
//!                                          published sample, total → the five together}}
//!                    (or {error} for a run that failed)
//! throughput         {max_zero_loss_samples_per_s, afap_samples_per_s, afap_zero_loss,
//!                     open_loop_max_sustained_hz, open_loop [{rate_hz, samples, published_rate_hz, zero_loss,
//!                     loss, sustained, raw_to_nav_intended_us}]}
//! comparison         {iceoryx2_vs_uds {WAIT → {iceoryx2_one_way_p50_us, uds_one_way_p50_us, uds_over_iceoryx2}},
//!                     bus_over_iceoryx2_one_way_p50 {WAIT → ratio},
//!                     pipeline_adds_pct_raw_to_nav_p50 {WAIT/LOAD → %}}
//! targets            [{target, setting, measured, bound, met}]
//! ```

pub mod latency_json;
pub mod loop_check;
pub mod machine;
pub mod pingpong;
pub mod pipeline;
pub mod plot;
pub mod scale;
pub mod stats;
pub mod suite;
pub mod tables;
