//! Log lines: `YYYY-MM-DDTHH:MM:SS.mmmZ estimator: message` (UTC), on stderr (the launcher sends it to
//! DIR/logs/NAME.log).

use std::time::{SystemTime, UNIX_EPOCH};

/// Writes one log line for `process`.
pub fn line(process: &str, message: &str) {
    eprintln!("{} {process}: {message}", utc_now());
}

/// UTC wall time as ISO 8601 with milliseconds.
pub fn utc_now() -> String {
    let now = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
    let secs = now.as_secs();
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{:03}Z", rem / 3600, rem / 60 % 60, rem % 60, now.subsec_millis())
}

/// Days since 1970-01-01 to (year, month, day), H. Hinnant's algorithm.
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// `log!("estimator", "cycle {} solved", k)`.
#[macro_export]
macro_rules! log {
    ($process:expr, $($arg:tt)*) => {
        $crate::log::line($process, &format!($($arg)*))
    };
}

#[cfg(test)]
mod tests {
    #[test]
    fn civil_dates() {
        assert_eq!(super::civil_from_days(0), (1970, 1, 1));
        assert_eq!(super::civil_from_days(20_801), (2026, 12, 14));
    }
}
