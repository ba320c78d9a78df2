//! The WGS84 Earth at altitude 0 (`model.md`, "Beyond the seed: a local-level INS"), SI units.
//!
//! Constants from NIMA TR8350.2, "Department of Defense World Geodetic System 1984" (3rd edition): semi-major
//! axis a, first eccentricity squared e², the Earth rate Ω and the normal gravity at the equator and the pole;
//! the formulas are those of P. D. Groves, "Principles of GNSS, Inertial, and Multisensor Integrated Navigation
//! Systems" (2nd ed.), §2.4 (radii of curvature) and §2.4.7 (Somigliana's normal gravity).

/// Semi-major axis a [m].
pub const SEMI_MAJOR_AXIS_M: f64 = 6_378_137.0;

/// First eccentricity squared e².
pub const ECCENTRICITY_SQUARED: f64 = 6.694_379_990_141_3e-3;

/// The Earth's rotation rate Ω [rad/s].
pub const EARTH_RATE_RADPS: f64 = 7.292_115e-5;

/// Normal gravity at the equator γ_e [m/s²].
pub const GRAVITY_EQUATOR_MPS2: f64 = 9.780_325_335_9;

/// Normal gravity at the poles γ_p [m/s²].
pub const GRAVITY_POLE_MPS2: f64 = 9.832_184_937_8;

/// Somigliana's normal gravity at geodetic latitude `latitude_rad`, altitude 0:
///
/// ```text
/// γ(L) = γ_e (1 + k sin²L) / √(1 − e² sin²L),    k = √(1 − e²) γ_p / γ_e − 1   (k = b γ_p / (a γ_e) − 1)
/// ```
pub fn gravity_mps2(latitude_rad: f64) -> f64 {
    let k = (1.0 - ECCENTRICITY_SQUARED).sqrt() * GRAVITY_POLE_MPS2 / GRAVITY_EQUATOR_MPS2 - 1.0;
    let sin2 = latitude_rad.sin().powi(2);
    GRAVITY_EQUATOR_MPS2 * (1.0 + k * sin2) / (1.0 - ECCENTRICITY_SQUARED * sin2).sqrt()
}

/// The two principal radii of curvature at one latitude, altitude 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Radii {
    /// Meridian radius R_N = a (1 − e²) / (1 − e² sin²L)^{3/2} [m]: north displacement per latitude.
    pub meridian_m: f64,
    /// Prime-vertical radius R_E = a / √(1 − e² sin²L) [m]: east displacement per longitude is R_E cos L.
    pub prime_vertical_m: f64,
}

impl Radii {
    /// The radii at geodetic latitude `latitude_rad`.
    pub fn at(latitude_rad: f64) -> Radii {
        let x = 1.0 - ECCENTRICITY_SQUARED * latitude_rad.sin().powi(2);
        let prime_vertical_m = SEMI_MAJOR_AXIS_M / x.sqrt();
        Radii { meridian_m: prime_vertical_m * (1.0 - ECCENTRICITY_SQUARED) / x, prime_vertical_m }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gravity_and_radii_at_the_equator_and_the_pole() {
        assert!((gravity_mps2(0.0) - GRAVITY_EQUATOR_MPS2).abs() < 1e-12);
        assert!((gravity_mps2(std::f64::consts::FRAC_PI_2) - GRAVITY_POLE_MPS2).abs() < 1e-9);
        let equator = Radii::at(0.0);
        assert_eq!(equator.prime_vertical_m, SEMI_MAJOR_AXIS_M);
        assert!((equator.meridian_m - SEMI_MAJOR_AXIS_M * (1.0 - ECCENTRICITY_SQUARED)).abs() < 1e-6);
        let pole = Radii::at(std::f64::consts::FRAC_PI_2);
        assert!((pole.meridian_m - pole.prime_vertical_m).abs() < 1e-6, "{pole:?}");
    }
}
