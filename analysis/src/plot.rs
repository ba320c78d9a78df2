//! The pictures of a run, drawn with plotters' SVG backend (text is written as SVG
//! `<text>` and laid out with plotters' built-in estimate, so no font or system library is needed):
//!
//! - `DIR/position_error.svg`: the position error against truth over simulated time \[h\]. Top panel: uncompensated
//!   (the INS alone, red) and compensated (blue). Bottom panel: the compensated error alone with its ±1σ band
//!   (the compensator's `sigma_position_m`), scaled to the non-degraded samples (values off that scale break the
//!   line).
//! - `DIR/sprt.svg`: one panel per monitored parameter of the supervisor's `records/sprt.csv`: the test
//!   statistic at each cycle end (blue dots and line) against its upper (red, dashed) and lower (green, dashed)
//!   threshold, decisions other than `stay` marked with a black triangle. Without `sprt.csv` the picture holds the
//!   mode timeline and says that the file is missing.
//!
//! In every panel the cycles estimated in full mode are shaded orange (reduced mode is unshaded) and each
//! scenario fault is a dashed vertical line numbered at its top. One legend strip under each picture's title
//! names the series and the faults (`fault 1: gyro_drift_radps +5e-8 at 12.00 h`), so nothing covers the data.
//!
//! The position picture is drawn from the [`Decimation`] kept while recording (the smallest and the largest value
//! of each series per column of the time axis, with their times), so spikes survive, the SVG stays small and
//! nothing reads the per-sample record back: `recorder plot` loads `DIR/records/decimation.json`. The mode
//! timeline comes from `cycles.csv` and the test statistics from `sprt.csv` (a row per cycle each).

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use runtime::RunDir;

use crate::error::AnalysisError;
use records::decimation::{Column, DECIMATION_JSON, Decimation};
use records::{CycleRow, SprtRow};

/// File name of the position error picture in the run directory.
pub const POSITION_ERROR_SVG: &str = "position_error.svg";
/// File name of the sequential-test picture in the run directory.
pub const SPRT_SVG: &str = "sprt.svg";

const WIDTH: u32 = 1200;
const FULL_SHADE: RGBColor = RGBColor(255, 170, 60);
const UNCOMPENSATED: RGBColor = RGBColor(200, 30, 30);
const COMPENSATED: RGBColor = RGBColor(20, 70, 200);
const LOW: RGBColor = RGBColor(20, 140, 40);
const HIGH: RGBColor = RGBColor(200, 30, 30);
const SECONDS_PER_HOUR: f64 = 3600.0;

/// A span of simulated time estimated in one mode (from `cycles.csv`).
#[derive(Debug, Clone, PartialEq)]
pub struct ModeSpan {
    /// Cycle start \[s\].
    pub t0_s: f64,
    /// Cycle end \[s\].
    pub t1_s: f64,
    /// Whether the cycle was estimated in full mode.
    pub full: bool,
}

/// A fault to mark: its time \[s\] and a label.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultMark {
    /// Start of the fault \[s\].
    pub at_s: f64,
    /// E.g. `gyro_drift_radps +5e-8`.
    pub label: String,
}

impl FaultMark {
    /// The marks of a scenario's faults.
    pub fn of(faults: &[scenario::Fault]) -> Vec<FaultMark> {
        faults
            .iter()
            .map(|f| {
                let mut label = f.param.name().to_string();
                if f.step != 0.0 {
                    label += &format!(" {:+e}", f.step);
                }
                if f.ramp_per_s != 0.0 {
                    label += &format!(" ramp {:+e}/s", f.ramp_per_s);
                }
                FaultMark { at_s: f.at_s, label }
            })
            .collect()
    }
}

/// The lines of the position picture, from a [`Decimation`]: per column its extremes in time order; a NaN point
/// where the lines break (a column with a sample without truth, or a stretch without samples longer than 1.5
/// sample periods).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PositionLines {
    /// (t \[h\], uncompensated error \[m\]).
    pub uncompensated: Vec<(f64, f64)>,
    /// (t \[h\], compensated error \[m\]).
    pub compensated: Vec<(f64, f64)>,
    /// (t \[h\], largest 1σ \[m\]) per column.
    pub sigma: Vec<(f64, f64)>,
    /// The lower panel's y range: the non-degraded compensated errors and ±their 1σ (all samples when every
    /// sample is degraded).
    pub nominal_range: (f64, f64),
}

impl PositionLines {
    /// The lines of `d`.
    pub fn of(d: &Decimation) -> PositionLines {
        let h = |t: f64| t / SECONDS_PER_HOUR;
        let mut out = PositionLines::default();
        let mut previous: Option<&Column> = None;
        for c in d.columns.iter().filter(|c| c.samples > 0) {
            let broken = c.without_truth > 0 || previous.is_some_and(|p| d.gap_between(p, c));
            if broken {
                let t = h(previous.map_or(c.first_t_s, |p| 0.5 * (p.last_t_s + c.first_t_s)));
                for line in [&mut out.uncompensated, &mut out.compensated, &mut out.sigma] {
                    line.push((t, f64::NAN));
                }
            }
            let push = |line: &mut Vec<(f64, f64)>, e: Option<records::decimation::Extremes>| {
                line.extend(e.iter().flat_map(|e| e.points()).map(|(t, v)| (h(t), v)));
            };
            push(&mut out.uncompensated, c.uncompensated_m);
            push(&mut out.compensated, c.compensated_m);
            if let Some(s) = c.sigma_max_m {
                out.sigma.push((h(0.5 * (c.first_t_s + c.last_t_s)), s));
            }
            previous = Some(c);
        }
        let nominal = d.columns.iter().filter_map(|c| c.compensated_nominal_m).flat_map(|e| [e.min, e.max]);
        let sigmas = d.columns.iter().filter_map(|c| c.sigma_nominal_max_m).flat_map(|s| [s, -s]);
        let mut scale: Vec<f64> = nominal.chain(sigmas).collect();
        if scale.is_empty() {
            scale = d.columns.iter().filter_map(|c| c.compensated_m).flat_map(|e| [e.min, e.max]).collect();
        }
        out.nominal_range = padded_range(scale.into_iter());
        out
    }
}

/// The mode timeline of `cycles.csv`'s rows (absent file: no spans).
pub fn mode_spans(rows: &[CycleRow]) -> Vec<ModeSpan> {
    rows.iter().map(|r| ModeSpan { t0_s: r.t0_s.0, t1_s: r.t1_s.0, full: r.is_full() }).collect()
}

/// One monitored parameter's rows of `sprt.csv`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SprtSeries {
    /// The `param` column's value.
    pub param: String,
    /// The `cycle` column of each row.
    pub cycle: Vec<f64>,
    /// Cycle end \[s\] of each row.
    pub t1_s: Vec<f64>,
    /// The statistic (dimensionless).
    pub statistic: Vec<f64>,
    /// Its lower threshold.
    pub low: Vec<f64>,
    /// Its upper threshold.
    pub high: Vec<f64>,
    /// The decision column (`stay`, `switch_to_full`, …).
    pub decision: Vec<String>,
}

/// The rows of `sprt.csv` grouped by parameter, in order of first appearance.
pub fn sprt_series(rows: &[SprtRow]) -> Vec<SprtSeries> {
    let mut out: Vec<SprtSeries> = Vec::new();
    for row in rows {
        let param = row.param.name();
        let k = match out.iter().position(|s| s.param == param) {
            Some(k) => k,
            None => {
                out.push(SprtSeries { param: param.to_string(), ..SprtSeries::default() });
                out.len() - 1
            }
        };
        let s = &mut out[k];
        s.cycle.push(row.cycle as f64);
        s.t1_s.push(row.t1_s);
        s.statistic.push(row.statistic);
        s.low.push(row.threshold_low);
        s.high.push(row.threshold_high);
        s.decision.push(row.decision.name().to_string());
    }
    out
}

/// Draws both pictures of the run in `run_dir` from `decimation` (`None`: from `DIR/records/decimation.json`)
/// and the per-cycle records; returns the files written. A run whose nav samples all lack truth (a replay)
/// gets no `position_error.svg`: it shows errors against truth.
///
/// `faults` are the scenario's faults (the vertical lines); `duration_s` the scenario's length, which fixes the
/// time axis (`None`: the decimation's axis).
pub fn plot_run(
    run_dir: &RunDir,
    decimation: Option<&Decimation>,
    faults: &[FaultMark],
    duration_s: Option<f64>,
) -> Result<Vec<PathBuf>, AnalysisError> {
    let loaded;
    let decimation = match decimation {
        Some(d) => d,
        None => {
            loaded = Decimation::load(&run_dir.record(DECIMATION_JSON))?;
            &loaded
        }
    };
    let records = run_dir.file("records");
    let modes = mode_spans(&records::read_cycles(&records)?.unwrap_or_default());
    let sprt = records::read_sprt(&records)?.map(|rows| sprt_series(&rows));
    let end_s = duration_s.unwrap_or(decimation.end_s);
    let mut files = Vec::new();
    // A run without truth (a replay, real data) has no error against truth to draw: no position picture.
    let without_truth = decimation.samples() > 0 && decimation.columns.iter().all(|c| c.samples == c.without_truth);
    if !without_truth {
        let position = run_dir.file(POSITION_ERROR_SVG);
        draw_position_error(&position, &PositionLines::of(decimation), &modes, faults, end_s)?;
        files.push(position);
    }
    let sprt_path = run_dir.file(SPRT_SVG);
    draw_sprt(&sprt_path, sprt.as_deref(), &modes, faults, end_s)?;
    files.push(sprt_path);
    files.extend(crate::meters::plot(&run_dir.file(crate::meters::METERS_SVG), &run_dir.summary())?);
    Ok(files)
}

/// What drawing a picture can fail with: plotters' error (any backend's, boxed), kept as the source.
pub type DrawError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Boxes a plotters error as a [`DrawError`].
pub(crate) fn draw_error<E: std::error::Error + Send + Sync + 'static>(err: E) -> DrawError {
    Box::new(err)
}

fn plot_error(path: &Path) -> impl Fn(DrawError) -> AnalysisError + '_ {
    move |source| AnalysisError::Plot { path: path.to_path_buf(), source }
}

/// Draws `position_error.svg` (see the module docs).
pub fn draw_position_error(
    path: &Path,
    nav: &PositionLines,
    modes: &[ModeSpan],
    faults: &[FaultMark],
    end_s: f64,
) -> Result<(), AnalysisError> {
    position_error(path, nav, modes, faults, end_s).map_err(plot_error(path))
}

/// Draws `sprt.svg` (see the module docs); `sprt` is `None` when the supervisor wrote no `sprt.csv`.
pub fn draw_sprt(
    path: &Path,
    sprt: Option<&[SprtSeries]>,
    modes: &[ModeSpan],
    faults: &[FaultMark],
    end_s: f64,
) -> Result<(), AnalysisError> {
    sprt_picture(path, sprt, modes, faults, end_s).map_err(plot_error(path))
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

fn position_error(
    path: &Path,
    nav: &PositionLines,
    modes: &[ModeSpan],
    faults: &[FaultMark],
    end_s: f64,
) -> Result<(), DrawError> {
    let mut items = vec![
        Legend::Line(UNCOMPENSATED, "uncompensated (INS alone)".into()),
        Legend::Line(COMPENSATED, "compensated".into()),
        Legend::Band(COMPENSATED.mix(BAND_ALPHA), "compensator's ±1σ (lower panel)".into()),
    ];
    items.extend(common_legend(faults));
    let strip_height = legend_height(&items);
    let root = SVGBackend::new(path, (WIDTH, 846 + strip_height)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_error)?;
    let root = root.titled("Position error against truth", ("sans-serif", 24)).map_err(draw_error)?;
    let (strip, body) = root.split_vertically(strip_height);
    legend(&strip, &items)?;
    let (top, bottom) = body.split_vertically(410);
    let x_end_h = end_s / SECONDS_PER_HOUR;

    let (lo, hi) = padded_range(nav.uncompensated.iter().chain(nav.compensated.iter()).map(|p| p.1));
    panel(&top, "uncompensated and compensated", "position error [m]", x_end_h, (lo, hi), modes, faults, |chart| {
        draw_line(chart, &nav.uncompensated, UNCOMPENSATED)?;
        draw_line(chart, &nav.compensated, COMPENSATED)
    })?;

    // Bottom: the compensated error alone, scaled to the samples that had a compensation.
    let (lo, hi) = nav.nominal_range;
    // Values off the scale (the degraded start) break the line; the σ band is clamped to the panel.
    let inside = |v: f64| if (lo..=hi).contains(&v) { v } else { f64::NAN };
    let clamp = |v: f64| if v.is_finite() { v.clamp(lo, hi) } else { v };
    let comp: Vec<(f64, f64)> = nav.compensated.iter().map(|&(t, v)| (t, inside(v))).collect();
    let up: Vec<(f64, f64)> = nav.sigma.iter().map(|&(t, s)| (t, clamp(s))).collect();
    let down: Vec<(f64, f64)> = nav.sigma.iter().map(|&(t, s)| (t, clamp(-s))).collect();
    let title = "compensated alone, with the compensator's ±1σ (scaled to the non-degraded samples)";
    panel(&bottom, title, "position error [m]", x_end_h, (lo, hi), modes, faults, |chart| {
        // One polygon per stretch without a gap: +σ forward, then −σ backward.
        let finite = |p: &(f64, f64)| p.1.is_finite();
        for (up, down) in up.split(|p| !finite(p)).zip(down.split(|p| !finite(p))) {
            let band: Vec<(f64, f64)> = up.iter().copied().chain(down.iter().rev().copied()).collect();
            if band.len() > 2 {
                let polygon = Polygon::new(band, COMPENSATED.mix(BAND_ALPHA).filled());
                chart.draw_series(std::iter::once(polygon)).map_err(draw_error)?;
            }
        }
        draw_line(chart, &comp, COMPENSATED)
    })?;
    root.present().map_err(draw_error)
}

fn sprt_picture(
    path: &Path,
    sprt: Option<&[SprtSeries]>,
    modes: &[ModeSpan],
    faults: &[FaultMark],
    end_s: f64,
) -> Result<(), DrawError> {
    let panels = sprt.map_or(1, |s| s.len().max(1));
    let mut items = vec![
        Legend::Line(COMPENSATED, "statistic".into()),
        Legend::Dashed(HIGH, "upper threshold".into()),
        Legend::Dashed(LOW, "lower threshold".into()),
        Legend::Triangle("decision other than stay".into()),
    ];
    items.extend(common_legend(faults));
    let strip_height = legend_height(&items);
    let height = 40 + strip_height + 300 * panels as u32;
    let root = SVGBackend::new(path, (WIDTH, height)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_error)?;
    let root = root
        .titled("Sequential test per cycle (supervisor's records/sprt.csv)", ("sans-serif", 24))
        .map_err(draw_error)?;
    let (strip, body) = root.split_vertically(strip_height);
    let x_end_h = end_s / SECONDS_PER_HOUR;
    let series = match sprt {
        Some(s) if !s.is_empty() => s,
        other => {
            legend(&strip, &common_legend(faults))?;
            let note = if other.is_some() {
                "records/sprt.csv has no rows: mode timeline only"
            } else {
                "no records/sprt.csv (the supervisor wrote no test records): mode timeline only"
            };
            panel(&body, note, "", x_end_h, (0.0, 1.0), modes, faults, |_| Ok(()))?;
            return root.present().map_err(draw_error);
        }
    };
    legend(&strip, &items)?;
    for (area, s) in body.split_evenly((series.len(), 1)).iter().zip(series) {
        let view = SprtView::of(s);
        let title = format!("{}: statistic at each cycle end against its thresholds", s.param);
        panel(area, &title, "statistic", x_end_h, view.range, modes, faults, |chart| {
            draw_dashed(chart, &view.high, HIGH)?;
            draw_dashed(chart, &view.low, LOW)?;
            draw_line(chart, &view.statistic, COMPENSATED)?;
            let dots = view.statistic.iter().filter(|p| p.1.is_finite());
            chart.draw_series(dots.map(|p| Circle::new(*p, 3, COMPENSATED.filled()))).map_err(draw_error)?;
            // Off-scale values: a hollow marker on the edge with the value written next to it.
            for &(x, y, value) in &view.clipped {
                chart
                    .draw_series(std::iter::once(Circle::new((x, y), 5, COMPENSATED.stroke_width(2))))
                    .map_err(draw_error)?;
                // Text hangs below its anchor: just under the top edge, or high enough above the bottom one.
                let span = view.range.1 - view.range.0;
                let y_text = if y >= view.range.1 { y - 0.01 * span } else { y + 0.12 * span };
                let label = Text::new(format!("  {}", short_number(value)), (x, y_text), ("sans-serif", 12));
                chart.draw_series(std::iter::once(label)).map_err(draw_error)?;
            }
            let decided = view.decided.iter().map(|p| TriangleMarker::new(*p, 8, BLACK.filled()));
            chart.draw_series(decided).map_err(draw_error)?;
            Ok(())
        })?;
    }
    root.present().map_err(draw_error)
}

/// What one sequential-test panel draws: lines broken between non-consecutive cycles (the parameter was not
/// tested in between), and a y range that keeps the thresholds readable: statistics farther than twice the
/// threshold span beyond a threshold are drawn on the edge (`clipped`: x, y on the edge, true value).
#[derive(Debug, Clone, PartialEq)]
pub struct SprtView {
    /// (t \[h\], statistic), NaN between non-consecutive cycles and where clipped.
    pub statistic: Vec<(f64, f64)>,
    /// (t \[h\], lower threshold), broken like `statistic`.
    pub low: Vec<(f64, f64)>,
    /// (t \[h\], upper threshold), broken like `statistic`.
    pub high: Vec<(f64, f64)>,
    /// Off-scale statistics: (t \[h\], y on the edge, value).
    pub clipped: Vec<(f64, f64, f64)>,
    /// Decisions other than `stay`: (t \[h\], statistic as drawn).
    pub decided: Vec<(f64, f64)>,
    /// The y range of the panel.
    pub range: (f64, f64),
}

impl SprtView {
    /// The view of one parameter's rows.
    pub fn of(s: &SprtSeries) -> SprtView {
        let thresholds = s.low.iter().chain(&s.high).copied().filter(|v| v.is_finite());
        let (t_lo, t_hi) = thresholds.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let limits = if t_lo.is_finite() {
            let span = (t_hi - t_lo).max(1.0);
            (t_lo - 2.0 * span, t_hi + 2.0 * span)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        let shown = s.statistic.iter().map(|v| v.clamp(limits.0, limits.1));
        let range = padded_range(shown.chain(s.low.iter().copied()).chain(s.high.iter().copied()));
        let mut view =
            SprtView { statistic: vec![], low: vec![], high: vec![], clipped: vec![], decided: vec![], range };
        for i in 0..s.t1_s.len() {
            let x = s.t1_s[i] / SECONDS_PER_HOUR;
            if i > 0 && s.cycle[i] != s.cycle[i - 1] + 1.0 {
                for line in [&mut view.statistic, &mut view.low, &mut view.high] {
                    line.push((x, f64::NAN));
                }
            }
            let v = s.statistic[i];
            let on_scale = v.is_finite() && (range.0..=range.1).contains(&v);
            view.statistic.push((x, if on_scale { v } else { f64::NAN }));
            if v.is_finite() && !on_scale {
                view.clipped.push((x, v.clamp(range.0, range.1), v));
            }
            view.low.push((x, s.low[i]));
            view.high.push((x, s.high[i]));
            let d = s.decision[i].as_str();
            if v.is_finite() && !d.is_empty() && d != "stay" {
                view.decided.push((x, v.clamp(range.0, range.1)));
            }
        }
        view
    }
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Height of one row of the legend strip under a picture's title \[px\].
const LEGEND_ROW: i32 = 22;
/// Left edge of the legend entries \[px\] (aligned with the plotting areas).
const LEGEND_LEFT: i32 = 90;
/// Opacity of the ±1σ band.
const BAND_ALPHA: f64 = 0.15;
/// Opacity of the full-mode shading.
const SHADE_ALPHA: f64 = 0.25;

/// One entry of a legend strip.
enum Legend {
    Line(RGBColor, String),
    Dashed(RGBColor, String),
    Band(RGBAColor, String),
    Triangle(String),
}

impl Legend {
    fn label(&self) -> &str {
        match self {
            Legend::Line(_, l) | Legend::Dashed(_, l) | Legend::Band(_, l) | Legend::Triangle(l) => l,
        }
    }
}

/// The entries every picture has: the mode shading and each fault (numbered as on its line).
fn common_legend(faults: &[FaultMark]) -> Vec<Legend> {
    let mut items = vec![Legend::Band(FULL_SHADE.mix(SHADE_ALPHA), "full mode (reduced: unshaded)".into())];
    for (i, f) in faults.iter().enumerate() {
        let label = format!("fault {}: {} at {:.2} h", i + 1, f.label, f.at_s / SECONDS_PER_HOUR);
        items.push(Legend::Dashed(BLACK, label));
    }
    items
}

/// Width of a legend entry's label \[px\]: about 8 px per character of 14 px sans-serif text (DejaVu Sans
/// averages 7.5; plotters' built-in estimate is lower, so this is measured from a rendering, with some air).
fn label_width(label: &str) -> i32 {
    label.chars().count() as i32 * 8
}

/// Positions (x, row) of the legend entries, wrapping to a new row at the picture's right edge.
fn legend_layout(items: &[Legend]) -> Vec<(i32, i32)> {
    let mut out = Vec::with_capacity(items.len());
    let (mut x, mut row) = (LEGEND_LEFT, 0);
    for item in items {
        let width = 30 + label_width(item.label()) + 24;
        if x > LEGEND_LEFT && x + width > WIDTH as i32 - 10 {
            x = LEGEND_LEFT;
            row += 1;
        }
        out.push((x, row));
        x += width;
    }
    out
}

/// Height of the legend strip of `items` \[px\].
fn legend_height(items: &[Legend]) -> u32 {
    let rows = legend_layout(items).last().map_or(1, |(_, row)| row + 1);
    (rows * LEGEND_ROW + 10) as u32
}

/// Draws `items` in rows in `area` (see [`legend_layout`]).
fn legend(area: &Area<'_>, items: &[Legend]) -> Result<(), DrawError> {
    let font = ("sans-serif", 14).into_font();
    for (item, (x, row)) in items.iter().zip(legend_layout(items)) {
        let y = row * LEGEND_ROW + LEGEND_ROW / 2 + 4;
        match item {
            Legend::Line(color, _) => {
                area.draw(&PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2))).map_err(draw_error)?;
            }
            Legend::Dashed(color, _) => {
                for k in 0..3 {
                    let x0 = x + k * 9;
                    area.draw(&PathElement::new(vec![(x0, y), (x0 + 6, y)], color.stroke_width(2)))
                        .map_err(draw_error)?;
                }
            }
            Legend::Band(color, _) => {
                area.draw(&Rectangle::new([(x, y - 6), (x + 24, y + 6)], color.filled())).map_err(draw_error)?;
            }
            Legend::Triangle(_) => {
                area.draw(&TriangleMarker::new((x + 12, y), 7, BLACK.filled())).map_err(draw_error)?;
            }
        }
        area.draw(&Text::new(item.label().to_string(), (x + 30, y - 7), font.clone())).map_err(draw_error)?;
    }
    Ok(())
}

/// One panel: axes over \[0, x_end_h\] hours × `y`, mode shading, numbered fault lines, then `draw`.
#[allow(clippy::too_many_arguments)]
fn panel(
    area: &Area<'_>,
    title: &str,
    y_desc: &str,
    x_end_h: f64,
    (y_lo, y_hi): (f64, f64),
    modes: &[ModeSpan],
    faults: &[FaultMark],
    draw: impl FnOnce(&mut Chart<'_, '_>) -> Result<(), DrawError>,
) -> Result<(), DrawError> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 17))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..x_end_h.max(1e-9), y_lo..y_hi)
        .map_err(draw_error)?;
    chart
        .configure_mesh()
        .x_desc("simulated time [h]")
        .y_desc(y_desc)
        .light_line_style(BLACK.mix(0.06))
        .bold_line_style(BLACK.mix(0.15))
        .y_label_formatter(&|v| short_number(*v))
        .draw()
        .map_err(draw_error)?;
    let shade = FULL_SHADE.mix(SHADE_ALPHA);
    let spans = modes.iter().filter(|m| m.full && m.t0_s.is_finite() && m.t1_s.is_finite());
    chart
        .draw_series(spans.map(|m| {
            Rectangle::new([(m.t0_s / SECONDS_PER_HOUR, y_lo), (m.t1_s / SECONDS_PER_HOUR, y_hi)], shade.filled())
        }))
        .map_err(draw_error)?;
    for (i, fault) in faults.iter().enumerate() {
        let x = fault.at_s / SECONDS_PER_HOUR;
        chart
            .draw_series(DashedLineSeries::new(vec![(x, y_lo), (x, y_hi)], 6, 4, BLACK.stroke_width(2)))
            .map_err(draw_error)?;
        let y = y_hi - (y_hi - y_lo) * 0.02;
        chart
            .draw_series(std::iter::once(Text::new(format!("{}", i + 1), (x + 0.004 * x_end_h, y), ("sans-serif", 14))))
            .map_err(draw_error)?;
    }
    draw(&mut chart)
}

/// A line through `points`, broken where a value is not finite.
fn draw_line(chart: &mut Chart<'_, '_>, points: &[(f64, f64)], color: RGBColor) -> Result<(), DrawError> {
    for segment in points.split(|p| !p.1.is_finite() || !p.0.is_finite()).filter(|s| !s.is_empty()) {
        chart.draw_series(LineSeries::new(segment.iter().copied(), color.stroke_width(1))).map_err(draw_error)?;
    }
    Ok(())
}

/// A dashed line through `points` (thresholds), broken where a value is not finite.
fn draw_dashed(chart: &mut Chart<'_, '_>, points: &[(f64, f64)], color: RGBColor) -> Result<(), DrawError> {
    for segment in points.split(|p| !p.1.is_finite()).filter(|s| !s.is_empty()) {
        chart.draw_series(DashedLineSeries::new(segment.to_vec(), 8, 4, color.stroke_width(2))).map_err(draw_error)?;
    }
    Ok(())
}

/// \[min, max\] of the finite values with 8 % padding; (−1, 1) when there is none, ±1 around a constant.
pub fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    if hi - lo <= f64::EPSILON * lo.abs().max(1.0) {
        let pad = lo.abs().max(1.0) * 0.1;
        return (lo - pad, hi + pad);
    }
    let pad = (hi - lo) * 0.08;
    (lo - pad, hi + pad)
}

/// A tick label: plain for 0.01 ≤ |v| < 1e5, else in exponent form, at most 4 significant digits.
fn short_number(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".to_string()
    } else if (0.01..1e5).contains(&a) {
        let s = format!("{v:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    } else {
        format!("{v:.2e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use protocol::payloads::{NavSample, TruthSample};
    use records::NavRow;
    use records::decimation::COLUMNS;

    /// A nav row at `t_s` with compensated error `comp_m`, uncompensated `unc_m` (no truth when NaN).
    fn row(seq: u64, t_s: f64, comp_m: f64, unc_m: f64, degraded: bool) -> NavRow {
        NavRow {
            nav: NavSample {
                seq,
                t_s,
                position_m: comp_m,
                sigma_position_m: 8.0,
                degraded: u8::from(degraded),
                ..NavSample::zeroed()
            },
            truth: unc_m.is_finite().then(|| TruthSample {
                seq,
                t_s,
                error_position_m: unc_m,
                ..TruthSample::zeroed()
            }),
            latency_us: 1.0,
        }
    }

    /// The lines drawn from a decimation of 1 M samples show the same extremes as the full series (largest,
    /// smallest, a one-sample spike), in time order, with a break at the sample without truth.
    #[test]
    fn lines_from_the_decimation_show_the_same_extremes() {
        let n = 1_000_000u64;
        let mut d = Decimation::new(n as f64 / 100.0);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for seq in 0..n {
            let t = seq as f64 / 100.0;
            let mut comp = 5.0 * (t / 700.0).sin() + 0.3 * ((seq * 7919) % 1000) as f64 / 1000.0;
            if seq == 424_242 {
                comp = -77.0; // a one-sample spike
            }
            let unc = if seq == 600_000 { f64::NAN } else { 300.0 * (t / 5000.0).sin() };
            let r = row(seq, t, comp, unc, false);
            if r.truth.is_some() {
                lo = lo.min(comp);
                hi = hi.max(comp);
            }
            d.add(&r);
        }
        let lines = PositionLines::of(&d);
        let finite = |l: &[(f64, f64)]| l.iter().map(|p| p.1).filter(|v| v.is_finite()).collect::<Vec<f64>>();
        let comp = finite(&lines.compensated);
        assert_eq!(comp.iter().copied().fold(f64::INFINITY, f64::min), lo);
        assert_eq!(comp.iter().copied().fold(f64::NEG_INFINITY, f64::max), hi);
        assert!(lines.compensated.contains(&(424_242.0 / 100.0 / SECONDS_PER_HOUR, -77.0)), "the spike, at its time");
        assert!(lines.compensated.len() <= 2 * COLUMNS + 2, "{} points", lines.compensated.len());
        assert!(lines.compensated.windows(2).all(|w| w[0].0 <= w[1].0), "time order");
        assert_eq!(lines.compensated.iter().filter(|p| p.1.is_nan()).count(), 1, "one break: the sample without truth");
        assert!(lines.nominal_range.0 < -77.0 && lines.nominal_range.1 > 8.0, "{:?}", lines.nominal_range);
    }

    #[test]
    fn gaps_in_nav_break_the_lines() {
        let mut d = Decimation::new(11.0);
        for (seq, t) in [0.0, 1.0, 2.0, 10.0, 11.0].into_iter().enumerate() {
            d.add(&row(seq as u64, t, 1.0, 1.0, false));
        }
        let lines = PositionLines::of(&d);
        let breaks: Vec<f64> = lines.compensated.iter().filter(|p| p.1.is_nan()).map(|p| p.0).collect();
        assert_eq!(breaks, [6.0 / SECONDS_PER_HOUR]);
        assert!(lines.sigma.iter().any(|p| p.1.is_nan()));
    }

    #[test]
    fn sprt_view_breaks_gaps_and_clips_far_values() {
        let s = SprtSeries {
            param: "f2".into(),
            cycle: vec![0.0, 1.0, 5.0, 6.0],
            t1_s: vec![3600.0, 7200.0, 21600.0, 25200.0],
            statistic: vec![340.0, 1.0, f64::NAN, -2.0],
            low: vec![-3.0; 4],
            high: vec![3.0; 4],
            decision: vec!["stay".into(), "switch_to_reduced".into(), "stay".into(), "stay".into()],
        };
        let v = SprtView::of(&s);
        assert!(v.range.1 < 20.0 && v.range.0 > -20.0, "{:?}", v.range);
        assert_eq!(v.clipped.len(), 1);
        assert_eq!(v.clipped[0].2, 340.0);
        assert_eq!(v.clipped[0].1, v.range.1);
        // 4 rows + 1 break between cycles 1 and 5.
        assert_eq!(v.statistic.len(), 5);
        assert!(v.statistic[2].1.is_nan() && v.low[2].1.is_nan());
        assert_eq!(v.decided, [(2.0, 1.0)]);
    }

    #[test]
    fn ranges_and_labels() {
        assert_eq!(padded_range([f64::NAN].into_iter()), (-1.0, 1.0));
        let (lo, hi) = padded_range([0.0, 10.0, f64::INFINITY].into_iter());
        assert!((lo + 0.8).abs() < 1e-12 && (hi - 10.8).abs() < 1e-12);
        let (lo, hi) = padded_range([5.0, 5.0].into_iter());
        assert!(lo < 5.0 && hi > 5.0);
        assert_eq!(short_number(12.5), "12.5");
        assert_eq!(short_number(2e-7), "2.00e-7");
        assert_eq!(short_number(0.0), "0");
    }

    #[test]
    fn draws_both_pictures_from_the_decimation() {
        let dir = std::env::temp_dir().join(format!("recorder-plot-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let run_dir = RunDir::new(&dir);
        run_dir.create().unwrap();
        let mut d = Decimation::new(7200.0);
        for seq in 0..7200u64 {
            let t = seq as f64;
            let unc = 300.0 * (t / 5000.0).sin() + t * 0.1;
            let comp = if seq < 600 { unc } else { 5.0 * (t / 900.0).sin() };
            d.add(&row(seq, t, comp, if seq == 100 { f64::NAN } else { unc }, seq < 600));
        }
        d.save(&run_dir.record(DECIMATION_JSON)).unwrap();
        let cycles: Vec<CycleRow> = (0..12u64)
            .map(|c| {
                let mode = if (6..8).contains(&c) || c == 0 { model::Mode::Full } else { model::Mode::Reduced };
                let e = protocol::payloads::Estimate {
                    cycle: c,
                    t0_s: (c * 600) as f64,
                    t1_s: ((c + 1) * 600) as f64,
                    mode: mode.wire(),
                    ..Default::default()
                };
                CycleRow::of(&e)
            })
            .collect();
        records::table::write_table(&run_dir.file("records"), &cycles).unwrap();
        let faults = vec![FaultMark { at_s: 3600.0, label: "gyro_drift_radps +5e-8".into() }];

        // Without sprt.csv: a note and the mode timeline.
        let files = plot_run(&run_dir, Some(&d), &faults, Some(7200.0)).unwrap();
        let sprt = std::fs::read_to_string(&files[1]).unwrap();
        assert!(sprt.contains("no records/sprt.csv"), "{}", &sprt[..sprt.len().min(400)]);

        let mut rows = Vec::new();
        for c in 0..12u64 {
            let stat = if c < 6 { -0.5 * c as f64 } else { 2.0 * (c - 5) as f64 };
            let decision = if c == 6 { records::Decision::SwitchToFull } else { records::Decision::Stay };
            let row = |param, statistic, decision| SprtRow {
                cycle: c,
                t1_s: ((c + 1) * 600) as f64,
                param,
                statistic,
                threshold_low: -4.6,
                threshold_high: 6.9,
                decision,
            };
            rows.push(row(model::Param::GyroDrift, stat, decision));
            rows.push(row(model::Param::AccelBias, f64::NAN, records::Decision::Stay));
        }
        records::table::write_table(&run_dir.file("records"), &rows).unwrap();
        let files = plot_run(&run_dir, None, &faults, Some(7200.0)).unwrap(); // from decimation.json
        let position = std::fs::read_to_string(&files[0]).unwrap();
        assert!(position.starts_with("<svg"));
        for text in [
            "Position error against truth",
            "uncompensated (INS alone)",
            "simulated time [h]",
            "fault 1: gyro_drift_radps +5e-8 at 1.00 h",
        ] {
            assert!(position.contains(text), "position_error.svg lacks '{text}'");
        }
        assert!(position.len() < 2_000_000, "thinned: {} bytes", position.len());
        let sprt = std::fs::read_to_string(&files[1]).unwrap();
        for text in
            ["gyro_drift_radps: statistic", "accel_bias_mps2: statistic", "upper threshold", "decision other than stay"]
        {
            assert!(sprt.contains(text), "sprt.svg lacks '{text}'");
        }
        if std::env::var_os("RECORDER_KEEP_PLOTS").is_none() {
            std::fs::remove_dir_all(&dir).unwrap();
        } else {
            eprintln!("plots kept in {}", dir.display());
        }
    }
}
