//! The reference motion the error model is linearised about (`model.md`, "Beyond the seed: a local-level
//! INS"): at rest, or a constant NED velocity (v_N, v_E) at altitude 0, level, heading along the track.
//!
//! The position follows
//!
//! ```text
//! dL/dt = v_N / R_N(L)        dλ/dt = v_E / (R_E(L) cos L)
//! ```
//!
//! (a rhumb line), integrated with classical RK4 at steps of at most [`POSITION_STEP_S`]. The latitude changes
//! on the scale of R_N / v ≈ 6e5 s at 10 m/s, so RK4's relative error per step is of order (h v / R_N)⁵ — far
//! below rounding.

use super::earth::Radii;

/// The largest RK4 step of the position integration [s].
pub const POSITION_STEP_S: f64 = 60.0;

/// A point of the reference trajectory: where the vehicle is and how it moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Geodetic latitude L [rad].
    pub latitude_rad: f64,
    /// Longitude λ [rad].
    pub longitude_rad: f64,
    /// North velocity v_N [m/s].
    pub velocity_n_mps: f64,
    /// East velocity v_E [m/s].
    pub velocity_e_mps: f64,
    /// Heading ψ [rad], from north towards east; roll and pitch are 0 (level).
    pub heading_rad: f64,
}

impl Point {
    /// d(L, λ)/dt [rad/s] at this point.
    pub fn position_rate_radps(&self) -> [f64; 2] {
        position_rate(self, self.latitude_rad)
    }
}

/// The reference trajectory: a start position and a constant NED velocity (zero at rest).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trajectory {
    start: Point,
}

impl Trajectory {
    /// At rest at (`latitude_rad`, `longitude_rad`), heading 0 (north).
    pub fn at_rest(latitude_rad: f64, longitude_rad: f64) -> Trajectory {
        Trajectory::course(latitude_rad, longitude_rad, 0.0, 0.0)
    }

    /// Starting at (`latitude_rad`, `longitude_rad`) with the constant velocity (v_N, v_E); the heading is along
    /// the track, atan2(v_E, v_N) (0 at rest).
    pub fn course(latitude_rad: f64, longitude_rad: f64, velocity_n_mps: f64, velocity_e_mps: f64) -> Trajectory {
        let heading_rad =
            if velocity_n_mps == 0.0 && velocity_e_mps == 0.0 { 0.0 } else { velocity_e_mps.atan2(velocity_n_mps) };
        Trajectory { start: Point { latitude_rad, longitude_rad, velocity_n_mps, velocity_e_mps, heading_rad } }
    }

    /// The point at t = 0.
    pub fn start(&self) -> Point {
        self.start
    }

    /// Whether the vehicle stands still (the error model is then time-invariant).
    pub fn is_at_rest(&self) -> bool {
        self.start.velocity_n_mps == 0.0 && self.start.velocity_e_mps == 0.0
    }

    /// The point at `t_s` (t ≥ 0), integrated from the start.
    pub fn point_at(&self, t_s: f64) -> Point {
        advance(&self.start, t_s)
    }
}

/// `point` moved on by `dt_s` along its constant velocity (RK4, steps of at most [`POSITION_STEP_S`]).
pub fn advance(point: &Point, dt_s: f64) -> Point {
    if dt_s == 0.0 || (point.velocity_n_mps == 0.0 && point.velocity_e_mps == 0.0) {
        return *point;
    }
    let steps = (dt_s.abs() / POSITION_STEP_S).ceil().max(1.0) as usize;
    let h = dt_s / steps as f64;
    let mut p = *point;
    for _ in 0..steps {
        p = rk4_position_step(&p, h);
    }
    p
}

/// d(L, λ)/dt at `latitude_rad` for the velocity of `point`.
fn position_rate(point: &Point, latitude_rad: f64) -> [f64; 2] {
    let radii = Radii::at(latitude_rad);
    [point.velocity_n_mps / radii.meridian_m, point.velocity_e_mps / (radii.prime_vertical_m * latitude_rad.cos())]
}

fn rk4_position_step(p: &Point, h: f64) -> Point {
    let k1 = position_rate(p, p.latitude_rad);
    let k2 = position_rate(p, p.latitude_rad + 0.5 * h * k1[0]);
    let k3 = position_rate(p, p.latitude_rad + 0.5 * h * k2[0]);
    let k4 = position_rate(p, p.latitude_rad + h * k3[0]);
    let mut next = *p;
    next.latitude_rad += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
    next.longitude_rad += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
    next
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_northbound_course_covers_its_meridian_arc() {
        let lat0 = 30f64.to_radians();
        let t = Trajectory::course(lat0, 0.0, 10.0, 0.0);
        let end = t.point_at(86_400.0);
        // The meridian arc from lat0 to end.latitude (Simpson, fine) equals v_N t.
        let n = 2000;
        let h = (end.latitude_rad - lat0) / n as f64;
        let arc: f64 = (0..=n)
            .map(|i| {
                let w = if i == 0 || i == n {
                    1.0
                } else if i % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                w * Radii::at(lat0 + i as f64 * h).meridian_m
            })
            .sum::<f64>()
            * h
            / 3.0;
        assert!((arc - 864_000.0).abs() < 1e-3, "arc {arc}");
        assert_eq!(end.longitude_rad, 0.0);
        assert!(Trajectory::at_rest(lat0, 0.1).point_at(1e5) == Trajectory::at_rest(lat0, 0.1).start());
    }
}
