//! The `dump` format: one CSV row per [`SimSample`], with a header naming every column and its unit.
//!
//! Numbers are written with Rust's shortest round-trip representation (`{:?}`, e.g. `4.8e-8`, `86400.0`), so
//! reading them back gives the same bits.

use crate::simulate::{SimSample, Simulator};
use model::Param;
use records::arrow_raw::RAW_COLUMNS;
use std::io::{self, Write};

/// Index of `sigma_position_m` in [`RAW_COLUMNS`]: the last column the dump shares with the raw record.
const RAW_COLUMNS_SIGMA_POSITION: usize = 10;

/// The header row: seq, t_s, INS, meter, σ, true error, true f1..f8 (SI names), vehicle, then the meter bits:
/// `meters_present` (bit k: meter k has a reading) and `outliers` (bit k: meter k's reading carries an outlier).
pub fn header() -> String {
    // The raw sample's columns as the raw record names them, `seq` … `sigma_position_m`.
    let mut columns: Vec<String> = RAW_COLUMNS[..=RAW_COLUMNS_SIGMA_POSITION].iter().map(|c| c.to_string()).collect();
    columns.extend(["true_velocity_error_mps", "true_tilt_rad", "true_position_error_m"].map(String::from));
    columns.extend(Param::ALL.iter().map(|p| format!("true_{}", p.name())));
    columns.extend(["vehicle_velocity_mps", "vehicle_angle_rad", "vehicle_position_m"].map(String::from));
    columns.extend(["meters_present", "outliers"].map(String::from));
    columns.join(",")
}

/// One sample as a CSV row, in [`header`]'s column order.
pub fn row(sample: &SimSample) -> String {
    let e = &sample.truth_error;
    let numbers = [sample.t_s]
        .iter()
        .chain(&sample.ins)
        .chain(&sample.meter)
        .chain(&sample.sigma)
        .chain(&[e.velocity_mps, e.tilt_rad, e.position_m])
        .chain(&sample.true_params)
        .chain(&sample.vehicle)
        .map(|x| format!("{x:?}"))
        .collect::<Vec<_>>();
    format!("{},{},{},{}", sample.seq, numbers.join(","), sample.present, sample.outliers)
}

/// Writes the header and every remaining sample of `sim`; returns the number of rows written.
pub fn write_csv(sim: &mut Simulator, out: &mut impl Write) -> io::Result<u64> {
    writeln!(out, "{}", header())?;
    let mut rows = 0;
    for sample in sim {
        writeln!(out, "{}", row(&sample))?;
        rows += 1;
    }
    out.flush()?;
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::ErrorState;

    #[test]
    fn rows_have_as_many_columns_as_the_header_and_round_trip() {
        let sample = SimSample {
            seq: 42,
            t_s: 42.0,
            ins: [0.1, 4.8e-8, 1234.5],
            meter: [0.2, -3e-6, 1200.0],
            sigma: [0.05, 2.4e-5, 30.0],
            truth_error: ErrorState { velocity_mps: 0.1, tilt_rad: 1e-5, position_m: 34.5 },
            true_params: [2e-4, 4.8e-8, 0.2, 5e-5, 50.0, 0.02, 1e-5, 10.0],
            vehicle: [0.0, 0.0, 0.0],
            present: 0b111,
            outliers: 0b001,
        };
        let row = row(&sample);
        assert_eq!(row.split(',').count(), header().split(',').count());
        assert_eq!(header().split(',').count(), 27);
        assert!(row.ends_with(",7,1"), "{row}");
        let values: Vec<f64> = row.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(values[3], 4.8e-8);
        assert_eq!(values[15], 4.8e-8);
        assert!(header().contains("true_gyro_drift_radps"));
    }
}
