//! The deterministic in-process runner: a scenario flown by a controller on the
//! `sim-bridge` simulator, no sockets, with its metrics.
//!
//! Per frame k (sim time t_k), in this order, exactly as `sim-bridge run` and the daemon do it
//! over UDP:
//! 1. the truth now and the delayed observation the simulator returned last become
//!    CFBS_SIM_TRUTH and HIL_STATE_QUATERNION (stamped t_k);
//! 2. the daemon's [`VehicleCore`] answers the state with the scenario's setpoint at t_k
//!    (dt from the time stamps) — HIL_ACTUATOR_CONTROLS;
//! 3. a trace row is recorded from the truth and the core ([`record::row`]);
//! 4. the answer, decoded as the simulator decodes it, flies the next frame.
//!
//! Errors are measured between the true [α, β, μ] and the prefiltered command yc at
//! the same instant; Δ1 = ẋ1 − (f1 + g1·x2) is the simulator's true ẋ1 against the
//! controller's nominal model at the state the controller saw.

use sim_bridge::airframe::Airframe;
use sim_bridge::sim::{Command, Observation, Simulator};
use sim_bridge::wire::{
    hil_state_quaternion, sim_time_usec, sim_truth, surfaces_from_actuator_controls, GeoOrigin, WireError,
};

use super::record;
use super::trace::Trace;
use crate::control::aircraft::{AircraftController, AircraftSettings, Measurement, Setpoint, TrimPoint};
use crate::control::pid::{PidController, PidSettings};
use crate::control::{wrap_pi, ConfigError};
use crate::daemon::vehicle::{CoreConfig, Flier, VehicleCore};
use sim_bridge::scenario::{PlantError, Scenario};

/// Which controller flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Baseline {
    /// The controller under test, as configured.
    None,
    /// The same, adaptation off (no network).
    NoNn,
    /// The same gains on the exact model (aero scale 1), no network.
    ExactModel,
    /// The PX4-style PID cascade.
    Pid,
    /// The same CFBS with integral action on z1 instead of the networks (and θ̂ off).
    NoNnIntegral,
    /// Incremental NDI on the rates with the same outer loop (networks and θ̂ off).
    Indi,
}

/// Bandwidth of the `indi` baseline's gyro and surface low-pass, rad/s.
pub const INDI_FILTER_RADPS: f64 = 40.0;

/// Integral gains [α, β, μ] of the `no-nn-integral` baseline, 1/s²: k1²/4 per channel at the
/// defaults' k1 (a critically damped PI outer loop).
pub fn integral_gains(k1: [f64; 3]) -> [f64; 3] {
    k1.map(|k| k * k / 4.0)
}

impl Baseline {
    /// Every baseline, in report order.
    pub const ALL: [Baseline; 5] =
        [Baseline::NoNn, Baseline::NoNnIntegral, Baseline::ExactModel, Baseline::Pid, Baseline::Indi];

    /// The controller under test and every baseline, in report order.
    pub const EVERY: [Baseline; 6] =
        [Baseline::None, Baseline::NoNn, Baseline::NoNnIntegral, Baseline::ExactModel, Baseline::Pid, Baseline::Indi];

    /// The name used in reports and on the command line (`none` for the controller under test).
    pub fn name(&self) -> &'static str {
        match self {
            Baseline::None => "none",
            Baseline::NoNn => "no-nn",
            Baseline::ExactModel => "exact-model",
            Baseline::Pid => "pid",
            Baseline::NoNnIntegral => "no-nn-integral",
            Baseline::Indi => "indi",
        }
    }

    /// The name in campaign files and summaries: `cfbs` for the controller under test, else
    /// [`Baseline::name`].
    pub fn label(&self) -> &'static str {
        match self {
            Baseline::None => "cfbs",
            b => b.name(),
        }
    }

    /// The baseline a campaign label names (`cfbs` = the controller under test).
    pub fn from_name(name: &str) -> Option<Baseline> {
        Baseline::EVERY.into_iter().find(|b| b.label() == name)
    }
}

/// Settings of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// The CFBS settings (the scenario's plant overrides `aero_scale`).
    pub settings: AircraftSettings,
    /// The PID baseline's settings.
    pub pid: PidSettings,
    /// Which controller flies.
    pub baseline: Baseline,
}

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

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The plant (trim, simulator settings) could not be built.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// The controller's answer did not decode (it is never non-finite; a bug if seen).
    #[error("controller answer: {0}")]
    Wire(WireError),
    /// A controller setting was refused.
    #[error("controller settings: {0}")]
    Controller(#[from] ConfigError),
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

/// The simulator and trim for a scenario's plant and initial condition.
pub fn plant_for(scenario: &Scenario, airframe: &Airframe) -> Result<(Simulator, TrimPoint), RunError> {
    let (sim, cmd) = scenario.plant_sim(airframe)?;
    Ok((sim, TrimPoint { surfaces: cmd.surfaces, throttle: cmd.throttle }))
}

/// True when the aircraft has left the envelope a run is scored in (or its state is not finite).
pub fn out_of_envelope(o: &Observation) -> bool {
    let a = &o.air;
    let finite = [a.vt_mps, a.alpha_rad, a.beta_rad, a.phi_rad, a.theta_rad, a.alt_m].iter().all(|v| v.is_finite())
        && o.body.omega_b_radps.iter().all(|v| v.is_finite());
    !finite || record::outside_envelope(a.alpha_rad, a.beta_rad, a.vt_mps) || a.alt_m < 0.0
}

/// The controller `opts` selects for `scenario`, in a vehicle core ready for its first state.
pub fn core_for(
    scenario: &Scenario,
    airframe: &Airframe,
    opts: &RunOptions,
    trim_point: TrimPoint,
) -> Result<VehicleCore, RunError> {
    let mut settings = opts.settings;
    let plant = &scenario.plant;
    settings.aero_scale = plant.controller_aero_scale;
    if let Some(xcg) = plant.controller_xcg {
        settings.xcg = xcg;
    }
    // the nominal model's per-group errors (the overall scale travels in the settings)
    let mut nominal = airframe.clone().with_aero_scales(plant.controller_aero());
    let flier = match opts.baseline {
        Baseline::Pid => Flier::Pid(Box::new(PidController::new(opts.pid.sharing(&settings), trim_point)?)),
        b => {
            if b == Baseline::NoNnIntegral {
                // NN1 as a pure integrator: ζ ≡ 1 (a huge width), no leak, e = z, so
                // Ŵ1ᵀζ1 = Σ Ŵ = ki ∫ z1 per channel; NN2 and θ̂ off
                settings.rbf_width = 1e6;
                settings.xi1 = [1.0 / crate::control::aircraft::NODES as f64; crate::control::aircraft::NODES];
                settings.nn1_channel_gain = integral_gains(settings.k1);
                settings.nn1_channel_sigma = [1.0; 3];
                settings.sigma1 = 0.0;
                settings.nn2_channel_gain = [0.0; 3];
                settings.update_law = crate::control::UpdateLaw::Compensated;
                settings.nn_input = crate::control::aircraft::NnInput::TrackingError;
                settings.effectiveness_gain = 0.0;
            }
            if b == Baseline::Indi {
                settings.inner_loop = crate::control::aircraft::InnerLoop::Indi {
                    filter_radps: INDI_FILTER_RADPS,
                    actuator_radps: sim_bridge::sim::ActuatorConfig::default().lag_bandwidth_radps.unwrap_or(20.2),
                };
                settings.saturation_compensation = false;
                settings.effectiveness_gain = 0.0;
            }
            if b == Baseline::ExactModel {
                settings.aero_scale = 1.0;
                settings.xcg = sim_bridge::sim::SimConfig::default().xcg_chord;
                nominal = airframe.clone();
            }
            Flier::Cfbs(Box::new(AircraftController::new(settings, &nominal, trim_point)?))
        }
    };
    let config = CoreConfig { nominal_dt_s: scenario.plant.sample_time_s, ..CoreConfig::default() };
    let mut core = VehicleCore::new(flier, trim_point, setpoint_at(scenario, 0), config);
    if matches!(opts.baseline, Baseline::NoNn | Baseline::ExactModel | Baseline::Indi) {
        core.set_adaptation_frozen(true);
    }
    Ok(core)
}

/// The scenario's setpoint at sim time `time_usec`.
pub fn setpoint_at(scenario: &Scenario, time_usec: u64) -> Setpoint {
    let sp = scenario.setpoint_at(time_usec as f64 / 1e6);
    Setpoint { alpha_rad: sp.alpha_rad, beta_rad: sp.beta_rad, mu_rad: sp.mu_rad, airspeed_mps: sp.airspeed_mps }
}

/// Flies `scenario` on `airframe` with the controller `opts` selects.
///
/// The controller sits in the daemon's [`VehicleCore`] and sees exactly what it would see over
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
        let now = sim.observe();
        let t_usec = sim_time_usec(now.t_s);
        let truth = sim_truth(&now, t_usec, &seen, sim_time_usec(seen.t_s), true);
        if record::diverged(&truth) {
            diverged = true;
            break;
        }
        let sp = setpoint_at(scenario, t_usec);
        core.set_setpoint(sp);
        let state = hil_state_quaternion(&seen, t_usec, &origin);
        let (answer, _) = core.on_state(&state, true);
        let mut row = record::row(&truth, &core);
        scorer.score(&mut row, [sp.alpha_rad, sp.beta_rad, sp.mu_rad]);
        trace.rows.push(row);
        let (surfaces, throttle) = surfaces_from_actuator_controls(&answer, limits).map_err(RunError::Wire)?;
        seen = sim.step(&Command { throttle, surfaces });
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
