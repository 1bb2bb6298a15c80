//! The time series a scenario run records: one row per control step.

/// One control step of a run. Angles in rad, rates in rad/s, Δ in the units of the
/// channel's derivative (rad/s for x1, rad/s² for x2), surfaces in rad.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct TraceRow {
    /// Simulation time, s.
    pub t_s: f64,
    /// True [α, β, μ] at t, rad.
    pub x1: [f64; 3],
    /// Raw command [α, β, μ] after the envelope clamp, rad.
    pub command: [f64; 3],
    /// Prefiltered command yc, rad.
    pub yc: [f64; 3],
    /// True [p, q, r] at t, rad/s.
    pub x2: [f64; 3],
    /// Filtered virtual control x2c, rad/s.
    pub x2c: [f64; 3],
    /// Tracking error x̃1 the controller saw, rad.
    pub x1_tilde: [f64; 3],
    /// True Δ1 = ẋ1 − (f1 + g1 x2) against the controller's nominal model, rad/s.
    pub delta1: [f64; 3],
    /// The controller's estimate of Δ1 (the networks' Δ̂1 plus b̂1 and d̂1), rad/s.
    pub delta1_hat: [f64; 3],
    /// True Δ2 = ẋ2 − (f2 + g2 u), rad/s².
    pub delta2: [f64; 3],
    /// The network's estimate Δ̂2, rad/s².
    pub delta2_hat: [f64; 3],
    /// Commanded surfaces after the limits [δa, δe, δr], rad.
    pub surfaces_cmd: [f64; 3],
    /// Actual surface positions, rad.
    pub surfaces: [f64; 3],
    /// Throttle, 0..1.
    pub throttle: f64,
    /// True airspeed, m/s.
    pub airspeed_mps: f64,
    /// Any surface command hit its limit.
    pub saturated: bool,
    /// The fixed reference [α, β, μ] at t ([`super::record::Scorer`]), rad.
    pub y_ref: [f64; 3],
    /// A true surface sat at its position or rate limit this step.
    pub surface_limited: bool,
    /// The controller's control-effectiveness estimate θ̂ [δa, δe, δr] (1 without one).
    pub effectiveness: [f64; 3],
    /// The controller's estimate of its nominal model's aerodynamic scale, relative to the
    /// configured one (1 without one).
    pub aero_scale_estimate: f64,
    /// The flight-path angle γ the controller measured (its nominal model's wind axes), rad;
    /// NaN for a controller without a model.
    pub gamma: f64,
}

/// A recorded run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    /// Scenario name (and baseline, if any).
    pub name: String,
    /// Surface limits [δa, δe, δr], rad (for the plots).
    pub surface_limit: [f64; 3],
    /// One row per control step.
    pub rows: Vec<TraceRow>,
}
