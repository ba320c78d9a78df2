//! The local-level INS error model at known altitude (`model.md`, "Beyond the seed: a local-level INS"): the
//! "modified phi-angle" model of B. M. Scherzinger and D. B. Reid, "Modified Strapdown Inertial Navigator Error
//! Models" (IEEE PLANS 1994), frame NED, WGS84 at altitude 0.
//!
//! State x = (δr_N, δr_E, δv_N, δv_E, φ_N, φ_E, φ_D): position error [m], velocity error [m/s] in the modified
//! sense (the velocity error relative to the true velocity resolved in the platform frame, so the specific
//! force drops out of the model), and the platform's rotation error φ [rad] (φ_D is the azimuth error).
//!
//! With the Earth rate Ω = (Ω cos L, 0, −Ω sin L), the curvature matrix Ψ (transport rate ρ = Ψ v:
//! ρ = (v_E / R_E, −v_N / R_N, −v_E tan L / R_E)), gravity g = (0, 0, γ(L)), the reference velocity v and the
//! body-to-NED rotation C (level, heading ψ), the full 9-state model reads
//!
//! ```text
//! δr' = δv + [v×] φ
//! δv' = −[(2Ω + ρ)×] δv − [g×] φ             + [v×] C ε + C ∇
//! φ'  = [Ω×] Ψ δr + Ψ δv + (Ψ [v×] − [(Ω + ρ)×]) φ − C ε
//! ```
//!
//! with gyro drifts ε and accelerometer biases ∇ in body axes. At known altitude δr_D = 0, and the vertical
//! velocity error seen at the output, δv_D + ([v×] φ)_D, is 0, so δv_D = v_E φ_N − v_N φ_E: substituting these
//! gives the 7-state F, B_g (7×3) and B_a (7×2, the horizontal accelerometers; the vertical one only drives the
//! known vertical channel). At rest, level, heading 0: B_g = −I on φ, B_a = I on (δv_N, δv_E), and F holds the
//! two Schuler loops (δv_N' ∋ +g φ_E, δv_E' ∋ −g φ_N, φ' ∋ Ψ δv), the Coriolis terms 2Ω sin L and the
//! Earth-rate terms.
//!
//! Outputs y = H x (what the meters compare with): δr_N, δr_E; the velocity error δv + [v×] φ (north, east);
//! the roll, pitch and heading errors of the level attitude at heading ψ,
//!
//! ```text
//! δroll = −cos ψ φ_N − sin ψ φ_E      δpitch = sin ψ φ_N − cos ψ φ_E      δheading = −φ_D
//! ```
//!
//! (at heading 0: −φ_N, −φ_E, −φ_D), all in SI (radians).

use super::earth::{EARTH_RATE_RADPS, Radii, gravity_mps2};
use super::trajectory::Point;
use nalgebra::{Matrix3, SMatrix, Vector3};

/// Number of error states (δr_N, δr_E, δv_N, δv_E, φ_N, φ_E, φ_D).
pub const STATE_COUNT: usize = 7;
/// Number of output channels (δr_N, δr_E, δv_N, δv_E, roll, pitch, heading).
pub const OUTPUT_COUNT: usize = 7;

/// F: the error dynamics (7×7).
pub type StateMatrix = SMatrix<f64, STATE_COUNT, STATE_COUNT>;
/// B_g: how the gyro drifts (x, y, z body) drive the state (7×3).
pub type GyroInput = SMatrix<f64, STATE_COUNT, 3>;
/// B_a: how the horizontal accelerometer biases (x, y body) drive the state (7×2).
pub type AccelInput = SMatrix<f64, STATE_COUNT, 2>;
/// H: the outputs from the state (7×7).
pub type OutputMatrix = SMatrix<f64, OUTPUT_COUNT, STATE_COUNT>;

/// The model's matrices at one point of the trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SystemMatrices {
    pub f: StateMatrix,
    pub b_gyro: GyroInput,
    pub b_accel: AccelInput,
}

/// The 9-state blocks, in (δr, δv, φ) order, before the known-altitude substitution.
struct Blocks {
    v_skew: Matrix3<f64>,
    curvature: Matrix3<f64>,
    earth_rate: Vector3<f64>,
    transport_rate: Vector3<f64>,
    gravity: Vector3<f64>,
    body_to_ned: Matrix3<f64>,
}

impl Blocks {
    fn at(point: &Point) -> Blocks {
        let (sin_l, cos_l) = point.latitude_rad.sin_cos();
        let radii = Radii::at(point.latitude_rad);
        let v = Vector3::new(point.velocity_n_mps, point.velocity_e_mps, 0.0);
        let curvature = Matrix3::new(
            0.0,
            1.0 / radii.prime_vertical_m,
            0.0,
            -1.0 / radii.meridian_m,
            0.0,
            0.0,
            0.0,
            -sin_l / cos_l / radii.prime_vertical_m,
            0.0,
        );
        let (sin_h, cos_h) = point.heading_rad.sin_cos();
        Blocks {
            v_skew: v.cross_matrix(),
            curvature,
            earth_rate: Vector3::new(EARTH_RATE_RADPS * cos_l, 0.0, -EARTH_RATE_RADPS * sin_l),
            transport_rate: curvature * v,
            gravity: Vector3::new(0.0, 0.0, gravity_mps2(point.latitude_rad)),
            body_to_ned: Matrix3::new(cos_h, -sin_h, 0.0, sin_h, cos_h, 0.0, 0.0, 0.0, 1.0),
        }
    }

    /// The 9-state F, B_g, B_a (the vertical channel's gravity term is irrelevant at known altitude: left 0).
    fn full(&self) -> (SMatrix<f64, 9, 9>, SMatrix<f64, 9, 3>, SMatrix<f64, 9, 3>) {
        let mut f = SMatrix::<f64, 9, 9>::zeros();
        f.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
        f.fixed_view_mut::<3, 3>(0, 6).copy_from(&self.v_skew);
        f.fixed_view_mut::<3, 3>(3, 3).copy_from(&-(2.0 * self.earth_rate + self.transport_rate).cross_matrix());
        f.fixed_view_mut::<3, 3>(3, 6).copy_from(&-self.gravity.cross_matrix());
        f.fixed_view_mut::<3, 3>(6, 0).copy_from(&(self.earth_rate.cross_matrix() * self.curvature));
        f.fixed_view_mut::<3, 3>(6, 3).copy_from(&self.curvature);
        f.fixed_view_mut::<3, 3>(6, 6)
            .copy_from(&(self.curvature * self.v_skew - (self.earth_rate + self.transport_rate).cross_matrix()));
        let mut b_gyro = SMatrix::<f64, 9, 3>::zeros();
        b_gyro.fixed_view_mut::<3, 3>(3, 0).copy_from(&(self.v_skew * self.body_to_ned));
        b_gyro.fixed_view_mut::<3, 3>(6, 0).copy_from(&-self.body_to_ned);
        let mut b_accel = SMatrix::<f64, 9, 3>::zeros();
        b_accel.fixed_view_mut::<3, 3>(3, 0).copy_from(&self.body_to_ned);
        (f, b_gyro, b_accel)
    }
}

/// The rows of the 9-state vector kept in the 7-state one (δr_D and δv_D dropped).
const KEPT_ROWS: [usize; STATE_COUNT] = [0, 1, 3, 4, 6, 7, 8];

/// The 9-state vector from the 7-state one at known altitude: δr_D = 0, δv_D = v_E φ_N − v_N φ_E.
fn expansion(point: &Point) -> SMatrix<f64, 9, STATE_COUNT> {
    let mut t = SMatrix::<f64, 9, STATE_COUNT>::zeros();
    for (column, &row) in KEPT_ROWS.iter().enumerate() {
        t[(row, column)] = 1.0;
    }
    t[(5, 4)] = point.velocity_e_mps;
    t[(5, 5)] = -point.velocity_n_mps;
    t
}

/// The rows `KEPT_ROWS` of a 9-row matrix.
fn kept<const C: usize>(m: &SMatrix<f64, 9, C>) -> SMatrix<f64, STATE_COUNT, C> {
    SMatrix::from_fn(|i, j| m[(KEPT_ROWS[i], j)])
}

/// F, B_g, B_a at `point` (see the module's equations).
pub fn system_matrices(point: &Point) -> SystemMatrices {
    let (f9, b_gyro9, b_accel9) = Blocks::at(point).full();
    let f = kept(&(f9 * expansion(point)));
    let b_accel3 = kept(&b_accel9);
    SystemMatrices { f, b_gyro: kept(&b_gyro9), b_accel: b_accel3.fixed_columns::<2>(0).into_owned() }
}

/// H at `point`: position, velocity (δv + [v×] φ), roll, pitch and heading errors from the state.
pub fn output_matrix(point: &Point) -> OutputMatrix {
    let mut h = OutputMatrix::zeros();
    let (ve, vn) = (point.velocity_e_mps, point.velocity_n_mps);
    let (sin_h, cos_h) = point.heading_rad.sin_cos();
    h[(0, 0)] = 1.0;
    h[(1, 1)] = 1.0;
    h[(2, 2)] = 1.0;
    h[(2, 6)] = ve;
    h[(3, 3)] = 1.0;
    h[(3, 6)] = -vn;
    h[(4, 4)] = -cos_h;
    h[(4, 5)] = -sin_h;
    h[(5, 4)] = sin_h;
    h[(5, 5)] = -cos_h;
    h[(6, 6)] = -1.0;
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::local_level::trajectory::Trajectory;

    #[test]
    fn at_rest_the_model_is_the_textbook_one() {
        let lat = 55f64.to_radians();
        let m = system_matrices(&Trajectory::at_rest(lat, 0.0).start());
        let g = gravity_mps2(lat);
        assert_eq!((m.f[(2, 5)], m.f[(3, 4)]), (g, -g));
        let two_omega_sin = 2.0 * EARTH_RATE_RADPS * lat.sin();
        assert!((m.f[(2, 3)] - -two_omega_sin).abs() < 1e-18 && (m.f[(3, 2)] - two_omega_sin).abs() < 1e-18);
        assert_eq!(m.b_gyro.fixed_view::<3, 3>(4, 0).into_owned(), -Matrix3::identity());
        assert_eq!(m.b_accel.fixed_view::<2, 2>(2, 0).into_owned(), nalgebra::Matrix2::identity());
        let h = output_matrix(&Trajectory::at_rest(lat, 0.0).start());
        assert_eq!((h[(4, 4)], h[(5, 5)], h[(6, 6)]), (-1.0, -1.0, -1.0));
    }
}
