//! One trace row per control step, made from what crosses the wire: the simulator's truth
//! message (CFBS_SIM_TRUTH) and the vehicle core that answered the state. The in-process runner
//! and the daemon's flights (`cfbs demo`) both record through [`row`], so their metrics agree
//! to the last bit when their inputs do.

use nalgebra::Vector3;
use sim_bridge::wire::dialect::CFBS_SIM_TRUTH_DATA;
use sim_bridge::wire::vec3;

use super::trace::TraceRow;
use crate::control::{wrap_pi, Prefilter, PrefilterKind};
use crate::daemon::vehicle::{Flier, VehicleCore};

/// Time constant of the fixed reference model, s: a second-order prefilter with the same
/// 10–90 % rise time (1.1 s) as the paper's first-order 0.5 s.
pub const REFERENCE_TAU_S: f64 = 0.33;

/// What every controller is scored against, whatever its settings: the scenario's raw setpoint
/// through one fixed reference model ([`REFERENCE_TAU_S`], μ taken the short way), and whether
/// the true surfaces sat at the plant's position or rate limits.
#[derive(Debug, Clone)]
pub struct Scorer {
    reference: Prefilter<3>,
    started: bool,
    last: Option<(f64, [f64; 3])>,
    limit_rad: f64,
    rate_limit_radps: f64,
}

impl Scorer {
    /// A scorer for a plant with these surface limits (rad, rad/s).
    pub fn new(limit_rad: f64, rate_limit_radps: f64) -> Self {
        Scorer {
            reference: Prefilter::new(PrefilterKind::SecondOrder, Vector3::repeat(REFERENCE_TAU_S))
                .expect("a positive, finite time constant"),
            started: false,
            last: None,
            limit_rad,
            rate_limit_radps,
        }
    }

    /// The scorer for a scenario's plant.
    pub fn for_plant(plant: &sim_bridge::scenario::Plant) -> Self {
        Scorer::new(sim_bridge::sim::ActuatorConfig::default().limit_rad[0], plant.actuator_rate_limit_radps)
    }

    /// Fills `row.y_ref` and `row.surface_limited` for the raw setpoint [α, β, μ] (rad) in force
    /// at `row.t_s`.
    pub fn score(&mut self, row: &mut TraceRow, setpoint: [f64; 3]) {
        let x1 = Vector3::from(row.x1);
        if !self.started {
            self.reference.reset(&x1);
            self.started = true;
        }
        let mut r = Vector3::from(setpoint);
        let y = *self.reference.yc();
        r[2] = y[2] + wrap_pi(r[2] - y[2]);
        let y = match self.last {
            Some((t, _)) if row.t_s > t => self.reference.step(&r, row.t_s - t).0,
            _ => y,
        };
        row.y_ref = arr(&y);
        let at_limit = row.surfaces.iter().any(|d| d.abs() >= self.limit_rad * (1.0 - 1e-6));
        let rate_limited = self.last.is_some_and(|(t, prev)| {
            let dt = row.t_s - t;
            dt > 0.0 && (0..3).any(|i| ((row.surfaces[i] - prev[i]) / dt).abs() >= 0.99 * self.rate_limit_radps)
        });
        row.surface_limited = at_limit || rate_limited;
        self.last = Some((row.t_s, row.surfaces));
    }
}

fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

/// True outside the envelope a run is scored in: |α| > 45°, |β| > 30°, V < 60 m/s, or any
/// of them not finite.
pub fn outside_envelope(alpha_rad: f64, beta_rad: f64, vt_mps: f64) -> bool {
    !(alpha_rad.abs() <= 45f64.to_radians() && beta_rad.abs() <= 30f64.to_radians() && vt_mps >= 60.0)
}

/// True when the truth says the aircraft left the envelope ([`outside_envelope`]) or is not
/// finite.
pub fn diverged(truth: &CFBS_SIM_TRUTH_DATA) -> bool {
    let finite = truth.x1.iter().chain(truth.x2.iter()).all(|v| v.is_finite()) && truth.airspeed.is_finite();
    !finite || outside_envelope(f64::from(truth.x1[0]), f64::from(truth.x1[1]), f64::from(truth.airspeed))
}

/// The row of the step `core` just ran, against the simulator truth `truth` of the same frame
/// (t = `truth.time_usec`).
pub fn row(truth: &CFBS_SIM_TRUTH_DATA, core: &VehicleCore) -> TraceRow {
    let out = core.last_output();
    let mut row = TraceRow {
        t_s: truth.time_usec as f64 / 1e6,
        x1: truth.x1.map(f64::from),
        x2: truth.x2.map(f64::from),
        surfaces_cmd: arr(&out.surfaces.to_vector()),
        surfaces: truth.surfaces.map(f64::from),
        throttle: out.throttle,
        airspeed_mps: f64::from(truth.airspeed),
        saturated: out.saturated.iter().any(|s| *s),
        ..TraceRow::default()
    };
    match core.flier() {
        Flier::Cfbs(c) => {
            let st = c.status();
            row.command = arr(&st.command);
            row.yc = arr(&st.yc);
            row.x2c = arr(&st.core.xc[1]);
            row.x1_tilde = arr(&st.core.x_tilde[0]);
            row.delta1_hat = arr(&st.delta1_estimate);
            row.delta2_hat = arr(&st.core.delta_hat[1]);
            row.effectiveness = arr(&st.effectiveness);
            row.aero_scale_estimate = st.aero_scale_estimate;
            row.gamma = st.model.map_or(f64::NAN, |m| m.wind.gamma_rad);
            if let Some((x1_dot_model, x2_dot_model)) = core.model_prediction() {
                row.delta1 = arr(&(vec3(&truth.x1_dot) - x1_dot_model));
                row.delta2 = arr(&(vec3(&truth.x2_dot) - x2_dot_model));
            }
        }
        Flier::Pid(c) => {
            row.effectiveness = [1.0; 3];
            row.aero_scale_estimate = 1.0;
            row.gamma = f64::NAN;
            let st = c.status();
            row.command = arr(&st.command);
            row.yc = arr(&st.yc);
            row.x2c = arr(&st.rate_sp);
            let mut e = Vector3::from(row.x1) - st.yc;
            e[2] = wrap_pi(e[2]);
            row.x1_tilde = arr(&e);
        }
    }
    row
}
