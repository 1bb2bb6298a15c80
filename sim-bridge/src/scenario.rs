//! Scenario files (`params/scenarios/*.toml`): a setpoint program and the plant it
//! is flown on.
//!
//! ```toml
//! name = "paper"
//! duration_s = 20.0
//! [plant]                       # all optional, paper defaults shown
//! controller_aero_scale = 2.0
//! disturbance = true            # sin(pi t)*[0.05,0.01,0.05] on x1 and x2
//! actuator_lag = true           # first-order, 20.2 rad/s
//! state_delay_s = 0.005
//! sample_time_s = 0.005
//! [initial]                     # optional, the paper's Table 1 shown
//! speed_mps = 238.9
//! altitude_m = 3048.0
//! alpha_deg = 0.5
//! beta_deg = 0.2
//! p_degps = 0.08
//! q_degps = 0.0
//! r_degps = -0.07
//! [[command]]                   # from time t, set the listed channels
//! t = 0.0
//! alpha_deg = 0.5
//! ```
//! Channels: `alpha_deg, beta_deg, mu_deg, airspeed_mps`; unlisted channels keep their
//! value (the first command's unlisted channels start at the initial condition).
//! Unknown keys, non-increasing times and non-finite values are refused with file and line.

use std::path::Path;

use nalgebra::Vector3;

use crate::airframe::{AeroScale, Airframe, Surfaces};
use crate::sim::{Command, DisturbanceConfig, SensorNoise, SimConfig, SimConfigError, Simulator};
use crate::trim::{trim, Manoeuvre, TrimError, TrimRequest};

use serde::Deserialize;
use toml::Spanned;

/// Why a scenario file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{path}: cannot read scenario: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// The content is invalid.
    #[error("{path}:{line}: {reason}")]
    Invalid {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// Why.
        reason: String,
    },
}

impl ScenarioError {
    /// The line of an `Invalid` error.
    pub fn line(&self) -> Option<usize> {
        match self {
            ScenarioError::Invalid { line, .. } => Some(*line),
            ScenarioError::Io { .. } => None,
        }
    }
}

/// The plant a scenario is flown on: the true aircraft's settings and the controller's model
/// error. Every field has a key of the same name in the file's `[plant]` table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    /// Aerodynamic scale of the controller's nominal model, every coefficient (2 = 100 % error).
    pub controller_aero_scale: f64,
    /// The nominal model's force coefficients (non-control parts), on top of the overall scale.
    pub controller_force_scale: f64,
    /// The nominal model's moment coefficients (non-control parts), on top of the overall scale.
    pub controller_moment_scale: f64,
    /// The nominal model's control derivatives, on top of the overall scale.
    pub controller_control_scale: f64,
    /// The c.g. the nominal model assumes, fraction of chord (`None`: the controller's own
    /// setting, `CFBS_XCG`; the true aircraft flies at 0.35).
    pub controller_xcg: Option<f64>,
    /// The true surfaces' effectiveness, all three (1 = as filed).
    pub surface_effectiveness: f64,
    /// Per-surface effectiveness [aileron, elevator, rudder], times `surface_effectiveness`.
    pub effectiveness: [f64; 3],
    /// The paper's disturbance on x1 and x2.
    pub disturbance: bool,
    /// Scale on the disturbance amplitudes (1 = the paper's [0.05, 0.01, 0.05]).
    pub disturbance_scale: f64,
    /// The disturbance's angular frequency, rad/s (the paper: π).
    pub disturbance_frequency_radps: f64,
    /// The disturbance's phase, rad.
    pub disturbance_phase_rad: f64,
    /// First-order actuator lag.
    pub actuator_lag: bool,
    /// Its bandwidth, rad/s (the F-16's 20.2).
    pub actuator_bandwidth_radps: f64,
    /// Surface rate limit, rad/s (60°/s).
    pub actuator_rate_limit_radps: f64,
    /// State output delay, s.
    pub state_delay_s: f64,
    /// Controller sample time (= simulator frame), s.
    pub sample_time_s: f64,
    /// White noise 1σ on the measured α, β, φ, θ, rad.
    pub noise_angle_rad: f64,
    /// White noise 1σ on the measured body rates, rad/s.
    pub noise_rate_radps: f64,
    /// The noise generator's seed.
    pub noise_seed: u64,
}

impl Default for Plant {
    fn default() -> Self {
        Plant {
            controller_aero_scale: 2.0,
            controller_force_scale: 1.0,
            controller_moment_scale: 1.0,
            controller_control_scale: 1.0,
            controller_xcg: None,
            surface_effectiveness: 1.0,
            effectiveness: [1.0; 3],
            disturbance: true,
            disturbance_scale: 1.0,
            disturbance_frequency_radps: std::f64::consts::PI,
            disturbance_phase_rad: 0.0,
            actuator_lag: true,
            actuator_bandwidth_radps: 20.2,
            actuator_rate_limit_radps: 60f64.to_radians(),
            state_delay_s: 0.005,
            sample_time_s: 0.005,
            noise_angle_rad: 0.0,
            noise_rate_radps: 0.0,
            noise_seed: 0,
        }
    }
}

impl Plant {
    /// The controller's nominal-model scales.
    pub fn controller_aero(&self) -> AeroScale {
        AeroScale {
            overall: self.controller_aero_scale,
            force: self.controller_force_scale,
            moment: self.controller_moment_scale,
            control: self.controller_control_scale,
        }
    }

    /// The simulator settings for this plant.
    pub fn sim_config(&self) -> SimConfig {
        let d = DisturbanceConfig::default();
        let mut config = SimConfig {
            frame_s: self.sample_time_s,
            state_delay_s: self.state_delay_s,
            disturbance: DisturbanceConfig {
                enabled: self.disturbance,
                x1_amplitude: d.x1_amplitude * self.disturbance_scale,
                x2_amplitude: d.x2_amplitude * self.disturbance_scale,
                frequency_radps: self.disturbance_frequency_radps,
                phase_rad: self.disturbance_phase_rad,
            },
            noise: SensorNoise {
                angle_rad: self.noise_angle_rad,
                rate_radps: self.noise_rate_radps,
                seed: self.noise_seed,
            },
            ..SimConfig::default()
        };
        let a = &mut config.actuators;
        a.lag_bandwidth_radps = self.actuator_lag.then_some(self.actuator_bandwidth_radps);
        a.rate_limit_radps = Vector3::repeat(self.actuator_rate_limit_radps);
        a.effectiveness = Vector3::from(self.effectiveness) * self.surface_effectiveness;
        config
    }
}

/// The initial condition: a level trim at speed and altitude, then α, β and the body
/// rates set as given (θ = α, φ = 0, the trim's surfaces and throttle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Initial {
    /// True airspeed, m/s.
    pub speed_mps: f64,
    /// Altitude, m.
    pub altitude_m: f64,
    /// α, rad.
    pub alpha_rad: f64,
    /// β, rad.
    pub beta_rad: f64,
    /// Body rates, rad/s.
    pub omega_b_radps: [f64; 3],
    /// Scale on the file's speeds: `speed_mps` above is already scaled, and every airspeed
    /// command of the program is multiplied by it (1 = as written).
    pub speed_scale: f64,
}

impl Default for Initial {
    /// The paper's Table 1.
    fn default() -> Self {
        Initial {
            speed_mps: 238.9,
            altitude_m: 3048.0,
            alpha_rad: 0.5f64.to_radians(),
            beta_rad: 0.2f64.to_radians(),
            omega_b_radps: [0.08f64.to_radians(), 0.0, -0.07f64.to_radians()],
            speed_scale: 1.0,
        }
    }
}

/// A command from time `t_s` on, in SI (rad, m/s); `None` keeps the previous value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandStep {
    /// From this time, s.
    pub t_s: f64,
    /// α, rad.
    pub alpha_rad: Option<f64>,
    /// β, rad.
    pub beta_rad: Option<f64>,
    /// μ, rad.
    pub mu_rad: Option<f64>,
    /// Airspeed, m/s.
    pub airspeed_mps: Option<f64>,
}

/// A scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Duration, s.
    pub duration_s: f64,
    /// The plant.
    pub plant: Plant,
    /// The initial condition.
    pub initial: Initial,
    /// The setpoint program, times strictly increasing.
    pub commands: Vec<CommandStep>,
    /// Scale on the program's amplitudes: α and airspeed about the initial condition, β and μ
    /// about zero (1 = as written).
    pub command_scale: f64,
}

/// The setpoint at one time: [α, β, μ] in rad and airspeed in m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScenarioSetpoint {
    /// α, rad.
    pub alpha_rad: f64,
    /// β, rad.
    pub beta_rad: f64,
    /// μ, rad.
    pub mu_rad: f64,
    /// Airspeed, m/s.
    pub airspeed_mps: f64,
}

type Sf = Spanned<f64>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Root {
    name: String,
    duration_s: Sf,
    #[serde(default)]
    plant: Option<PlantFile>,
    #[serde(default)]
    initial: Option<InitialFile>,
    command_scale: Option<Sf>,
    command: Spanned<Vec<Spanned<CommandFile>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlantFile {
    controller_aero_scale: Option<Sf>,
    controller_force_scale: Option<Sf>,
    controller_moment_scale: Option<Sf>,
    controller_control_scale: Option<Sf>,
    controller_xcg: Option<Sf>,
    surface_effectiveness: Option<Sf>,
    aileron_effectiveness: Option<Sf>,
    elevator_effectiveness: Option<Sf>,
    rudder_effectiveness: Option<Sf>,
    disturbance: Option<bool>,
    disturbance_scale: Option<Sf>,
    disturbance_frequency_radps: Option<Sf>,
    disturbance_phase_rad: Option<Sf>,
    actuator_lag: Option<bool>,
    actuator_bandwidth_radps: Option<Sf>,
    actuator_rate_limit_degps: Option<Sf>,
    state_delay_s: Option<Sf>,
    sample_time_s: Option<Sf>,
    noise_angle_deg: Option<Sf>,
    noise_rate_degps: Option<Sf>,
    noise_seed: Option<Spanned<i64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InitialFile {
    speed_mps: Option<Sf>,
    speed_scale: Option<Sf>,
    altitude_m: Option<Sf>,
    alpha_deg: Option<Sf>,
    beta_deg: Option<Sf>,
    p_degps: Option<Sf>,
    q_degps: Option<Sf>,
    r_degps: Option<Sf>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CommandFile {
    t: Sf,
    alpha_deg: Option<Sf>,
    beta_deg: Option<Sf>,
    mu_deg: Option<Sf>,
    airspeed_mps: Option<Sf>,
}

struct Ctx<'a> {
    path: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    fn line(&self, offset: usize) -> usize {
        self.text.as_bytes()[..offset.min(self.text.len())].iter().filter(|&&b| b == b'\n').count() + 1
    }

    fn err<T>(&self, offset: usize, reason: impl Into<String>) -> Result<T, ScenarioError> {
        Err(ScenarioError::Invalid { path: self.path.into(), line: self.line(offset), reason: reason.into() })
    }

    /// A finite value in [lo, hi].
    fn ranged(&self, v: &Sf, what: &str, lo: f64, hi: f64) -> Result<f64, ScenarioError> {
        let x = *v.get_ref();
        if !x.is_finite() {
            return self.err(v.span().start, format!("{what} must be finite, got {x}"));
        }
        if !(lo..=hi).contains(&x) {
            return self.err(v.span().start, format!("{what} = {x} is outside {lo}..{hi}"));
        }
        Ok(x)
    }

    fn opt(&self, v: &Option<Sf>, what: &str, lo: f64, hi: f64, default: f64) -> Result<f64, ScenarioError> {
        v.as_ref().map_or(Ok(default), |v| self.ranged(v, what, lo, hi))
    }
}

/// Why a scenario's plant could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// The initial trim failed.
    #[error("initial condition: {0}")]
    Trim(#[from] TrimError),
    /// A simulator setting was refused.
    #[error(transparent)]
    Sim(#[from] SimConfigError),
}

impl Scenario {
    /// The simulator for this scenario's plant at its initial condition, and the trim command
    /// it starts on (a level trim at the initial speed and altitude, xcg 0.35, then α, β and
    /// the body rates of the initial condition, θ = α, φ = 0).
    pub fn plant_sim(&self, airframe: &Airframe) -> Result<(Simulator, Command), PlantError> {
        let ic = &self.initial;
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
        let config = self.plant.sim_config();
        // the trim deflections on surfaces of this effectiveness
        let mut cmd = t.command();
        let eff = config.actuators.effectiveness;
        cmd.surfaces = Surfaces::from_vector(&cmd.surfaces.to_vector().component_div(&eff));
        let sim = Simulator::new(airframe.clone(), config, book.to_body(), cmd)?;
        Ok((sim, cmd))
    }

    /// Parses and validates scenario text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let ctx = Ctx { path: origin, text };
        let root: Root = toml::from_str(text).map_err(|e| ScenarioError::Invalid {
            path: origin.into(),
            line: e.span().map_or(0, |s| ctx.line(s.start)),
            reason: e.message().to_string(),
        })?;
        let duration_s = ctx.ranged(&root.duration_s, "duration_s", 0.01, 3600.0)?;
        let d = Plant::default();
        let plant = match &root.plant {
            None => d,
            Some(p) => {
                let scale = |v: &Option<Sf>, what: &str, default: f64| ctx.opt(v, what, 0.1, 10.0, default);
                let eff = |v: &Option<Sf>, what: &str| ctx.opt(v, what, 0.1, 2.0, 1.0);
                Plant {
                    controller_aero_scale: scale(
                        &p.controller_aero_scale,
                        "controller_aero_scale",
                        d.controller_aero_scale,
                    )?,
                    controller_force_scale: scale(&p.controller_force_scale, "controller_force_scale", 1.0)?,
                    controller_moment_scale: scale(&p.controller_moment_scale, "controller_moment_scale", 1.0)?,
                    controller_control_scale: scale(&p.controller_control_scale, "controller_control_scale", 1.0)?,
                    controller_xcg: p
                        .controller_xcg
                        .as_ref()
                        .map(|v| ctx.ranged(v, "controller_xcg", 0.1, 0.6))
                        .transpose()?,
                    surface_effectiveness: eff(&p.surface_effectiveness, "surface_effectiveness")?,
                    effectiveness: [
                        eff(&p.aileron_effectiveness, "aileron_effectiveness")?,
                        eff(&p.elevator_effectiveness, "elevator_effectiveness")?,
                        eff(&p.rudder_effectiveness, "rudder_effectiveness")?,
                    ],
                    disturbance: p.disturbance.unwrap_or(d.disturbance),
                    disturbance_scale: ctx.opt(&p.disturbance_scale, "disturbance_scale", 0.0, 10.0, 1.0)?,
                    disturbance_frequency_radps: ctx.opt(
                        &p.disturbance_frequency_radps,
                        "disturbance_frequency_radps",
                        0.0,
                        100.0,
                        d.disturbance_frequency_radps,
                    )?,
                    disturbance_phase_rad: ctx.opt(
                        &p.disturbance_phase_rad,
                        "disturbance_phase_rad",
                        -7.0,
                        7.0,
                        0.0,
                    )?,
                    actuator_lag: p.actuator_lag.unwrap_or(d.actuator_lag),
                    actuator_bandwidth_radps: ctx.opt(
                        &p.actuator_bandwidth_radps,
                        "actuator_bandwidth_radps",
                        1.0,
                        1000.0,
                        d.actuator_bandwidth_radps,
                    )?,
                    actuator_rate_limit_radps: ctx
                        .opt(&p.actuator_rate_limit_degps, "actuator_rate_limit_degps", 5.0, 1000.0, 60.0)?
                        .to_radians(),
                    state_delay_s: ctx.opt(&p.state_delay_s, "state_delay_s", 0.0, 0.5, d.state_delay_s)?,
                    sample_time_s: ctx.opt(&p.sample_time_s, "sample_time_s", 0.001, 0.1, d.sample_time_s)?,
                    noise_angle_rad: ctx.opt(&p.noise_angle_deg, "noise_angle_deg", 0.0, 5.0, 0.0)?.to_radians(),
                    noise_rate_radps: ctx.opt(&p.noise_rate_degps, "noise_rate_degps", 0.0, 50.0, 0.0)?.to_radians(),
                    noise_seed: match &p.noise_seed {
                        None => 0,
                        Some(v) => u64::try_from(*v.get_ref()).or_else(|_| {
                            ctx.err(v.span().start, format!("noise_seed must be >= 0, got {}", v.get_ref()))
                        })?,
                    },
                }
            }
        };
        // frames are whole milliseconds, as `sim-bridge run --rate` and the HIL clock require
        let ms = plant.sample_time_s * 1000.0;
        if (ms - ms.round()).abs() > 1e-9 {
            let at = root.plant.as_ref().and_then(|p| p.sample_time_s.as_ref()).map_or(0, |v| v.span().start);
            return ctx.err(at, "sample_time_s must be a whole number of milliseconds");
        }
        let di = Initial::default();
        let initial = match &root.initial {
            None => di,
            Some(i) => {
                let speed_scale = ctx.opt(&i.speed_scale, "speed_scale", 0.5, 2.0, 1.0)?;
                let speed = ctx.opt(&i.speed_mps, "speed_mps", 60.0, 350.0, di.speed_mps)?;
                if !(60.0..=350.0).contains(&(speed * speed_scale)) {
                    let at = i.speed_scale.as_ref().map_or(0, |v| v.span().start);
                    return ctx.err(at, format!("speed_scale {speed_scale} takes speed_mps {speed} outside 60..350"));
                }
                Initial {
                    speed_mps: speed * speed_scale,
                    altitude_m: ctx.opt(&i.altitude_m, "altitude_m", 0.0, 15_000.0, di.altitude_m)?,
                    alpha_rad: ctx.opt(&i.alpha_deg, "alpha_deg", -10.0, 30.0, di.alpha_rad.to_degrees())?.to_radians(),
                    beta_rad: ctx.opt(&i.beta_deg, "beta_deg", -20.0, 20.0, di.beta_rad.to_degrees())?.to_radians(),
                    omega_b_radps: [
                        ctx.opt(&i.p_degps, "p_degps", -360.0, 360.0, di.omega_b_radps[0].to_degrees())?.to_radians(),
                        ctx.opt(&i.q_degps, "q_degps", -180.0, 180.0, di.omega_b_radps[1].to_degrees())?.to_radians(),
                        ctx.opt(&i.r_degps, "r_degps", -180.0, 180.0, di.omega_b_radps[2].to_degrees())?.to_radians(),
                    ],
                    speed_scale,
                }
            }
        };
        let list = root.command.get_ref();
        if list.is_empty() {
            return ctx.err(root.command.span().start, "a scenario needs at least one [[command]]");
        }
        let mut commands = Vec::with_capacity(list.len());
        let mut last_t = f64::NEG_INFINITY;
        for c in list {
            let at = c.span().start;
            let c = c.get_ref();
            let t = ctx.ranged(&c.t, "t", 0.0, duration_s)?;
            if t <= last_t {
                return ctx.err(c.t.span().start, format!("command times must increase: t = {t} after t = {last_t}"));
            }
            last_t = t;
            let ang = |v: &Option<Sf>, what: &str, lim: f64| -> Result<Option<f64>, ScenarioError> {
                v.as_ref().map(|v| ctx.ranged(v, what, -lim, lim).map(f64::to_radians)).transpose()
            };
            let step = CommandStep {
                t_s: t,
                alpha_rad: ang(&c.alpha_deg, "alpha_deg", 45.0)?,
                beta_rad: ang(&c.beta_deg, "beta_deg", 30.0)?,
                mu_rad: ang(&c.mu_deg, "mu_deg", 180.0)?,
                airspeed_mps: c
                    .airspeed_mps
                    .as_ref()
                    .map(|v| ctx.ranged(v, "airspeed_mps", 60.0, 350.0))
                    .transpose()?,
            };
            if step.alpha_rad.is_none()
                && step.beta_rad.is_none()
                && step.mu_rad.is_none()
                && step.airspeed_mps.is_none()
            {
                return ctx.err(at, "a [[command]] must set at least one channel");
            }
            commands.push(step);
        }
        let command_scale = ctx.opt(&root.command_scale, "command_scale", 0.0, 3.0, 1.0)?;
        Ok(Scenario { name: root.name, duration_s, plant, initial, commands, command_scale })
    }

    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io { path: shown.clone(), source })?;
        Self::parse(&text, &shown)
    }

    /// The setpoint in force at `t_s`, starting from the initial condition (μ = 0,
    /// airspeed = initial speed) before the first command.
    pub fn setpoint_at(&self, t_s: f64) -> ScenarioSetpoint {
        let mut s = ScenarioSetpoint {
            alpha_rad: self.initial.alpha_rad,
            beta_rad: self.initial.beta_rad,
            mu_rad: 0.0,
            airspeed_mps: self.initial.speed_mps,
        };
        for c in self.commands.iter().take_while(|c| c.t_s <= t_s) {
            if let Some(v) = c.alpha_rad {
                s.alpha_rad = v;
            }
            if let Some(v) = c.beta_rad {
                s.beta_rad = v;
            }
            if let Some(v) = c.mu_rad {
                s.mu_rad = v;
            }
            if let Some(v) = c.airspeed_mps {
                s.airspeed_mps = v * self.initial.speed_scale;
            }
        }
        if self.command_scale != 1.0 {
            let (k, ic) = (self.command_scale, &self.initial);
            s.alpha_rad = ic.alpha_rad + k * (s.alpha_rad - ic.alpha_rad);
            s.beta_rad *= k;
            s.mu_rad *= k;
            s.airspeed_mps = ic.speed_mps + k * (s.airspeed_mps - ic.speed_mps);
        }
        s
    }
}
