//! The simulator executive: one frame at a time, in a fixed documented order.
//!
//! Each [`Simulator::step`] takes the command for the coming frame and
//! 1. sanitises it (a non-finite command is refused and the last one held),
//! 2. without actuator lag, moves the surfaces toward the position-limited command at the rate limit,
//! 3. integrates the body, engine and (with lag) actuator states over the frame
//!    in equal steps of the configured integrator no longer than `substep_s` (by default
//!    one RK4 step per 5 ms frame), the disturbance evaluated at every stage time,
//!    renormalising the attitude quaternion after each step,
//! 4. advances the frame counter (time is `frame · frame_s`, never accumulated),
//! 5. records the truth [`Observation`] and returns the one `state_delay_s` old.

use std::collections::VecDeque;

use nalgebra::{SVector, UnitQuaternion, Vector3};

use crate::airframe::wind::Trig;
use crate::airframe::{AirState, Airframe, Surfaces, TableCache, WindAxes};
use crate::dynamics::{self, BodyDerivative, BodyState, BookState, ChannelDisturbance, Physics};

/// Numerical integrator of the continuous states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Classic fourth-order Runge–Kutta.
    #[default]
    Rk4,
    /// Forward Euler (first order; for comparison only).
    Euler,
}

/// Surface actuators: position limit, rate limit and an optional first-order lag,
/// per channel in the order [aileron, elevator, rudder].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorConfig {
    /// Position limit (symmetric), rad.
    pub limit_rad: Vector3<f64>,
    /// Rate limit, rad/s.
    pub rate_limit_radps: Vector3<f64>,
    /// First-order lag bandwidth 1/τ, rad/s; `None` for no lag.
    pub lag_bandwidth_radps: Option<f64>,
    /// Effectiveness of each surface: the aerodynamics see this × the surface's position
    /// (1 = as filed; 0.5 = a surface that does half of what the data says).
    pub effectiveness: Vector3<f64>,
}

impl Default for ActuatorConfig {
    /// The paper's ±25° on all three surfaces, 60°/s, and the F-16's 20.2 rad/s lag.
    fn default() -> Self {
        ActuatorConfig {
            limit_rad: Vector3::repeat(25f64.to_radians()),
            rate_limit_radps: Vector3::repeat(60f64.to_radians()),
            lag_bandwidth_radps: Some(20.2),
            effectiveness: Vector3::repeat(1.0),
        }
    }
}

/// The paper's disturbance: `sin(ω t) · amplitude` on each strict-feedback channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbanceConfig {
    /// Whether it acts.
    pub enabled: bool,
    /// Amplitude on [α̇, β̇, μ̇], rad/s.
    pub x1_amplitude: Vector3<f64>,
    /// Amplitude on [ṗ, q̇, ṙ], rad/s².
    pub x2_amplitude: Vector3<f64>,
    /// Angular frequency ω, rad/s.
    pub frequency_radps: f64,
    /// Phase φ, rad: the disturbance is sin(ω t + φ)·amplitude.
    pub phase_rad: f64,
}

impl Default for DisturbanceConfig {
    /// Off, with the paper's shape sin(πt)·[0.05, 0.01, 0.05] when switched on.
    fn default() -> Self {
        DisturbanceConfig {
            enabled: false,
            x1_amplitude: Vector3::new(0.05, 0.01, 0.05),
            x2_amplitude: Vector3::new(0.05, 0.01, 0.05),
            frequency_radps: std::f64::consts::PI,
            phase_rad: 0.0,
        }
    }
}

impl DisturbanceConfig {
    /// The disturbance at time `t_s`.
    pub fn at(&self, t_s: f64) -> ChannelDisturbance {
        if !self.enabled {
            return ChannelDisturbance::default();
        }
        let s = (self.frequency_radps * t_s + self.phase_rad).sin();
        ChannelDisturbance { x1: self.x1_amplitude * s, x2: self.x2_amplitude * s }
    }
}

/// Simulator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Frame length (one command, one observation), s.
    pub frame_s: f64,
    /// Longest integration step, s: each frame is flown in the fewest equal steps not longer
    /// than this (`frame_s / substep_s` of them when it divides the frame, as 0.001 does).
    ///
    /// Default 0.005 s, one RK4 step per default frame. On a 20 s open-loop flight exciting
    /// every axis (doublets on all three surfaces and a throttle step, and separately the
    /// paper's plant with its disturbance) it stays within 0.01° in α, β, φ, θ, 0.01°/s in
    /// p, q, r and 0.01 m/s in VT of RK4 at 0.1 ms; measured worst errors are below 1e-3 of
    /// those units (`tests/integrator_accuracy.rs`). The earlier default 0.001 s remains
    /// selectable (about 5× the cost, errors below 2e-4).
    pub substep_s: f64,
    /// Integrator.
    pub integrator: Integrator,
    /// Surface actuators.
    pub actuators: ActuatorConfig,
    /// Disturbance on the strict-feedback channels.
    pub disturbance: DisturbanceConfig,
    /// Age of the observation returned by [`Simulator::step`], s (rounded to frames).
    pub state_delay_s: f64,
    /// Centre of gravity, fraction of the chord, positive aft.
    pub xcg_chord: f64,
    /// Which physical effects act.
    pub physics: Physics,
    /// White noise on the observation [`Simulator::step`] returns (the truth stays clean).
    pub noise: SensorNoise,
}

/// Gaussian white noise on what the controller sees, drawn once per frame from a seeded
/// generator (the same seed gives the same noise).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorNoise {
    /// 1σ on the measured α, β, φ and θ, rad.
    pub angle_rad: f64,
    /// 1σ on each body rate, rad/s.
    pub rate_radps: f64,
    /// Generator seed.
    pub seed: u64,
}

impl SensorNoise {
    fn is_on(&self) -> bool {
        self.angle_rad > 0.0 || self.rate_radps > 0.0
    }
}

/// One standard-normal draw (Box–Muller).
fn standard_normal(rng: &mut impl rand::Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            frame_s: 0.005,
            substep_s: 0.005,
            integrator: Integrator::Rk4,
            actuators: ActuatorConfig::default(),
            disturbance: DisturbanceConfig::default(),
            state_delay_s: 0.0,
            xcg_chord: 0.35,
            physics: Physics::default(),
            noise: SensorNoise::default(),
        }
    }
}

/// A refused simulator setting.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimConfigError {
    /// A setting is out of its valid range.
    #[error("invalid simulator setting {name} = {value}: {reason}")]
    Invalid {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why.
        reason: &'static str,
    },
}

impl SimConfig {
    /// Checks the settings; returns the number of integration steps per frame.
    pub fn validate(&self) -> Result<usize, SimConfigError> {
        let bad = |name, value, reason| Err(SimConfigError::Invalid { name, value, reason });
        if !(self.frame_s.is_finite() && self.frame_s > 0.0 && self.frame_s <= 1.0) {
            return bad("frame_s", self.frame_s, "must be in (0, 1] s");
        }
        if !(self.substep_s.is_finite() && self.substep_s > 0.0) {
            return bad("substep_s", self.substep_s, "must be finite and > 0 s");
        }
        // the fewest equal steps no longer than substep_s; exactly frame/substep when it divides
        let ratio = self.frame_s / self.substep_s;
        let n = if (ratio.round() * self.substep_s - self.frame_s).abs() <= 1e-9 * self.frame_s {
            ratio.round()
        } else {
            ratio.ceil()
        }
        .max(1.0);
        if n > 1e6 {
            return bad("substep_s", self.substep_s, "more than a million steps per frame");
        }
        if !(self.state_delay_s.is_finite() && (0.0..=1.0).contains(&self.state_delay_s)) {
            return bad("state_delay_s", self.state_delay_s, "must be in [0, 1] s");
        }
        if !(self.xcg_chord.is_finite() && (0.0..=1.0).contains(&self.xcg_chord)) {
            return bad("xcg_chord", self.xcg_chord, "must be in [0, 1]");
        }
        let a = &self.actuators;
        for i in 0..3 {
            if !(a.limit_rad[i].is_finite() && a.limit_rad[i] > 0.0) {
                return bad("actuators.limit_rad", a.limit_rad[i], "must be finite and > 0");
            }
            if a.rate_limit_radps[i].is_nan() || a.rate_limit_radps[i] <= 0.0 {
                return bad("actuators.rate_limit_radps", a.rate_limit_radps[i], "must be > 0");
            }
        }
        if let Some(w) = a.lag_bandwidth_radps {
            if !(w.is_finite() && w > 0.0) {
                return bad("actuators.lag_bandwidth_radps", w, "must be finite and > 0");
            }
        }
        if let Some(&e) = a.effectiveness.iter().find(|e| !(e.is_finite() && **e > 0.0)) {
            return bad("actuators.effectiveness", e, "must be finite and > 0");
        }
        let noise = &self.noise;
        for (name, v) in [("noise.angle_rad", noise.angle_rad), ("noise.rate_radps", noise.rate_radps)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, v, "must be finite and >= 0");
            }
        }
        let d = &self.disturbance;
        if !(d.frequency_radps.is_finite()
            && d.phase_rad.is_finite()
            && d.x1_amplitude.iter().chain(d.x2_amplitude.iter()).all(|v| v.is_finite()))
        {
            return bad("disturbance", d.frequency_radps, "amplitudes and frequency must be finite");
        }
        Ok(n as usize)
    }
}

/// What the aircraft is told for one frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Throttle, 0..1 (clamped).
    pub throttle: f64,
    /// Commanded surface positions, rad (clamped to the actuator limits).
    pub surfaces: Surfaces,
}

impl Command {
    fn is_finite(&self) -> bool {
        self.throttle.is_finite() && self.surfaces.to_vector().iter().all(|v| v.is_finite())
    }
}

/// The truth at one instant, as the simulator knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Simulation time, s.
    pub t_s: f64,
    /// Frame number (time = frame · frame_s).
    pub frame: u64,
    /// Rigid-body and engine state.
    pub body: BodyState,
    /// The airframe model's view of it.
    pub air: AirState,
    /// The book's 13-state view (heading and position included).
    pub book: BookState,
    /// Wind-axis quantities.
    pub wind: WindAxes,
    /// Actual surface positions, rad.
    pub surfaces: Surfaces,
    /// Throttle applied, 0..1.
    pub throttle: f64,
    /// True [α̇, β̇, μ̇], disturbance included, rad/s.
    pub x1_dot: Vector3<f64>,
    /// True [ṗ, q̇, ṙ], disturbance included, rad/s².
    pub x2_dot: Vector3<f64>,
    /// The disturbance acting now.
    pub disturbance: ChannelDisturbance,
    /// Specific force (what an accelerometer at the c.g. reads), body axes, m/s².
    pub specific_force_b_mps2: Vector3<f64>,
}

const NX: usize = 17;
type Packed = SVector<f64, NX>;

fn pack(b: &BodyState, surf: &Vector3<f64>) -> Packed {
    let q = b.q_ned_from_body.into_inner();
    let mut x = Packed::zeros();
    x.fixed_rows_mut::<3>(0).copy_from(&b.pos_ned_m);
    x.fixed_rows_mut::<3>(3).copy_from(&b.v_body_mps);
    x[6] = q.w;
    x[7] = q.i;
    x[8] = q.j;
    x[9] = q.k;
    x.fixed_rows_mut::<3>(10).copy_from(&b.omega_b_radps);
    x[13] = b.power_pct;
    x.fixed_rows_mut::<3>(14).copy_from(surf);
    x
}

fn unpack(x: &Packed) -> (BodyState, Vector3<f64>) {
    let q = nalgebra::Quaternion::new(x[6], x[7], x[8], x[9]);
    (
        BodyState {
            pos_ned_m: x.fixed_rows::<3>(0).into_owned(),
            v_body_mps: x.fixed_rows::<3>(3).into_owned(),
            q_ned_from_body: UnitQuaternion::new_normalize(q),
            omega_b_radps: x.fixed_rows::<3>(10).into_owned(),
            power_pct: x[13],
        },
        x.fixed_rows::<3>(14).into_owned(),
    )
}

/// The simulated aircraft.
#[derive(Debug, Clone)]
pub struct Simulator {
    airframe: Airframe,
    /// The airframe's tables as the hot path reads them, built once (the airframe is private:
    /// it cannot change under the cache).
    tables: TableCache,
    config: SimConfig,
    substeps: usize,
    delay_frames: usize,
    frame: u64,
    body: BodyState,
    surfaces: Vector3<f64>,
    command: Command,
    rejected_commands: u64,
    history: VecDeque<Observation>,
    noise_rng: rand::rngs::StdRng,
    /// The derivative [`Simulator::observe`] computed at the end of the last frame, with the
    /// packed state and time it was computed at: the next frame's first stage is the same
    /// evaluation (only the command-driven engine and actuator rates are redone).
    last_derivative: Option<(f64, Packed, Packed)>,
}

impl Simulator {
    /// A simulator starting at `body` with the surfaces at `surfaces` and the
    /// command `command` (usually the trim).
    pub fn new(
        airframe: Airframe,
        config: SimConfig,
        body: BodyState,
        command: Command,
    ) -> Result<Self, SimConfigError> {
        let substeps = config.validate()?;
        let delay_frames = (config.state_delay_s / config.frame_s).round() as usize;
        let mut sim = Simulator {
            tables: airframe.table_cache(),
            airframe,
            config,
            substeps,
            delay_frames,
            frame: 0,
            body,
            surfaces: Vector3::zeros(),
            command: Command::default(),
            rejected_commands: 0,
            history: VecDeque::with_capacity(delay_frames + 2),
            noise_rng: rand::SeedableRng::seed_from_u64(config.noise.seed),
            last_derivative: None,
        };
        sim.command = sim.limited(&command);
        sim.surfaces = sim.command.surfaces.to_vector();
        let (obs, cached) = sim.observe_with_derivative();
        sim.last_derivative = Some(cached);
        sim.history.push_back(obs);
        Ok(sim)
    }

    /// The airframe flown.
    pub fn airframe(&self) -> &Airframe {
        &self.airframe
    }

    /// The settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Simulation time, s.
    pub fn time_s(&self) -> f64 {
        self.frame as f64 * self.config.frame_s
    }

    /// Frames flown.
    pub fn frame(&self) -> u64 {
        self.frame
    }

    /// Commands refused because they were not finite.
    pub fn rejected_commands(&self) -> u64 {
        self.rejected_commands
    }

    /// The command in force.
    pub fn command(&self) -> Command {
        self.command
    }

    fn limited(&self, c: &Command) -> Command {
        let lim = &self.config.actuators.limit_rad;
        let u = c.surfaces.to_vector();
        let u = Vector3::new(u[0].clamp(-lim[0], lim[0]), u[1].clamp(-lim[1], lim[1]), u[2].clamp(-lim[2], lim[2]));
        Command { throttle: c.throttle.clamp(0.0, 1.0), surfaces: Surfaces::from_vector(&u) }
    }

    /// What the aerodynamics see of the surface positions (× their effectiveness).
    fn effective(&self, surf: &Vector3<f64>) -> Surfaces {
        Surfaces::from_vector(&surf.component_mul(&self.config.actuators.effectiveness))
    }

    /// The derivative at (`t`, `x`) packed, and as the dynamics gave it.
    #[inline(always)]
    fn derivative(&self, t: f64, x: &Packed) -> (Packed, BodyDerivative) {
        self.derivative_with_air(t, x, None)
    }

    /// [`Simulator::derivative`] given `x`'s air state when the caller has it (`air_state()`
    /// of the same body: the airframe reads none of the fields that the attitude changes).
    #[inline(always)]
    fn derivative_with_air(&self, t: f64, x: &Packed, air: Option<&AirState>) -> (Packed, BodyDerivative) {
        let (body, surf) = unpack(x);
        let surfaces = self.effective(&surf);
        let d = self.config.disturbance.at(t);
        let dx = dynamics::derivative_with(
            &self.airframe,
            &self.tables,
            air,
            &self.config.physics,
            self.config.xcg_chord,
            &body,
            &surfaces,
            self.command.throttle,
            &d,
        );
        let mut out = Packed::zeros();
        out.fixed_rows_mut::<3>(0).copy_from(&dx.pos_ned_dot);
        out.fixed_rows_mut::<3>(3).copy_from(&dx.v_body_dot);
        out[6] = dx.q_dot.w;
        out[7] = dx.q_dot.i;
        out[8] = dx.q_dot.j;
        out[9] = dx.q_dot.k;
        out.fixed_rows_mut::<3>(10).copy_from(&dx.omega_b_dot);
        out[13] = dx.power_dot;
        self.set_actuator_rates(x, &mut out);
        (out, dx)
    }

    /// The actuator rates at `x` for the command in force, into `out[14..17]`.
    fn set_actuator_rates(&self, x: &Packed, out: &mut Packed) {
        let mut surf_dot = Vector3::zeros();
        if let Some(w) = self.config.actuators.lag_bandwidth_radps {
            let cmd = self.command.surfaces.to_vector();
            let rl = &self.config.actuators.rate_limit_radps;
            for i in 0..3 {
                surf_dot[i] = (w * (cmd[i] - x[14 + i])).clamp(-rl[i], rl[i]);
            }
        }
        out.fixed_rows_mut::<3>(14).copy_from(&surf_dot);
    }

    /// The derivative at the start of a frame: the one the last [`Simulator::observe`] computed
    /// when the state and time are still those (always, unless the surfaces moved without lag
    /// or the state was replaced), with the engine and actuator rates of the new command;
    /// else a fresh evaluation. Bit-identical either way.
    fn first_stage(&self, t: f64, x: &Packed) -> Packed {
        match &self.last_derivative {
            Some((t_c, x_c, dx_c)) if *t_c == t && x_c == x => {
                let mut out = *dx_c;
                let e = &self.airframe.engine;
                out[13] = e.power_rate(x[13], e.gearing_pct(self.command.throttle));
                self.set_actuator_rates(x, &mut out);
                out
            }
            _ => self.derivative(t, x).0,
        }
    }

    /// The truth now (not delayed), as the last step (or the construction) recorded it: no
    /// evaluation, unlike [`Simulator::observe`], and the same value unless the state was
    /// replaced since ([`Simulator::set_body`]; then it is evaluated).
    pub fn truth(&self) -> Observation {
        match (self.last_derivative.is_some(), self.history.back()) {
            (true, Some(o)) => *o,
            _ => self.observe(),
        }
    }

    /// The truth now (not delayed), evaluated at the current state.
    pub fn observe(&self) -> Observation {
        self.observe_with_derivative().0
    }

    /// [`Simulator::observe`], and the packed derivative it evaluated, with its time and state.
    fn observe_with_derivative(&self) -> (Observation, (f64, Packed, Packed)) {
        let t = self.time_s();
        let x = pack(&self.body, &self.surfaces);
        let (air, psi) = self.body.air_state_and_psi();
        let (out, dx) = self.derivative_with_air(t, &x, Some(&air));
        let trig = Trig::new(air.alpha_rad, air.beta_rad, air.phi_rad, air.theta_rad);
        let (book_dot, mu_dot) = BookState::rates_trig(&self.body, &trig, &dx);
        let surfaces = Surfaces::from_vector(&self.surfaces);
        let loads = dx.loads.unwrap_or_else(|| {
            self.airframe.loads_with(&air, &self.effective(&self.surfaces), self.config.xcg_chord, &self.tables)
        });
        let mut force = Vector3::zeros();
        if self.config.physics.aerodynamics {
            force += loads.aero_force_b_n;
        }
        if self.config.physics.thrust {
            force[0] += loads.thrust_n;
        }
        let obs = Observation {
            t_s: t,
            frame: self.frame,
            body: self.body,
            air,
            book: BookState::from_air(&self.body, &air, psi),
            wind: WindAxes::with_trig(&air, &loads, &trig),
            surfaces,
            throttle: self.command.throttle,
            x1_dot: Vector3::new(book_dot.alpha_rad, book_dot.beta_rad, mu_dot),
            x2_dot: dx.omega_b_dot,
            disturbance: self.config.disturbance.at(t),
            specific_force_b_mps2: force / self.airframe.mass.mass_kg,
        };
        (obs, (t, x, out))
    }

    /// Flies one frame with `command` and returns the observation `state_delay_s` old
    /// (the newest one when the delay is zero).
    pub fn step(&mut self, command: &Command) -> Observation {
        if command.is_finite() {
            self.command = self.limited(command);
        } else {
            self.rejected_commands += 1;
            tracing::warn!(?command, "non-finite command refused; holding the last one");
        }
        if self.config.actuators.lag_bandwidth_radps.is_none() {
            let cmd = self.command.surfaces.to_vector();
            let max = self.config.actuators.rate_limit_radps * self.config.frame_s;
            for i in 0..3 {
                self.surfaces[i] += (cmd[i] - self.surfaces[i]).clamp(-max[i], max[i]);
            }
        }
        let h = self.config.frame_s / self.substeps as f64;
        let t0 = self.time_s();
        let mut x = pack(&self.body, &self.surfaces);
        for k in 0..self.substeps {
            let t = t0 + k as f64 * h;
            let k1 = if k == 0 { self.first_stage(t, &x) } else { self.derivative(t, &x).0 };
            x = match self.config.integrator {
                Integrator::Euler => x + k1 * h,
                Integrator::Rk4 => {
                    let k2 = self.derivative(t + 0.5 * h, &(x + k1 * (0.5 * h))).0;
                    let k3 = self.derivative(t + 0.5 * h, &(x + k2 * (0.5 * h))).0;
                    let k4 = self.derivative(t + h, &(x + k3 * h)).0;
                    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
                }
            };
            // renormalise the attitude
            let (b, s) = unpack(&x);
            x = pack(&b, &s);
        }
        let (body, surfaces) = unpack(&x);
        self.body = body;
        self.surfaces = surfaces;
        self.frame += 1;
        let (obs, cached) = self.observe_with_derivative();
        self.last_derivative = Some(cached);
        if self.history.len() > self.delay_frames {
            self.history.pop_front();
        }
        self.history.push_back(obs);
        let seen = self.history[0];
        if self.config.noise.is_on() {
            self.noisy(seen)
        } else {
            seen
        }
    }

    /// `obs` with the configured white noise on α, β, φ, θ and the body rates (airspeed,
    /// heading and position kept).
    fn noisy(&mut self, mut obs: Observation) -> Observation {
        let n = self.config.noise;
        let rng = &mut self.noise_rng;
        let mut draw = |sigma: f64| sigma * standard_normal(rng);
        let b = &mut obs.body;
        let (phi, theta, psi) = dynamics::euler_angles(&b.q_ned_from_body);
        let (d_phi, d_theta) = (draw(n.angle_rad), draw(n.angle_rad));
        b.q_ned_from_body = dynamics::from_euler(phi + d_phi, theta + d_theta, psi);
        let vt = b.vt_mps();
        let alpha = b.v_body_mps[2].atan2(b.v_body_mps[0]) + draw(n.angle_rad);
        let beta = (b.v_body_mps[1] / vt).clamp(-1.0, 1.0).asin() + draw(n.angle_rad);
        b.v_body_mps = vt * Vector3::new(alpha.cos() * beta.cos(), beta.sin(), alpha.sin() * beta.cos());
        for w in b.omega_b_radps.iter_mut() {
            *w += draw(n.rate_radps);
        }
        obs.air = obs.body.air_state();
        obs.book = BookState::from_body(&obs.body);
        obs
    }

    /// Replaces the state (for tests and resets); keeps time and command.
    pub fn set_body(&mut self, body: BodyState) {
        self.body = body;
        self.last_derivative = None;
    }
}
