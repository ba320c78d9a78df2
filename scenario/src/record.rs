//! `[record]`: how much of the run the recorder writes per sample, and in which format (optional table).
//!
//! ```toml
//! [record]
//! nav = "all"        # "all" (default), "every:N" (samples with seq % N == 0), or "none"
//! format = "arrow"   # "arrow" (default: Arrow IPC files, records/nav-NNN.arrow) or "csv" (records/nav.csv)
//! raw = "none"       # "none" (default) or "all": every raw sample, records/raw-NNN.arrow (what a replay reads)
//! ```
//!
//! The recorder's command line (`--record-nav`, `--record-format`) overrides the table. Statistics, the summary
//! and the pictures always cover every sample; only the per-sample record is thinned.

use std::fmt;
use std::str::FromStr;

use serde::Deserialize;
use toml::Spanned;

/// `[record]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordTable {
    /// Which nav samples get a row: "all" (default), "every:N" (N ≥ 1: seq % N == 0), "none".
    pub nav: Option<Spanned<String>>,
    /// The per-sample record's format: "arrow" (default) or "csv".
    pub format: Option<Spanned<String>>,
    /// The raw record: "none" (default) or "all".
    pub raw: Option<Spanned<String>>,
}

/// Whether the recorder writes the raw record (every raw sample received, Arrow IPC `records/raw-NNN.arrow`,
/// whatever `format` says: the replay's input).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RawSelection {
    /// No raw record (the default: a day at 100 Hz is ≈ 1 GB).
    #[default]
    None,
    /// Every raw sample.
    All,
}

impl FromStr for RawSelection {
    type Err = String;

    fn from_str(s: &str) -> Result<RawSelection, String> {
        match s {
            "all" => Ok(RawSelection::All),
            "none" => Ok(RawSelection::None),
            other => Err(format!("'{other}': expected \"all\" or \"none\"")),
        }
    }
}

impl fmt::Display for RawSelection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RawSelection::All => "all",
            RawSelection::None => "none",
        })
    }
}

/// Which nav samples get a row in the per-sample record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NavSelection {
    /// Every sample.
    #[default]
    All,
    /// Samples whose `seq` is a multiple of N (N ≥ 1), so the thinned record is the same in every run.
    EveryNth(u64),
    /// No per-sample record.
    None,
}

impl NavSelection {
    /// Whether the sample `seq` gets a row.
    pub fn keeps(self, seq: u64) -> bool {
        match self {
            NavSelection::All => true,
            NavSelection::EveryNth(n) => seq.is_multiple_of(n),
            NavSelection::None => false,
        }
    }
}

impl FromStr for NavSelection {
    type Err = String;

    fn from_str(s: &str) -> Result<NavSelection, String> {
        let bad = || format!("'{s}': expected \"all\", \"every:N\" (N an integer >= 1) or \"none\"");
        match s {
            "all" => Ok(NavSelection::All),
            "none" => Ok(NavSelection::None),
            other => match other.strip_prefix("every:").map(str::parse::<u64>) {
                Some(Ok(1)) => Ok(NavSelection::All),
                Some(Ok(n)) if n >= 2 => Ok(NavSelection::EveryNth(n)),
                _ => Err(bad()),
            },
        }
    }
}

impl fmt::Display for NavSelection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NavSelection::All => f.write_str("all"),
            NavSelection::EveryNth(n) => write!(f, "every:{n}"),
            NavSelection::None => f.write_str("none"),
        }
    }
}

/// The format of the per-sample record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RecordFormat {
    /// Arrow IPC files (Feather v2), one per recorder start.
    #[default]
    Arrow,
    /// One CSV file, for small runs.
    Csv,
}

impl FromStr for RecordFormat {
    type Err = String;

    fn from_str(s: &str) -> Result<RecordFormat, String> {
        match s {
            "arrow" => Ok(RecordFormat::Arrow),
            "csv" => Ok(RecordFormat::Csv),
            other => Err(format!("'{other}': expected \"arrow\" or \"csv\"")),
        }
    }
}

impl fmt::Display for RecordFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RecordFormat::Arrow => "arrow",
            RecordFormat::Csv => "csv",
        })
    }
}

/// `[record]`, validated (an absent table: every sample, Arrow).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Record {
    /// Which nav samples get a row.
    pub nav: NavSelection,
    /// In which format.
    pub format: RecordFormat,
    /// Whether every raw sample is recorded too.
    pub raw: RawSelection,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selections_parse_and_keep() {
        assert_eq!("all".parse(), Ok(NavSelection::All));
        assert_eq!("every:1".parse(), Ok(NavSelection::All));
        assert_eq!("every:10".parse(), Ok(NavSelection::EveryNth(10)));
        assert_eq!("none".parse(), Ok(NavSelection::None));
        for bad in ["every:0", "every:", "every:x", "some", "every:-1"] {
            assert!(bad.parse::<NavSelection>().is_err(), "{bad}");
        }
        assert!(NavSelection::EveryNth(10).keeps(20) && !NavSelection::EveryNth(10).keeps(21));
        assert_eq!(NavSelection::EveryNth(10).to_string(), "every:10");
        assert_eq!("csv".parse(), Ok(RecordFormat::Csv));
        assert!("parquet".parse::<RecordFormat>().is_err());
        assert_eq!("all".parse(), Ok(RawSelection::All));
        assert_eq!(RawSelection::default(), RawSelection::None);
        assert!("every:2".parse::<RawSelection>().unwrap_err().contains("expected \"all\" or \"none\""));
    }
}
