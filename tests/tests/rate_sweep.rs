//! The rate sweep: `scenarios/rate_sweep.toml` (the reference day shortened to 40 min in twelve 200 s cycles,
//! a gyro drift step on the boundary of cycle 6) through `launch.sh` at 1 Hz, 100 Hz, 1 kHz and 10 kHz
//! (2 400 to 24 M samples), one run after the other, each under its own prefix and run directory with a hard
//! cap. At every rate the loop must close as it does at 1 Hz:
//!
//! - every cycle has a solution (finite σ in `summary.json`, solve status 0 in `records/estimates.jsonl`);
//! - the switches follow the 1 Hz run's ([`bench::loop_check::switch_problems`]): the step declared (reduced →
//!   full) in the same cycle or earlier, never before it; the returns to reduced at most two cycles later;
//! - the compensated position RMS is at least 10 times below the uncompensated one, and no worse than the
//!   1 Hz loop's by more than 1 % (see [`rms_problems`] for what "the 1 Hz loop's" must mean here);
//! - the compensation's errors against the truth, normalized by the compensation covariance the estimator
//!   reports, are consistent with N(0, 1) ([`z_problems`]).
//!
//! The 1 Hz run is also checked against the scenario's purpose: full → reduced, the step declared in the cycle
//! after it, back to reduced. Wall times are printed with the table, never asserted.

use std::time::{Duration, Instant};

use bench::loop_check::{self, Direction, LoopExpectation, LoopOutcome, SummaryView, SwitchAt};
use model::{EARTH_RADIUS_M, GRAVITY_MPS2, MeasurementKind, Mode, PARAM_COUNT, measurement_row};
use records::{ESTIMATES_JSONL, EstimateRecord, read_estimates};
use scenario::{RunKey, Scenario};
use tests::*;

const RATES_HZ: [f64; 4] = [1.0, 100.0, 1_000.0, 10_000.0];

/// Hard cap of one run: the 10 kHz run moves 24 M samples, about 2 minutes on the 2-CPU machine when it is
/// quiet (200–300 k samples/s) and 5 minutes beside a parallel build (75 k/s).
const CAP: Duration = Duration::from_secs(900);

/// Seeds of the in-process 1 Hz loop whose mean compensated RMS is the 1 Hz reference ([`rms_problems`]).
const REFERENCE_SEEDS: u64 = 256;

/// How much worse than the 1 Hz loop's compensated RMS a faster run may be.
const RMS_TOLERANCE: f64 = 0.01;

/// No normalized error beyond this (P(|z| > 5) = 5.7e-7 each).
const Z_MAX: f64 = 5.0;

/// No cycle's χ² of the six data-determined errors beyond this (P(χ²₆ > 38) = 1.1e-6).
const CHI2_6_MAX: f64 = 38.0;

/// The mean over a run's cycles of χ²/6 at most this (see [`z_problems`]).
const MEAN_CHI2_PER_DOF_MAX: f64 = 4.0;

/// The quantities the data determine: linear functionals u·F of the eight disturbances (SI, f1..f8) with u
/// orthogonal to both unobservable combinations of `model.md` ("Observability"), n₁ = (f5, f7, f8) = (R, 1, R)
/// and n₂ = (f1, f4, f7) = (g, 1, −1). Along n₁ and n₂ the compensation stays where the prior put it: for a
/// fixed truth that error is a fixed number, not an N(0, 1) draw, so only these six are judged against N(0, 1).
fn functionals() -> [(&'static str, [f64; PARAM_COUNT]); 6] {
    let (g, r) = (GRAVITY_MPS2, EARTH_RADIUS_M);
    [
        ("f2", [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        ("f3", [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        ("f6", [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
        ("f1-g*f4", [1.0, 0.0, 0.0, -g, 0.0, 0.0, 0.0, 0.0]),
        ("f5-f8", [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0]),
        ("f5/R-f4-f7", [0.0, 0.0, 0.0, -1.0, 1.0 / r, 0.0, -1.0, 0.0]),
    ]
}

fn unobservable() -> [[f64; PARAM_COUNT]; 2] {
    let (g, r) = (GRAVITY_MPS2, EARTH_RADIUS_M);
    [[0.0, 0.0, 0.0, 0.0, r, 0.0, 1.0, r], [g, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0]]
}

/// Whether `x` is beyond `max` (NaN is).
fn beyond(x: f64, max: f64) -> bool {
    x.is_nan() || x > max
}

fn dot(a: &[f64; PARAM_COUNT], b: &[f64; PARAM_COUNT]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The combinations are unobservable (every row of A is orthogonal to them at every time) and the six
/// functionals see nothing of them: what the z-test judges is what the meters determine.
#[test]
fn the_judged_functionals_are_what_the_data_determine() {
    for n in unobservable() {
        for t_s in [0.0, 1.0, 200.0, 1234.5, 5000.0] {
            for kind in MeasurementKind::ALL {
                let row = measurement_row(kind, t_s);
                let scale: f64 = row.iter().zip(&n).map(|(a, b)| (a * b).abs()).sum::<f64>().max(1e-300);
                assert!(dot(&row, &n).abs() <= 1e-12 * scale, "{kind} at {t_s}: {}", dot(&row, &n));
            }
        }
        for (name, u) in functionals() {
            let scale: f64 = u.iter().zip(&n).map(|(a, b)| (a * b).abs()).sum();
            assert!(dot(&u, &n).abs() <= 1e-12 * scale.max(1.0), "{name}");
        }
    }
}

/// The true disturbances the compensation after a cycle ending at `t1_s` estimates: the constants in force
/// during the cycle (a step at `t1_s` itself is the next cycle's) and the true INS error state at `t1_s`,
/// integrated with sensor-sim's own integrator.
fn truth_at(scenario: &Scenario, t1_s: f64) -> [f64; PARAM_COUNT] {
    let mut truth = scenario.true_params_at(t1_s - 1e-9 * t1_s.max(1.0));
    let state =
        sensor_sim::integrate::propagate(scenario, &scenario.breakpoints_s(), &scenario.initial_state(), 0.0, t1_s);
    truth[2] = state.velocity_mps;
    truth[3] = state.tilt_rad;
    truth[4] = state.position_m;
    truth
}

/// One cycle's compensation error against the truth, normalized.
#[derive(Debug, Clone)]
struct CycleZ {
    cycle: u64,
    /// u·e / √(uᵀPu) of each functional (e = compensation − truth, P = compensation covariance).
    functional: [f64; 6],
    /// e_i / √P_ii of each parameter (prior-dominated ones included).
    param: [f64; PARAM_COUNT],
    /// χ² of the six functionals together (6 degrees of freedom).
    chi2: f64,
}

/// The z values of every cycle whose compensation rests on a model that held: a cycle is left out from a
/// fault of the scenario until the first full cycle starting at or after it (a reduced cycle cannot see a
/// changed constant — that is what the supervisor's switch is for — and a cycle the fault falls into breaks the
/// constant-over-a-cycle model). Returns the judged cycles and the left-out ones.
fn z_values(scenario: &Scenario, estimates: &[EstimateRecord]) -> (Vec<CycleZ>, Vec<u64>) {
    let faults: Vec<f64> = scenario.faults().iter().map(|f| f.at_s).collect();
    let (mut judged, mut left_out) = (Vec::new(), Vec::new());
    for e in estimates {
        let relearned =
            |at_s: f64| estimates.iter().any(|k| k.cycle <= e.cycle && k.mode == Some(Mode::Full) && k.t0_s >= at_s);
        if faults.iter().any(|&at_s| at_s < e.t1_s && !relearned(at_s)) {
            left_out.push(e.cycle);
            continue;
        }
        let truth = truth_at(scenario, e.compensation_origin_s);
        let error: [f64; PARAM_COUNT] = std::array::from_fn(|i| e.compensation[i] - truth[i]);
        let p = &e.compensation_covariance;
        let us = functionals().map(|(_, u)| u);
        let variance = |a: &[f64; PARAM_COUNT], b: &[f64; PARAM_COUNT]| -> f64 {
            (0..PARAM_COUNT).map(|i| (0..PARAM_COUNT).map(|k| a[i] * p[i][k] * b[k]).sum::<f64>()).sum()
        };
        let sd: [f64; 6] = std::array::from_fn(|i| variance(&us[i], &us[i]).sqrt());
        let functional: [f64; 6] = std::array::from_fn(|i| dot(&us[i], &error) / sd[i]);
        let correlation: [[f64; 6]; 6] =
            std::array::from_fn(|i| std::array::from_fn(|k| variance(&us[i], &us[k]) / (sd[i] * sd[k])));
        judged.push(CycleZ {
            cycle: e.cycle,
            functional,
            param: std::array::from_fn(|i| error[i] / p[i][i].sqrt()),
            chi2: mahalanobis(&functional, &correlation),
        });
    }
    (judged, left_out)
}

/// zᵀ C⁻¹ z for a symmetric positive definite C (Cholesky: C = L Lᵀ, then |L⁻¹ z|²); ∞ when C is not
/// positive definite.
fn mahalanobis(z: &[f64; 6], c: &[[f64; 6]; 6]) -> f64 {
    let mut l = [[0.0; 6]; 6];
    for i in 0..6 {
        for k in 0..=i {
            let s = c[i][k] - (0..k).map(|m| l[i][m] * l[k][m]).sum::<f64>();
            if i == k {
                if s <= 0.0 {
                    return f64::INFINITY;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][k] = s / l[k][k];
            }
        }
    }
    let mut y = [0.0; 6];
    for i in 0..6 {
        y[i] = (z[i] - (0..i).map(|m| l[i][m] * y[m]).sum::<f64>()) / l[i][i];
    }
    y.iter().map(|v| v * v).sum()
}

/// The normalized errors of a run are consistent with N(0, 1):
/// - no |z| beyond [`Z_MAX`], neither of a functional nor of a single parameter (a prior-dominated parameter's
///   error is the prior's fixed pull, |z| ≈ 0.5 here, plus noise: bounded as well);
/// - no cycle's χ² of the six functionals beyond [`CHI2_6_MAX`];
/// - the mean over the judged cycles of χ²/6 at most [`MEAN_CHI2_PER_DOF_MAX`]. The cycles are not independent
///   (a constant not re-estimated in a reduced cycle keeps its error; a carried prior carries it), so no bound
///   that assumes independence holds; but the mean of identically distributed variables is below any one of them
///   in convex order, whatever their dependence, so P(mean ≥ 4) ≤ min over t of E[(χ²₆/6 − t)⁺]/(4 − t) =
///   1.4e-3. A σ too optimistic by a factor 2 on average fails it.
///
/// Over the four rates (44 judged cycles, 616 z values) the chance that an honest estimator fails any of these
/// is below 0.6 %, by the union bound.
fn z_problems(rate_hz: f64, judged: &[CycleZ]) -> Vec<String> {
    let names = functionals().map(|(name, _)| name);
    let mut problems = Vec::new();
    for c in judged {
        for (name, z) in names.iter().zip(&c.functional).filter(|(_, z)| beyond(z.abs(), Z_MAX)) {
            problems.push(format!("{rate_hz} Hz, cycle {}: {name} off by {z:.2} σ", c.cycle));
        }
        for (i, z) in c.param.iter().enumerate().filter(|(_, z)| beyond(z.abs(), Z_MAX)) {
            problems.push(format!("{rate_hz} Hz, cycle {}: f{} off by {z:.2} σ", c.cycle, i + 1));
        }
        if beyond(c.chi2, CHI2_6_MAX) {
            problems.push(format!("{rate_hz} Hz, cycle {}: χ² of the six functionals {:.1}", c.cycle, c.chi2));
        }
    }
    let mean = judged.iter().map(|c| c.chi2 / 6.0).sum::<f64>() / judged.len().max(1) as f64;
    if judged.is_empty() || beyond(mean, MEAN_CHI2_PER_DOF_MAX) {
        problems.push(format!("{rate_hz} Hz: mean χ²/6 {mean:.2} over {} cycles", judged.len()));
    }
    problems
}

/// The mean and its standard error of the compensated RMS of the in-process 1 Hz loop over seeds 1..=N.
fn reference_rms_1hz(text: &str) -> (f64, f64) {
    let values: Vec<f64> = (1..=REFERENCE_SEEDS)
        .map(|seed| {
            let mut edit = scenario::ScenarioEdit::new(text, "rate_sweep.toml").unwrap();
            edit.set_seed(seed).unwrap();
            let (_, scenario) = edit.finish(None, "rate_sweep.toml, seed changed").unwrap();
            montecarlo::run_loop(&scenario).unwrap().compensated_rms_m
        })
        .collect();
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// The compensated RMS of a run faster than 1 Hz is no worse than the 1 Hz loop's by more than
/// [`RMS_TOLERANCE`], where "the 1 Hz loop's" is its expectation over the meters' noise: the mean over
/// [`REFERENCE_SEEDS`] seeds of the in-process loop at 1 Hz (the pipeline's numbers bit for bit, checked on
/// this scenario's own seed), plus 3 standard errors of that mean.
///
/// Not the one 1 Hz run's: the compensated position is limited by the prior along n₁ (an initial position
/// error cannot be told from an equal bias of the angle and position meters), about 20 m off for this truth
/// and prior at every rate. At 10 kHz the compensation sits on that floor; at 1 Hz the noise moves it by a few
/// metres either way from cycle to cycle, so one 1 Hz run's RMS is one draw of a spread of ±8 % (1σ), and this
/// scenario's own seed happens to draw a lucky one (25.1 m against a mean near 27.8 m).
fn rms_problems(run: &RateRun, reference: (f64, f64)) -> Vec<String> {
    let (mean, standard_error) = reference;
    let bound = mean * (1.0 + RMS_TOLERANCE) + 3.0 * standard_error;
    let rms = run.outcome.compensated_rms_m;
    if run.rate_hz > 1.0 && beyond(rms, bound) {
        return vec![format!(
            "{} Hz: compensated RMS {rms:.3} m, above the 1 Hz loop's mean {mean:.3} m (± {standard_error:.3}) by more \
             than 1 %",
            run.rate_hz
        )];
    }
    Vec::new()
}

/// One rate's run and what was read from it.
struct RateRun {
    rate_hz: f64,
    wall_s: f64,
    outcome: LoopOutcome,
    judged: Vec<CycleZ>,
    left_out: Vec<u64>,
}

/// Runs the sweep's scenario at `rate_hz` through `launch.sh`, reads its summary and estimate record, and
/// judges its loop against `reference` (the 1 Hz run's switches; `None` for the 1 Hz run).
fn run_at(text: &str, rate_hz: f64, reference: Option<&[SwitchAt]>) -> RateRun {
    let text = with_run(text, "rate_sweep.toml", &[(RunKey::RateHz, rate_hz)]);
    let scenario = Scenario::from_str(&text, "rate_sweep.toml").unwrap();
    let run = Run::new(&format!("sweep{rate_hz}"));
    let path = write_scenario(&run.dir, "sweep.toml", &text);
    let started = Instant::now();
    let out = run.launch(&path, &[], CAP);
    let wall_s = started.elapsed().as_secs_f64();
    assert!(out.status.success(), "{rate_hz} Hz: {}\n{}", String::from_utf8_lossy(&out.stderr), run.logs());
    let summary = SummaryView::read(&run.dir).unwrap();
    assert!(summary.complete, "{rate_hz} Hz: the run is not complete\n{}", run.logs());
    assert_eq!((summary.samples.nav, summary.samples.lost), (scenario.sample_count(), 0), "{rate_hz} Hz");
    let estimates = read_estimates(&run.dir.join("records").join(ESTIMATES_JSONL)).unwrap();
    assert_eq!(estimates.len() as u64, scenario.cycle_count(), "{rate_hz} Hz: one estimate per cycle");
    let faults = loop_check::fault_cycles(&scenario);
    let expect = LoopExpectation { cycles: scenario.cycle_count(), fault_cycles: &faults, reference };
    let outcome = loop_check::judge(&summary, Some(&estimates), &expect);
    let (judged, left_out) = z_values(&scenario, &estimates);
    run.assert_no_leftovers();
    RateRun { rate_hz, wall_s, outcome, judged, left_out }
}

/// The table of the report: one line per rate.
fn table(runs: &[RateRun]) -> String {
    let mut out = String::from(
        "rate_hz   wall_s  switches                 compensated_m  uncompensated_m  mean_z2  max_|z|  mean_chi2/6  left_out\n",
    );
    for r in runs {
        let zs: Vec<f64> = r.judged.iter().flat_map(|c| c.functional).collect();
        let mean_z2 = zs.iter().map(|z| z * z).sum::<f64>() / zs.len().max(1) as f64;
        let max_z =
            r.judged.iter().flat_map(|c| c.functional.iter().chain(&c.param)).fold(0.0_f64, |m, z| m.max(z.abs()));
        let mean_chi2 = r.judged.iter().map(|c| c.chi2 / 6.0).sum::<f64>() / r.judged.len().max(1) as f64;
        let switches: Vec<String> = r
            .outcome
            .switches
            .iter()
            .map(|s| format!("{}{}", s.cycle, if s.direction == Direction::ReducedToFull { "F" } else { "r" }))
            .collect();
        out.push_str(&format!(
            "{:<9} {:>6.1}  {:<24} {:>13.3}  {:>15.3}  {:>7.3}  {:>7.2}  {:>11.3}  {:?}\n",
            r.rate_hz,
            r.wall_s,
            switches.join(" "),
            r.outcome.compensated_rms_m,
            r.outcome.uncompensated_rms_m,
            mean_z2,
            max_z,
            mean_chi2,
            r.left_out
        ));
    }
    out
}

/// The 1 Hz run does what the scenario is for: leaves full mode before the fault, declares the step in the
/// cycle after it (the earliest possible: the decision on a cycle governs the next), and returns to reduced.
fn reference_problems(first: &RateRun, fault_cycle: u64) -> Vec<String> {
    let s = &first.outcome.switches;
    let purpose = s.len() == 3
        && s[0].direction == Direction::FullToReduced
        && s[0].cycle <= fault_cycle
        && s[1] == SwitchAt { cycle: fault_cycle + 1, direction: Direction::ReducedToFull }
        && s[2].direction == Direction::FullToReduced;
    if purpose {
        Vec::new()
    } else {
        vec![format!(
            "the 1 Hz run does not show the scenario's loop (full → reduced, step declared in cycle {}, back to reduced): {s:?}",
            fault_cycle + 1
        )]
    }
}

#[test]
fn the_loop_closes_the_same_way_at_every_rate() {
    let text = std::fs::read_to_string(scenario("rate_sweep.toml")).unwrap();
    let scenario_1hz = Scenario::from_str(&with_run(&text, "rate_sweep.toml", &[(RunKey::RateHz, 1.0)]), "x").unwrap();
    let fault_cycle = loop_check::fault_cycles(&scenario_1hz)[0];
    let own_seed = montecarlo::run_loop(&scenario_1hz).unwrap();
    let reference_rms = reference_rms_1hz(&text);
    let mut runs: Vec<RateRun> = Vec::new();
    for rate_hz in RATES_HZ {
        let reference = runs.first().map(|r| r.outcome.switches.clone());
        runs.push(run_at(&text, rate_hz, reference.as_deref()));
    }
    let mut problems = reference_problems(&runs[0], fault_cycle);
    let pipeline_1hz = runs[0].outcome.compensated_rms_m;
    if (pipeline_1hz - own_seed.compensated_rms_m).abs() > 1e-6 * pipeline_1hz {
        problems.push(format!(
            "the in-process 1 Hz loop gives {} m, the pipeline {pipeline_1hz} m: the reference is not the pipeline's",
            own_seed.compensated_rms_m
        ));
    }
    for r in &runs {
        problems.extend(r.outcome.problems.iter().map(|p| format!("{} Hz: {p}", r.rate_hz)));
        problems.extend(rms_problems(r, reference_rms));
        problems.extend(z_problems(r.rate_hz, &r.judged));
    }
    let report = format!(
        "{}1 Hz loop over {REFERENCE_SEEDS} seeds: compensated RMS {:.3} m ± {:.3} (standard error); this seed's 1 Hz run {:.3} m\n",
        table(&runs),
        reference_rms.0,
        reference_rms.1,
        pipeline_1hz
    );
    println!("{report}");
    assert!(problems.is_empty(), "{report}{}", problems.join("\n"));
}
