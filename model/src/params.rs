//! The eight systematic disturbances of the seed, f1..f8, with SI names (`model.md`, "State and dynamics").

use std::fmt;
use std::str::FromStr;

/// Number of disturbances in the full model.
pub const PARAM_COUNT: usize = 8;

/// One systematic disturbance. The discriminant is its column in A (f1 = 0 … f8 = 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Param {
    /// f1: accelerometer bias [m/s²], the input of the first integrator.
    AccelBias = 0,
    /// f2: gyro drift ε [rad/s] (`model.md` writes it as the velocity R·ε).
    GyroDrift = 1,
    /// f3: initial velocity error δv(t0) [m/s].
    InitialVelocity = 2,
    /// f4: initial platform tilt φ(t0) [rad].
    InitialTilt = 3,
    /// f5: initial position error δs(t0) [m] (`model.md` writes it as the angle δs/R).
    InitialPosition = 4,
    /// f6: velocity meter bias [m/s].
    VelocityMeterBias = 5,
    /// f7: angle meter bias [rad].
    AngleMeterBias = 6,
    /// f8: position meter bias [m] (`model.md` writes it as an angle).
    PositionMeterBias = 7,
}

impl Param {
    /// All eight, in column order.
    pub const ALL: [Param; PARAM_COUNT] = [
        Param::AccelBias,
        Param::GyroDrift,
        Param::InitialVelocity,
        Param::InitialTilt,
        Param::InitialPosition,
        Param::VelocityMeterBias,
        Param::AngleMeterBias,
        Param::PositionMeterBias,
    ];

    /// Column index in A (0-based: f1 → 0).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The parameter of column `index` (0-based).
    pub fn from_index(index: usize) -> Option<Param> {
        Param::ALL.get(index).copied()
    }

    /// Descriptive SI name, used in files, JSON and logs.
    pub fn name(self) -> &'static str {
        match self {
            Param::AccelBias => "accel_bias_mps2",
            Param::GyroDrift => "gyro_drift_radps",
            Param::InitialVelocity => "initial_velocity_mps",
            Param::InitialTilt => "initial_tilt_rad",
            Param::InitialPosition => "initial_position_m",
            Param::VelocityMeterBias => "velocity_meter_bias_mps",
            Param::AngleMeterBias => "angle_meter_bias_rad",
            Param::PositionMeterBias => "position_meter_bias_m",
        }
    }

    /// The seed's name, "f1" … "f8".
    pub fn seed_name(self) -> &'static str {
        ["f1", "f2", "f3", "f4", "f5", "f6", "f7", "f8"][self.index()]
    }

    /// Whether the disturbance is one of the initial errors f3, f4, f5 (the state at a cycle origin).
    pub fn is_initial_error(self) -> bool {
        matches!(self, Param::InitialVelocity | Param::InitialTilt | Param::InitialPosition)
    }
}

impl fmt::Display for Param {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is neither an SI parameter name nor an alias f1..f8.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown parameter '{name}' (expected one of accel_bias_mps2, gyro_drift_radps, initial_velocity_mps, initial_tilt_rad, initial_position_m, velocity_meter_bias_mps, angle_meter_bias_rad, position_meter_bias_m, or f1..f8)"
)]
pub struct ParamParseError {
    pub name: String,
}

impl FromStr for Param {
    type Err = ParamParseError;

    /// Accepts the SI name or the seed's alias (`f1` … `f8`, case-insensitive).
    fn from_str(text: &str) -> Result<Param, ParamParseError> {
        let trimmed = text.trim();
        Param::ALL
            .into_iter()
            .find(|p| p.name() == trimmed || p.seed_name().eq_ignore_ascii_case(trimmed))
            .ok_or_else(|| ParamParseError { name: trimmed.to_string() })
    }
}

/// Serialized as its SI name (`initial_velocity_mps`), as in every file, JSON and log.
impl serde::Serialize for Param {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

/// Read from the SI name or the seed's alias (`f3`), as [`Param::from_str`] accepts.
impl<'de> serde::Deserialize<'de> for Param {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Param, D::Error> {
        let name = <String as serde::Deserialize>::deserialize(deserializer)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

/// A subset of the eight disturbances, as a bit mask (bit i = column i).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ParamSet {
    mask: u8,
}

impl ParamSet {
    /// All eight disturbances: the full estimator.
    pub const FULL: ParamSet = ParamSet { mask: 0xFF };
    /// The initial errors f3, f4, f5: the seed's default reduced ("working") estimator.
    pub const REDUCED_DEFAULT: ParamSet = ParamSet { mask: 0b0001_1100 };
    /// No parameter.
    pub const EMPTY: ParamSet = ParamSet { mask: 0 };

    pub fn from_mask(mask: u8) -> ParamSet {
        ParamSet { mask }
    }

    pub fn mask(self) -> u8 {
        self.mask
    }

    pub fn with(self, param: Param) -> ParamSet {
        ParamSet { mask: self.mask | (1 << param.index()) }
    }

    pub fn contains(self, param: Param) -> bool {
        self.mask & (1 << param.index()) != 0
    }

    pub fn is_subset_of(self, other: ParamSet) -> bool {
        self.mask & !other.mask == 0
    }

    /// Parameters in `self` that are not in `other`.
    pub fn minus(self, other: ParamSet) -> ParamSet {
        ParamSet { mask: self.mask & !other.mask }
    }

    pub fn len(self) -> usize {
        self.mask.count_ones() as usize
    }

    pub fn is_empty(self) -> bool {
        self.mask == 0
    }

    /// The members in column order.
    pub fn iter(self) -> impl Iterator<Item = Param> {
        Param::ALL.into_iter().filter(move |p| self.contains(*p))
    }

    /// Parses `full`, `reduced`, or a comma-separated list of names/aliases (`f3,f4,initial_position_m`).
    pub fn parse(text: &str) -> Result<ParamSet, ParamParseError> {
        match text.trim() {
            "full" => Ok(ParamSet::FULL),
            "reduced" => Ok(ParamSet::REDUCED_DEFAULT),
            list => list
                .split(',')
                .filter(|s| !s.trim().is_empty())
                .map(Param::from_str)
                .try_fold(ParamSet::EMPTY, |set, p| p.map(|p| set.with(p))),
        }
    }

    /// The SI names of the members, in column order.
    pub fn names(self) -> Vec<&'static str> {
        self.iter().map(Param::name).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_aliases_round_trip() {
        for p in Param::ALL {
            assert_eq!(p.name().parse::<Param>().unwrap(), p);
            assert_eq!(p.seed_name().parse::<Param>().unwrap(), p);
            assert_eq!(Param::from_index(p.index()), Some(p));
        }
        assert_eq!("F2".parse::<Param>().unwrap(), Param::GyroDrift);
        let err = "gyro".parse::<Param>().unwrap_err();
        assert!(err.to_string().contains("'gyro'"), "{err}");
    }

    #[test]
    fn sets_parse_and_iterate_in_column_order() {
        assert_eq!(ParamSet::parse("full").unwrap().len(), 8);
        let reduced = ParamSet::parse("reduced").unwrap();
        assert_eq!(reduced.names(), ["initial_velocity_mps", "initial_tilt_rad", "initial_position_m"]);
        assert_eq!(ParamSet::parse("f5,f3,initial_tilt_rad").unwrap(), reduced);
        assert!(ParamSet::parse("f3,f9").is_err());
        assert_eq!(ParamSet::FULL.minus(reduced).len(), 5);
        assert!(reduced.is_subset_of(ParamSet::FULL));
    }
}
