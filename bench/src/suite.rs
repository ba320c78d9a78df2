//! The whole benchmark in one run: the bare limits, the pipeline at every load and wait setting, the
//! throughput, then `latency.json` (layout in [`crate`] docs) and `latency.svg`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde_json::{Map, Value, json};

use crate::machine::Machine;
use crate::pingpong::{self, PingConfig, PingResult, Placement, Transport, Wait};
use crate::pipeline::{self, Env, RunResult, RunSpec, WaitSetting};
use crate::plot::{self, Curve, LIMIT, PALETTE, Panel, SAME_CORE, SOCKET};
use crate::stats::{Percentiles, curve, round3};

/// What to run.
#[derive(Debug, Clone)]
pub struct SuiteConfig {
    pub env: Env,
    /// `selforg-pingpong` (ping and pong roles).
    pub pingpong_exe: PathBuf,
    pub json_path: PathBuf,
    pub svg_path: PathBuf,
    /// Open-loop loads of the pipeline \[Hz\]; an as-fast-as-possible run is added for every wait setting but
    /// busy-poll-all.
    pub rates_hz: Vec<f64>,
    /// Samples per open-loop run, at most `max_seconds` worth (but at least `min_samples`).
    pub samples: u64,
    pub max_seconds: f64,
    pub min_samples: u64,
    /// Samples of the as-fast-as-possible run (also the throughput measurement).
    pub afap_samples: u64,
    /// Wait settings of the pipeline runs.
    pub waits: Vec<WaitSetting>,
    /// Loads of the busy-poll-all setting (five spinning processes on this machine's cores).
    pub busy_all_rates_hz: Vec<f64>,
    /// Round trips of each bare ping-pong, after `pingpong_warmup` unmeasured ones.
    pub pingpong_samples: u64,
    pub pingpong_warmup: u64,
    /// Wall seconds of each paced (same-rate) blocking ping-pong; 0 = none.
    pub paced_limit_seconds: f64,
    /// Wall seconds at the start of every open-loop run left out of `raw_to_nav_steady`.
    pub warmup_s: f64,
    /// Open-loop rates tried for the zero-loss throughput, in increasing order \[Hz\].
    pub throughput_rates_hz: Vec<f64>,
    /// Wall seconds of each of those runs.
    pub throughput_seconds: f64,
}

impl SuiteConfig {
    fn samples_at(&self, rate_hz: f64) -> u64 {
        ((rate_hz * self.max_seconds) as u64).clamp(self.min_samples.min(self.samples), self.samples)
    }

    /// The open-loop run of `wait` at `rate_hz`.
    fn open_loop(&self, wait: WaitSetting, rate_hz: f64) -> RunSpec {
        let samples = self.samples_at(rate_hz);
        let warmup_samples = ((rate_hz * self.warmup_s) as u64).min(samples / 2);
        RunSpec { wait, rate_hz: Some(rate_hz), samples, warmup_samples }
    }
}

/// The hops of the paths reported, by histogram stem: the processes receiving each hop in order (their wait
/// decides which limit applies).
pub fn path_receivers(stem: &str) -> Option<&'static [&'static str]> {
    Some(match stem {
        "raw_to_nav" | "raw_to_nav_steady" | "raw_to_nav_intended" => &["compensator", "recorder"],
        "raw_to_compensator" | "estimate_to_compensator" => &["compensator"],
        "nav_to_recorder" | "raw_to_recorder" => &["recorder"],
        "raw_to_estimator" | "mode_to_estimator" => &["estimator"],
        "estimate_to_supervisor" => &["supervisor"],
        _ => return None,
    })
}

/// Where the limits are measured: ping on CPU 0, pong on CPU 1 (the scheduler alone puts a back-to-back
/// ping-pong on one CPU or on two from one run to the next, and the blocking latency differs several times);
/// wherever the scheduler likes on a single-CPU machine.
pub fn primary_placement() -> Placement {
    if std::thread::available_parallelism().map_or(1, |n| n.get()) >= 2 {
        Placement::CrossCore(0, 1)
    } else {
        Placement::Free
    }
}

/// Subscribers of `raw` (estimator, compensator, recorder): the fan-out of the first hop of raw → nav.
pub const FANOUT_SUBSCRIBERS: usize = 3;

/// Order of the paths in `latency.json` (others follow by name).
pub const PATH_ORDER: [&str; 10] = [
    "raw_to_nav",
    "raw_to_nav_steady",
    "raw_to_nav_intended",
    "raw_to_compensator",
    "nav_to_recorder",
    "raw_to_estimator",
    "raw_to_recorder",
    "estimate_to_compensator",
    "estimate_to_supervisor",
    "mode_to_estimator",
];

/// Runs everything, writes the JSON and the picture, returns the JSON.
pub fn run(config: &SuiteConfig) -> anyhow::Result<Value> {
    let started = Instant::now();
    let mut machine = Machine::read();
    let limits_dir = config.env.work.join("limits");
    std::fs::create_dir_all(&config.env.work)?;

    // One ping-pong, saved under limits/NAME; a failure is noted, not fatal.
    let mut limit_errors = Map::new();
    let primary = primary_placement();
    let mut measure =
        |name: String, transport: Transport, wait: Wait, rate_hz: Option<f64>, fanout: usize, placement| {
            let samples = match rate_hz {
                Some(rate) => ((rate * config.paced_limit_seconds) as u64).clamp(50, config.pingpong_samples.max(50)),
                None => config.pingpong_samples,
            };
            progress(&format!("limit {name}: {samples} round trips"));
            let ping = PingConfig {
                transport,
                wait,
                samples,
                warmup: config.pingpong_warmup.min(samples),
                rate_hz,
                fanout,
                placement,
                pong_exe: config.pingpong_exe.clone(),
            };
            match pingpong::ping(&ping).and_then(|r| r.save(&limits_dir.join(&name)).map(|()| r)) {
                Ok(result) => {
                    progress(&format!("  one-way p50 {:.2} µs", Percentiles::of(&result.one_way).p50));
                    Some(result)
                }
                Err(e) => {
                    progress(&format!("  failed: {e:#}"));
                    limit_errors.insert(name, json!(format!("{e:#}")));
                    None
                }
            }
        };

    // 1. The bare limits, back to back.
    let mut limits: BTreeMap<(Transport, Wait), PingResult> = BTreeMap::new();
    for transport in Transport::ALL {
        for wait in Wait::ALL {
            let name = format!("{}-{}", transport.name(), wait.name());
            if let Some(r) = measure(name, transport, wait, None, 1, primary) {
                limits.insert((transport, wait), r);
            }
        }
    }
    // 1b. Blocking with ping and pong on one CPU: the best case (a local context switch instead of a wake-up of
    //     another CPU).
    let mut same_core: BTreeMap<Transport, PingResult> = BTreeMap::new();
    if primary != Placement::Free {
        for transport in Transport::ALL {
            let name = format!("{}-blocking-samecore", transport.name());
            if let Some(r) = measure(name, transport, Wait::Blocking, None, 1, Placement::SameCore(0)) {
                same_core.insert(transport, r);
            }
        }
    }
    // 2. The same, blocking, paced at the pipeline's rates (waking an idle process costs more than back to
    //    back), and raw iceoryx2 with the fan-out of `raw` (the last of FANOUT_SUBSCRIBERS receivers).
    let mut paced: BTreeMap<(Transport, u64), PingResult> = BTreeMap::new();
    let mut fanout: BTreeMap<Option<u64>, PingResult> = BTreeMap::new();
    let fanout_name = |rate: Option<f64>| {
        format!(
            "iceoryx2-blocking-fanout{FANOUT_SUBSCRIBERS}{}",
            rate.map_or(String::new(), |r| format!("-{}hz", r as u64))
        )
    };
    if let Some(r) = measure(fanout_name(None), Transport::Iceoryx2, Wait::Blocking, None, FANOUT_SUBSCRIBERS, primary)
    {
        fanout.insert(None, r);
    }
    if config.paced_limit_seconds > 0.0 {
        for &rate in &config.rates_hz {
            for transport in [Transport::Iceoryx2, Transport::Uds] {
                let name = format!("{}-blocking-{}hz", transport.name(), rate as u64);
                if let Some(r) = measure(name, transport, Wait::Blocking, Some(rate), 1, primary) {
                    paced.insert((transport, rate as u64), r);
                }
            }
            let name = fanout_name(Some(rate));
            if let Some(r) = measure(name, Transport::Iceoryx2, Wait::Blocking, Some(rate), FANOUT_SUBSCRIBERS, primary)
            {
                fanout.insert(Some(rate as u64), r);
            }
        }
    }

    // 3. The pipeline.
    let mut specs = Vec::new();
    for &wait in &config.waits {
        if wait == WaitSetting::BusyPollAll {
            for &rate in &config.busy_all_rates_hz {
                specs.push(config.open_loop(wait, rate));
            }
            continue;
        }
        for &rate in &config.rates_hz {
            specs.push(config.open_loop(wait, rate));
        }
        // Pinning is the layout for paced runs: an as-fast run goes faster with its load spread by the scheduler.
        if wait != WaitSetting::BlockingPinned {
            let samples = pipeline::afap_samples(config.afap_samples);
            specs.push(RunSpec { wait, rate_hz: None, samples, warmup_samples: 0 });
        }
    }
    let mut runs: Vec<(RunSpec, anyhow::Result<RunResult>)> = Vec::new();
    for (n, spec) in specs.into_iter().enumerate() {
        progress(&format!("pipeline {} {}: {} samples", spec.wait.name(), spec.load_name(), spec.samples));
        let result = run_pipeline(config, &spec, n);
        match &result {
            Ok(r) => progress(&format!(
                "  raw_to_nav p50 {:.1} µs, p99.9 {:.1} µs (after the warm-up {:.1} µs), {:.0} samples/s, loss {:?}; machine stalls up to {:.0} µs",
                r.hops.get("raw_to_nav").map_or(0.0, |h| Percentiles::of(h).p50),
                r.hops.get("raw_to_nav").map_or(0.0, |h| Percentiles::of(h).p999),
                r.hops.get(pipeline::STEADY_RAW_TO_NAV).map_or(f64::NAN, |h| Percentiles::of(h).p999),
                r.published_rate_hz(),
                r.loss,
                Percentiles::of(&r.machine_lateness).max
            )),
            Err(e) => progress(&format!("  failed: {e:#}")),
        }
        runs.push((spec, result));
    }

    // 4. Throughput: open loop at increasing rates until one loses samples or cannot be kept (each rate gets a
    //    second try, so one disturbance by other work on the machine does not end the ladder).
    let mut ladder: Vec<(RunSpec, anyhow::Result<RunResult>)> = Vec::new();
    'ladder: for (n, &rate) in config.throughput_rates_hz.iter().enumerate() {
        for attempt in 0..2 {
            let spec = RunSpec {
                wait: WaitSetting::Blocking,
                rate_hz: Some(rate),
                samples: ((rate * config.throughput_seconds) as u64).max(1),
                warmup_samples: 0,
            };
            progress(&format!(
                "throughput {rate} Hz: {} samples{}",
                spec.samples,
                if attempt > 0 { ", again" } else { "" }
            ));
            let result = run_pipeline(config, &spec, 1000 + 2 * n + attempt);
            let sustained = result.as_ref().is_ok_and(|r| sustains(r, rate));
            match &result {
                Ok(r) => progress(&format!(
                    "  published {:.0} samples/s, loss {:?}: {}",
                    r.published_rate_hz(),
                    r.loss,
                    if sustained { "sustained" } else { "not sustained" }
                )),
                Err(e) => progress(&format!("  failed: {e:#}")),
            }
            ladder.push((spec, result));
            if sustained {
                continue 'ladder;
            }
        }
        break;
    }

    machine.finish();
    let limit_set = LimitSet { back_to_back: &limits, same_core: &same_core, paced: &paced, fanout: &fanout };
    let report = build_report(config, &machine, &limit_set, limit_errors, &runs, &ladder, started.elapsed());
    if let Some(parent) = config.json_path.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(&config.json_path, serde_json::to_string_pretty(&report)? + "\n")?;
    draw(config, &machine, &limit_set, &runs)?;
    Ok(report)
}

fn run_pipeline(config: &SuiteConfig, spec: &RunSpec, n: usize) -> anyhow::Result<RunResult> {
    let prefix = format!("bench-{}-{n}", std::process::id());
    let expected_s = match spec.rate_hz {
        Some(rate) => spec.samples as f64 / rate,
        None => spec.samples as f64 / 20_000.0,
    };
    let cap = Duration::from_secs_f64(expected_s * 2.0 + 60.0);
    let result = pipeline::run(&config.env, spec, &prefix, cap);
    let _ = protocol::release_prefix(&prefix);
    result
}

/// An open-loop run at `rate` sustained it: nothing lost anywhere, and the sender kept the rate (within 3 %).
fn sustains(r: &RunResult, rate: f64) -> bool {
    r.complete && r.loss.is_zero() && r.published == r.spec.samples && r.published_rate_hz() >= 0.97 * rate
}

fn progress(line: &str) {
    eprintln!("selforg-bench: {line}");
}

fn limit_json(r: &PingResult) -> Value {
    json!({
        "one_way_us": Percentiles::of(&r.one_way),
        "forward_us": Percentiles::of(&r.forward),
        "back_us": Percentiles::of(&r.back),
        "rtt_us": Percentiles::of(&r.rtt),
        "round_trips_per_s": round3(r.rtt.count() as f64 / r.wall_s.max(1e-9)),
    })
}

/// p50 of the bare iceoryx2 one-way latency with the wait of each receiver on `stem`'s path, summed.
fn path_limit_p50(
    stem: &str,
    wait: WaitSetting,
    limits: &BTreeMap<(Transport, Wait), PingResult>,
    transport: Transport,
) -> Option<f64> {
    let receivers = path_receivers(stem)?;
    receivers
        .iter()
        .map(|process| {
            let w = if wait.busy_processes().contains(process) { Wait::BusyPoll } else { Wait::Blocking };
            limits.get(&(transport, w)).map(|r| Percentiles::of(&r.one_way).p50)
        })
        .sum()
}

#[allow(clippy::too_many_arguments)]
/// Every limit measured.
struct LimitSet<'a> {
    back_to_back: &'a BTreeMap<(Transport, Wait), PingResult>,
    /// Blocking, ping and pong on one CPU.
    same_core: &'a BTreeMap<Transport, PingResult>,
    /// Blocking, one round trip per period, by load \[Hz\].
    paced: &'a BTreeMap<(Transport, u64), PingResult>,
    /// Raw iceoryx2, blocking, FANOUT_SUBSCRIBERS subscribers: back to back (`None`) and by load.
    fanout: &'a BTreeMap<Option<u64>, PingResult>,
}

fn build_report(
    config: &SuiteConfig,
    machine: &Machine,
    set: &LimitSet<'_>,
    limit_errors: Map<String, Value>,
    runs: &[(RunSpec, anyhow::Result<RunResult>)],
    ladder: &[(RunSpec, anyhow::Result<RunResult>)],
    elapsed: Duration,
) -> Value {
    let (limits, paced) = (set.back_to_back, set.paced);
    // limits[transport][wait]
    let mut limits_json = Map::new();
    for transport in Transport::ALL {
        let mut by_wait = Map::new();
        for wait in Wait::ALL {
            if let Some(r) = limits.get(&(transport, wait)) {
                by_wait.insert(wait.name().into(), limit_json(r));
            }
        }
        limits_json.insert(transport.name().into(), Value::Object(by_wait));
    }
    let mut paced_json = Map::new();
    for ((transport, rate), r) in paced {
        let entry = paced_json.entry(transport.name()).or_insert_with(|| json!({ "blocking": {} }));
        entry["blocking"][format!("{rate}hz")] = limit_json(r);
    }

    // pipeline[wait][load]
    let mut pipeline_json = Map::new();
    let mut targets = Vec::new();
    let mut adds = Map::new();
    for (spec, result) in runs {
        let wait_entry = pipeline_json.entry(spec.wait.name()).or_insert_with(|| Value::Object(Map::new()));
        let value = match result {
            Ok(r) => {
                let (value, raw_to_nav) = run_json(r, set);
                if let (Some(_), Some(RawToNav { p50, p999, p999_steady, limit, paced_limit, same_core_limit })) =
                    (spec.rate_hz, raw_to_nav)
                {
                    let setting = format!("{}/{}", spec.wait.name(), spec.load_name());
                    adds.insert(setting.clone(), json!(round3((p50 / limit - 1.0) * 100.0)));
                    match spec.wait {
                        WaitSetting::Blocking | WaitSetting::BlockingPinned => {
                            targets.push(target(
                                "blocking: raw_to_nav p50 / sum of the bare blocking per-hop limits (back to back, across CPUs) ≤ 1.25",
                                &setting,
                                p50 / limit,
                                1.25,
                            ));
                            if let Some(paced_limit) = paced_limit {
                                targets.push(target(
                                    "blocking: raw_to_nav p50 / sum of the bare blocking per-hop limits (same rate, across CPUs) ≤ 1.25",
                                    &setting,
                                    p50 / paced_limit,
                                    1.25,
                                ));
                            }
                            if let Some(same_core_limit) = same_core_limit {
                                targets.push(target(
                                    "blocking: raw_to_nav p50 / sum of the bare blocking per-hop limits (back to back, one CPU, as pinned) ≤ 1.25",
                                    &setting,
                                    p50 / same_core_limit,
                                    1.25,
                                ));
                            }
                            if let Some(p999_steady) = p999_steady {
                                targets.push(target(
                                    "blocking: raw_to_nav p99.9 [µs] < 1000 (after the warm-up)",
                                    &setting,
                                    p999_steady,
                                    1000.0,
                                ));
                            }
                            targets.push(target(
                                "blocking: raw_to_nav p99.9 [µs] < 1000 (whole run, start-up included)",
                                &setting,
                                p999,
                                1000.0,
                            ));
                        }
                        WaitSetting::BusyPollPath | WaitSetting::BusyPollAll => targets.push(target(
                            "busy-poll: raw_to_nav p50 / sum of the bare busy-poll per-hop limits ≤ 2",
                            &setting,
                            p50 / limit,
                            2.0,
                        )),
                    }
                }
                value
            }
            Err(e) => json!({ "error": format!("{e:#}") }),
        };
        wait_entry[spec.load_name()] = value;
    }

    // Throughput.
    let afap = runs.iter().find_map(|(s, r)| match r {
        Ok(r) if s.wait == WaitSetting::Blocking && s.rate_hz.is_none() => Some(r),
        _ => None,
    });
    let afap_rate = afap.filter(|r| r.complete && r.loss.is_zero()).map_or(0.0, RunResult::published_rate_hz);
    let mut ladder_json = Vec::new();
    let mut paced_max = 0.0f64;
    for (spec, result) in ladder {
        let rate = spec.rate_hz.unwrap_or(0.0);
        ladder_json.push(match result {
            Ok(r) => {
                let ok = sustains(r, rate);
                if ok {
                    paced_max = paced_max.max(rate);
                }
                json!({
                    "rate_hz": rate,
                    "samples": spec.samples,
                    "published_rate_hz": round3(r.published_rate_hz()),
                    "zero_loss": r.complete && r.loss.is_zero(),
                    "loss": r.loss,
                    "sustained": ok,
                    "raw_to_nav_intended_us": r.hops.get("raw_to_nav_intended").map(Percentiles::of),
                })
            }
            Err(e) => json!({ "rate_hz": rate, "error": format!("{e:#}"), "sustained": false }),
        });
    }
    let throughput = afap_rate.max(paced_max);
    targets.push(target(
        "throughput: raw samples per second with zero loss ≥ 200000",
        if afap_rate >= paced_max { "blocking/afap" } else { "open-loop ladder" },
        throughput,
        200_000.0,
    ));

    let mut comparison = Map::new();
    let mut vs_uds = Map::new();
    let mut bus_over = Map::new();
    for wait in Wait::ALL {
        let p50 = |t: Transport| limits.get(&(t, wait)).map(|r| Percentiles::of(&r.one_way).p50);
        if let (Some(iox), Some(uds)) = (p50(Transport::Iceoryx2), p50(Transport::Uds)) {
            vs_uds.insert(
                wait.name().into(),
                json!({
                    "iceoryx2_one_way_p50_us": iox,
                    "uds_one_way_p50_us": uds,
                    "uds_over_iceoryx2": round3(uds / iox),
                }),
            );
        }
        if let (Some(iox), Some(bus)) = (p50(Transport::Iceoryx2), p50(Transport::Bus)) {
            bus_over.insert(wait.name().into(), json!(round3(bus / iox)));
        }
    }
    comparison.insert("iceoryx2_vs_uds".into(), Value::Object(vs_uds));
    comparison.insert("bus_over_iceoryx2_one_way_p50".into(), Value::Object(bus_over));
    comparison.insert("pipeline_adds_pct_raw_to_nav_p50".into(), Value::Object(adds));

    json!({
        "version": 1,
        "generated_unix_s": std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()),
        "duration_s": round3(elapsed.as_secs_f64()),
        "machine": machine,
        "settings": {
            "payload_bytes": size_of::<protocol::payloads::RawSample>(),
            "limit_placement": primary_placement().name(),
            "rates_hz": config.rates_hz,
            "samples": config.samples,
            "max_seconds": config.max_seconds,
            "afap_samples": config.afap_samples,
            "waits": config.waits.iter().map(|w| w.name()).collect::<Vec<_>>(),
            "busy_all_rates_hz": config.busy_all_rates_hz,
            "pingpong_samples": config.pingpong_samples,
            "pingpong_warmup": config.pingpong_warmup,
            "paced_limit_seconds": config.paced_limit_seconds,
            "warmup_s": config.warmup_s,
            "throughput_rates_hz": config.throughput_rates_hz,
            "throughput_seconds": config.throughput_seconds,
        },
        "limits": limits_json,
        "limits_same_core": set
            .same_core
            .iter()
            .map(|(t, r)| (t.name().to_string(), json!({ "blocking": limit_json(r) })))
            .collect::<Map<String, Value>>(),
        "limits_paced": paced_json,
        "limits_fanout": {
            "transport": "iceoryx2",
            "wait": "blocking",
            "subscribers": FANOUT_SUBSCRIBERS,
            "back_to_back": set.fanout.get(&None).map(limit_json),
            "paced": set
                .fanout
                .iter()
                .filter_map(|(rate, r)| Some((format!("{}hz", (*rate)?), limit_json(r))))
                .collect::<Map<String, Value>>(),
        },
        "limit_errors": limit_errors,
        "pipeline": pipeline_json,
        "throughput": {
            "max_zero_loss_samples_per_s": round3(throughput),
            "afap_samples_per_s": round3(afap_rate),
            "afap_zero_loss": afap.is_some_and(|r| r.complete && r.loss.is_zero()),
            "open_loop_max_sustained_hz": paced_max,
            "open_loop": ladder_json,
        },
        "comparison": comparison,
        "targets": targets,
    })
}

fn target(name: &str, setting: &str, measured: f64, bound: f64) -> Value {
    let met = if name.starts_with("throughput") {
        measured >= bound
    } else if name.contains("< ") {
        measured < bound
    } else {
        measured <= bound
    };
    json!({ "target": name, "setting": setting, "measured": round3(measured), "bound": bound, "met": met })
}

/// What the targets need of one run's raw → nav \[µs\].
struct RawToNav {
    p50: f64,
    p999: f64,
    /// p99.9 after the warm-up (open-loop runs).
    p999_steady: Option<f64>,
    /// Sum of the one-CPU per-hop limits, for pinned runs (both hops of the path run on one CPU).
    same_core_limit: Option<f64>,
    /// Sum of the back-to-back per-hop limits.
    limit: f64,
    /// Sum of the same-rate (paced) per-hop limits, for blocking open-loop runs.
    paced_limit: Option<f64>,
}

/// One pipeline run as JSON, and its raw → nav summary when known.
fn run_json(r: &RunResult, set: &LimitSet<'_>) -> (Value, Option<RawToNav>) {
    let (limits, paced) = (set.back_to_back, set.paced);
    let mut paths = Map::new();
    let mut stems: Vec<&String> = r.hops.keys().collect();
    stems.sort_by_key(|s| (PATH_ORDER.iter().position(|p| p == s).unwrap_or(PATH_ORDER.len()), s.as_str()));
    let mut ratios = Map::new();
    for stem in stems {
        let p = Percentiles::of(&r.hops[stem]);
        paths.insert(stem.clone(), json!(p));
        if let Some(limit) = path_limit_p50(stem, r.spec.wait, limits, Transport::Iceoryx2)
            && p.count > 0
            && limit > 0.0
        {
            ratios.insert(stem.clone(), json!(round3(p.p50 / limit)));
        }
    }
    let raw_to_nav = r.hops.get("raw_to_nav").map(Percentiles::of).filter(|p| p.count > 0);
    let limit = path_limit_p50("raw_to_nav", r.spec.wait, limits, Transport::Iceoryx2);
    let uds_limit = path_limit_p50("raw_to_nav", r.spec.wait, limits, Transport::Uds);
    // Blocking: the fan-out ping-pong's forward leg (into the last of the raw receivers) plus its back leg (a
    // single-subscriber hop), at the run's rate when measured there.
    let fanout_limit = r
        .spec
        .wait
        .blocks()
        .then(|| set.fanout.get(&r.spec.rate_hz.map(|rate| rate as u64)).or(set.fanout.get(&None)))
        .flatten()
        .map(|l| Percentiles::of(&l.forward).p50 + Percentiles::of(&l.back).p50);
    let paced_limit = r
        .spec
        .rate_hz
        .filter(|_| r.spec.wait.blocks())
        .and_then(|rate| paced.get(&(Transport::Iceoryx2, rate as u64)))
        .map(|l| 2.0 * Percentiles::of(&l.one_way).p50);
    // The tail of two bare hops at the run's rate: the paced ping-pong's round trip (ping → pong → ping).
    let paced_two_hop_p999 = r
        .spec
        .rate_hz
        .filter(|_| r.spec.wait.blocks())
        .and_then(|rate| paced.get(&(Transport::Iceoryx2, rate as u64)))
        .map(|l| Percentiles::of(&l.rtt).p999);
    let same_core_limit = (r.spec.wait == WaitSetting::BlockingPinned)
        .then(|| set.same_core.get(&Transport::Bus))
        .flatten()
        .map(|l| 2.0 * Percentiles::of(&l.one_way).p50);
    let p999_steady =
        r.hops.get(pipeline::STEADY_RAW_TO_NAV).map(Percentiles::of).filter(|p| p.count > 0).map(|p| p.p999);
    let vs_limit = match (raw_to_nav, limit) {
        (Some(p), Some(limit)) if limit > 0.0 => json!({
            "hops": 2,
            "limit_p50_us": round3(limit),
            "ratio_p50": round3(p.p50 / limit),
            "adds_pct": round3((p.p50 / limit - 1.0) * 100.0),
            "uds_limit_p50_us": uds_limit.map(round3),
            "paced_limit_p50_us": paced_limit.map(round3),
            "ratio_p50_paced": paced_limit.map(|l| round3(p.p50 / l)),
            "fanout_limit_p50_us": fanout_limit.map(round3),
            "ratio_p50_fanout": fanout_limit.map(|l| round3(p.p50 / l)),
            "paced_two_hop_p999_us": paced_two_hop_p999.map(round3),
            "steady_p999_over_paced_two_hop_p999": paced_two_hop_p999.zip(p999_steady).map(|(l, p)| round3(p / l)),
            "same_core_limit_p50_us": same_core_limit.map(round3),
            "ratio_p50_same_core": same_core_limit.map(|l| round3(p.p50 / l)),
        }),
        _ => Value::Null,
    };
    let value = json!({
        "load": if r.spec.rate_hz.is_some() { "open-loop" } else { "as-fast-as-possible" },
        "rate_hz": r.spec.rate_hz,
        "samples": r.spec.samples,
        "busy_poll": r.spec.wait.busy_processes(),
        "published": r.published,
        "published_s": r.published_s,
        "published_rate_hz": round3(r.published_rate_hz()),
        "complete": r.complete,
        "zero_loss": r.complete && r.loss.is_zero(),
        "loss": r.loss,
        "wall_s": round3(r.wall_s),
        "load_1min_before": r.load_before,
        "machine_timer_lateness_us": Percentiles::of(&r.machine_lateness),
        "run_dir": r.dir.display().to_string(),
        "paths_us": paths,
        "p50_over_hop_limit": ratios,
        "raw_to_nav_vs_limit": vs_limit,
    });
    let summary = match (raw_to_nav, limit) {
        (Some(p), Some(l)) if l > 0.0 => {
            Some(RawToNav { p50: p.p50, p999: p.p999, p999_steady, limit: l, paced_limit, same_core_limit })
        }
        _ => None,
    };
    (value, summary)
}

fn draw(
    config: &SuiteConfig,
    machine: &Machine,
    set: &LimitSet<'_>,
    runs: &[(RunSpec, anyhow::Result<RunResult>)],
) -> anyhow::Result<()> {
    let (limits, paced) = (set.back_to_back, set.paced);
    let waits: Vec<WaitSetting> = {
        let mut w: Vec<WaitSetting> = runs.iter().map(|(s, _)| s.wait).collect();
        w.dedup();
        w
    };
    let placement_label = match primary_placement() {
        Placement::CrossCore(a, b) => format!("CPU {a} → {b}"),
        _ => "back to back".to_string(),
    };
    let limit_curves = |wait: Wait, hops: f64| -> Vec<Curve> {
        let mut out = Vec::new();
        for (transport, color, what) in
            [(Transport::Iceoryx2, LIMIT, "iceoryx2"), (Transport::Uds, SOCKET, "Unix socket")]
        {
            if let Some(l) = limits.get(&(transport, wait)) {
                out.push(Curve {
                    label: format!("limit: {}{what}, {}", if hops > 1.0 { "2 × " } else { "" }, placement_label),
                    points: curve(&l.one_way, hops),
                    color,
                    dashed: true,
                });
            }
        }
        if wait == Wait::Blocking
            && let Some(l) = set.same_core.get(&Transport::Iceoryx2)
        {
            out.push(Curve {
                label: format!("limit: {}iceoryx2, one CPU", if hops > 1.0 { "2 × " } else { "" }),
                points: curve(&l.one_way, hops),
                color: SAME_CORE,
                dashed: true,
            });
        }
        out
    };
    let mut top = Vec::new();
    let mut bottom = Vec::new();
    // The load of the bottom row: 1 kHz when it was run, else the first open-loop load.
    let reference =
        config.rates_hz.iter().copied().find(|r| (*r - 1000.0).abs() < 0.5).or(config.rates_hz.first().copied());
    for wait in waits {
        let limit_wait = if wait.path_spins() { Wait::BusyPoll } else { Wait::Blocking };
        let mut curves = Vec::new();
        let mut hop_curves = Vec::new();
        for (i, (spec, result)) in runs.iter().filter(|(s, _)| s.wait == wait).enumerate() {
            let Ok(r) = result else { continue };
            if let Some(h) = r.hops.get("raw_to_nav") {
                curves.push(Curve {
                    label: format!("raw → nav, {}", spec.load_name()),
                    points: curve(h, 1.0),
                    color: PALETTE[i % PALETTE.len()],
                    dashed: spec.rate_hz.is_none(),
                });
            }
            // The same-rate limit of the path, in the load's colour (blocking only: paced limits are blocking).
            if wait.blocks()
                && let Some(l) = spec.rate_hz.and_then(|rate| paced.get(&(Transport::Iceoryx2, rate as u64)))
            {
                curves.push(Curve {
                    label: format!("limit: 2 × iceoryx2, paced {}", spec.load_name()),
                    points: curve(&l.one_way, 2.0),
                    color: PALETTE[i % PALETTE.len()],
                    dashed: true,
                });
            }
            let at_reference = match (spec.rate_hz, reference) {
                (Some(a), Some(b)) => (a - b).abs() < 0.5,
                _ => false,
            };
            if at_reference || (reference.is_none() && spec.rate_hz.is_none()) {
                for (j, stem) in [
                    "raw_to_nav_intended",
                    "raw_to_compensator",
                    "nav_to_recorder",
                    "raw_to_estimator",
                    "raw_to_recorder",
                ]
                .iter()
                .enumerate()
                {
                    if let Some(h) = r.hops.get(*stem).filter(|h| h.count() > 0) {
                        hop_curves.push(Curve {
                            label: stem.replace("_to_", " → ").replace('_', " "),
                            points: curve(h, 1.0),
                            color: PALETTE[j % PALETTE.len()],
                            dashed: false,
                        });
                    }
                }
            }
        }
        curves.extend(limit_curves(limit_wait, 2.0));
        hop_curves.extend(limit_curves(limit_wait, 1.0));
        top.push(Panel { title: format!("{}: raw → nav by load", wait.name()), curves });
        bottom.push(Panel {
            title: format!(
                "{}: single hops at {}",
                wait.name(),
                reference.map_or("afap".into(), |r| format!("{r} Hz"))
            ),
            curves: hop_curves,
        });
    }
    let title = format!(
        "selforg latency, one run on {} × {} ({}; load {:.1} → {:.1})",
        machine.cpus, machine.cpu_model, machine.kernel, machine.load_at_start[0], machine.load_at_end[0]
    );
    if let Some(parent) = config.svg_path.parent() {
        std::fs::create_dir_all(parent)?;
    }
    plot::draw(&config.svg_path, &title, &[top, bottom])
}
