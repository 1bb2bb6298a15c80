//! The deterministic in-process runner: a scenario flown by a controller on the
//! `sim-bridge` simulator, no sockets, with its metrics.
//!
//! Per frame k (sim time t_k), in this order, exactly as `sim-bridge run` and the daemon do it
//! over UDP:
//! 1. the truth now and the delayed observation the simulator returned last become
//!    CFBS_SIM_TRUTH and HIL_STATE_QUATERNION (stamped t_k);
//! 2. the daemon's [`VehicleCore`](crate::daemon::vehicle::VehicleCore) answers the state with the scenario's setpoint at t_k
//!    (dt from the time stamps) — HIL_ACTUATOR_CONTROLS;
//! 3. a trace row is recorded from the truth and the core ([`record::row`]);
//! 4. the answer, decoded as the simulator decodes it, flies the next frame.
//!
//! Errors are measured between the true [α, β, μ] and the prefiltered command yc at
//! the same instant; Δ1 = ẋ1 − (f1 + g1·x2) is the simulator's true ẋ1 against the
//! controller's nominal model at the state the controller saw.

use sim_bridge::airframe::Airframe;
use sim_bridge::sim::{Command, Observation};
use sim_bridge::wire::{
    hil_state_quaternion, sim_time_usec, sim_truth, surfaces_from_actuator_controls, GeoOrigin, SURFACE_SCALE_RAD,
};

use super::record;
use super::trace::Trace;
use crate::control::aircraft::Measurement;
use crate::control::wrap_pi;
use sim_bridge::scenario::Scenario;

pub use crate::daemon::flight::{
    core_for, integral_gains, plant_for, setpoint_at, Baseline, RunError, RunOptions, INDI_FILTER_RADPS,
};

/// Per-channel figures [α, β, μ].
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
#[allow(missing_docs)]
pub struct Channels {
    pub alpha: f64,
    pub beta: f64,
    pub mu: f64,
}

impl Channels {
    fn from(v: [f64; 3]) -> Self {
        Channels { alpha: v[0], beta: v[1], mu: v[2] }
    }
}

/// The figures of a run.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Metrics {
    /// RMS of x1 − yc, deg.
    pub rms_deg: Channels,
    /// RMS of x1 − y_ref against the fixed reference ([`record::Scorer`]), deg: the figure no
    /// controller setting (prefilter, envelope) can improve by asking for less.
    pub rms_ref_deg: Channels,
    /// Max |x1 − yc|, deg.
    pub max_abs_deg: Channels,
    /// Fraction of steps with a surface command clamped by the controller or a true surface at
    /// the plant's position or rate limit.
    pub saturation_fraction: f64,
    /// RMS(Δ̂1 − Δ1)/RMS(Δ1) over t ≥ 5 s, channels pooled.
    pub delta1_nrmse: f64,
    /// The same per channel.
    pub delta1_nrmse_channels: Channels,
    /// The flight departed: it left the envelope (|α| > 45°, |β| > 30°, V < 60 m/s, h < 0, or
    /// non-finite; the flight is stopped there), or its error against the fixed reference stayed
    /// beyond [`DEPARTURE_ERROR_DEG`] on a channel for [`DEPARTURE_HOLD_S`] without a break.
    pub diverged: bool,
}

/// Error bounds [α, β, μ] against the fixed reference beyond which a sustained error is a
/// departure, deg.
pub const DEPARTURE_ERROR_DEG: [f64; 3] = [5.0, 5.0, 45.0];
/// How long an error must stay beyond [`DEPARTURE_ERROR_DEG`] to count as a departure, s.
pub const DEPARTURE_HOLD_S: f64 = 1.0;

/// A run's metrics and time series.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Figures.
    pub metrics: Metrics,
    /// Time series.
    pub trace: Trace,
    /// Control steps flown.
    pub steps: u64,
}

/// A simulator observation as the controller's measurement, directly (no wire encoding): for
/// tuning tools that fly the plant without the vehicle core.
pub fn measure(o: &Observation) -> Measurement {
    Measurement {
        vt_mps: o.air.vt_mps,
        alpha_rad: o.air.alpha_rad,
        beta_rad: o.air.beta_rad,
        phi_rad: o.air.phi_rad,
        theta_rad: o.air.theta_rad,
        omega_b_radps: o.body.omega_b_radps,
        alt_m: o.air.alt_m,
    }
}

/// True when the aircraft has left the envelope a run is scored in (or its state is not finite).
pub fn out_of_envelope(o: &Observation) -> bool {
    let a = &o.air;
    let finite = [a.vt_mps, a.alpha_rad, a.beta_rad, a.phi_rad, a.theta_rad, a.alt_m].iter().all(|v| v.is_finite())
        && o.body.omega_b_radps.iter().all(|v| v.is_finite());
    !finite || record::outside_envelope(a.alpha_rad, a.beta_rad, a.vt_mps) || a.alt_m < 0.0
}

/// Flies `scenario` on `airframe` with the controller `opts` selects.
///
/// The controller sits in the daemon's [`VehicleCore`](crate::daemon::vehicle::VehicleCore) and sees exactly what it would see over
/// UDP: each frame's state goes through HIL_STATE_QUATERNION's integer units, its answer through
/// HIL_ACTUATOR_CONTROLS' normalised floats, and the truth through CFBS_SIM_TRUTH — only the
/// sockets are missing. A lockstep flight of the daemon therefore gives the same figures.
pub fn run(scenario: &Scenario, airframe: &Airframe, opts: &RunOptions) -> Result<RunResult, RunError> {
    let (mut sim, trim_point) = plant_for(scenario, airframe)?;
    let mut core = core_for(scenario, airframe, opts, trim_point)?;
    let origin = GeoOrigin::default();
    let limits = core.flier().surface_limit();
    let dt = scenario.plant.sample_time_s;
    let steps = (scenario.duration_s / dt).round() as u64;
    let mut trace = Trace {
        name: match opts.baseline {
            Baseline::None => scenario.name.clone(),
            b => format!("{} ({})", scenario.name, b.name()),
        },
        surface_limit: limits,
        rows: Vec::with_capacity(steps as usize),
    };
    let mut seen = sim.observe();
    let mut diverged = false;
    let mut flown = 0;
    let mut scorer = record::Scorer::for_plant(&scenario.plant);
    for _ in 0..steps {
        let now = sim.truth();
        let t_usec = sim_time_usec(now.t_s);
        let truth = sim_truth(&now, t_usec, &seen, sim_time_usec(seen.t_s), true);
        if record::diverged(&truth) {
            diverged = true;
            break;
        }
        let sp = setpoint_at(scenario, t_usec);
        core.set_setpoint(sp);
        let state = hil_state_quaternion(&seen, t_usec, &origin);
        // Time only moves forward here: every state is answered.
        let (answer, _) = core.on_state(&state, true);
        let mut row = record::row(&truth, &core);
        scorer.score(&mut row, [sp.alpha_rad, sp.beta_rad, sp.mu_rad]);
        trace.rows.push(row);
        let command = match answer {
            Some(a) => {
                let (surfaces, throttle) =
                    surfaces_from_actuator_controls(&a, SURFACE_SCALE_RAD).map_err(RunError::Wire)?;
                Command { throttle, surfaces }
            }
            None => sim.command(),
        };
        seen = sim.step(&command);
        flown += 1;
    }
    let metrics = metrics(&trace, diverged);
    Ok(RunResult { metrics, trace, steps: flown })
}

/// The figures of a recorded run; `stopped` = the flight was stopped outside the envelope.
pub fn metrics(trace: &Trace, stopped: bool) -> Metrics {
    let n = trace.rows.len().max(1) as f64;
    let mut sq = [0.0; 3];
    let mut sq_ref = [0.0; 3];
    let mut max = [0.0f64; 3];
    let mut sat = 0usize;
    let (mut d_err, mut d_ref, mut m) = ([0.0; 3], [0.0; 3], 0usize);
    // since when each channel's error against the reference has been beyond its bound
    let mut beyond_since: [Option<f64>; 3] = [None; 3];
    let mut departed = stopped;
    for r in &trace.rows {
        for i in 0..3 {
            let mut e = r.x1[i] - r.yc[i];
            let mut e_ref = r.x1[i] - r.y_ref[i];
            if i == 2 {
                e = wrap_pi(e);
                e_ref = wrap_pi(e_ref);
            }
            sq[i] += e * e;
            sq_ref[i] += e_ref * e_ref;
            max[i] = max[i].max(e.abs());
            if e_ref.abs() > DEPARTURE_ERROR_DEG[i].to_radians() {
                let since = *beyond_since[i].get_or_insert(r.t_s);
                departed |= r.t_s - since >= DEPARTURE_HOLD_S;
            } else {
                beyond_since[i] = None;
            }
        }
        sat += usize::from(r.saturated || r.surface_limited);
        if r.t_s >= 5.0 {
            m += 1;
            for i in 0..3 {
                d_err[i] += (r.delta1_hat[i] - r.delta1[i]).powi(2);
                d_ref[i] += r.delta1[i].powi(2);
            }
        }
    }
    let rms = sq.map(|s| (s / n).sqrt().to_degrees());
    let nrmse = |e: f64, r: f64| if m == 0 || r == 0.0 { f64::NAN } else { (e / r).sqrt() };
    Metrics {
        rms_deg: Channels::from(rms),
        rms_ref_deg: Channels::from(sq_ref.map(|s| (s / n).sqrt().to_degrees())),
        max_abs_deg: Channels::from(max.map(f64::to_degrees)),
        saturation_fraction: sat as f64 / n,
        delta1_nrmse: nrmse(d_err.iter().sum(), d_ref.iter().sum()),
        delta1_nrmse_channels: Channels::from([0, 1, 2].map(|i| nrmse(d_err[i], d_ref[i]))),
        diverged: departed,
    }
}
