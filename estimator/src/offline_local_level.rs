//! `estimator offline --scenario FILE`: one cycle of a local-level scenario's model from a CSV file of INS −
//! meter differences (yours, from a recording), estimated with the scenario's `[prior]` and printed as the same
//! JSON report as the Schuler channel's ([`OfflineReport`]).
//!
//! Input: the header `t_s,kind,value,sigma`, then one measurement per line with kind a channel name
//! (`position_n_m`, `position_e_m`, `velocity_n_mps`, `velocity_e_mps`, `roll_rad`, `pitch_rad`,
//! `heading_rad`); value = INS − meter in SI; sigma = the meter's 1σ. Times must not decrease; the rows of A at
//! each distinct time come from the scenario's reference trajectory, from the cycle origin `--origin-s`.

use crate::accumulator::RowAccumulator;
use crate::model_solve::{LocalLevelSolution, ModelPrior, solve_model};
use crate::offline::{Counts, OfflineError, OfflineReport, Weights, data_lines, selected, split_fields};
use model::local_level::{Channel, DISTURBANCE_COUNT, Disturbance, DisturbanceSet, Trajectory, rows_at};
use scenario::LocalLevelScenario;
use std::path::PathBuf;

/// What the local-level offline command needs.
#[derive(Debug, Clone)]
pub struct LocalLevelRequest {
    pub input: PathBuf,
    pub scenario: LocalLevelScenario,
    pub set: DisturbanceSet,
    pub skip_invalid: bool,
    pub origin_s: f64,
}

/// One parsed line: its number, time, channel, value and σ.
struct Line {
    number: usize,
    t_s: f64,
    channel: Channel,
    value: f64,
    sigma: f64,
}

/// Reads, estimates, and returns the report.
pub fn run(request: &LocalLevelRequest) -> Result<OfflineReport, OfflineError> {
    let path = request.input.display().to_string();
    let text =
        std::fs::read_to_string(&request.input).map_err(|source| OfflineError::Io { path: path.clone(), source })?;
    let trajectory = request.scenario.trajectory();
    let mut sums = RowAccumulator::<DISTURBANCE_COUNT>::new(request.origin_s, request.set.mask());
    let mut rows = None;
    let mut counts = [0u64; 7];
    let mut skipped = Vec::new();
    for (number, l) in data_lines(&path, &text)? {
        let added = parse(&path, number, l).and_then(|line| {
            let last = sums.last_t_s();
            add(&path, &line, last, &trajectory, request.origin_s, &mut rows, &mut sums)?;
            counts[line.channel.index()] += 1;
            Ok(())
        });
        match added {
            Err(e) if request.skip_invalid => skipped.push(e.to_string()),
            other => other?,
        }
    }
    let prior = ModelPrior::from_sigmas(&request.scenario.prior_sigma().map(Some))
        .map_err(|e| OfflineError::BadPrior { path: path.clone(), message: e.to_string() })?;
    let priority: Vec<usize> = Disturbance::INITIAL.iter().map(|d| d.index()).collect();
    let solution = solve_model(&sums, request.set.mask(), &Disturbance::ALL, &priority, &prior).map_err(|e| {
        OfflineError::UnsolvableModel { path: path.clone(), params: request.set.names(), message: e.to_string() }
    })?;
    Ok(report(&solution, counts, skipped))
}

/// One data line: its channel by name and its numbers checked.
fn parse(path: &str, number: usize, text: &str) -> Result<Line, OfflineError> {
    let malformed = |column: usize, message: String| OfflineError::Malformed {
        path: path.to_string(),
        line: number,
        column,
        message,
    };
    let f = split_fields(path, number, text)?;
    let channel = Channel::ALL.into_iter().find(|c| c.name() == f.kind.1).ok_or_else(|| {
        let names: Vec<&str> = Channel::ALL.iter().map(|c| c.name()).collect();
        malformed(
            f.kind.0,
            format!("kind '{}' is not a channel of the local-level model ({})", f.kind.1, names.join(", ")),
        )
    })?;
    for ((column, v), name) in [(f.t_s, "t_s"), (f.value, "value")] {
        if !v.is_finite() {
            return Err(malformed(column, format!("{name} {v} is not finite")));
        }
    }
    if !(f.sigma.1.is_finite() && f.sigma.1 > 0.0) {
        return Err(malformed(f.sigma.0, format!("sigma {} must be finite and > 0", f.sigma.1)));
    }
    Ok(Line { number, t_s: f.t_s.1, channel, value: f.value.1, sigma: f.sigma.1 })
}

/// Adds one line's row (the rows of its time computed once per distinct time).
fn add(
    path: &str,
    line: &Line,
    last_t_s: Option<f64>,
    trajectory: &Trajectory,
    origin_s: f64,
    rows: &mut Option<(f64, model::local_level::DesignRows)>,
    sums: &mut RowAccumulator<DISTURBANCE_COUNT>,
) -> Result<(), OfflineError> {
    if let Some(previous) = last_t_s.filter(|&p| line.t_s < p) {
        let message =
            format!("t_s {} is earlier than the previous line's {previous} (time must not decrease)", line.t_s);
        return Err(OfflineError::Malformed { path: path.to_string(), line: line.number, column: 1, message });
    }
    if rows.is_none_or(|(t, _)| t != line.t_s) {
        *rows = Some((line.t_s, rows_at(trajectory, origin_s, line.t_s)));
    }
    let (_, at) = rows.as_ref().expect("just set");
    sums.add_row(&at[line.channel.index()], line.value, line.sigma, line.t_s);
    Ok(())
}

/// The report of a local-level solution.
fn report(solution: &LocalLevelSolution, counts: [u64; 7], skipped: Vec<String>) -> OfflineReport {
    let idx: Vec<usize> = (0..DISTURBANCE_COUNT).filter(|&i| solution.mask & (1 << i) != 0).collect();
    let (estimate, sigma, covariance) =
        selected(&idx, &solution.estimate, &solution.sigma(), |i, j| solution.covariance[i][j]);
    OfflineReport {
        params: idx.iter().map(|&i| Disturbance::ALL[i].name()).collect(),
        origin_s: solution.origin_s,
        estimate,
        sigma,
        covariance,
        rank: solution.observability.rank,
        unobservable: solution
            .observability
            .unobservable
            .iter()
            .map(|c| Weights(c.weights.iter().map(|(d, w)| (d.name(), *w)).collect()))
            .collect(),
        prior_used: solution.prior_used,
        residual_chi2: solution.residual_chi2,
        dof: solution.dof,
        n: solution.n_measurements,
        n_by_kind: Counts(Channel::ALL.iter().map(|c| (c.name(), counts[c.index()])).collect()),
        skipped: skipped.len(),
        skipped_lines: skipped,
    }
}
