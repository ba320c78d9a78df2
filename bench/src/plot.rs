//! `latency.svg`: percentile curves of the latency distributions (HdrHistogram style: the x axis runs through
//! the percentiles 0, 90, 99, 99.9, … at equal steps, the y axis is logarithmic in µs).
//!
//! One column per wait setting. Top row: raw → nav (sensor publish to nav received by the recorder) at every
//! load, against the limit of its two-hop path (twice the bare iceoryx2 one-way latency with the same wait) and
//! the same over a Unix domain socket. Bottom row: the single hops at one load, against the one-hop limits.

use std::path::Path;

use anyhow::anyhow;
use plotters::prelude::*;

use crate::stats::CURVE_NINES;

/// One curve: label, points (x = log10(1/(1−q)), µs), colour, dashed.
pub struct Curve {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub dashed: bool,
}

/// One panel of curves.
pub struct Panel {
    pub title: String,
    pub curves: Vec<Curve>,
}

/// Colours of the loads / hops, in order.
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(20, 70, 200),
    RGBColor(200, 30, 30),
    RGBColor(20, 140, 40),
    RGBColor(230, 130, 0),
    RGBColor(130, 40, 170),
    RGBColor(0, 150, 160),
    RGBColor(120, 90, 40),
];
/// The iceoryx2 limit.
pub const LIMIT: RGBColor = RGBColor(0, 0, 0);
/// The Unix-socket limit.
pub const SOCKET: RGBColor = RGBColor(140, 140, 140);
/// The iceoryx2 limit with both ends on one CPU.
pub const SAME_CORE: RGBColor = RGBColor(150, 110, 200);

const PANEL_W: u32 = 560;
const PANEL_H: u32 = 520;
/// Height of the legend strip under each chart \[px\]: [`LEGEND_ROWS`] rows of two entries.
const LEGEND_H: u32 = 108;
const LEGEND_ROWS: usize = 5;
const LEGEND_ROW_H: i32 = 19;

/// Draws `rows` (each a row of panels, all rows the same length) to `path` under `title`.
pub fn draw(path: &Path, title: &str, rows: &[Vec<Panel>]) -> anyhow::Result<()> {
    let columns = rows.iter().map(Vec::len).max().unwrap_or(1).max(1);
    let size = (PANEL_W * columns as u32, PANEL_H * rows.len().max(1) as u32 + 40);
    let root = SVGBackend::new(path, size).into_drawing_area();
    let e = |e: &dyn std::fmt::Debug| anyhow!("{}: {e:?}", path.display());
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(|x| e(&x))?;
    let areas = root.split_evenly((rows.len().max(1), columns));
    for (r, row) in rows.iter().enumerate() {
        for (c, panel) in row.iter().enumerate() {
            draw_panel(&areas[r * columns + c], panel).map_err(|x| e(&x))?;
        }
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

fn draw_panel<'a>(area: &Area<'a>, panel: &Panel) -> Result<(), Box<dyn std::error::Error + 'a>> {
    let (area, legend_area) = area.split_vertically(PANEL_H - LEGEND_H);
    let area = &area;
    let values = panel.curves.iter().flat_map(|c| c.points.iter().map(|p| p.1)).filter(|v| *v > 0.0);
    let (lo, hi) = values.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let (lo, hi) = if hi > 0.0 { (10f64.powf(lo.log10().floor()), 10f64.powf(hi.log10().ceil())) } else { (1.0, 1e3) };
    let x_max =
        panel.curves.iter().flat_map(|c| c.points.last().map(|p| p.0)).fold(1.0f64, f64::max).ceil().min(CURVE_NINES);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..x_max, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_labels(x_max as usize + 1)
        .x_label_formatter(&|x| percentile_label(*x))
        .x_desc("percentile")
        .y_desc("latency [µs]")
        .y_label_formatter(&|y| format_us(*y))
        .draw()?;
    for curve in &panel.curves {
        if curve.points.is_empty() {
            continue;
        }
        let style = curve.color.stroke_width(2);
        if curve.dashed {
            chart.draw_series(DashedLineSeries::new(curve.points.iter().copied(), 6, 4, style))?;
        } else {
            chart.draw_series(LineSeries::new(curve.points.iter().copied(), style))?;
        }
    }
    // The legend goes under the chart, in two columns, so it never covers a curve.
    let drawn: Vec<&Curve> = panel.curves.iter().filter(|c| !c.points.is_empty()).collect();
    let column_w = (PANEL_W as i32 - 70) / 2;
    for (i, c) in drawn.iter().take(2 * LEGEND_ROWS).enumerate() {
        let x = 60 + (i % 2) as i32 * column_w;
        let y = 10 + (i / 2) as i32 * LEGEND_ROW_H;
        let style = c.color.stroke_width(2);
        if c.dashed {
            for k in 0..3 {
                legend_area.draw(&PathElement::new(vec![(x + k * 8, y), (x + k * 8 + 5, y)], style))?;
            }
        } else {
            legend_area.draw(&PathElement::new(vec![(x, y), (x + 21, y)], style))?;
        }
        legend_area.draw(&Text::new(c.label.clone(), (x + 28, y - 7), ("sans-serif", 12)))?;
    }
    Ok(())
}

/// `0%`, `90%`, `99%`, `99.9%`, … for x = 0, 1, 2, 3, …
pub fn percentile_label(x: f64) -> String {
    let n = x.round() as i32;
    if (x - f64::from(n)).abs() > 1e-6 {
        return String::new();
    }
    match n {
        0 => "0%".to_string(),
        1 => "90%".to_string(),
        2 => "99%".to_string(),
        n => format!("99.{}%", "9".repeat((n - 2) as usize)),
    }
}

fn format_us(y: f64) -> String {
    if y >= 1000.0 { format!("{}k", y / 1000.0) } else { format!("{y}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_labels() {
        assert_eq!(percentile_label(0.0), "0%");
        assert_eq!(percentile_label(1.0), "90%");
        assert_eq!(percentile_label(2.0), "99%");
        assert_eq!(percentile_label(3.0), "99.9%");
        assert_eq!(percentile_label(4.0), "99.99%");
        assert_eq!(percentile_label(0.5), "");
    }
}
