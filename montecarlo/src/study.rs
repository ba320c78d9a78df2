//! A study: N days of a scenario with seeds `seed_base + i`, spread over worker threads, written as
//! `montecarlo.json` ([`StudyFile`]); shards (`--shard K/M`: every M-th seed from K) merge into the file one run
//! would have written.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use scenario::{ModelSpec, Scenario, ScenarioEdit};
use serde::{Deserialize, Serialize};

use crate::figures::Figures;
use crate::in_process::run_loop;
use crate::record::RunRecord;

/// The file name of a study's result.
pub const MONTECARLO_JSON: &str = "montecarlo.json";

/// `--shard K/M`: the seeds i with i mod M = K.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Shard, String> {
        let bad = || format!("--shard {s:?}: want K/M with 0 ≤ K < M, e.g. 0/4");
        let (k, m) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (k.trim().parse().map_err(|_| bad())?, m.trim().parse().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// What a study is asked to do.
#[derive(Debug, Clone)]
pub struct StudySpec {
    /// The scenario's text (its own seed is replaced by each day's).
    pub scenario_text: String,
    /// Where the text came from, for messages.
    pub origin: String,
    pub runs: u64,
    pub seed_base: u64,
    pub shard: Option<Shard>,
    pub jobs: usize,
}

impl StudySpec {
    /// The seeds this study (or shard) runs, in order.
    pub fn seeds(&self) -> Vec<u64> {
        let shard = self.shard.unwrap_or(Shard { index: 0, count: 1 });
        (0..self.runs).filter(|i| i % shard.count == shard.index).map(|i| self.seed_base + i).collect()
    }

    /// The scenario with `seed`.
    pub fn scenario_with_seed(&self, seed: u64) -> anyhow::Result<Scenario> {
        let mut edit = ScenarioEdit::new(&self.scenario_text, &self.origin)?;
        edit.set_seed(seed)?;
        Ok(edit.finish(None, &self.origin)?.1)
    }
}

/// `montecarlo.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyFile {
    pub version: u32,
    /// Whether every seed asked for was run (false after Ctrl-C: the finished days are kept).
    pub complete: bool,
    /// Days asked for (of this shard).
    pub runs_requested: u64,
    pub runs: u64,
    pub seed_base: u64,
    /// `None` for a whole study or a merge of all its shards.
    pub shard: Option<Shard>,
    /// The scenario's text (each day with its own seed).
    pub scenario: String,
    pub figures: Figures,
    /// One record per day, by seed.
    pub per_run: Vec<RunRecord>,
}

impl StudyFile {
    /// The file of `per_run` (sorted by seed here).
    pub fn new(spec: &StudySpec, scenario: &Scenario, mut per_run: Vec<RunRecord>, requested: u64) -> StudyFile {
        per_run.sort_by_key(|r| r.seed);
        StudyFile {
            version: 1,
            complete: per_run.len() as u64 == requested,
            runs_requested: requested,
            runs: per_run.len() as u64,
            seed_base: spec.seed_base,
            shard: spec.shard,
            scenario: spec.scenario_text.clone(),
            figures: Figures::of(scenario, &per_run),
            per_run,
        }
    }

    pub fn read(path: &Path) -> anyhow::Result<StudyFile> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} is not a montecarlo.json", path.display()))
    }

    /// Writes `dir/montecarlo.json` (through a temporary file, so a reader never sees half of it).
    pub fn write(&self, dir: &Path) -> anyhow::Result<PathBuf> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let path = dir.join(MONTECARLO_JSON);
        let tmp = dir.join(format!("{MONTECARLO_JSON}.tmp"));
        let text = serde_json::to_string_pretty(self)?;
        std::fs::write(&tmp, text + "\n").with_context(|| format!("cannot write {}", tmp.display()))?;
        std::fs::rename(&tmp, &path).with_context(|| format!("cannot rename {}", tmp.display()))?;
        Ok(path)
    }
}

/// Runs the study's days on `spec.jobs` threads until done or `stop` is set; prints progress to stderr
/// every second. Returns the finished days (in no particular order).
pub fn run_days(spec: &StudySpec, stop: &AtomicBool) -> anyhow::Result<Vec<RunRecord>> {
    let seeds = spec.seeds();
    let next = AtomicUsize::new(0);
    let done: Mutex<Vec<RunRecord>> = Mutex::new(Vec::with_capacity(seeds.len()));
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let started = Instant::now();
    std::thread::scope(|scope| {
        for _ in 0..spec.jobs.max(1) {
            scope.spawn(|| {
                while !stop.load(Ordering::Relaxed) {
                    let Some(&seed) = seeds.get(next.fetch_add(1, Ordering::Relaxed)) else { break };
                    match spec.scenario_with_seed(seed).and_then(|s| run_day(&s, seed)) {
                        Ok(record) => done.lock().unwrap().push(record),
                        Err(e) => {
                            *failure.lock().unwrap() = Some(e.context(format!("seed {seed}")));
                            stop.store(true, Ordering::Relaxed);
                        }
                    }
                }
            });
        }
        report_progress(&done, seeds.len(), started, stop);
    });
    if let Some(e) = failure.into_inner().unwrap() {
        bail!(e);
    }
    Ok(done.into_inner().unwrap())
}

/// One day of `scenario` (its seed set to `seed`) through the loop of its model kind.
fn run_day(scenario: &Scenario, seed: u64) -> anyhow::Result<RunRecord> {
    match scenario.model() {
        ModelSpec::Schuler => Ok(RunRecord::of(seed, &run_loop(scenario)?)),
        ModelSpec::LocalLevel(_) => {
            let day = crate::local_level::run_day(scenario, seed)?;
            Ok(RunRecord::of_local_level(seed, &day, scenario.run().cycle_s))
        }
    }
}

/// A progress line a second (rewritten in place) until every day is done or `stop` is set.
fn report_progress(done: &Mutex<Vec<RunRecord>>, total: usize, started: Instant, stop: &AtomicBool) {
    let mut printed = Instant::now();
    loop {
        let finished = done.lock().unwrap().len();
        if finished >= total || stop.load(Ordering::Relaxed) {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
        if printed.elapsed() >= Duration::from_secs(1) {
            printed = Instant::now();
            let rate = finished as f64 / started.elapsed().as_secs_f64();
            let left =
                if finished > 0 { format!("{:.0} s left", (total - finished) as f64 / rate) } else { String::new() };
            eprint!("\rmontecarlo: {finished} of {total} days, {rate:.1} days/s, {left}   ");
        }
    }
    eprintln!();
}

/// Merges shard files of one study into the file the whole study would have written: the same scenario and seed
/// base, no seed twice.
pub fn merge(files: &[StudyFile]) -> anyhow::Result<StudyFile> {
    let Some(first) = files.first() else { bail!("nothing to merge") };
    let mut per_run = Vec::new();
    let mut requested = 0;
    for (i, f) in files.iter().enumerate() {
        if f.scenario != first.scenario || f.seed_base != first.seed_base {
            bail!("file {} of the merge is of another study (scenario or seed base differ from the first)", i + 1);
        }
        requested += f.runs_requested;
        per_run.extend(f.per_run.iter().cloned());
    }
    per_run.sort_by_key(|r| r.seed);
    if let Some(w) = per_run.windows(2).find(|w| w[0].seed == w[1].seed) {
        bail!("seed {} is in two of the files: shards of one study must not overlap", w[0].seed);
    }
    let spec = StudySpec {
        scenario_text: first.scenario.clone(),
        origin: "montecarlo.json".into(),
        runs: requested,
        seed_base: first.seed_base,
        shard: None,
        jobs: 1,
    };
    let scenario = spec.scenario_with_seed(first.seed_base)?;
    Ok(StudyFile::new(&spec, &scenario, per_run, requested))
}
