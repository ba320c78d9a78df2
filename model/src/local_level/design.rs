//! The rows of A for the local-level model (`model.md`, "Beyond the seed: a local-level INS"): the response of
//! the seven outputs to each of the 19 disturbances, measured from a cycle origin t0.
//!
//! With the state augmented by the five sensor constants u = (ε_x, ε_y, ε_z, ∇_x, ∇_y), whose derivative is 0,
//!
//! ```text
//! z = (x, u),   z' = F_aug z,   F_aug = | F  B |,   B = [B_g  B_a],
//!                                       | 0  0 |
//! ```
//!
//! the transition from t0 is Φ_aug(t) = | Φ(t)  Γ(t) |: Φ the response to the initial errors x(t0), Γ = ∫Φ B the
//! response to the constants. The rows of A at t are H(t)·[Φ Γ], and each meter bias enters its own channel's
//! row with −1 (the measurement is the INS minus the meter). We carry the top block M = [Φ Γ] (7×12):
//!
//! - at rest F is constant, so one step of dt is exact: M ← E_xx M + [0 E_xu] with E = exp(F_aug dt),
//!   precomputed once per sample interval ([`ExactStep`]);
//! - on a course F(t) follows the latitude: dM/dt = F(t) M + [0 B] is integrated with classical RK4 at steps of
//!   at most [`MAX_RESPONSE_STEP_S`], the latitude carried along the trajectory.

use super::disturbance::{Channel, DISTURBANCE_COUNT, Disturbance};
use super::dynamics::{OUTPUT_COUNT, OutputMatrix, STATE_COUNT, StateMatrix, output_matrix, system_matrices};
use super::trajectory::{Point, Trajectory, advance};
use nalgebra::SMatrix;

/// The largest RK4 step of the response on a course [s]: the fastest dynamics is the Schuler loop (period
/// 84 min), so RK4's relative error per step is of order (ωh)⁵/120 ≈ 2.5e-17.
pub const MAX_RESPONSE_STEP_S: f64 = 1.0;

/// Number of sensor constants (ε_x, ε_y, ε_z, ∇_x, ∇_y).
pub const SENSOR_COUNT: usize = 5;

/// Columns of the augmented response: the 7 initial errors, then the 5 sensor constants.
const AUGMENTED: usize = STATE_COUNT + SENSOR_COUNT;

/// M = [Φ Γ] (7×12): the state's response to the initial errors and to the sensor constants.
pub type Response = SMatrix<f64, STATE_COUNT, AUGMENTED>;

/// B = [B_g B_a] (7×5).
type SensorInput = SMatrix<f64, STATE_COUNT, SENSOR_COUNT>;

/// The rows of A at one time, `[channel.index()][disturbance.index()]`.
pub type DesignRows = [[f64; DISTURBANCE_COUNT]; OUTPUT_COUNT];

/// The sensor input B = [B_g B_a] at `point`.
fn sensor_input(point: &Point) -> (StateMatrix, SensorInput) {
    let m = system_matrices(point);
    let mut b = SensorInput::zeros();
    b.fixed_columns_mut::<3>(0).copy_from(&m.b_gyro);
    b.fixed_columns_mut::<2>(3).copy_from(&m.b_accel);
    (m.f, b)
}

/// The identity response at the origin: Φ = I, Γ = 0.
fn origin_response() -> Response {
    Response::identity()
}

/// The rows of A from the outputs H and the response M: H·[Φ Γ] in disturbance columns, −1 at each channel's
/// meter bias.
pub fn assemble_rows(h: &OutputMatrix, response: &Response) -> DesignRows {
    let y = h * response;
    let mut rows = [[0.0; DISTURBANCE_COUNT]; OUTPUT_COUNT];
    for channel in Channel::ALL {
        let (c, row) = (channel.index(), &mut rows[channel.index()]);
        for (j, d) in Disturbance::INITIAL.into_iter().enumerate() {
            row[d.index()] = y[(c, j)];
        }
        for (j, d) in Disturbance::SENSORS.into_iter().enumerate() {
            row[d.index()] = y[(c, STATE_COUNT + j)];
        }
        row[channel.meter_bias().index()] = -1.0;
    }
    rows
}

/// One exact step of dt at rest: E = exp(F_aug dt), split into E_xx (7×7) and E_xu (7×5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExactStep {
    dt_s: f64,
    e_xx: StateMatrix,
    e_xu: SensorInput,
}

impl ExactStep {
    /// The step of `dt_s` for the constant F and B at `point`.
    pub fn new(point: &Point, dt_s: f64) -> ExactStep {
        let (f, b) = sensor_input(point);
        let mut aug = SMatrix::<f64, AUGMENTED, AUGMENTED>::zeros();
        aug.fixed_view_mut::<STATE_COUNT, STATE_COUNT>(0, 0).copy_from(&(f * dt_s));
        aug.fixed_view_mut::<STATE_COUNT, SENSOR_COUNT>(0, STATE_COUNT).copy_from(&(b * dt_s));
        let e = aug.exp();
        ExactStep {
            dt_s,
            e_xx: e.fixed_view::<STATE_COUNT, STATE_COUNT>(0, 0).into_owned(),
            e_xu: e.fixed_view::<STATE_COUNT, SENSOR_COUNT>(0, STATE_COUNT).into_owned(),
        }
    }

    /// M(t + dt) from M(t).
    pub fn apply(&self, m: &Response) -> Response {
        let mut next = self.e_xx * m;
        let mut sensors = next.fixed_columns_mut::<SENSOR_COUNT>(STATE_COUNT);
        sensors += self.e_xu;
        next
    }
}

/// dM/dt = F(t) M + [0 B] at one point.
fn response_rate(point: &Point, m: &Response) -> Response {
    let (f, b) = sensor_input(point);
    let mut rate = f * m;
    let mut sensors = rate.fixed_columns_mut::<SENSOR_COUNT>(STATE_COUNT);
    sensors += b;
    rate
}

/// One RK4 step of h from `point` (the latitude moved along the trajectory at the stages).
fn rk4_response_step(point: &Point, m: &Response, h: f64) -> (Point, Response) {
    let mid = advance(point, 0.5 * h);
    let end = advance(&mid, 0.5 * h);
    let k1 = response_rate(point, m);
    let k2 = response_rate(&mid, &(m + k1 * (0.5 * h)));
    let k3 = response_rate(&mid, &(m + k2 * (0.5 * h)));
    let k4 = response_rate(&end, &(m + k3 * h));
    (end, m + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0))
}

/// The rows of A sample by sample from a cycle origin: `rows()` at the current time, `step()` to the next
/// sample. Cheap per sample: at rest one 7×7·7×12 product.
#[derive(Debug, Clone, PartialEq)]
pub struct RowStepper {
    dt_s: f64,
    elapsed_s: f64,
    point: Point,
    h: OutputMatrix,
    response: Response,
    /// At rest the precomputed exact step of one sample interval; on a course `None` (RK4 along the trajectory).
    exact: Option<ExactStep>,
}

impl RowStepper {
    /// Rows from the cycle origin `t0_s` on `trajectory`, stepping by the sample interval `dt_s`.
    pub fn new(trajectory: &Trajectory, t0_s: f64, dt_s: f64) -> RowStepper {
        let point = trajectory.point_at(t0_s);
        let exact = trajectory.is_at_rest().then(|| ExactStep::new(&point, dt_s));
        RowStepper { dt_s, elapsed_s: 0.0, point, h: output_matrix(&point), response: origin_response(), exact }
    }

    /// Time since the cycle origin [s].
    pub fn elapsed_s(&self) -> f64 {
        self.elapsed_s
    }

    /// The response M = [Φ Γ] at the current time.
    pub fn response(&self) -> &Response {
        &self.response
    }

    /// The rows of A at the current time.
    pub fn rows(&self) -> DesignRows {
        assemble_rows(&self.h, &self.response)
    }

    /// Moves on by one sample interval.
    pub fn step(&mut self) {
        self.step_by(self.dt_s);
    }

    /// Moves on by `dt_s` (the precomputed step when it is the sample interval).
    pub fn step_by(&mut self, dt_s: f64) {
        match &self.exact {
            Some(exact) if exact.dt_s == dt_s => self.response = exact.apply(&self.response),
            Some(_) => self.response = ExactStep::new(&self.point, dt_s).apply(&self.response),
            None => {
                let steps = (dt_s / MAX_RESPONSE_STEP_S).ceil().max(1.0) as usize;
                let h = dt_s / steps as f64;
                for _ in 0..steps {
                    (self.point, self.response) = rk4_response_step(&self.point, &self.response, h);
                }
                self.h = output_matrix(&self.point);
            }
        }
        self.elapsed_s += dt_s;
    }
}

/// The rows of A at `t_s` for a cycle starting at `t0_s` (random access: one exponential at rest, an
/// integration from t0 on a course; the stepper is the per-sample path).
pub fn rows_at(trajectory: &Trajectory, t0_s: f64, t_s: f64) -> DesignRows {
    let mut stepper = RowStepper::new(trajectory, t0_s, t_s - t0_s);
    if t_s > t0_s {
        stepper.step();
    }
    stepper.rows()
}
