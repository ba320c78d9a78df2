//! `estimator offline`: one cycle from a CSV file of measurements, estimated and printed as JSON
//! ([`OfflineReport`]).
//!
//! Input: a header `t_s,kind,value,sigma`, then one measurement per line (kind `velocity`, `angle` or
//! `position`; value = INS − meter in SI; sigma = the meter's 1σ). Blank lines and lines starting with `#` are
//! ignored. The cycle origin t0 is `--origin-s` (default 0): the initial errors are estimated at t0.
//!
//! The format is four plain fields without quoting, so it is parsed here directly: that keeps the exact
//! line and column of every error without a CSV dependency.

use crate::{Accumulator, Measurement, Prior, Solution, SolveError, solve};
use model::{MeasurementKind, PARAM_COUNT, Param, ParamSet};
use serde::Serialize;
use serde::ser::Serializer;
use std::path::{Path, PathBuf};

/// Expected CSV header.
pub const HEADER: &str = "t_s,kind,value,sigma";

/// What the offline command needs.
#[derive(Debug, Clone)]
pub struct OfflineRequest {
    pub input: PathBuf,
    pub params: ParamSet,
    pub prior: Option<PathBuf>,
    pub skip_invalid: bool,
    pub origin_s: f64,
}

/// An input the command cannot use (exit code 2) or a problem it cannot solve (exit code 3).
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}:{line}:{column}: {message}")]
    Malformed { path: String, line: usize, column: usize, message: String },
    #[error("{path}: {message}")]
    BadPrior { path: String, message: String },
    #[error("{path}: cannot estimate {params:?}: {source}")]
    Unsolvable { path: String, params: Vec<&'static str>, source: SolveError },
    #[error("{path}: cannot estimate {params:?}: {message}")]
    UnsolvableModel { path: String, params: Vec<&'static str>, message: String },
}

impl OfflineError {
    /// 2 for unusable input, 3 for a well-formed input that does not determine the requested parameters.
    pub fn exit_code(&self) -> i32 {
        match self {
            OfflineError::Unsolvable { .. } | OfflineError::UnsolvableModel { .. } => 3,
            _ => 2,
        }
    }
}

/// Reads, estimates, and returns the report.
pub fn run(request: &OfflineRequest) -> Result<OfflineReport, OfflineError> {
    let path = request.input.display().to_string();
    let text =
        std::fs::read_to_string(&request.input).map_err(|source| OfflineError::Io { path: path.clone(), source })?;
    let prior = match &request.prior {
        Some(p) => read_prior(p)?,
        None => Prior::none(),
    };
    let mut accumulator = Accumulator::new(request.origin_s, request.params);
    let mut skipped = Vec::new();
    for parsed in parse_lines(&path, &text)? {
        let result = parsed.and_then(|(line, m)| {
            accumulator.add(&m).map_err(|e| OfflineError::Malformed {
                path: path.clone(),
                line,
                // Fields were validated by the parser, so only the time order can fail here: field 1.
                column: 1,
                message: e.to_string(),
            })
        });
        if let Err(error) = result {
            if request.skip_invalid {
                skipped.push(error.to_string());
            } else {
                return Err(error);
            }
        }
    }
    let solution = solve(&accumulator, request.params, &prior).map_err(|source| OfflineError::Unsolvable {
        path: path.clone(),
        params: request.params.names(),
        source,
    })?;
    Ok(report(&solution, &accumulator, skipped))
}

type ParsedLine = Result<(usize, Measurement), OfflineError>;

/// Parses every data line. The header must be right (else the whole file is refused); each data line is
/// returned as a measurement or as its own error, so `--skip-invalid` can skip it.
fn parse_lines(path: &str, text: &str) -> Result<Vec<ParsedLine>, OfflineError> {
    let lines = data_lines(path, text)?;
    Ok(lines.into_iter().map(|(line, l)| parse_line(path, line, l).map(|m| (line, m))).collect())
}

/// The data lines (number, text) after a right header; the header wrong or missing refuses the whole file.
pub(crate) fn data_lines<'t>(path: &str, text: &'t str) -> Result<Vec<(usize, &'t str)>, OfflineError> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    let header = lines.by_ref().find(|(_, l)| !is_skippable(l));
    match header {
        Some((_, l)) if l.replace(' ', "") == HEADER => {}
        Some((line, l)) => {
            return Err(OfflineError::Malformed {
                path: path.to_string(),
                line,
                column: 1,
                message: format!("expected header '{HEADER}', found '{l}'"),
            });
        }
        None => {
            return Err(OfflineError::Malformed {
                path: path.to_string(),
                line: 1,
                column: 1,
                message: format!("empty file: expected header '{HEADER}'"),
            });
        }
    }
    Ok(lines.filter(|(_, l)| !is_skippable(l)).collect())
}

fn is_skippable(line: &str) -> bool {
    let t = line.trim();
    t.is_empty() || t.starts_with('#')
}

/// The four fields of a data line with the 1-based character column of each (for errors).
pub(crate) struct Fields<'t> {
    pub t_s: (usize, f64),
    pub kind: (usize, &'t str),
    pub value: (usize, f64),
    pub sigma: (usize, f64),
}

/// Splits one data line `t_s,kind,value,sigma` into its fields, the numbers parsed.
pub(crate) fn split_fields<'t>(path: &str, line: usize, text: &'t str) -> Result<Fields<'t>, OfflineError> {
    let malformed =
        |column: usize, message: String| OfflineError::Malformed { path: path.to_string(), line, column, message };
    let mut fields = Vec::with_capacity(4);
    let mut column = 1;
    for field in text.split(',') {
        fields.push((column, field.trim()));
        column += field.chars().count() + 1;
    }
    if fields.len() != 4 {
        return Err(malformed(1, format!("expected 4 fields ({HEADER}), found {}", fields.len())));
    }
    let number = |(column, field): (usize, &str), name: &str| {
        field
            .parse::<f64>()
            .map(|v| (column, v))
            .map_err(|_| malformed(column, format!("{name} '{field}' is not a number")))
    };
    Ok(Fields {
        t_s: number(fields[0], "t_s")?,
        kind: fields[1],
        value: number(fields[2], "value")?,
        sigma: number(fields[3], "sigma")?,
    })
}

/// One data line of the Schuler channel: `t_s,kind,value,sigma` with kind velocity, angle or position.
fn parse_line(path: &str, line: usize, text: &str) -> Result<Measurement, OfflineError> {
    let malformed =
        |column: usize, message: String| OfflineError::Malformed { path: path.to_string(), line, column, message };
    let fields = split_fields(path, line, text)?;
    let kind: MeasurementKind = fields.kind.1.parse().map_err(|e: String| malformed(fields.kind.0, e))?;
    let m = Measurement { t_s: fields.t_s.1, kind, value: fields.value.1, sigma: fields.sigma.1 };
    m.validate().map_err(|e| {
        let column = match e {
            crate::MeasurementError::NonFiniteTime { .. } => fields.t_s.0,
            crate::MeasurementError::NonFiniteValue { .. } => fields.value.0,
            _ => fields.sigma.0,
        };
        malformed(column, e.to_string())
    })?;
    Ok(m)
}

/// Reads a `[prior]` table of 1σ values keyed by parameter name (SI names or f1..f8).
pub fn read_prior(path: &Path) -> Result<Prior, OfflineError> {
    let name = path.display().to_string();
    let bad = |message: String| OfflineError::BadPrior { path: name.clone(), message };
    let text = std::fs::read_to_string(path).map_err(|source| OfflineError::Io { path: name.clone(), source })?;
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| bad(e.to_string().replace('\n', " ")))?;
    if let Some(key) = table.keys().find(|k| k.as_str() != "prior") {
        return Err(bad(format!("unknown table or key '{key}' (expected only [prior])")));
    }
    let entries =
        table.get("prior").and_then(|v| v.as_table()).ok_or_else(|| bad("missing [prior] table".to_string()))?;
    let mut sigmas: [Option<f64>; PARAM_COUNT] = [None; PARAM_COUNT];
    for (key, value) in entries {
        let param: Param = key.parse().map_err(|e: model::ParamParseError| bad(format!("[prior]: {e}")))?;
        let sigma = value
            .as_float()
            .or_else(|| value.as_integer().map(|i| i as f64))
            .ok_or_else(|| bad(format!("[prior] {key} = {value}: expected a number (1σ in SI units)")))?;
        if sigmas[param.index()].replace(sigma).is_some() {
            return Err(bad(format!("[prior] {key}: {param} given twice")));
        }
    }
    Prior::from_sigmas(&sigmas).map_err(|e| bad(format!("[prior]: {e}")))
}

/// What `estimator offline` prints, as one JSON object: the arrays are aligned with `params`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OfflineReport {
    /// The parameters estimated, by name.
    pub params: Vec<&'static str>,
    /// The cycle origin t0 \[s\].
    pub origin_s: f64,
    pub estimate: Vec<f64>,
    /// 1σ of each estimate.
    pub sigma: Vec<f64>,
    pub covariance: Vec<Vec<f64>>,
    /// Numerical rank of the information matrix.
    pub rank: usize,
    /// The combinations of parameters the measurements cannot see, each as `{name: weight}`.
    pub unobservable: Vec<Weights>,
    pub prior_used: bool,
    pub residual_chi2: f64,
    pub dof: f64,
    /// Measurements used.
    pub n: u64,
    /// By kind (the Schuler channel: velocity, angle, position) or channel (local-level: position_n_m, …).
    pub n_by_kind: Counts,
    /// Lines skipped (`--skip-invalid`) …
    pub skipped: usize,
    /// … and why, one message each (`path:line:column: message`).
    pub skipped_lines: Vec<String>,
}

/// One unobservable combination: written as a JSON object from parameter name to weight, in the
/// combination's order.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights(pub Vec<(&'static str, f64)>);

impl Serialize for Weights {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_map(self.0.iter().map(|(p, w)| (p, w)))
    }
}

/// Measurements used per kind or channel: written as a JSON object from name to count, in this order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Counts(pub Vec<(&'static str, u64)>);

impl Serialize for Counts {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_map(self.0.iter().map(|(k, n)| (k, n)))
    }
}

/// The entries `idx` of a whole-model estimate, its σ and its covariance (`covariance(i, j)`): the report's
/// arrays, aligned with its `params`.
pub(crate) fn selected(
    idx: &[usize],
    estimate: &[f64],
    sigma: &[f64],
    covariance: impl Fn(usize, usize) -> f64,
) -> (Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
    (
        idx.iter().map(|&i| estimate[i]).collect(),
        idx.iter().map(|&i| sigma[i]).collect(),
        idx.iter().map(|&i| idx.iter().map(|&j| covariance(i, j)).collect()).collect(),
    )
}

/// The report of `solution` (from `accumulator`'s measurements, `skipped` lines left out).
pub fn report(solution: &Solution, accumulator: &Accumulator, skipped: Vec<String>) -> OfflineReport {
    let idx: Vec<usize> = solution.params.iter().map(Param::index).collect();
    let (estimate, sigma, covariance) =
        selected(&idx, &solution.estimate, &solution.sigma(), |i, j| solution.covariance[i][j]);
    let [velocity, angle, position] = accumulator.count_by_kind();
    OfflineReport {
        params: solution.params.names(),
        origin_s: solution.origin_s,
        estimate,
        sigma,
        covariance,
        rank: solution.observability.rank,
        unobservable: solution
            .observability
            .unobservable
            .iter()
            .map(|c| Weights(c.weights.iter().map(|(p, w)| (p.name(), *w)).collect()))
            .collect(),
        prior_used: solution.prior_used,
        residual_chi2: solution.residual_chi2,
        dof: solution.dof,
        n: solution.n_measurements,
        n_by_kind: Counts(vec![("velocity", velocity), ("angle", angle), ("position", position)]),
        skipped: skipped.len(),
        skipped_lines: skipped,
    }
}
