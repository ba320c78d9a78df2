//! `nav.csv`, the nav record as CSV (`[record] format = "csv"`): its file name, its columns ([`NAV_COLUMNS`], also
//! the Arrow record's) and its line format. Numbers are written in Rust's shortest round-trip form, SI units as
//! in the column names; a value that does not exist (no truth for a nav sample) is an empty field. The reader is
//! [`crate::nav_reader`].

use crate::nav_row::NavRow;

/// File name of the nav record as CSV.
pub const NAV_CSV: &str = "nav.csv";
/// Columns of the nav record (`nav.csv` and `nav-NNN.arrow`). `true_*` is the true vehicle motion; `uncompensated_error_*` the true INS error (truth
/// `error_velocity_mps`, `error_position_m`); `compensated_error_*` = nav − true vehicle motion; `latency_us` =
/// raw → nav, end to end, measured at reception by the recorder.
pub const NAV_COLUMNS: [&str; 19] = [
    "seq",
    "t_s",
    "velocity_mps",
    "angle_rad",
    "position_m",
    "sigma_velocity_mps",
    "sigma_angle_rad",
    "sigma_position_m",
    "compensation_id",
    "degraded",
    "true_velocity_mps",
    "true_angle_rad",
    "true_position_m",
    "uncompensated_error_velocity_mps",
    "uncompensated_error_position_m",
    "compensated_error_velocity_mps",
    "compensated_error_angle_rad",
    "compensated_error_position_m",
    "latency_us",
];

/// The header line of `nav.csv` (without the newline).
pub fn nav_header() -> String {
    NAV_COLUMNS.join(",")
}

/// One `nav.csv` line (without the newline).
pub fn nav_line(row: &NavRow) -> String {
    let mut line = String::new();
    write_nav_line(&mut line, row);
    line
}

/// Appends the shortest text that reads back as exactly `value` (nothing for a non-finite value), without
/// allocating. zmij (Schubfach) instead of `Display`: the same round trip, a third of the time — float
/// formatting was the largest cost of the recorder, the pipeline's throughput bottleneck. Very small and very
/// large values get an exponent (`8.84e-6`), which every CSV reader parses.
fn push_num(out: &mut String, value: f64) {
    if value.is_finite() {
        out.push_str(zmij::Buffer::new().format_finite(value));
    }
}

/// Appends one `nav.csv` line (without the newline) to `out`: the recorder's hot path, one call per nav sample,
/// so it formats in place (the field-by-field `String`s and `join` it replaced were 21 allocations a row and
/// about a third of the recorder's time in as-fast runs).
pub fn write_nav_line(out: &mut String, row: &NavRow) {
    use std::fmt::Write as _;
    let n = &row.nav;
    let truth = row.truth.as_ref();
    let _ = write!(out, "{},", n.seq);
    for value in
        [n.t_s, n.velocity_mps, n.angle_rad, n.position_m, n.sigma_velocity_mps, n.sigma_angle_rad, n.sigma_position_m]
    {
        push_num(out, value);
        out.push(',');
    }
    let _ = write!(out, "{},{},", n.compensation_id, n.degraded);
    for value in [
        truth.map_or(f64::NAN, |t| t.vehicle_velocity_mps),
        truth.map_or(f64::NAN, |t| t.vehicle_angle_rad),
        truth.map_or(f64::NAN, |t| t.vehicle_position_m),
        row.uncompensated_error_velocity_mps(),
        row.uncompensated_error_position_m(),
        row.compensated_error_velocity_mps(),
        row.compensated_error_angle_rad(),
        row.compensated_error_position_m(),
    ] {
        push_num(out, value);
        out.push(',');
    }
    push_num(out, row.latency_us);
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::payloads::{NavSample, TruthSample};

    #[test]
    fn lines_have_as_many_fields_as_the_header() {
        let row = NavRow {
            nav: NavSample { seq: 7, t_s: 7.0, position_m: 12.5, ..Default::default() },
            truth: Some(TruthSample {
                seq: 7,
                vehicle_position_m: 10.0,
                error_position_m: 300.0,
                ..Default::default()
            }),
            latency_us: 42.5,
        };
        let fields: Vec<String> = nav_line(&row).split(',').map(str::to_string).collect();
        assert_eq!(fields.len(), NAV_COLUMNS.len());
        assert_eq!(nav_header().split(',').count(), NAV_COLUMNS.len());
        let col = |name: &str| &fields[NAV_COLUMNS.iter().position(|c| *c == name).unwrap()];
        assert_eq!(col("compensated_error_position_m"), "2.5");
        assert_eq!(col("uncompensated_error_position_m"), "300.0");
        let mut text = String::new();
        for value in [0.1 + 0.2, -9.059611894543453e-6, 6.371e6, f64::MIN_POSITIVE, 1e300] {
            text.clear();
            push_num(&mut text, value);
            assert_eq!(text.parse::<f64>().unwrap().to_bits(), value.to_bits(), "{text} reads back as {value:e}");
        }
        assert_eq!(col("latency_us"), "42.5");

        let without = nav_line(&NavRow { truth: None, ..row });
        assert_eq!(without.split(',').count(), NAV_COLUMNS.len());
        assert!(without.contains(",,,"), "{without}");
    }
}
