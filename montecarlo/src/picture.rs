//! `DIR/montecarlo.svg` of a sweep: against the swept value, each fault's detection probability with its 95 %
//! interval (top), its time to detect in cycles, median and maximum (middle), and the false switches per
//! 1 000 h with the upper end of their 95 % interval (bottom). The value axis is logarithmic when every value
//! is positive and they span more than a decade. Drawn with plotters' SVG backend (no font or system library).

use std::path::{Path, PathBuf};

use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::sweep::SweepFile;

/// The picture's file name in the sweep's directory.
pub const MONTECARLO_SVG: &str = "montecarlo.svg";

const COLORS: [RGBColor; 4] =
    [RGBColor(20, 70, 200), RGBColor(200, 30, 30), RGBColor(20, 140, 40), RGBColor(150, 60, 170)];

/// Writes the picture of `file` into `dir`; its path.
pub fn write_sweep_picture(file: &SweepFile, dir: &Path) -> anyhow::Result<PathBuf> {
    let path = dir.join(MONTECARLO_SVG);
    {
        let root = SVGBackend::new(&path, (1000, 900)).into_drawing_area();
        root.fill(&WHITE)?;
        let title = format!("{} days per point, swept {}", file.runs_per_point, file.key);
        let root = root.titled(&title, ("sans-serif", 20))?;
        let panels = root.split_evenly((3, 1));
        let values: Vec<f64> = file.points.iter().map(|p| p.value).collect();
        let log = values.iter().all(|&v| v > 0.0) && span(&values) > 10.0;
        let x = |v: f64| if log { v.log10() } else { v };
        let range = axis(&values.iter().map(|&v| x(v)).collect::<Vec<_>>());
        let x_label = if log { format!("log10 {}", file.key) } else { file.key.clone() };
        detection_panel(&panels[0], file, &x, range.clone(), &x_label)?;
        time_panel(&panels[1], file, &x, range.clone(), &x_label)?;
        false_switch_panel(&panels[2], file, &x, range, &x_label)?;
        root.present()?;
    }
    std::fs::metadata(&path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}

/// max/min of positive values (1 otherwise).
fn span(values: &[f64]) -> f64 {
    let (lo, hi) = values.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    if lo > 0.0 { hi / lo } else { 1.0 }
}

/// The axis range over `xs`, widened by 5 % on each side (a unit around a single value).
fn axis(xs: &[f64]) -> std::ops::Range<f64> {
    let (lo, hi) = xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let pad = if hi > lo { 0.05 * (hi - lo) } else { 1.0 };
    (lo - pad)..(hi + pad)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

fn detection_panel(
    area: &Area,
    file: &SweepFile,
    x: &dyn Fn(f64) -> f64,
    range: std::ops::Range<f64>,
    x_label: &str,
) -> anyhow::Result<()> {
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(range, 0.0..1.05)?;
    chart.configure_mesh().x_desc(x_label).y_desc("detection probability").draw()?;
    let faults = file.points.first().map_or(0, |p| p.figures.faults.len());
    for k in 0..faults {
        let color = COLORS[k % COLORS.len()];
        let name = file.points[0].figures.faults[k].param.clone();
        let points: Vec<(f64, f64)> = file
            .points
            .iter()
            .map(|p| (x(p.value), p.figures.faults[k].detection.estimate))
            .filter(|(_, y)| y.is_finite())
            .collect();
        chart
            .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))?
            .label(format!("fault {}: {name}", k + 1))
            .legend(move |(a, b)| PathElement::new(vec![(a, b), (a + 20, b)], color));
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
        for p in &file.points {
            let d = &p.figures.faults[k].detection;
            if d.lower_95.is_finite() && d.upper_95.is_finite() {
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(x(p.value), d.lower_95), (x(p.value), d.upper_95)],
                    color,
                )))?;
            }
        }
    }
    if faults > 0 {
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .position(SeriesLabelPosition::LowerRight)
            .draw()?;
    }
    Ok(())
}

fn time_panel(
    area: &Area,
    file: &SweepFile,
    x: &dyn Fn(f64) -> f64,
    range: std::ops::Range<f64>,
    x_label: &str,
) -> anyhow::Result<()> {
    let faults = file.points.first().map_or(0, |p| p.figures.faults.len());
    let top = file
        .points
        .iter()
        .flat_map(|p| p.figures.faults.iter().map(|f| f.time_to_detect_cycles.max))
        .filter(|v| v.is_finite())
        .fold(1.0f64, f64::max);
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(range, 0.0..(top + 1.0))?;
    chart.configure_mesh().x_desc(x_label).y_desc("time to detect [cycles]: p50 (line), max (dots)").draw()?;
    for k in 0..faults {
        let color = COLORS[k % COLORS.len()];
        // One figure of fault k's time to detect at every swept value (the finite ones).
        let series = |figure: fn(&crate::interval::Percentiles) -> f64| -> Vec<(f64, f64)> {
            file.points
                .iter()
                .map(|p| (x(p.value), figure(&p.figures.faults[k].time_to_detect_cycles)))
                .filter(|(_, y)| y.is_finite())
                .collect()
        };
        let median = series(|t| t.p50);
        let max = series(|t| t.max);
        chart.draw_series(LineSeries::new(median, color.stroke_width(2)))?;
        chart.draw_series(max.into_iter().map(|p| Circle::new(p, 3, color.filled())))?;
    }
    Ok(())
}

fn false_switch_panel(
    area: &Area,
    file: &SweepFile,
    x: &dyn Fn(f64) -> f64,
    range: std::ops::Range<f64>,
    x_label: &str,
) -> anyhow::Result<()> {
    let rate: Vec<(f64, f64, f64)> = file
        .points
        .iter()
        .map(|p| (x(p.value), p.figures.false_switches.per_1000_h, p.figures.false_switches.per_1000_h_upper_95))
        .filter(|(_, r, u)| r.is_finite() && u.is_finite())
        .collect();
    let top = rate.iter().map(|&(_, _, u)| u).fold(1.0f64, f64::max);
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(range, 0.0..(top * 1.05))?;
    chart.configure_mesh().x_desc(x_label).y_desc("false switches per 1000 h (95 % upper)").draw()?;
    let color = COLORS[1];
    chart.draw_series(LineSeries::new(rate.iter().map(|&(x, r, _)| (x, r)), color.stroke_width(2)))?;
    chart.draw_series(rate.iter().map(|&(x, r, u)| PathElement::new(vec![(x, r), (x, u)], color)))?;
    chart.draw_series(rate.iter().map(|&(x, r, _)| Circle::new((x, r), 3, color.filled())))?;
    Ok(())
}
