//! `docs/performance.md`, generated from the benchmarks' JSON: the scale runs (`bench/scale.json`,
//! `bench/scale-1khz.json`) and the latency benchmark (`bench/latency.json`), each with the machine and the
//! commit it ran on.
//!
//! `selforg-perf-tables` writes the file; the unit test at the end checks that the committed file equals
//! what the committed JSON gives, so the documented figures cannot drift from the data. The JSON is read
//! through typed readers: the scale reports' types below (the reading end of what [`crate::scale`] writes) and
//! [`crate::latency_json`] (the one type of what [`crate::suite`] writes); keys this page does not show are
//! ignored, and objects keep the order the benchmark wrote them in ([`Ordered`]).

use std::fmt::{self, Write as _};
use std::path::{Path, PathBuf};

pub use crate::latency_json::{
    Fanout, LatencyReport, LatencySettings, Limit, OpenLoop, Ordered, PipelineEntry, PipelineRun, Target, Throughput,
    VsLimit,
};
use crate::machine::Machine;

/// Where the generated page goes, relative to the repository root.
pub const PERFORMANCE_MD: &str = "docs/performance.md";

/// One input of the page: its path under the repository root and the command that writes it.
#[derive(Debug, Clone, Copy)]
pub struct Source {
    pub path: &'static str,
    pub command: &'static str,
}

/// The scale benchmark at 1, 10 and 100 Hz.
pub const SCALE: Source = Source { path: "bench/scale.json", command: "bench/scale.sh" };
/// The scale benchmark at 1 kHz (86.4 M samples).
pub const SCALE_1KHZ: Source = Source {
    path: "bench/scale-1khz.json",
    command: "cargo build --release --bins && target/release/selforg-scale --rates-hz 1000 --json bench/scale-1khz.json",
};
/// The latency benchmark.
pub const LATENCY: Source = Source { path: "bench/latency.json", command: "./bench.sh" };

/// Why the page could not be made.
#[derive(Debug)]
pub enum TablesError {
    /// An input could not be read.
    Read { path: PathBuf, source: std::io::Error },
    /// An input is not the JSON the benchmark writes.
    Parse { path: PathBuf, source: serde_json::Error },
}

impl fmt::Display for TablesError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TablesError::Read { path, source } => write!(f, "cannot read {}: {source}", path.display()),
            TablesError::Parse { path, source } => {
                write!(f, "{}: not the JSON the benchmark writes: {source}", path.display())
            }
        }
    }
}

impl std::error::Error for TablesError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            TablesError::Read { source, .. } => Some(source),
            TablesError::Parse { source, .. } => Some(source),
        }
    }
}

/// `bench/scale.json` and `bench/scale-1khz.json` (written by `selforg-scale`).
#[derive(Debug, Clone, serde::Deserialize)]
pub struct ScaleReport {
    pub machine: Machine,
    pub runs: Vec<ScaleRun>,
    /// The largest run's ns per sample over the 864 000-sample run's (null unless both ran).
    #[serde(default)]
    pub cost_per_sample_ratio: Option<CostRatio>,
}

/// One run of the scale benchmark.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct ScaleRun {
    pub rate_hz: f64,
    pub samples: u64,
    pub complete: bool,
    pub lost: u64,
    pub launch_wall_s: f64,
    pub publish_wall_s: f64,
    pub samples_per_s: f64,
    pub ns_per_sample: f64,
    pub worst_hop: WorstHop,
    /// Per process, in the pipeline's order; null when the process did not report it.
    pub max_rss_mib: Ordered<Option<f64>>,
    pub record_bytes_per_sample: f64,
}

#[derive(Debug, Clone, serde::Deserialize)]
pub struct WorstHop {
    pub hop: String,
    pub max_us: f64,
}

#[derive(Debug, Clone, serde::Deserialize)]
pub struct CostRatio {
    pub of: u64,
    pub over: u64,
    pub ratio: f64,
}

/// Reads one input.
pub fn read<T: serde::de::DeserializeOwned>(root: &Path, source: &Source) -> Result<T, TablesError> {
    let path = root.join(source.path);
    let text = std::fs::read_to_string(&path).map_err(|e| TablesError::Read { path: path.clone(), source: e })?;
    serde_json::from_str(&text).map_err(|e| TablesError::Parse { path, source: e })
}

/// The page made from the inputs under `root` (the repository root).
pub fn generate(root: &Path) -> Result<String, TablesError> {
    let scale: ScaleReport = read(root, &SCALE)?;
    let scale_1khz: ScaleReport = read(root, &SCALE_1KHZ)?;
    let latency: LatencyReport = read(root, &LATENCY)?;
    Ok(render(&[(&SCALE, &scale), (&SCALE_1KHZ, &scale_1khz)], (&LATENCY, &latency)))
}

/// The page: the scale reports in the order given, then the latency report.
pub fn render(scales: &[(&Source, &ScaleReport)], latency: (&Source, &LatencyReport)) -> String {
    let mut out = String::new();
    let sources: Vec<String> =
        scales.iter().map(|(s, _)| s.path).chain([latency.0.path]).map(|p| format!("`{p}`")).collect();
    let _ = writeln!(out, "# Performance\n");
    let _ = writeln!(
        out,
        "Generated by `cargo run -p bench --bin selforg-perf-tables` from {}; do not edit by hand (a unit test of \
         the `bench` crate compares this page with the JSON). Each row is one run.\n",
        join_and(&sources)
    );
    for (source, report) in scales {
        scale_section(&mut out, source, report);
    }
    latency_section(&mut out, latency.0, latency.1);
    out.truncate(out.trim_end().len());
    out.push('\n');
    out
}

fn scale_section(out: &mut String, source: &Source, r: &ScaleReport) {
    let rates: Vec<String> = r.runs.iter().map(|run| format!("{} Hz", num(run.rate_hz))).collect();
    let _ = writeln!(out, "## Scale: the reference day at {}\n", join_and(&rates));
    let _ = writeln!(out, "`{}` writes `{}`.\n", source.command, source.path);
    machine_table(out, &r.machine);
    let _ = writeln!(
        out,
        "| samples | rate [Hz] | complete | launch [s] | publishing [s] | samples/s | ns/sample | lost | worst hop (max) | records [B/sample] |"
    );
    let _ = writeln!(out, "|---:|---:|---|---:|---:|---:|---:|---:|---|---:|");
    for run in &r.runs {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} {} ms | {:.1} |",
            int(run.samples),
            num(run.rate_hz),
            yes_no(run.complete),
            secs(run.launch_wall_s),
            secs(run.publish_wall_s),
            int(run.samples_per_s.round() as u64),
            int(run.ns_per_sample.round() as u64),
            int(run.lost),
            run.worst_hop.hop,
            ms(run.worst_hop.max_us),
            run.record_bytes_per_sample
        );
    }
    out.push('\n');
    let mut processes: Vec<&str> = Vec::new();
    for (name, _) in r.runs.iter().flat_map(|run| run.max_rss_mib.iter()) {
        if !processes.contains(&name) {
            processes.push(name);
        }
    }
    if !processes.is_empty() {
        let _ = writeln!(out, "Max RSS per process [MiB] (`getrusage`, `max_rss_kib` in `DIR/stats/NAME.json`):\n");
        let _ = writeln!(out, "| samples | {} |", processes.join(" | "));
        let _ = writeln!(out, "|---:|{}", "---:|".repeat(processes.len()));
        for run in &r.runs {
            let cells: Vec<String> = processes
                .iter()
                .map(|p| match run.max_rss_mib.get(p) {
                    Some(Some(mib)) => format!("{mib:.1}"),
                    _ => "-".to_string(),
                })
                .collect();
            let _ = writeln!(out, "| {} | {} |", int(run.samples), cells.join(" | "));
        }
        out.push('\n');
    }
    if let Some(c) = &r.cost_per_sample_ratio {
        let _ = writeln!(
            out,
            "Cost per sample of the {}-sample run over the {}-sample run's: {:.2}.\n",
            int(c.of),
            int(c.over),
            c.ratio
        );
    }
}

fn latency_section(out: &mut String, source: &Source, r: &LatencyReport) {
    let _ = writeln!(out, "## Latency: each hop against the bare transport\n");
    let _ =
        writeln!(out, "`{}` writes `{}` (payload {} bytes).\n", source.command, source.path, r.settings.payload_bytes);
    machine_table(out, &r.machine);

    let _ = writeln!(out, "### The bare transport, one way (RTT / 2) [µs]\n");
    let _ = writeln!(out, "| transport | wait | placement | p50 | p99 | p99.9 | max | n |");
    let _ = writeln!(out, "|---|---|---|---:|---:|---:|---:|---:|");
    let row = |out: &mut String, transport: &str, wait: &str, placement: &str, l: &Limit| {
        let p = &l.one_way_us;
        let _ = writeln!(
            out,
            "| {} | {wait} | {placement} | {} | {} | {} | {} | {} |",
            transport_name(transport),
            us(p.p50),
            us(p.p99),
            us(p.p999),
            us(p.max),
            int(p.count)
        );
    };
    let back_to_back = format!("back to back, {}", r.settings.limit_placement);
    for (transport, waits) in r.limits.iter() {
        for (wait, l) in waits.iter() {
            row(out, transport, wait, &back_to_back, l);
        }
    }
    for (transport, waits) in r.limits_same_core.iter() {
        for (wait, l) in waits.iter() {
            row(out, transport, wait, "back to back, one CPU", l);
        }
    }
    for (transport, waits) in r.limits_paced.iter() {
        for (wait, loads) in waits.iter() {
            for (load, l) in loads.iter() {
                row(out, transport, wait, &format!("paced at {}", load_name(load)), l);
            }
        }
    }
    if let Some(f) = &r.limits_fanout {
        let name = format!("{}, fan-out of {}", transport_name(&f.transport), f.subscribers);
        if let Some(b) = &f.back_to_back {
            row(out, &name, &f.wait, &back_to_back, b);
        }
        for (load, l) in f.paced.iter() {
            row(out, &name, &f.wait, &format!("paced at {}", load_name(load)), l);
        }
    }
    out.push('\n');
    if !r.limit_errors.is_empty() {
        let _ = writeln!(out, "| limit not measured | error |\n|---|---|");
        for (name, error) in r.limit_errors.iter() {
            let _ = writeln!(out, "| {} | {} |", cell(name), cell(error));
        }
        out.push('\n');
    }

    pipeline_runs(out, r);
    cpu_per_sample(out, r);
    per_hop(out, r);
    two_hops(out, r);
    throughput_and_targets(out, r);
}

/// The pipeline runs, one row per wait and load.
fn pipeline_runs(out: &mut String, r: &LatencyReport) {
    let _ = writeln!(out, "### Pipeline runs\n");
    let _ = writeln!(
        out,
        "| wait | load | samples | published [samples/s] | complete | zero loss | wall [s] | machine stalls p50 / max [µs] |"
    );
    let _ = writeln!(out, "|---|---|---:|---:|---|---|---:|---:|");
    for (wait, loads) in r.pipeline.iter() {
        for (load, entry) in loads.iter() {
            match entry {
                PipelineEntry::Run(run) => {
                    let stalls = run
                        .machine_timer_lateness_us
                        .as_ref()
                        .map_or("-".to_string(), |p| format!("{} / {}", us(p.p50), us(p.max)));
                    let _ = writeln!(
                        out,
                        "| {wait} | {} | {} | {} | {} | {} | {} | {stalls} |",
                        load_name(load),
                        int(run.samples),
                        int(run.published_rate_hz.round() as u64),
                        yes_no(run.complete),
                        yes_no(run.zero_loss),
                        secs(run.wall_s)
                    );
                }
                PipelineEntry::Failed { error } => {
                    let _ = writeln!(out, "| {wait} | {} | failed: {} | | | | | |", load_name(load), cell(error));
                }
            }
        }
    }
    out.push('\n');
}

/// CPU time per published sample of each process of each pipeline run (the runs that report it).
fn cpu_per_sample(out: &mut String, r: &LatencyReport) {
    let runs: Vec<(&str, &str, &PipelineRun)> = r
        .pipeline
        .iter()
        .flat_map(|(wait, loads)| loads.iter().map(move |(load, entry)| (wait, load, entry)))
        .filter_map(|(wait, load, entry)| match entry {
            PipelineEntry::Run(run) if !run.cpu_us_per_sample.0.is_empty() => Some((wait, load, &**run)),
            _ => None,
        })
        .collect();
    if runs.is_empty() {
        return;
    }
    let names: Vec<&str> = crate::pipeline::CPU_PROCESSES.iter().map(|p| p.as_str()).chain(["total"]).collect();
    let _ = writeln!(
        out,
        "### CPU per published sample (user + kernel over the whole run, start-up included, from each process's stats file) [µs]\n"
    );
    let _ = writeln!(out, "| wait | load | {} |", names.join(" | "));
    let _ = writeln!(out, "|---|---|{}", "---:|".repeat(names.len()));
    for (wait, load, run) in runs {
        let cells: Vec<String> =
            names.iter().map(|n| run.cpu_us_per_sample.get(n).map_or("-".to_string(), |x| us(*x))).collect();
        let _ = writeln!(out, "| {wait} | {} | {} |", load_name(load), cells.join(" | "));
    }
    out.push('\n');
}

/// Every hop of every pipeline run.
fn per_hop(out: &mut String, r: &LatencyReport) {
    for (wait, loads) in r.pipeline.iter() {
        let _ = writeln!(out, "### Per hop, {wait} [µs]\n");
        let _ = writeln!(out, "| load | hop | p50 | p99 | p99.9 | max | n | p50 / bare limit |");
        let _ = writeln!(out, "|---|---|---:|---:|---:|---:|---:|---:|");
        for (load, entry) in loads.iter() {
            let PipelineEntry::Run(run) = entry else { continue };
            for (path, p) in run.paths_us.iter() {
                let ratio = run.p50_over_hop_limit.get(path).copied().flatten().map_or("-".to_string(), ratio);
                let _ = writeln!(
                    out,
                    "| {} | {path} | {} | {} | {} | {} | {} | {ratio} |",
                    load_name(load),
                    us(p.p50),
                    us(p.p99),
                    us(p.p999),
                    us(p.max),
                    int(p.count)
                );
            }
        }
        out.push('\n');
    }
}

/// raw → nav against two bare hops.
fn two_hops(out: &mut String, r: &LatencyReport) {
    let _ = writeln!(out, "### raw → nav (two hops) against two bare hops, p50 [µs]\n");
    let _ = writeln!(
        out,
        "| wait | load | raw → nav | back to back | ratio | paced at the run's rate | ratio | with raw's fan-out | ratio | one CPU | ratio |"
    );
    let _ = writeln!(out, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (wait, loads) in r.pipeline.iter() {
        for (load, entry) in loads.iter() {
            let PipelineEntry::Run(run) = entry else { continue };
            let (Some(v), Some(p)) = (&run.raw_to_nav_vs_limit, run.paths_us.get("raw_to_nav")) else { continue };
            let opt_us = |x: Option<f64>| x.map_or("-".to_string(), us);
            let opt_ratio = |x: Option<f64>| x.map_or("-".to_string(), ratio);
            let _ = writeln!(
                out,
                "| {wait} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                load_name(load),
                us(p.p50),
                opt_us(v.limit_p50_us),
                opt_ratio(v.ratio_p50),
                opt_us(v.paced_limit_p50_us),
                opt_ratio(v.ratio_p50_paced),
                opt_us(v.fanout_limit_p50_us),
                opt_ratio(v.ratio_p50_fanout),
                opt_us(v.same_core_limit_p50_us),
                opt_ratio(v.ratio_p50_same_core)
            );
        }
    }
    out.push('\n');
}

/// Throughput and the targets.
fn throughput_and_targets(out: &mut String, r: &LatencyReport) {
    let t = &r.throughput;
    let _ = writeln!(out, "### Throughput\n");
    let _ = writeln!(out, "| measure | samples/s |\n|---|---:|");
    let opt_rate = |x: Option<f64>| x.map_or("-".to_string(), |x| int(x.round() as u64));
    let _ = writeln!(
        out,
        "| as fast as possible (zero loss: {}) | {} |",
        t.afap_zero_loss.map_or("-", yes_no),
        opt_rate(t.afap_samples_per_s)
    );
    let _ = writeln!(out, "| highest rate with zero loss | {} |", opt_rate(t.max_zero_loss_samples_per_s));
    let _ = writeln!(out, "| highest open-loop rate sustained | {} |\n", opt_rate(t.open_loop_max_sustained_hz));
    if !t.open_loop.is_empty() {
        let _ = writeln!(
            out,
            "| offered [samples/s] | samples | published [samples/s] | zero loss | sustained | raw → nav from the intended send time p50 / p99 / max [µs] |"
        );
        let _ = writeln!(out, "|---:|---:|---:|---|---|---:|");
        for o in t.open_loop.iter().filter_map(|o| o.run()) {
            let lat = o
                .raw_to_nav_intended_us
                .as_ref()
                .map_or("-".to_string(), |p| format!("{} / {} / {}", us(p.p50), us(p.p99), us(p.max)));
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {lat} |",
                int(o.rate_hz.round() as u64),
                int(o.samples),
                int(o.published_rate_hz.round() as u64),
                yes_no(o.zero_loss),
                yes_no(o.sustained)
            );
        }
        out.push('\n');
    }

    if !r.targets.is_empty() {
        let _ = writeln!(out, "### Targets\n");
        let _ = writeln!(out, "| target | setting | measured | bound | met |\n|---|---|---:|---:|---|");
        for target in &r.targets {
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} |",
                cell(&target.target),
                target.setting,
                target.measured.map_or("-".to_string(), figure),
                figure(target.bound),
                yes_no(target.met)
            );
        }
        out.push('\n');
    }
}
fn machine_table(out: &mut String, m: &Machine) {
    let _ = writeln!(out, "| machine | |\n|---|---|");
    let _ =
        writeln!(out, "| commit | {} |", m.commit.as_deref().map_or("not recorded".to_string(), |c| format!("`{c}`")));
    let _ =
        writeln!(out, "| CPUs | {} × {}{} |", m.cpus, m.cpu_model, if m.virtualized { " (virtualized)" } else { "" });
    let _ = writeln!(out, "| kernel | {} |", m.kernel);
    let _ = writeln!(out, "| memory | {:.1} GiB |", m.memory_gib);
    let _ = writeln!(out, "| load (1, 5, 15 min) at start | {} |", load(&m.load_at_start));
    let _ = writeln!(out, "| load (1, 5, 15 min) at end | {} |\n", load(&m.load_at_end));
}

fn load(l: &[f64; 3]) -> String {
    format!("{:.2}, {:.2}, {:.2}", l[0], l[1], l[2])
}

fn transport_name(t: &str) -> String {
    match t {
        "bus" => "protocol crate".to_string(),
        "uds" => "Unix socket".to_string(),
        other => other.to_string(),
    }
}

/// `1000hz` → `1000 Hz`, `afap` → `as fast as possible`.
fn load_name(load: &str) -> String {
    match load {
        "afap" => "as fast as possible".to_string(),
        other => match other.strip_suffix("hz").and_then(|n| n.parse::<u64>().ok()) {
            Some(hz) => format!("{} Hz", int(hz)),
            None => other.to_string(),
        },
    }
}

fn join_and(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} and {last}", init.join(", ")),
    }
}

fn cell(s: &str) -> String {
    s.replace('|', "\\|")
}

fn yes_no(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}

/// An integer with thin spaces between thousands: `8 640 000`.
fn int(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push('\u{202f}');
        }
        out.push(c);
    }
    out
}

/// A value as written, without a trailing `.0`: `100`, `0.5`.
fn num(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() < 1e15 { format!("{}", x as i64) } else { format!("{x}") }
}

/// Microseconds: three significant figures below 1000, whole µs above.
fn us(x: f64) -> String {
    if x < 10.0 {
        format!("{x:.2}")
    } else if x < 1000.0 {
        format!("{x:.1}")
    } else {
        int(x.round() as u64)
    }
}

fn ms(x_us: f64) -> String {
    format!("{:.1}", x_us / 1000.0)
}

fn secs(x: f64) -> String {
    if x < 10.0 { format!("{x:.2}") } else { format!("{x:.1}") }
}

fn ratio(x: f64) -> String {
    format!("{x:.2}")
}

/// A measured figure or a bound: a ratio with two decimals, larger values whole.
fn figure(x: f64) -> String {
    if x.abs() < 100.0 { format!("{x:.2}") } else { int(x.round() as u64) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
    }

    /// The committed `docs/performance.md` is exactly what the committed JSON gives: a benchmark re-run (new
    /// JSON) or a change of the generator shows up here until the page is regenerated.
    #[test]
    fn committed_page_matches_the_committed_json() {
        let generated = generate(&root()).expect("the committed benchmark JSON is readable");
        let committed = std::fs::read_to_string(root().join(PERFORMANCE_MD)).expect("docs/performance.md exists");
        assert!(
            committed == generated,
            "{PERFORMANCE_MD} differs from what bench/*.json give: run `cargo run -p bench --bin selforg-perf-tables`"
        );
    }

    /// A header written before the benchmarks recorded the commit says so; one that has it shows it.
    #[test]
    fn commit_is_shown_or_not_recorded() {
        let machine = |commit: &str| -> Machine {
            serde_json::from_str(&format!(
                r#"{{{commit}"cpus": 2, "cpu_model": "X", "virtualized": false, "kernel": "Linux 6", "memory_gib": 8.0,
                    "load_at_start": [0.1, 0.2, 0.3], "load_at_end": [0.4, 0.5, 0.6]}}"#
            ))
            .unwrap()
        };
        let mut out = String::new();
        machine_table(&mut out, &machine(""));
        assert!(out.contains("| commit | not recorded |"), "{out}");
        let mut out = String::new();
        machine_table(&mut out, &machine(r#""commit": "abc1234", "#));
        assert!(out.contains("| commit | `abc1234` |"), "{out}");
        assert!(out.contains("| CPUs | 2 × X |"), "{out}");
    }

    /// Objects keep the file's order; numbers are grouped and rounded as the tables print them.
    #[test]
    fn order_and_numbers() {
        let o: Ordered<u32> = serde_json::from_str(r#"{"b": 1, "a": 2, "c": 3}"#).unwrap();
        assert_eq!(o.iter().map(|(k, _)| k).collect::<Vec<_>>(), ["b", "a", "c"]);
        assert_eq!(o.get("a"), Some(&2));
        assert_eq!(int(8_640_000), "8\u{202f}640\u{202f}000");
        assert_eq!(int(999), "999");
        assert_eq!(us(0.8134), "0.81");
        assert_eq!(us(36.415), "36.4");
        assert_eq!(us(1535.2), "1\u{202f}535");
        assert_eq!(load_name("10000hz"), "10\u{202f}000 Hz");
        assert_eq!(load_name("afap"), "as fast as possible");
        assert_eq!(num(100.0), "100");
    }

    /// A failed pipeline run is shown as failed, not dropped.
    #[test]
    fn failed_run_is_listed() {
        let entry: PipelineEntry = serde_json::from_str(r#"{"error": "launch.sh timed out"}"#).unwrap();
        assert!(matches!(entry, PipelineEntry::Failed { ref error } if error == "launch.sh timed out"));
    }
}
