//! The whole benchmark in one run: the bare limits, the pipeline at every load and wait setting, the
//! throughput, then `latency.json` (layout in [`crate`] docs, type [`LatencyReport`]) and `latency.svg`.
//!
//! [`run`] reads as its steps: `Limits::measure` (the bare ping-pongs), [`pipeline_specs`] and
//! `run_pipelines` (the pipeline at every wait setting and load), `throughput_ladder`, then `build_report`
//! and `draw`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::latency_json::{
    Comparison, Fanout, LatencyReport, LatencySettings, Limit, OpenLoop, OpenLoopEntry, Ordered, PipelineEntry,
    PipelineRun, Target, Throughput, UdsComparison, VsLimit,
};
use crate::machine::Machine;
use crate::pingpong::{self, PingConfig, PingResult, Placement, Transport, Wait};
use crate::pipeline::{self, Env, RunResult, RunSpec, WaitSetting};
use crate::plot::{self, Curve, LIMIT, PALETTE, Panel, SAME_CORE, SOCKET};
use crate::stats::{Quantiles, curve, quantiles, round3};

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

    /// The ping-pong of `limit`: `pingpong_samples` round trips back to back; paced, `paced_limit_seconds`
    /// worth (between 50 and `pingpong_samples`).
    fn ping(&self, limit: &LimitSpec) -> PingConfig {
        let samples = match limit.rate_hz {
            Some(rate) => ((rate * self.paced_limit_seconds) as u64).clamp(50, self.pingpong_samples.max(50)),
            None => self.pingpong_samples,
        };
        PingConfig {
            transport: limit.transport,
            wait: limit.wait,
            samples,
            warmup: self.pingpong_warmup.min(samples),
            rate_hz: limit.rate_hz,
            fanout: limit.fanout,
            placement: limit.placement,
            pong_exe: self.pingpong_exe.clone(),
        }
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

/// Runs everything, writes the JSON and the picture, returns the report.
pub fn run(config: &SuiteConfig) -> anyhow::Result<LatencyReport> {
    let started = Instant::now();
    let mut machine = Machine::read();
    std::fs::create_dir_all(&config.env.work)?;
    let limits = Limits::measure(config);
    let runs = run_pipelines(config, pipeline_specs(config));
    let ladder = throughput_ladder(config);
    machine.finish();
    let report = build_report(config, &machine, &limits, &runs, &ladder, started.elapsed());
    if let Some(parent) = config.json_path.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(&config.json_path, serde_json::to_string_pretty(&report)? + "\n")?;
    draw(config, &machine, &limits, &runs)?;
    Ok(report)
}

/// One bare ping-pong to measure, saved under `limits/NAME`.
struct LimitSpec {
    name: String,
    transport: Transport,
    wait: Wait,
    /// Paced at this rate; `None`: back to back.
    rate_hz: Option<f64>,
    /// Subscribers of the ping (1: a plain ping-pong).
    fanout: usize,
    placement: Placement,
}

/// Every limit measured, and why some could not be.
struct Limits {
    back_to_back: BTreeMap<(Transport, Wait), PingResult>,
    /// Blocking, ping and pong on one CPU.
    same_core: BTreeMap<Transport, PingResult>,
    /// Blocking, one round trip per period, by load \[Hz\].
    paced: BTreeMap<(Transport, u64), PingResult>,
    /// Raw iceoryx2, blocking, FANOUT_SUBSCRIBERS subscribers: back to back (`None`) and by load.
    fanout: BTreeMap<Option<u64>, PingResult>,
    /// Limit name → why it could not be measured, in the order measured.
    errors: Ordered<String>,
}

impl Limits {
    /// Measures every limit in order: back to back, on one CPU, then raw's fan-out back to back and, per load,
    /// paced (iceoryx2 and the socket) and fanned out. A failure is noted, not fatal.
    fn measure(config: &SuiteConfig) -> Limits {
        let mut limits = Limits {
            back_to_back: BTreeMap::new(),
            same_core: BTreeMap::new(),
            paced: BTreeMap::new(),
            fanout: BTreeMap::new(),
            errors: Ordered::default(),
        };
        let primary = primary_placement();
        let dir = config.env.work.join("limits");
        let measure = |spec: LimitSpec, errors: &mut Ordered<String>| measure_limit(config, &dir, spec, errors);
        let plain = |name: String, transport, wait, placement| LimitSpec {
            name,
            transport,
            wait,
            rate_hz: None,
            fanout: 1,
            placement,
        };
        // 1. The bare limits, back to back.
        for transport in Transport::ALL {
            for wait in Wait::ALL {
                let name = format!("{}-{}", transport.name(), wait.name());
                if let Some(r) = measure(plain(name, transport, wait, primary), &mut limits.errors) {
                    limits.back_to_back.insert((transport, wait), r);
                }
            }
        }
        // 1b. Blocking with ping and pong on one CPU: the best case (a local context switch instead of a wake-up
        //     of another CPU).
        if primary != Placement::Free {
            for transport in Transport::ALL {
                let name = format!("{}-blocking-samecore", transport.name());
                let spec = plain(name, transport, Wait::Blocking, Placement::SameCore(0));
                if let Some(r) = measure(spec, &mut limits.errors) {
                    limits.same_core.insert(transport, r);
                }
            }
        }
        // 2. Blocking, paced at the pipeline's rates (waking an idle process costs more than back to back), and
        //    raw iceoryx2 with the fan-out of `raw` (the last of FANOUT_SUBSCRIBERS receivers).
        let fanout = |rate_hz: Option<f64>| LimitSpec {
            name: format!(
                "iceoryx2-blocking-fanout{FANOUT_SUBSCRIBERS}{}",
                rate_hz.map_or(String::new(), |r| format!("-{}hz", r as u64))
            ),
            transport: Transport::Iceoryx2,
            wait: Wait::Blocking,
            rate_hz,
            fanout: FANOUT_SUBSCRIBERS,
            placement: primary,
        };
        if let Some(r) = measure(fanout(None), &mut limits.errors) {
            limits.fanout.insert(None, r);
        }
        if config.paced_limit_seconds > 0.0 {
            for &rate in &config.rates_hz {
                for transport in [Transport::Iceoryx2, Transport::Uds] {
                    let name = format!("{}-blocking-{}hz", transport.name(), rate as u64);
                    let spec = LimitSpec { rate_hz: Some(rate), ..plain(name, transport, Wait::Blocking, primary) };
                    if let Some(r) = measure(spec, &mut limits.errors) {
                        limits.paced.insert((transport, rate as u64), r);
                    }
                }
                if let Some(r) = measure(fanout(Some(rate)), &mut limits.errors) {
                    limits.fanout.insert(Some(rate as u64), r);
                }
            }
        }
        limits
    }

    /// p50 of the bare one-way latency over `transport` with the wait of each receiver on `stem`'s path,
    /// summed.
    fn path_p50(&self, stem: &str, wait: WaitSetting, transport: Transport) -> Option<f64> {
        path_receivers(stem)?
            .iter()
            .map(|process| {
                let w = if wait.busy_processes().contains(process) { Wait::BusyPoll } else { Wait::Blocking };
                self.back_to_back.get(&(transport, w)).map(|r| quantiles(&r.one_way).p50)
            })
            .sum()
    }

    /// The paced iceoryx2 limit at the run's rate, for blocking open-loop runs.
    fn paced_at(&self, spec: &RunSpec) -> Option<&PingResult> {
        spec.rate_hz.filter(|_| spec.wait.blocks()).and_then(|rate| self.paced.get(&(Transport::Iceoryx2, rate as u64)))
    }

    /// `limits`: transport → wait → the back-to-back limit (every transport, measured or not).
    fn back_to_back_json(&self) -> Ordered<Ordered<Limit>> {
        Transport::ALL
            .into_iter()
            .map(|transport| {
                let by_wait = Wait::ALL
                    .into_iter()
                    .filter_map(|wait| {
                        self.back_to_back.get(&(transport, wait)).map(|r| (wait.name().into(), limit(r)))
                    })
                    .collect();
                (transport.name().to_string(), by_wait)
            })
            .collect()
    }

    /// `limits_same_core`: transport → blocking → the limit.
    fn same_core_json(&self) -> Ordered<Ordered<Limit>> {
        self.same_core
            .iter()
            .map(|(t, r)| (t.name().to_string(), Ordered(vec![("blocking".to_string(), limit(r))])))
            .collect()
    }

    /// `limits_paced`: transport → blocking → load → the limit.
    fn paced_json(&self) -> Ordered<Ordered<Ordered<Limit>>> {
        let mut out: Ordered<Ordered<Ordered<Limit>>> = Ordered::default();
        for ((transport, rate), r) in &self.paced {
            out.entry_or_insert_with(transport.name(), Ordered::default)
                .entry_or_insert_with("blocking", Ordered::default)
                .insert(format!("{rate}hz"), limit(r));
        }
        out
    }

    /// `limits_fanout`.
    fn fanout_json(&self) -> Fanout {
        Fanout {
            transport: "iceoryx2".into(),
            wait: "blocking".into(),
            subscribers: FANOUT_SUBSCRIBERS as u64,
            back_to_back: self.fanout.get(&None).map(limit),
            paced: self.fanout.iter().filter_map(|(rate, r)| Some((format!("{}hz", (*rate)?), limit(r)))).collect(),
        }
    }

    /// `comparison`: the bare transports against each other per wait, and what the pipeline adds.
    fn comparison(&self, adds: Ordered<f64>) -> Comparison {
        let mut comparison = Comparison { pipeline_adds_pct_raw_to_nav_p50: adds, ..Comparison::default() };
        for wait in Wait::ALL {
            let p50 = |t: Transport| self.back_to_back.get(&(t, wait)).map(|r| quantiles(&r.one_way).p50);
            if let (Some(iox), Some(uds)) = (p50(Transport::Iceoryx2), p50(Transport::Uds)) {
                let vs = UdsComparison {
                    iceoryx2_one_way_p50_us: iox,
                    uds_one_way_p50_us: uds,
                    uds_over_iceoryx2: round3(uds / iox),
                };
                comparison.iceoryx2_vs_uds.insert(wait.name(), vs);
            }
            if let (Some(iox), Some(bus)) = (p50(Transport::Iceoryx2), p50(Transport::Bus)) {
                comparison.bus_over_iceoryx2_one_way_p50.insert(wait.name(), round3(bus / iox));
            }
        }
        comparison
    }
}

/// One ping-pong, saved under `dir/NAME`; a failure goes to `errors`.
fn measure_limit(
    config: &SuiteConfig,
    dir: &Path,
    spec: LimitSpec,
    errors: &mut Ordered<String>,
) -> Option<PingResult> {
    let ping = config.ping(&spec);
    progress(&format!("limit {}: {} round trips", spec.name, ping.samples));
    match pingpong::ping(&ping).and_then(|r| r.save(&dir.join(&spec.name)).map(|()| r)) {
        Ok(result) => {
            progress(&format!("  one-way p50 {:.2} µs", quantiles(&result.one_way).p50));
            Some(result)
        }
        Err(e) => {
            progress(&format!("  failed: {e:#}"));
            errors.insert(spec.name, format!("{e:#}"));
            None
        }
    }
}

/// A pipeline run as specified, and what it gave.
struct PipelineOutcome {
    spec: RunSpec,
    result: anyhow::Result<RunResult>,
}

/// The pipeline runs: every wait setting at every open-loop load (busy-poll-all at its own loads), and an
/// as-fast-as-possible run for every wait setting but busy-poll-all and blocking-pinned.
pub fn pipeline_specs(config: &SuiteConfig) -> Vec<RunSpec> {
    let mut specs = Vec::new();
    for &wait in &config.waits {
        if wait == WaitSetting::BusyPollAll {
            specs.extend(config.busy_all_rates_hz.iter().map(|&rate| config.open_loop(wait, rate)));
            continue;
        }
        specs.extend(config.rates_hz.iter().map(|&rate| config.open_loop(wait, rate)));
        // Pinning is the layout for paced runs: an as-fast run goes faster with its load spread by the scheduler.
        if wait != WaitSetting::BlockingPinned {
            let samples = pipeline::afap_samples(config.afap_samples);
            specs.push(RunSpec { wait, rate_hz: None, samples, warmup_samples: 0 });
        }
    }
    specs
}

/// Runs `specs` one after the other, reporting each on stderr.
fn run_pipelines(config: &SuiteConfig, specs: Vec<RunSpec>) -> Vec<PipelineOutcome> {
    let mut runs = Vec::new();
    for (n, spec) in specs.into_iter().enumerate() {
        progress(&format!("pipeline {} {}: {} samples", spec.wait.name(), spec.load_name(), spec.samples));
        let result = run_pipeline(config, &spec, n);
        match &result {
            Ok(r) => progress(&format!(
                "  raw_to_nav p50 {:.1} µs, p99.9 {:.1} µs (after the warm-up {:.1} µs), {:.0} samples/s, loss {:?}; machine stalls up to {:.0} µs",
                r.hops.get("raw_to_nav").map_or(0.0, |h| quantiles(h).p50),
                r.hops.get("raw_to_nav").map_or(0.0, |h| quantiles(h).p999),
                r.hops.get(pipeline::STEADY_RAW_TO_NAV).map_or(f64::NAN, |h| quantiles(h).p999),
                r.published_rate_hz(),
                r.loss,
                quantiles(&r.machine_lateness).max
            )),
            Err(e) => progress(&format!("  failed: {e:#}")),
        }
        runs.push(PipelineOutcome { spec, result });
    }
    runs
}

/// Throughput: open loop at increasing rates until one loses samples or cannot be kept (each rate gets a
/// second try, so one disturbance by other work on the machine does not end the ladder).
fn throughput_ladder(config: &SuiteConfig) -> Vec<PipelineOutcome> {
    let mut ladder = Vec::new();
    for (n, &rate) in config.throughput_rates_hz.iter().enumerate() {
        if !ladder_rung(config, n, rate, &mut ladder) {
            break;
        }
    }
    ladder
}

/// Up to two runs at `rate` (rung `n` of the ladder), appended to `ladder`; whether one sustained it.
fn ladder_rung(config: &SuiteConfig, n: usize, rate: f64, ladder: &mut Vec<PipelineOutcome>) -> bool {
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
        ladder.push(PipelineOutcome { spec, result });
        if sustained {
            return true;
        }
    }
    false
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

/// Nothing lost anywhere, and the run completed.
fn zero_loss(r: &RunResult) -> bool {
    r.complete && r.loss.is_zero()
}

fn progress(line: &str) {
    eprintln!("selforg-bench: {line}");
}

/// One ping-pong's limit as reported.
fn limit(r: &PingResult) -> Limit {
    Limit {
        one_way_us: quantiles(&r.one_way),
        forward_us: Some(quantiles(&r.forward)),
        back_us: Some(quantiles(&r.back)),
        rtt_us: Some(quantiles(&r.rtt)),
        round_trips_per_s: Some(round3(r.rtt.count() as f64 / r.wall_s.max(1e-9))),
    }
}

/// `latency.json` from everything measured.
fn build_report(
    config: &SuiteConfig,
    machine: &Machine,
    limits: &Limits,
    runs: &[PipelineOutcome],
    ladder: &[PipelineOutcome],
    elapsed: Duration,
) -> LatencyReport {
    let pipeline = PipelineSection::of(runs, limits);
    let (throughput, throughput_target) = throughput(runs, ladder);
    let mut targets = pipeline.targets;
    targets.push(throughput_target);
    LatencyReport {
        version: 1,
        generated_unix_s: std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()),
        duration_s: round3(elapsed.as_secs_f64()),
        machine: machine.clone(),
        settings: settings(config),
        limits: limits.back_to_back_json(),
        limits_same_core: limits.same_core_json(),
        limits_paced: limits.paced_json(),
        limits_fanout: Some(limits.fanout_json()),
        limit_errors: limits.errors.clone(),
        pipeline: pipeline.entries,
        throughput,
        comparison: limits.comparison(pipeline.adds),
        targets,
    }
}

/// `settings`: what was run.
fn settings(config: &SuiteConfig) -> LatencySettings {
    LatencySettings {
        payload_bytes: size_of::<protocol::payloads::RawSample>() as u64,
        limit_placement: primary_placement().name(),
        rates_hz: config.rates_hz.clone(),
        samples: config.samples,
        max_seconds: config.max_seconds,
        afap_samples: config.afap_samples,
        waits: config.waits.iter().map(|w| w.name().to_string()).collect(),
        busy_all_rates_hz: config.busy_all_rates_hz.clone(),
        pingpong_samples: config.pingpong_samples,
        pingpong_warmup: config.pingpong_warmup,
        paced_limit_seconds: config.paced_limit_seconds,
        warmup_s: config.warmup_s,
        throughput_rates_hz: config.throughput_rates_hz.clone(),
        throughput_seconds: config.throughput_seconds,
    }
}

/// `pipeline` (wait → load → run), the targets of its open-loop runs and what they add to their limits.
struct PipelineSection {
    entries: Ordered<Ordered<PipelineEntry>>,
    targets: Vec<Target>,
    /// WAIT/LOAD → raw → nav's p50 above its limit \[%\].
    adds: Ordered<f64>,
}

impl PipelineSection {
    fn of(runs: &[PipelineOutcome], limits: &Limits) -> PipelineSection {
        let mut section =
            PipelineSection { entries: Ordered::default(), targets: Vec::new(), adds: Ordered::default() };
        for PipelineOutcome { spec, result } in runs {
            let entry = match result {
                Ok(r) => {
                    let (run, raw_to_nav) = pipeline_run(r, limits);
                    if let (Some(_), Some(raw_to_nav)) = (spec.rate_hz, raw_to_nav) {
                        let setting = format!("{}/{}", spec.wait.name(), spec.load_name());
                        section.adds.insert(setting.clone(), round3((raw_to_nav.p50 / raw_to_nav.limit - 1.0) * 100.0));
                        section.targets.extend(raw_to_nav.targets(spec.wait, &setting));
                    }
                    PipelineEntry::Run(Box::new(run))
                }
                Err(e) => PipelineEntry::Failed { error: format!("{e:#}") },
            };
            section.entries.entry_or_insert_with(spec.wait.name(), Ordered::default).insert(spec.load_name(), entry);
        }
        section
    }
}

/// `throughput` (the as-fast run and the ladder) and its target.
fn throughput(runs: &[PipelineOutcome], ladder: &[PipelineOutcome]) -> (Throughput, Target) {
    let afap = runs.iter().find_map(|o| match &o.result {
        Ok(r) if o.spec.wait == WaitSetting::Blocking && o.spec.rate_hz.is_none() => Some(r),
        _ => None,
    });
    let afap_rate = afap.filter(|r| zero_loss(r)).map_or(0.0, RunResult::published_rate_hz);
    let open_loop: Vec<OpenLoopEntry> = ladder.iter().map(open_loop_entry).collect();
    let paced_max = open_loop
        .iter()
        .filter_map(OpenLoopEntry::run)
        .filter(|o| o.sustained)
        .fold(0.0f64, |max, o| max.max(o.rate_hz));
    let throughput = afap_rate.max(paced_max);
    let target = target(
        "throughput: raw samples per second with zero loss ≥ 200000",
        if afap_rate >= paced_max { "blocking/afap" } else { "open-loop ladder" },
        throughput,
        200_000.0,
    );
    let section = Throughput {
        max_zero_loss_samples_per_s: Some(round3(throughput)),
        afap_samples_per_s: Some(round3(afap_rate)),
        afap_zero_loss: Some(afap.is_some_and(zero_loss)),
        open_loop_max_sustained_hz: Some(paced_max),
        open_loop,
    };
    (section, target)
}

/// One rung of the ladder as reported.
fn open_loop_entry(outcome: &PipelineOutcome) -> OpenLoopEntry {
    let rate = outcome.spec.rate_hz.unwrap_or(0.0);
    match &outcome.result {
        Ok(r) => OpenLoopEntry::Run(OpenLoop {
            rate_hz: rate,
            samples: outcome.spec.samples,
            published_rate_hz: round3(r.published_rate_hz()),
            zero_loss: zero_loss(r),
            loss: r.loss,
            sustained: sustains(r, rate),
            raw_to_nav_intended_us: r.hops.get("raw_to_nav_intended").map(quantiles),
        }),
        Err(e) => OpenLoopEntry::Failed { rate_hz: rate, error: format!("{e:#}"), sustained: false },
    }
}

fn target(name: &str, setting: &str, measured: f64, bound: f64) -> Target {
    let met = if name.starts_with("throughput") {
        measured >= bound
    } else if name.contains("< ") {
        measured < bound
    } else {
        measured <= bound
    };
    Target { target: name.into(), setting: setting.into(), measured: Some(round3(measured)), bound, met }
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

impl RawToNav {
    /// The targets of an open-loop run of `wait` (`setting` = WAIT/LOAD).
    fn targets(&self, wait: WaitSetting, setting: &str) -> Vec<Target> {
        const BLOCKING_P50: &str = "blocking: raw_to_nav p50 / sum of the bare blocking per-hop limits";
        let mut targets = Vec::new();
        match wait {
            WaitSetting::Blocking | WaitSetting::BlockingPinned => {
                let ratio = |what: &str, limit: f64| {
                    target(&format!("{BLOCKING_P50} ({what}) ≤ 1.25"), setting, self.p50 / limit, 1.25)
                };
                targets.push(ratio("back to back, across CPUs", self.limit));
                targets.extend(self.paced_limit.map(|l| ratio("same rate, across CPUs", l)));
                targets.extend(self.same_core_limit.map(|l| ratio("back to back, one CPU, as pinned", l)));
                targets.extend(
                    self.p999_steady.map(|p| {
                        target("blocking: raw_to_nav p99.9 [µs] < 1000 (after the warm-up)", setting, p, 1000.0)
                    }),
                );
                targets.push(target(
                    "blocking: raw_to_nav p99.9 [µs] < 1000 (whole run, start-up included)",
                    setting,
                    self.p999,
                    1000.0,
                ));
            }
            WaitSetting::BusyPollPath | WaitSetting::BusyPollAll => targets.push(target(
                "busy-poll: raw_to_nav p50 / sum of the bare busy-poll per-hop limits ≤ 2",
                setting,
                self.p50 / self.limit,
                2.0,
            )),
        }
        targets
    }
}

/// One pipeline run as reported, and its raw → nav summary when known.
fn pipeline_run(r: &RunResult, limits: &Limits) -> (PipelineRun, Option<RawToNav>) {
    let (paths_us, p50_over_hop_limit) = paths(r, limits);
    let (raw_to_nav_vs_limit, summary) = raw_to_nav_vs_limit(r, limits);
    let run = PipelineRun {
        load: if r.spec.rate_hz.is_some() { "open-loop" } else { "as-fast-as-possible" }.into(),
        rate_hz: r.spec.rate_hz,
        samples: r.spec.samples,
        busy_poll: r.spec.wait.busy_processes().iter().map(|p| p.to_string()).collect(),
        published: r.published,
        published_s: r.published_s,
        published_rate_hz: round3(r.published_rate_hz()),
        complete: r.complete,
        zero_loss: zero_loss(r),
        loss: r.loss,
        wall_s: round3(r.wall_s),
        load_1min_before: r.load_before,
        machine_timer_lateness_us: Some(quantiles(&r.machine_lateness)),
        run_dir: r.dir.display().to_string(),
        paths_us,
        p50_over_hop_limit,
        raw_to_nav_vs_limit,
        cpu_us_per_sample: cpu_per_sample(r),
    };
    (run, summary)
}

/// Each process's CPU time per published sample and their `total` \[µs\] (empty when nothing was published).
fn cpu_per_sample(r: &RunResult) -> Ordered<f64> {
    let mut out = Ordered::default();
    if r.published == 0 {
        return out;
    }
    let per_sample = |cpu_s: f64| round3(cpu_s * 1e6 / r.published as f64);
    for (process, cpu_s) in &r.cpu_s {
        out.insert(process.clone(), per_sample(*cpu_s));
    }
    out.insert("total".to_string(), per_sample(r.cpu_s.iter().map(|(_, s)| s).sum()));
    out
}

/// Every path's latency (in [`PATH_ORDER`], then by name), and its p50 over its back-to-back limit.
fn paths(r: &RunResult, limits: &Limits) -> (Ordered<Quantiles>, Ordered<Option<f64>>) {
    let mut stems: Vec<&String> = r.hops.keys().collect();
    stems.sort_by_key(|s| (PATH_ORDER.iter().position(|p| p == s).unwrap_or(PATH_ORDER.len()), s.as_str()));
    let (mut paths, mut ratios) = (Ordered::default(), Ordered::default());
    for stem in stems {
        let p = quantiles(&r.hops[stem]);
        paths.insert(stem.clone(), p);
        if let Some(limit) = limits.path_p50(stem, r.spec.wait, Transport::Iceoryx2)
            && p.count > 0
            && limit > 0.0
        {
            ratios.insert(stem.clone(), Some(round3(p.p50 / limit)));
        }
    }
    (paths, ratios)
}

/// raw → nav against every limit of its two hops (null without raw → nav or its limit), and the summary the
/// targets use.
fn raw_to_nav_vs_limit(r: &RunResult, limits: &Limits) -> (Option<VsLimit>, Option<RawToNav>) {
    let raw_to_nav = r.hops.get("raw_to_nav").map(quantiles).filter(|p| p.count > 0);
    let limit = limits.path_p50("raw_to_nav", r.spec.wait, Transport::Iceoryx2);
    let (Some(p), Some(limit)) = (raw_to_nav, limit.filter(|l| *l > 0.0)) else { return (None, None) };
    let uds_limit = limits.path_p50("raw_to_nav", r.spec.wait, Transport::Uds);
    // Blocking: the fan-out ping-pong's forward leg (into the last of the raw receivers) plus its back leg (a
    // single-subscriber hop), at the run's rate when measured there.
    let fanout_limit = r
        .spec
        .wait
        .blocks()
        .then(|| limits.fanout.get(&r.spec.rate_hz.map(|rate| rate as u64)).or(limits.fanout.get(&None)))
        .flatten()
        .map(|l| quantiles(&l.forward).p50 + quantiles(&l.back).p50);
    let paced_limit = limits.paced_at(&r.spec).map(|l| 2.0 * quantiles(&l.one_way).p50);
    // The tail of two bare hops at the run's rate: the paced ping-pong's round trip (ping → pong → ping).
    let paced_two_hop_p999 = limits.paced_at(&r.spec).map(|l| quantiles(&l.rtt).p999);
    let same_core_limit = (r.spec.wait == WaitSetting::BlockingPinned)
        .then(|| limits.same_core.get(&Transport::Bus))
        .flatten()
        .map(|l| 2.0 * quantiles(&l.one_way).p50);
    let p999_steady = r.hops.get(pipeline::STEADY_RAW_TO_NAV).map(quantiles).filter(|p| p.count > 0).map(|p| p.p999);
    let vs = VsLimit {
        hops: Some(2),
        limit_p50_us: Some(round3(limit)),
        ratio_p50: Some(round3(p.p50 / limit)),
        adds_pct: Some(round3((p.p50 / limit - 1.0) * 100.0)),
        uds_limit_p50_us: uds_limit.map(round3),
        paced_limit_p50_us: paced_limit.map(round3),
        ratio_p50_paced: paced_limit.map(|l| round3(p.p50 / l)),
        fanout_limit_p50_us: fanout_limit.map(round3),
        ratio_p50_fanout: fanout_limit.map(|l| round3(p.p50 / l)),
        paced_two_hop_p999_us: paced_two_hop_p999.map(round3),
        steady_p999_over_paced_two_hop_p999: paced_two_hop_p999.zip(p999_steady).map(|(l, p)| round3(p / l)),
        same_core_limit_p50_us: same_core_limit.map(round3),
        ratio_p50_same_core: same_core_limit.map(|l| round3(p.p50 / l)),
    };
    let summary = RawToNav { p50: p.p50, p999: p.p999, p999_steady, limit, paced_limit, same_core_limit };
    (Some(vs), Some(summary))
}

/// The single hops of the picture's bottom row.
const SINGLE_HOPS: [&str; 5] =
    ["raw_to_nav_intended", "raw_to_compensator", "nav_to_recorder", "raw_to_estimator", "raw_to_recorder"];

/// `latency.svg`: per wait setting, raw → nav by load (top row) and the single hops at the reference load
/// (bottom row), each against its limits.
fn draw(config: &SuiteConfig, machine: &Machine, limits: &Limits, runs: &[PipelineOutcome]) -> anyhow::Result<()> {
    let mut waits: Vec<WaitSetting> = runs.iter().map(|o| o.spec.wait).collect();
    waits.dedup();
    let limit_curves = LimitCurves::new(limits);
    // The load of the bottom row: 1 kHz when it was run, else the first open-loop load.
    let reference =
        config.rates_hz.iter().copied().find(|r| (*r - 1000.0).abs() < 0.5).or(config.rates_hz.first().copied());
    let (mut top, mut bottom) = (Vec::new(), Vec::new());
    for wait in waits {
        let limit_wait = if wait.path_spins() { Wait::BusyPoll } else { Wait::Blocking };
        let mut curves = load_curves(wait, runs, limits);
        curves.extend(limit_curves.of(limit_wait, 2.0));
        let mut hop_curves = single_hop_curves(wait, runs, reference);
        hop_curves.extend(limit_curves.of(limit_wait, 1.0));
        top.push(Panel { title: format!("{}: raw → nav by load", wait.name()), curves });
        let at = reference.map_or("afap".into(), |r| format!("{r} Hz"));
        bottom.push(Panel { title: format!("{}: single hops at {at}", wait.name()), curves: hop_curves });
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

/// The dashed limit curves of a panel.
struct LimitCurves<'a> {
    limits: &'a Limits,
    /// Where the back-to-back limits ran, for their labels.
    placement: String,
}

impl<'a> LimitCurves<'a> {
    fn new(limits: &'a Limits) -> LimitCurves<'a> {
        let placement = match primary_placement() {
            Placement::CrossCore(a, b) => format!("CPU {a} → {b}"),
            _ => "back to back".to_string(),
        };
        LimitCurves { limits, placement }
    }

    /// iceoryx2's and the socket's back-to-back limit of `wait` over `hops` hops, and (blocking) iceoryx2's on
    /// one CPU.
    fn of(&self, wait: Wait, hops: f64) -> Vec<Curve> {
        let times = if hops > 1.0 { "2 × " } else { "" };
        let mut out = Vec::new();
        for (transport, color, what) in
            [(Transport::Iceoryx2, LIMIT, "iceoryx2"), (Transport::Uds, SOCKET, "Unix socket")]
        {
            if let Some(l) = self.limits.back_to_back.get(&(transport, wait)) {
                let label = format!("limit: {times}{what}, {}", self.placement);
                out.push(Curve { label, points: curve(&l.one_way, hops), color, dashed: true });
            }
        }
        if wait == Wait::Blocking
            && let Some(l) = self.limits.same_core.get(&Transport::Iceoryx2)
        {
            let label = format!("limit: {times}iceoryx2, one CPU");
            out.push(Curve { label, points: curve(&l.one_way, hops), color: SAME_CORE, dashed: true });
        }
        out
    }
}

/// raw → nav of every run of `wait`, each followed by its same-rate limit in the load's colour (blocking only:
/// paced limits are blocking).
fn load_curves(wait: WaitSetting, runs: &[PipelineOutcome], limits: &Limits) -> Vec<Curve> {
    let mut curves = Vec::new();
    for (i, o) in runs.iter().filter(|o| o.spec.wait == wait).enumerate() {
        let Ok(r) = &o.result else { continue };
        let color = PALETTE[i % PALETTE.len()];
        if let Some(h) = r.hops.get("raw_to_nav") {
            let label = format!("raw → nav, {}", o.spec.load_name());
            curves.push(Curve { label, points: curve(h, 1.0), color, dashed: o.spec.rate_hz.is_none() });
        }
        if wait.blocks()
            && let Some(l) = o.spec.rate_hz.and_then(|rate| limits.paced.get(&(Transport::Iceoryx2, rate as u64)))
        {
            let label = format!("limit: 2 × iceoryx2, paced {}", o.spec.load_name());
            curves.push(Curve { label, points: curve(&l.one_way, 2.0), color, dashed: true });
        }
    }
    curves
}

/// The single hops of the runs of `wait` at the `reference` load (the as-fast run without one).
fn single_hop_curves(wait: WaitSetting, runs: &[PipelineOutcome], reference: Option<f64>) -> Vec<Curve> {
    let mut curves = Vec::new();
    for o in runs.iter().filter(|o| o.spec.wait == wait) {
        let Ok(r) = &o.result else { continue };
        let at_reference = match (o.spec.rate_hz, reference) {
            (Some(a), Some(b)) => (a - b).abs() < 0.5,
            _ => false,
        };
        if !(at_reference || (reference.is_none() && o.spec.rate_hz.is_none())) {
            continue;
        }
        for (j, stem) in SINGLE_HOPS.iter().enumerate() {
            if let Some(h) = r.hops.get(*stem).filter(|h| h.count() > 0) {
                curves.push(Curve {
                    label: stem.replace("_to_", " → ").replace('_', " "),
                    points: curve(h, 1.0),
                    color: PALETTE[j % PALETTE.len()],
                    dashed: false,
                });
            }
        }
    }
    curves
}
