//! The `Estimate` payload of one closed cycle, from the runner's report, and its log lines.

use super::{Counters, PROCESS};
use crate::SolveError;
use crate::meters as estimator_meters;
use crate::observability::Combination;
use crate::runner::CycleReport;
use model::{PARAM_COUNT, ParamSet};
use protocol::payloads::Estimate;
use runtime::log;

/// The estimate of one closed cycle (`published_ns` is left to the caller).
pub(super) fn build_estimate(report: &CycleReport, last_origin_ns: u64, counters: &mut Counters) -> Estimate {
    let mut e = Estimate::zeroed();
    e.cycle = report.cycle;
    e.mode = report.mode.wire();
    e.active_mask = report.active.mask();
    e.t0_s = report.t0_s;
    e.t1_s = report.t1_s;
    e.compensation_origin_s = report.compensation.origin_s;
    e.compensation = report.compensation.values;
    e.compensation_covariance = flatten(&report.compensation_covariance);
    e.compensation_id = report.compensation_id;
    e.mode_command_seq = report.mode_command_seq;
    e.last_raw_seq = report.last_seq;
    e.last_raw_origin_ns = last_origin_ns;
    match &report.solution {
        Ok(s) => {
            e.rank = s.observability.rank as u8;
            e.n_measurements = s.n_measurements;
            e.delta = s.estimate;
            e.sigma = s.sigma();
            e.consider_sigma = std::array::from_fn(|i| report.test_covariance[i][i].max(0.0).sqrt());
            e.covariance = flatten(&s.covariance);
            e.residual_chi2 = s.residual_chi2;
            e.dof = s.dof;
            fill_unobservable(&mut e, &s.observability.unobservable);
            log!(
                PROCESS,
                "cycle {} [{}, {}) s {}: rank {}, χ²/dof {:.3}, compensation id {}",
                report.cycle,
                report.t0_s,
                report.t1_s,
                report.mode,
                s.observability.rank,
                s.residual_chi2 / s.dof.max(1.0),
                report.compensation_id
            );
        }
        Err(error) => {
            counters.cycles_without_solution += 1;
            e.solve_status = solve_status(error);
            e.sigma = [f64::INFINITY; PARAM_COUNT];
            e.consider_sigma = [f64::INFINITY; PARAM_COUNT];
            match error {
                SolveError::Unobservable { rank, combinations, .. } => {
                    e.rank = *rank as u8;
                    fill_unobservable(&mut e, combinations);
                }
                SolveError::TooFewMeasurements { have, .. } => e.n_measurements = *have,
                _ => {}
            }
            log!(
                PROCESS,
                "cycle {} [{}, {}) s: no estimate, compensation unchanged: {error}",
                report.cycle,
                report.t0_s,
                report.t1_s
            );
        }
    }
    if let Some(test) = &report.prior_reset {
        counters.prior_resets += 1;
        e.prior_reset = 1;
        log!(
            PROCESS,
            "cycle {}: the carried prior contradicts the cycle's data (χ² {:.1} for {} dof, above {:.1}, tail {:e}): solved with the scenario's prior",
            report.cycle,
            test.statistic,
            test.dof,
            test.threshold,
            crate::solve::PRIOR_TEST_TAIL
        );
    }
    fill_meters(&mut e, report);
    if let Some((request, why)) = &report.refused {
        counters.mode_commands_refused += 1;
        e.mode_refused = 1;
        log!(PROCESS, "mode command {} ({:?}) {why}", request.seq, ParamSet::from_mask(request.active_mask).names());
    }
    e
}

/// `n_unobservable` and the weights of the first two of `combinations` (`Estimate::unobservable`).
fn fill_unobservable(e: &mut Estimate, combinations: &[Combination]) {
    e.n_unobservable = combinations.len().min(2) as u8;
    for (k, combination) in combinations.iter().take(2).enumerate() {
        for (param, weight) in &combination.weights {
            e.unobservable[k * PARAM_COUNT + param.index()] = *weight;
        }
    }
}

/// The payload's code for why a cycle has no estimate.
fn solve_status(error: &SolveError) -> u8 {
    use protocol::payloads as p;
    match error {
        SolveError::NoMeasurements => p::SOLVE_STATUS_NO_MEASUREMENTS,
        SolveError::Unobservable { .. } | SolveError::TooFewMeasurements { .. } => p::SOLVE_STATUS_UNOBSERVABLE,
        SolveError::NothingObservable { .. } => p::SOLVE_STATUS_NOTHING_OBSERVABLE,
        _ => p::SOLVE_STATUS_OTHER,
    }
}

/// The meters' part of the estimate (`Estimate::meters`, `meters_in_use`, …), and a log line per meter event.
fn fill_meters(e: &mut Estimate, report: &CycleReport) {
    use estimator_meters::{MeterEvent, MeterReason, MeterStatus};
    use protocol::payloads as p;
    e.meters_in_use = report.meters_in_use;
    e.reformed_dropped_mask = report.reformed_dropped().mask();
    e.meters_degraded = u8::from(report.meters_degraded());
    for (slot, m) in e.meters.iter_mut().zip(&report.meters) {
        slot.state = match m.status {
            MeterStatus::Nominal => p::METER_STATE_NOMINAL,
            MeterStatus::Reweighted => p::METER_STATE_REWEIGHTED,
            MeterStatus::Excluded => p::METER_STATE_EXCLUDED,
        };
        (slot.event, slot.reason) = match m.event {
            None => (p::METER_EVENT_NONE, p::METER_REASON_NONE),
            Some((event, reason)) => (
                match event {
                    MeterEvent::Excluded => p::METER_EVENT_EXCLUDED,
                    MeterEvent::Reweighted => p::METER_EVENT_REWEIGHTED,
                    MeterEvent::Readmitted => p::METER_EVENT_READMITTED,
                },
                match reason {
                    MeterReason::Noise => p::METER_REASON_NOISE,
                    MeterReason::NoiseExcessive => p::METER_REASON_NOISE_EXCESSIVE,
                    MeterReason::Collapse => p::METER_REASON_COLLAPSE,
                    MeterReason::Dead => p::METER_REASON_DEAD,
                    MeterReason::Gated => p::METER_REASON_GATED,
                    MeterReason::Passed => p::METER_REASON_PASSED,
                },
            ),
        };
        slot.passing_cycles = m.passing_cycles.min(255) as u8;
        slot.sigma_nominal_si = m.sigma_nominal;
        slot.sigma_used_si = m.sigma_used;
        slot.sigma_estimated_si = m.sigma_estimated;
        slot.rows_used = m.rows_used;
        slot.samples_gated = m.samples_gated;
        slot.samples_seen = m.samples_seen;
        slot.nu = m.nu;
        slot.expected_chi2 = m.dof;
        slot.llr_noise = m.llr_noise;
        slot.llr_collapse = m.llr_collapse;
        slot.threshold_low = m.ln_lower;
        slot.threshold_high = m.ln_upper;
        slot.last_reading_t_s = m.last_reading_t_s.unwrap_or(f64::NAN);
        if let Some((event, reason)) = m.event {
            log!(
                PROCESS,
                "cycle {}: {} meter {event:?} ({reason:?}): statistic {:.4}, σ nominal {:.4e}, σ estimated {:.4e}, σ used {:.4e}, ν {:.4} (k {:.1}), gated {} of {}",
                report.cycle,
                m.kind,
                m.statistic,
                m.sigma_nominal,
                m.sigma_estimated,
                m.sigma_used,
                m.nu,
                m.dof,
                m.samples_gated,
                m.samples_seen
            );
        }
    }
    if !report.reformed_dropped().is_empty() || report.meters_degraded() {
        log!(
            PROCESS,
            "cycle {}: meters in use {:?}: estimated {:?} of {:?}{}",
            report.cycle,
            crate::runner::meter_names(report.meters_in_use),
            report.active.names(),
            report.requested.names(),
            if report.meters_degraded() { " (nothing observable: compensation kept, degraded)" } else { "" }
        );
    }
}

fn flatten(m: &[[f64; PARAM_COUNT]; PARAM_COUNT]) -> [f64; PARAM_COUNT * PARAM_COUNT] {
    std::array::from_fn(|k| m[k / PARAM_COUNT][k % PARAM_COUNT])
}
