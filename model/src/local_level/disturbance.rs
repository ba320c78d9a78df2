//! The 19 systematic disturbances of the local-level model (`model.md`, "Beyond the seed: a local-level INS")
//! and the seven measurement channels, with the scenario keys as names.

use std::fmt;
use std::str::FromStr;

/// Number of disturbances of the local-level model.
pub const DISTURBANCE_COUNT: usize = 19;

/// One systematic disturbance, constant over a cycle. The discriminant is its column in A.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Disturbance {
    /// Gyro drift ε_x, body x [rad/s].
    GyroDriftX = 0,
    /// Gyro drift ε_y, body y [rad/s].
    GyroDriftY,
    /// Gyro drift ε_z, body z (the azimuth gyro) [rad/s].
    GyroDriftZ,
    /// Accelerometer bias ∇_x, body x [m/s²].
    AccelBiasX,
    /// Accelerometer bias ∇_y, body y [m/s²].
    AccelBiasY,
    /// Initial north position error δr_N(t0) [m].
    InitialPositionN,
    /// Initial east position error δr_E(t0) [m].
    InitialPositionE,
    /// Initial north velocity error δv_N(t0) (the model's state) [m/s].
    InitialVelocityN,
    /// Initial east velocity error δv_E(t0) [m/s].
    InitialVelocityE,
    /// Initial tilt φ_N(t0) [rad].
    InitialTiltN,
    /// Initial tilt φ_E(t0) [rad].
    InitialTiltE,
    /// Initial azimuth error φ_D(t0) [rad].
    InitialAzimuth,
    /// Velocity meter bias, north [m/s].
    VelocityMeterBiasN,
    /// Velocity meter bias, east [m/s].
    VelocityMeterBiasE,
    /// Attitude meter bias, roll [rad].
    AttitudeMeterBiasRoll,
    /// Attitude meter bias, pitch [rad].
    AttitudeMeterBiasPitch,
    /// Attitude meter bias, heading [rad].
    AttitudeMeterBiasHeading,
    /// Position meter bias, north [m].
    PositionMeterBiasN,
    /// Position meter bias, east [m].
    PositionMeterBiasE,
}

impl Disturbance {
    /// All 19, in column order.
    pub const ALL: [Disturbance; DISTURBANCE_COUNT] = [
        Disturbance::GyroDriftX,
        Disturbance::GyroDriftY,
        Disturbance::GyroDriftZ,
        Disturbance::AccelBiasX,
        Disturbance::AccelBiasY,
        Disturbance::InitialPositionN,
        Disturbance::InitialPositionE,
        Disturbance::InitialVelocityN,
        Disturbance::InitialVelocityE,
        Disturbance::InitialTiltN,
        Disturbance::InitialTiltE,
        Disturbance::InitialAzimuth,
        Disturbance::VelocityMeterBiasN,
        Disturbance::VelocityMeterBiasE,
        Disturbance::AttitudeMeterBiasRoll,
        Disturbance::AttitudeMeterBiasPitch,
        Disturbance::AttitudeMeterBiasHeading,
        Disturbance::PositionMeterBiasN,
        Disturbance::PositionMeterBiasE,
    ];

    /// The five sensor constants (ε_x, ε_y, ε_z, ∇_x, ∇_y), in column order.
    pub const SENSORS: [Disturbance; 5] = [
        Disturbance::GyroDriftX,
        Disturbance::GyroDriftY,
        Disturbance::GyroDriftZ,
        Disturbance::AccelBiasX,
        Disturbance::AccelBiasY,
    ];

    /// The seven initial errors, in state order (δr_N, δr_E, δv_N, δv_E, φ_N, φ_E, φ_D).
    pub const INITIAL: [Disturbance; 7] = [
        Disturbance::InitialPositionN,
        Disturbance::InitialPositionE,
        Disturbance::InitialVelocityN,
        Disturbance::InitialVelocityE,
        Disturbance::InitialTiltN,
        Disturbance::InitialTiltE,
        Disturbance::InitialAzimuth,
    ];

    /// Column index in A.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The disturbance of column `index`.
    pub fn from_index(index: usize) -> Option<Disturbance> {
        Disturbance::ALL.get(index).copied()
    }

    /// The scenario key, used in files, JSON and logs.
    pub fn name(self) -> &'static str {
        NAMES[self.index()]
    }

    /// Whether it is one of the seven initial errors (the state at a cycle origin).
    pub fn is_initial_error(self) -> bool {
        Disturbance::INITIAL.contains(&self)
    }

    /// The channel whose meter this disturbance is the bias of, if it is a meter bias.
    pub fn meter_channel(self) -> Option<Channel> {
        Channel::ALL.into_iter().find(|c| c.meter_bias() == self)
    }
}

const NAMES: [&str; DISTURBANCE_COUNT] = [
    "gyro_drift_x_radps",
    "gyro_drift_y_radps",
    "gyro_drift_z_radps",
    "accel_bias_x_mps2",
    "accel_bias_y_mps2",
    "initial_position_n_m",
    "initial_position_e_m",
    "initial_velocity_n_mps",
    "initial_velocity_e_mps",
    "initial_tilt_n_rad",
    "initial_tilt_e_rad",
    "initial_azimuth_rad",
    "velocity_meter_bias_n_mps",
    "velocity_meter_bias_e_mps",
    "attitude_meter_bias_roll_rad",
    "attitude_meter_bias_pitch_rad",
    "attitude_meter_bias_heading_rad",
    "position_meter_bias_n_m",
    "position_meter_bias_e_m",
];

impl fmt::Display for Disturbance {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not one of the 19 disturbance keys.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown local-level disturbance '{name}' (expected one of {})", NAMES.join(", "))]
pub struct DisturbanceParseError {
    pub name: String,
}

impl FromStr for Disturbance {
    type Err = DisturbanceParseError;

    fn from_str(text: &str) -> Result<Disturbance, DisturbanceParseError> {
        let trimmed = text.trim();
        Disturbance::ALL
            .into_iter()
            .find(|d| d.name() == trimmed)
            .ok_or_else(|| DisturbanceParseError { name: trimmed.to_string() })
    }
}

/// Serialized as its scenario key.
impl serde::Serialize for Disturbance {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for Disturbance {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Disturbance, D::Error> {
        let name = <String as serde::Deserialize>::deserialize(deserializer)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

/// A subset of the 19 disturbances, as a bit mask (bit i = column i).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct DisturbanceSet {
    mask: u32,
}

impl DisturbanceSet {
    /// All 19: the full estimator.
    pub const FULL: DisturbanceSet = DisturbanceSet { mask: (1 << DISTURBANCE_COUNT) - 1 };
    /// The seven initial errors: the reduced estimator (full rank 7, `model.md`).
    pub const REDUCED: DisturbanceSet = DisturbanceSet { mask: 0b111_1111 << 5 };
    pub const EMPTY: DisturbanceSet = DisturbanceSet { mask: 0 };

    pub fn from_mask(mask: u32) -> DisturbanceSet {
        DisturbanceSet { mask: mask & DisturbanceSet::FULL.mask }
    }

    pub fn mask(self) -> u32 {
        self.mask
    }

    pub fn with(self, d: Disturbance) -> DisturbanceSet {
        DisturbanceSet { mask: self.mask | (1 << d.index()) }
    }

    pub fn contains(self, d: Disturbance) -> bool {
        self.mask & (1 << d.index()) != 0
    }

    pub fn len(self) -> usize {
        self.mask.count_ones() as usize
    }

    pub fn is_empty(self) -> bool {
        self.mask == 0
    }

    /// The members in column order.
    pub fn iter(self) -> impl Iterator<Item = Disturbance> {
        Disturbance::ALL.into_iter().filter(move |d| self.contains(*d))
    }

    /// Parses `full`, `reduced` or a comma-separated list of keys.
    pub fn parse(text: &str) -> Result<DisturbanceSet, DisturbanceParseError> {
        match text.trim() {
            "full" => Ok(DisturbanceSet::FULL),
            "reduced" => Ok(DisturbanceSet::REDUCED),
            list => list
                .split(',')
                .filter(|s| !s.trim().is_empty())
                .map(Disturbance::from_str)
                .try_fold(DisturbanceSet::EMPTY, |set, d| d.map(|d| set.with(d))),
        }
    }

    /// The keys of the members, in column order.
    pub fn names(self) -> Vec<&'static str> {
        self.iter().map(Disturbance::name).collect()
    }
}

/// The external meter a channel belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Meter {
    Velocity,
    Attitude,
    Position,
}

impl Meter {
    /// The name in `[meters]` and `[[meter_fault]]`.
    pub fn name(self) -> &'static str {
        match self {
            Meter::Velocity => "velocity",
            Meter::Attitude => "attitude",
            Meter::Position => "position",
        }
    }
}

/// One measurement channel (an output of H compared with one axis of a meter). The discriminant is its row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    PositionN = 0,
    PositionE,
    VelocityN,
    VelocityE,
    Roll,
    Pitch,
    Heading,
}

impl Channel {
    /// All seven, in output order.
    pub const ALL: [Channel; 7] = [
        Channel::PositionN,
        Channel::PositionE,
        Channel::VelocityN,
        Channel::VelocityE,
        Channel::Roll,
        Channel::Pitch,
        Channel::Heading,
    ];

    /// Row index (output order).
    pub fn index(self) -> usize {
        self as usize
    }

    pub fn meter(self) -> Meter {
        match self {
            Channel::PositionN | Channel::PositionE => Meter::Position,
            Channel::VelocityN | Channel::VelocityE => Meter::Velocity,
            Channel::Roll | Channel::Pitch | Channel::Heading => Meter::Attitude,
        }
    }

    /// The axis within the meter: n, e, roll, pitch or heading.
    pub fn axis(self) -> &'static str {
        ["n", "e", "n", "e", "roll", "pitch", "heading"][self.index()]
    }

    /// The SI unit of the channel.
    pub fn unit(self) -> &'static str {
        ["m", "m", "m/s", "m/s", "rad", "rad", "rad"][self.index()]
    }

    /// The name in files and CSV headers, e.g. `velocity_n_mps`, `roll_rad`.
    pub fn name(self) -> &'static str {
        ["position_n_m", "position_e_m", "velocity_n_mps", "velocity_e_mps", "roll_rad", "pitch_rad", "heading_rad"]
            [self.index()]
    }

    /// The meter bias that enters this channel's row with −1.
    pub fn meter_bias(self) -> Disturbance {
        match self {
            Channel::PositionN => Disturbance::PositionMeterBiasN,
            Channel::PositionE => Disturbance::PositionMeterBiasE,
            Channel::VelocityN => Disturbance::VelocityMeterBiasN,
            Channel::VelocityE => Disturbance::VelocityMeterBiasE,
            Channel::Roll => Disturbance::AttitudeMeterBiasRoll,
            Channel::Pitch => Disturbance::AttitudeMeterBiasPitch,
            Channel::Heading => Disturbance::AttitudeMeterBiasHeading,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_sets_parse() {
        for d in Disturbance::ALL {
            assert_eq!(d.name().parse::<Disturbance>().unwrap(), d);
            assert_eq!(Disturbance::from_index(d.index()), Some(d));
        }
        let err = "gyro_drift_radps".parse::<Disturbance>().unwrap_err();
        assert!(err.to_string().contains("'gyro_drift_radps'"), "{err}");
        assert_eq!(DisturbanceSet::FULL.len(), 19);
        assert_eq!(DisturbanceSet::REDUCED.iter().collect::<Vec<_>>(), Disturbance::INITIAL);
        assert_eq!(
            DisturbanceSet::parse("initial_azimuth_rad, gyro_drift_z_radps").unwrap().names(),
            ["gyro_drift_z_radps", "initial_azimuth_rad"]
        );
        let mut channels: Vec<_> = Disturbance::ALL.into_iter().filter_map(Disturbance::meter_channel).collect();
        channels.sort_by_key(|c| c.index());
        assert_eq!(channels, Channel::ALL);
    }
}
