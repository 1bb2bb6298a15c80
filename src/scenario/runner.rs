//! The deterministic in-process runner: a scenario flown by a controller on the
//! `sim-bridge` simulator, no sockets, with its metrics.
//!
//! Per control step k (t = k·Ts), in this order:
//! 1. the truth now (`Simulator::observe`) is recorded for the metrics;
//! 2. the controller gets the delayed observation the simulator returned last
//!    (through [`measure`], the one place a simulator observation becomes a
//!    measurement), the scenario's setpoint at t and dt = Ts;
//! 3. its surfaces and throttle fly the next frame.
//!
//! Errors are measured between the true [α, β, μ] and the prefiltered command yc at
//! the same instant; Δ1 = ẋ1 − (f1 + g1·x2) is the simulator's true ẋ1 against the
//! controller's nominal model at the state the controller saw.

use nalgebra::Vector3;
use sim_bridge::airframe::{Airframe, Surfaces};
use sim_bridge::sim::{Command, DisturbanceConfig, Observation, SimConfig, SimConfigError, Simulator};
use sim_bridge::trim::{trim, Manoeuvre, TrimError, TrimRequest};

use super::file::Scenario;
use super::trace::{Trace, TraceRow};
use crate::control::aircraft::{
    AircraftController, AircraftOutput, AircraftSettings, Measurement, Setpoint, TrimPoint,
};
use crate::control::pid::{PidController, PidSettings};
use crate::control::{wrap_pi, ConfigError, Prefilter};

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
}

impl Baseline {
    /// Every baseline, in report order.
    pub const ALL: [Baseline; 3] = [Baseline::NoNn, Baseline::ExactModel, Baseline::Pid];

    /// The name used in reports and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Baseline::None => "none",
            Baseline::NoNn => "no-nn",
            Baseline::ExactModel => "exact-model",
            Baseline::Pid => "pid",
        }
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
    /// Max |x1 − yc|, deg.
    pub max_abs_deg: Channels,
    /// Fraction of steps with any surface command at its limit.
    pub saturation_fraction: f64,
    /// RMS(Δ̂1 − Δ1)/RMS(Δ1) over t ≥ 5 s, channels pooled.
    pub delta1_nrmse: f64,
    /// The same per channel.
    pub delta1_nrmse_channels: Channels,
    /// The flight left the envelope (or went non-finite) and was stopped.
    pub diverged: bool,
}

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
    /// The initial trim failed.
    #[error("initial condition: {0}")]
    Trim(#[from] TrimError),
    /// A simulator setting was refused.
    #[error(transparent)]
    Sim(#[from] SimConfigError),
    /// A controller setting was refused.
    #[error("controller settings: {0}")]
    Controller(#[from] ConfigError),
}

/// A simulator observation as the controller's measurement.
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

enum Flier {
    Cfbs(Box<AircraftController>),
    Pid(Box<PidController>),
}

impl Flier {
    fn update(&mut self, m: &Measurement, sp: &Setpoint, dt: f64) -> AircraftOutput {
        match self {
            Flier::Cfbs(c) => c.update(m, sp, dt),
            Flier::Pid(c) => c.update(m, sp, dt),
        }
    }
}

/// The simulator and trim for a scenario's plant and initial condition.
pub fn plant_for(scenario: &Scenario, airframe: &Airframe) -> Result<(Simulator, TrimPoint), RunError> {
    let ic = &scenario.initial;
    let t = trim(
        airframe,
        &TrimRequest {
            speed_mps: ic.speed_mps,
            altitude_m: ic.altitude_m,
            xcg_chord: 0.35,
            manoeuvre: Manoeuvre::Level,
        },
    )?;
    let mut book = t.book_state();
    book.alpha_rad = ic.alpha_rad;
    book.beta_rad = ic.beta_rad;
    book.theta_rad = ic.alpha_rad;
    book.phi_rad = 0.0;
    book.p_radps = ic.omega_b_radps[0];
    book.q_radps = ic.omega_b_radps[1];
    book.r_radps = ic.omega_b_radps[2];
    let p = &scenario.plant;
    let mut config = SimConfig {
        frame_s: p.sample_time_s,
        state_delay_s: p.state_delay_s,
        disturbance: DisturbanceConfig { enabled: p.disturbance, ..DisturbanceConfig::default() },
        ..SimConfig::default()
    };
    if !p.actuator_lag {
        config.actuators.lag_bandwidth_radps = None;
    }
    let cmd = t.command();
    let sim = Simulator::new(airframe.clone(), config, book.to_body(), cmd)?;
    Ok((sim, TrimPoint { surfaces: cmd.surfaces, throttle: cmd.throttle }))
}

fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

/// True when the aircraft has left the envelope a run is scored in (or its state is not finite).
pub fn out_of_envelope(o: &Observation) -> bool {
    let a = &o.air;
    let finite = [a.vt_mps, a.alpha_rad, a.beta_rad, a.phi_rad, a.theta_rad, a.alt_m].iter().all(|v| v.is_finite())
        && o.body.omega_b_radps.iter().all(|v| v.is_finite());
    !finite
        || a.alpha_rad.abs() > 45f64.to_radians()
        || a.beta_rad.abs() > 30f64.to_radians()
        || a.vt_mps < 60.0
        || a.alt_m < 0.0
}

/// Flies `scenario` on `airframe` with the controller `opts` selects.
pub fn run(scenario: &Scenario, airframe: &Airframe, opts: &RunOptions) -> Result<RunResult, RunError> {
    let (mut sim, trim_point) = plant_for(scenario, airframe)?;
    let mut settings = opts.settings;
    settings.aero_scale = scenario.plant.controller_aero_scale;
    let mut flier = match opts.baseline {
        Baseline::Pid => Flier::Pid(Box::new(PidController::new(opts.pid, trim_point)?)),
        b => {
            if b == Baseline::ExactModel {
                settings.aero_scale = 1.0;
            }
            let mut c = AircraftController::new(settings, airframe, trim_point)?;
            if b != Baseline::None {
                c.set_adaptation_frozen(true);
            }
            Flier::Cfbs(Box::new(c))
        }
    };
    let dt = scenario.plant.sample_time_s;
    let steps = (scenario.duration_s / dt).round() as u64;
    let mut trace = Trace {
        name: match opts.baseline {
            Baseline::None => scenario.name.clone(),
            b => format!("{} ({})", scenario.name, b.name()),
        },
        surface_limit: settings.surface_limit,
        rows: Vec::with_capacity(steps as usize),
    };
    let mut seen = sim.observe();
    let mut pid_yc = Prefilter::new(opts.pid.prefilter, Vector3::repeat(opts.pid.prefilter_tau))?;
    pid_yc.reset(&Vector3::new(seen.wind.alpha_rad, seen.wind.beta_rad, seen.wind.mu_rad));
    let mut u_prev = trim_point.surfaces.to_vector();
    let mut diverged = false;
    let mut flown = 0;
    for k in 0..steps {
        let t = k as f64 * dt;
        let truth = sim.observe();
        if out_of_envelope(&truth) {
            diverged = true;
            break;
        }
        let sp = scenario.setpoint_at(t);
        let sp = Setpoint {
            alpha_rad: sp.alpha_rad,
            beta_rad: sp.beta_rad,
            mu_rad: sp.mu_rad,
            airspeed_mps: sp.airspeed_mps,
        };
        let out = flier.update(&measure(&seen), &sp, dt);
        let mut row = TraceRow {
            t_s: t,
            x1: [truth.wind.alpha_rad, truth.wind.beta_rad, truth.wind.mu_rad],
            x2: arr(&truth.body.omega_b_radps),
            surfaces_cmd: arr(&out.surfaces.to_vector()),
            surfaces: arr(&truth.surfaces.to_vector()),
            throttle: out.throttle,
            airspeed_mps: truth.air.vt_mps,
            saturated: out.saturated.iter().any(|s| *s),
            ..TraceRow::default()
        };
        match &flier {
            Flier::Cfbs(c) => {
                let st = c.status();
                row.command = arr(&st.command);
                row.yc = arr(&st.yc);
                row.x2c = arr(&st.core.xc[1]);
                row.x1_tilde = arr(&st.core.x_tilde[0]);
                row.delta1_hat = arr(&st.core.delta_hat[0]);
                row.delta2_hat = arr(&st.core.delta_hat[1]);
                if let Some(m) = &st.model {
                    let x2 = seen.body.omega_b_radps;
                    row.delta1 = arr(&(seen.x1_dot - (m.f1 + m.g1 * x2)));
                    row.delta2 = arr(&(seen.x2_dot - (m.f2 + m.g2 * u_prev)));
                }
            }
            Flier::Pid(_) => {
                // The PID prefilters its command with the same filter; replicate it here.
                let mut r = Vector3::new(sp.alpha_rad, sp.beta_rad, sp.mu_rad);
                r[2] = pid_yc.yc()[2] + wrap_pi(r[2] - pid_yc.yc()[2]);
                let yc = if k == 0 { *pid_yc.yc() } else { pid_yc.step(&r, dt).0 };
                row.command = [sp.alpha_rad, sp.beta_rad, sp.mu_rad];
                row.yc = arr(&yc);
                let mut e = Vector3::from(row.x1) - yc;
                e[2] = wrap_pi(e[2]);
                row.x1_tilde = arr(&e);
            }
        }
        trace.rows.push(row);
        u_prev = out.surfaces.to_vector();
        seen = sim.step(&Command { throttle: out.throttle, surfaces: Surfaces::from_vector(&u_prev) });
        flown += 1;
    }
    let mut metrics = metrics(&trace);
    metrics.diverged = diverged;
    Ok(RunResult { metrics, trace, steps: flown })
}

/// The figures of a recorded run (`diverged` is left false).
pub fn metrics(trace: &Trace) -> Metrics {
    let n = trace.rows.len().max(1) as f64;
    let mut sq = [0.0; 3];
    let mut max = [0.0f64; 3];
    let mut sat = 0usize;
    let (mut d_err, mut d_ref, mut m) = ([0.0; 3], [0.0; 3], 0usize);
    for r in &trace.rows {
        for i in 0..3 {
            let mut e = r.x1[i] - r.yc[i];
            if i == 2 {
                e = wrap_pi(e);
            }
            sq[i] += e * e;
            max[i] = max[i].max(e.abs());
        }
        sat += usize::from(r.saturated);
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
        max_abs_deg: Channels::from(max.map(f64::to_degrees)),
        saturation_fraction: sat as f64 / n,
        delta1_nrmse: nrmse(d_err.iter().sum(), d_ref.iter().sum()),
        delta1_nrmse_channels: Channels::from([0, 1, 2].map(|i| nrmse(d_err[i], d_ref[i]))),
        diverged: false,
    }
}
