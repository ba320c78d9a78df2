//! [`Hop`]: the latency hops of a run, by the stem of their histogram file (`DIR/latency/STEM.hdr`, the key
//! in `summary.json`'s `latency_us`), and what crosses each one ([`Crossing`]), hence its expected count.

/// What crosses a hop once per occurrence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Crossing {
    /// Every raw (or nav) sample of the run.
    Sample,
    /// Every cycle's estimate.
    Cycle,
    /// Every mode command.
    ModeCommand,
}

/// One measured hop of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hop {
    /// Raw → nav, end to end (`nav.origin_ns` to the recorder's reception); the recorder's.
    RawToNav,
    /// Raw → nav open loop: from the raw sample's intended send time to the recorder's reception of its nav
    /// sample (a late sender counts too); the recorder's.
    RawToNavIntended,
    /// Raw → recorder (`raw.origin_ns` to the recorder's reception of the raw sample); the recorder's.
    RawToRecorder,
    /// Nav → recorder (`nav.published_ns` to the recorder's reception); the recorder's.
    NavToRecorder,
    /// Raw → estimator; the estimator's.
    RawToEstimator,
    /// Raw → compensator; the compensator's.
    RawToCompensator,
    /// Estimate → compensator; the compensator's.
    EstimateToCompensator,
    /// Estimate → supervisor; the supervisor's.
    EstimateToSupervisor,
    /// Mode command → estimator; the estimator's.
    ModeToEstimator,
}

impl Hop {
    /// Every hop, the recorder's own first.
    pub const ALL: [Hop; 9] = [
        Hop::RawToNav,
        Hop::RawToNavIntended,
        Hop::RawToRecorder,
        Hop::NavToRecorder,
        Hop::RawToEstimator,
        Hop::RawToCompensator,
        Hop::EstimateToCompensator,
        Hop::EstimateToSupervisor,
        Hop::ModeToEstimator,
    ];

    /// The file stem (`raw_to_nav`).
    pub const fn stem(self) -> &'static str {
        match self {
            Hop::RawToNav => "raw_to_nav",
            Hop::RawToNavIntended => "raw_to_nav_intended",
            Hop::RawToRecorder => "raw_to_recorder",
            Hop::NavToRecorder => "nav_to_recorder",
            Hop::RawToEstimator => "raw_to_estimator",
            Hop::RawToCompensator => "raw_to_compensator",
            Hop::EstimateToCompensator => "estimate_to_compensator",
            Hop::EstimateToSupervisor => "estimate_to_supervisor",
            Hop::ModeToEstimator => "mode_to_estimator",
        }
    }

    /// The hop of file stem `stem`, if it is one.
    pub fn from_stem(stem: &str) -> Option<Hop> {
        Hop::ALL.into_iter().find(|h| h.stem() == stem)
    }

    /// What crosses it.
    pub const fn crossing(self) -> Crossing {
        match self {
            Hop::RawToNav
            | Hop::RawToNavIntended
            | Hop::RawToRecorder
            | Hop::NavToRecorder
            | Hop::RawToEstimator
            | Hop::RawToCompensator => Crossing::Sample,
            Hop::EstimateToCompensator | Hop::EstimateToSupervisor => Crossing::Cycle,
            Hop::ModeToEstimator => Crossing::ModeCommand,
        }
    }

    /// How many cross it in a complete run of `samples` samples and `cycles` cycles with `mode_commands`
    /// mode commands.
    pub const fn expected_count(self, samples: u64, cycles: u64, mode_commands: u64) -> u64 {
        match self.crossing() {
            Crossing::Sample => samples,
            Crossing::Cycle => cycles,
            Crossing::ModeCommand => mode_commands,
        }
    }
}

impl std::fmt::Display for Hop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.stem())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stems_round_trip_and_name_what_crosses() {
        for hop in Hop::ALL {
            assert_eq!(Hop::from_stem(hop.stem()), Some(hop));
            let prefix = hop.stem().split("_to_").next().unwrap();
            let crossing = match prefix {
                "raw" | "nav" => Crossing::Sample,
                "estimate" => Crossing::Cycle,
                _ => Crossing::ModeCommand,
            };
            assert_eq!(hop.crossing(), crossing, "{hop}");
        }
        assert_eq!(Hop::from_stem("raw_to_nav_steady"), None);
        assert_eq!(Hop::ModeToEstimator.expected_count(10, 2, 1), 1);
    }
}
