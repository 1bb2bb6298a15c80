//! The aircraft controller: the paper's two-block CFBS with x1 = [α, β, μ],
//! x2 = [p, q, r], u = [δa, δe, δr], over a nominal model built on
//! [`sim_bridge::airframe`] with a known aerodynamic error (its `aero_scale`), plus an
//! airspeed-hold PI on throttle.
//!
//! A plain struct: [`AircraftController::update`] takes the measurement, the
//! setpoint and dt and returns the surfaces and throttle; [`AircraftStatus`] is the
//! snapshot for logging. No I/O, no clock, no allocation per step. A non-finite
//! result resets the filters (the weights learnt up to the last good step are kept) and
//! commands trim, loudly (a `tracing` error and [`AircraftOutput::fault`]).
//!
//! The RBF networks have [`NODES`] nodes each (the paper's 8); their inputs are
//! either the paper's tracking errors or the normalised flight state [α, β, V]
//! that the model error Δ actually depends on ([`NnInput`]).

use nalgebra::{SVector, Vector3};
use sim_bridge::airframe::{AirState, Airframe, Engine, PreparedAirframe, StrictFeedback, Surfaces};

use super::{
    AdaptationConfig, BlockConfig, BlockModel, Cfbs, CfbsConfig, CfbsInput, CfbsStatus, CommandFilterConfig,
    ConfigError, Prefilter, PrefilterKind, Rbf, StepError, UpdateLaw,
};

/// RBF nodes per network.
pub const NODES: usize = 8;

type Core = Cfbs<2, 3, 3, NODES>;

/// What the RBF networks see.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NnInput {
    /// The paper: each block's tracking error x̃i (rad, rad/s), centres on the diagonal
    /// of (−c, c)³.
    #[default]
    TrackingError,
    /// The flight state [α, β, V] normalised to the envelope ((x − mid)/half-range), centres on a
    /// 2×2×2 grid at ±c.
    State,
}

/// Every tunable of the aircraft controller (SI units, radians). The parameter table in
/// `cfbs::params` binds each field to a named parameter with its range and doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AircraftSettings {
    /// Outer-loop gains k1 on [α, β, μ], 1/s (the paper: one scalar).
    pub k1: [f64; 3],
    /// Inner-loop gains k2 on [p, q, r], 1/s (the paper: one scalar).
    pub k2: [f64; 3],
    /// Ξ1 diagonal (NN1 adaptation gains).
    pub xi1: [f64; NODES],
    /// Ξ2 diagonal (NN2 adaptation gains).
    pub xi2: [f64; NODES],
    /// NN1 per-channel learning gain Γ1 on [α, β, μ] (1 = the paper).
    pub nn1_channel_gain: [f64; 3],
    /// NN2 per-channel learning gain Γ2 on [p, q, r] (1 = the paper).
    pub nn2_channel_gain: [f64; 3],
    /// NN1 per-channel σ multiplier on [α, β, μ]: that channel's σ = `sigma1` × this (1 = the
    /// paper, one σ for all).
    pub nn1_channel_sigma: [f64; 3],
    /// σ-modification of NN1.
    pub sigma1: f64,
    /// σ-modification of NN2.
    pub sigma2: f64,
    /// Frobenius-norm bound on Ŵ1 and Ŵ2.
    pub w_max: f64,
    /// RBF width b (both networks), in input units.
    pub rbf_width: f64,
    /// RBF centre extent c (diagonal of (−c, c)³ or grid at ±c), input units.
    pub rbf_centre: f64,
    /// Network inputs.
    pub nn_input: NnInput,
    /// Update law: e = x̃ (paper eq. 8) or e = z (the proof).
    pub update_law: UpdateLaw,
    /// Command filter natural frequency ω, rad/s.
    pub filter_omega: f64,
    /// Command filter damping ζ.
    pub filter_zeta: f64,
    /// Command filter magnitude limit on [p, q, r] commands, rad/s.
    pub filter_rate_cmd_limit: f64,
    /// Command filter rate limit on [p, q, r] commands, rad/s².
    pub filter_accel_limit: f64,
    /// Reference prefilter order.
    pub prefilter: PrefilterKind,
    /// Reference prefilter time constant τ, s.
    pub prefilter_tau: f64,
    /// Compensate actuator saturation in ξ2 (u_sat − u).
    pub saturation_compensation: bool,
    /// Aerodynamic scale of the nominal model (2 = the paper's 100 % error).
    pub aero_scale: f64,
    /// Surface limits [δa, δe, δr], rad.
    pub surface_limit: [f64; 3],
    /// Envelope: α range, rad.
    pub alpha_min: f64,
    /// Envelope: α range, rad.
    pub alpha_max: f64,
    /// Envelope: |β| limit, rad.
    pub beta_max: f64,
    /// Envelope: |μ| limit, rad.
    pub mu_max: f64,
    /// Envelope: airspeed range, m/s.
    pub airspeed_min: f64,
    /// Envelope: airspeed range, m/s.
    pub airspeed_max: f64,
    /// Airspeed hold: proportional gain, throttle per m/s.
    pub airspeed_kp: f64,
    /// Airspeed hold: integral gain, throttle per m.
    pub airspeed_ki: f64,
    /// c.g. the nominal model assumes, fraction of chord.
    pub xcg: f64,
    /// Control-effectiveness estimation: adaptation gain Γθ of θ̂, the per-surface scale on the
    /// nominal g2 (0 = off, θ̂ = 1: the paper).
    pub effectiveness_gain: f64,
    /// Lower bound of θ̂ (projection).
    pub effectiveness_min: f64,
    /// Upper bound of θ̂ (projection).
    pub effectiveness_max: f64,
    /// σ-leak of θ̂ towards 1, 1/s.
    pub effectiveness_sigma: f64,
    /// The last block: the paper's backstepping step, or incremental NDI (the `indi` baseline).
    pub inner_loop: InnerLoop,
}

/// How the last block turns the filtered rate command into surfaces.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum InnerLoop {
    /// The paper's step 2: u = −g2⁻¹(k2 x̃2 + f2 + g1ᵀz1 + Ŵ2ᵀζ2 − ẋ2c).
    #[default]
    Backstepping,
    /// Incremental nonlinear dynamic inversion: u = u₀ + g2⁻¹(ν − ω̇₀), ν = ẋ2c + k2(x2c − x2),
    /// with ω̇₀ the angular acceleration from filtered gyro differences and u₀ the surfaces
    /// through the same first-order low-pass (synchronised), no model of f2.
    Indi {
        /// The low-pass bandwidth on the gyros and the surfaces, rad/s.
        filter_radps: f64,
        /// The nominal actuator bandwidth the surface commands go through before that filter
        /// (the surfaces are not measured), rad/s.
        actuator_radps: f64,
    },
}

impl AircraftSettings {
    /// The paper's exact settings (k1 = 8, k2 = 6, its Ξ1, Ξ2, 8 centres on the diagonal
    /// of (−0.5, 0.5)³, width 1, e = x̃, first-order prefilter, 100 % aero error).
    pub fn paper() -> Self {
        AircraftSettings {
            k1: [8.0; 3],
            k2: [6.0; 3],
            xi1: [0.5; NODES],
            xi2: [1e-2, 1e-2, 1e-2, 1e-2, 1e-1, 1e-2, 1e-1, 1e-1],
            nn1_channel_gain: [1.0; 3],
            nn1_channel_sigma: [1.0; 3],
            nn2_channel_gain: [1.0; 3],
            sigma1: 0.01,
            sigma2: 0.01,
            w_max: 10.0,
            rbf_width: 1.0,
            rbf_centre: 0.5,
            nn_input: NnInput::TrackingError,
            update_law: UpdateLaw::TrackingError,
            filter_omega: 40.0,
            filter_zeta: 0.8,
            filter_rate_cmd_limit: 90f64.to_radians(),
            filter_accel_limit: 600f64.to_radians(),
            prefilter: PrefilterKind::FirstOrder,
            prefilter_tau: 0.5,
            saturation_compensation: false,
            aero_scale: 2.0,
            surface_limit: [25f64.to_radians(); 3],
            alpha_min: -5f64.to_radians(),
            alpha_max: 25f64.to_radians(),
            beta_max: 10f64.to_radians(),
            mu_max: 80f64.to_radians(),
            airspeed_min: 120.0,
            airspeed_max: 320.0,
            airspeed_kp: 0.05,
            airspeed_ki: 0.01,
            xcg: 0.35,
            effectiveness_gain: 0.0,
            effectiveness_min: 0.3,
            effectiveness_max: 3.0,
            effectiveness_sigma: 0.0,
            inner_loop: InnerLoop::Backstepping,
        }
    }
}

impl AircraftSettings {
    /// The previous defaults, tuned on the paper's one case (`params/scenarios/paper.toml`,
    /// nominal aero ×2): RMS α 0.163°, β 0.015°, μ 0.329° there, but they depart in most of
    /// the robustness campaign (fast NN1 on tracking errors, k2 = 25 against slow actuators).
    /// Kept as the `paper-tuned` preset (`params/paper-tuned.toml`).
    pub fn paper_tuned() -> Self {
        AircraftSettings {
            k1: [10.0; 3],
            k2: [25.0; 3],
            xi1: [10.0; NODES],
            nn1_channel_gain: [1.0; 3],
            nn1_channel_sigma: [1.0, 1.0, 30.0],
            sigma1: 0.1,
            xi2: [1e-2, 1e-2, 1e-2, 1e-2, 1e-1, 1e-2, 1e-1, 1e-1],
            nn2_channel_gain: [1.0; 3],
            sigma2: 0.01,
            update_law: UpdateLaw::Compensated,
            filter_omega: 80.0,
            prefilter: PrefilterKind::SecondOrder,
            prefilter_tau: 0.33,
            saturation_compensation: true,
            aero_scale: 1.0,
            ..AircraftSettings::paper()
        }
    }
}

impl Default for AircraftSettings {
    /// Our defaults: tuned on `params/campaigns/tuning.toml` (its own manoeuvres and draws;
    /// reported on `robustness.toml`), for the worst case of the campaign rather than for the
    /// paper's one case. README "Robust defaults" gives the search and the figures.
    fn default() -> Self {
        AircraftSettings {
            // Gains the whole campaign survives: with actuators down to 10 rad/s, 20 ms of
            // delay and a nominal g2 off by up to 2× either way, the inner loop's real gain
            // k2·g2/g2n must stay below ~15 rad/s; k1 below the inner loop, α the fastest.
            k1: [5.0, 3.0, 4.0],
            k2: [10.0, 12.0, 8.0],
            // NN1 learns Δ1 as a function of the flight state (α, β, V normalised to the
            // envelope, a 2×2×2 grid), at 0.3 of Ξ1 = 10: on tracking-error inputs the
            // fast network acted as a high-gain integrator and departed with slow actuators.
            nn_input: NnInput::State,
            nn1_channel_gain: [0.3; 3],
            filter_omega: 40.0,
            // the rest as the paper-tuned preset: NN2 as in the paper, e = z, second-order
            // prefilter τ = 0.33 s, saturation compensation, aero scale 1 (the user's model)
            ..AircraftSettings::paper_tuned()
        }
    }
}

/// What the controller measures (SI, rad). μ is derived from α, β, φ, θ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// True airspeed, m/s.
    pub vt_mps: f64,
    /// Angle of attack, rad.
    pub alpha_rad: f64,
    /// Sideslip, rad.
    pub beta_rad: f64,
    /// Roll (Euler), rad.
    pub phi_rad: f64,
    /// Pitch (Euler), rad.
    pub theta_rad: f64,
    /// Body rates, rad/s.
    pub omega_b_radps: Vector3<f64>,
    /// Altitude, m.
    pub alt_m: f64,
}

/// The commanded aerodynamic angles and airspeed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// α command, rad.
    pub alpha_rad: f64,
    /// β command, rad.
    pub beta_rad: f64,
    /// μ command, rad.
    pub mu_rad: f64,
    /// Airspeed command, m/s.
    pub airspeed_mps: f64,
}

impl Setpoint {
    /// The setpoint clamped to an envelope (α in [alpha_min, alpha_max], |β| ≤ beta_max,
    /// |μ| ≤ mu_max after wrapping to (−π, π], airspeed in [v_min, v_max]): ([α, β, μ], V, and
    /// whether anything was clamped — wrapping μ alone is not clamping).
    pub fn clamped(
        &self,
        alpha_min: f64,
        alpha_max: f64,
        beta_max: f64,
        mu_max: f64,
        v_min: f64,
        v_max: f64,
    ) -> (Vector3<f64>, f64, bool) {
        let a = self.alpha_rad.clamp(alpha_min, alpha_max);
        let b = self.beta_rad.clamp(-beta_max, beta_max);
        let mu = super::wrap_pi(self.mu_rad);
        let m = mu.clamp(-mu_max, mu_max);
        let v = self.airspeed_mps.clamp(v_min, v_max);
        let clamped = a != self.alpha_rad || b != self.beta_rad || m != mu || v != self.airspeed_mps;
        (Vector3::new(a, b, m), v, clamped)
    }
}

/// The trim the controller falls back to.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrimPoint {
    /// Surfaces, rad.
    pub surfaces: Surfaces,
    /// Throttle, 0..1.
    pub throttle: f64,
}

/// One step's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AircraftOutput {
    /// Surfaces after the limits, rad.
    pub surfaces: Surfaces,
    /// Throttle, 0..1.
    pub throttle: f64,
    /// Which surfaces hit their limit.
    pub saturated: [bool; 3],
    /// The step faulted (non-finite): these are the trim values.
    pub fault: bool,
}

/// Snapshot for logging and telemetry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AircraftStatus {
    /// The core's status (x̃, z, ξ, α, Δ̂, ‖Ŵ‖, x_c, ẋ_c, u).
    pub core: CfbsStatus<2, 3>,
    /// Measured x1 = [α, β, μ], rad.
    pub x1: Vector3<f64>,
    /// Measured x2 = [p, q, r], rad/s.
    pub x2: Vector3<f64>,
    /// The setpoint after the envelope clamp, rad.
    pub command: Vector3<f64>,
    /// Prefiltered command yc and ẏc.
    pub yc: Vector3<f64>,
    /// ẏc, rad/s.
    pub yc_dot: Vector3<f64>,
    /// The nominal model used this step (g2 as the nominal model gives it, before θ̂).
    pub model: Option<StrictFeedback>,
    /// The control-effectiveness estimate θ̂ [δa, δe, δr] (1 = the nominal g2).
    pub effectiveness: Vector3<f64>,
    /// Surfaces before the limits, rad.
    pub u_raw: Vector3<f64>,
    /// The last output.
    pub output: AircraftOutput,
    /// The setpoint was clamped to the envelope this step.
    pub clamped: bool,
    /// Faults since construction.
    pub faults: u64,
}

/// The aircraft controller.
#[derive(Debug, Clone)]
pub struct AircraftController {
    settings: AircraftSettings,
    /// The nominal model, its tables prepared once for the step.
    nominal: PreparedAirframe,
    core: Core,
    prefilter: Prefilter<3>,
    trim: TrimPoint,
    u_applied: Vector3<f64>,
    airspeed_integral: f64,
    /// The nominal model's engine power (it sees only its own throttle commands), %.
    power_pct: f64,
    /// Control-effectiveness estimate θ̂ per surface (kept across filter resets).
    theta: Vector3<f64>,
    /// The nominal g2 and the surfaces of the last step, for θ̂'s update.
    last_g2: Option<(nalgebra::Matrix3<f64>, Vector3<f64>)>,
    /// INDI: the filtered body rates and surfaces, and the filtered rates of the last step.
    indi: Option<IndiState>,
    /// The airspeed command in force (NaN before the first step).
    last_airspeed_cmd: f64,
    initialized: bool,
    status: AircraftStatus,
}

#[derive(Debug, Clone, Copy)]
struct IndiState {
    omega_f: Vector3<f64>,
    u_act: Vector3<f64>,
    u_f: Vector3<f64>,
}

fn rbf_for(s: &AircraftSettings) -> Result<Rbf<3, NODES>, ConfigError> {
    let c = s.rbf_centre;
    let base = match s.nn_input {
        NnInput::TrackingError => Rbf::paper_diagonal(-c, c)?,
        NnInput::State => Rbf::grid(SVector::repeat(-c), SVector::repeat(c), [2, 2, 2], 1.0)?,
    };
    Rbf::new(*base.centres(), SVector::repeat(s.rbf_width))
}

fn core_config(s: &AircraftSettings) -> Result<CfbsConfig<2, 3, 3, NODES>, ConfigError> {
    let rbf = rbf_for(s)?;
    let filter = CommandFilterConfig {
        omega: s.filter_omega,
        zeta: s.filter_zeta,
        mag_limit: SVector::repeat(s.filter_rate_cmd_limit),
        rate_limit: SVector::repeat(s.filter_accel_limit),
    };
    let block = |k: [f64; 3], xi: &[f64; NODES], sigma: f64| BlockConfig {
        k: Vector3::from(k),
        rbf,
        adaptation: AdaptationConfig { gain: SVector::from_column_slice(xi), sigma, w_max: s.w_max },
        filter,
    };
    Ok(CfbsConfig {
        blocks: [block(s.k1, &s.xi1, s.sigma1), block(s.k2, &s.xi2, s.sigma2)],
        update_law: s.update_law,
        wrap_mask: [false, false, true],
        saturation_compensation: s.saturation_compensation,
    })
}

impl AircraftController {
    /// A controller over `airframe` (the nominal model is it scaled by `aero_scale`),
    /// falling back to `trim`.
    pub fn new(settings: AircraftSettings, airframe: &Airframe, trim: TrimPoint) -> Result<Self, ConfigError> {
        if !(settings.aero_scale.is_finite() && settings.aero_scale > 0.0) {
            return Err(ConfigError::NonPositive { what: "aero_scale", value: settings.aero_scale });
        }
        check_effectiveness(&settings)?;
        let mut core = Cfbs::new(core_config(&settings)?)?;
        core.set_channel_gain(0, Vector3::from(settings.nn1_channel_gain))?;
        core.set_channel_sigma(0, Vector3::from(settings.nn1_channel_sigma))?;
        core.set_channel_gain(1, Vector3::from(settings.nn2_channel_gain))?;
        let prefilter = Prefilter::new(settings.prefilter, SVector::repeat(settings.prefilter_tau))?;
        let power_pct = airframe.engine.gearing_pct(trim.throttle);
        Ok(AircraftController {
            settings,
            // the overall scale from the settings; any per-group scales of `airframe` kept
            nominal: {
                let mut a = PreparedAirframe::new(airframe.clone());
                a.aero_scale_mut().overall = settings.aero_scale;
                a
            },
            core,
            prefilter,
            trim,
            u_applied: trim.surfaces.to_vector(),
            airspeed_integral: 0.0,
            power_pct,
            theta: Vector3::repeat(1.0),
            last_g2: None,
            indi: None,
            last_airspeed_cmd: f64::NAN,
            initialized: false,
            status: AircraftStatus {
                core: CfbsStatus::default(),
                x1: Vector3::zeros(),
                x2: Vector3::zeros(),
                command: Vector3::zeros(),
                yc: Vector3::zeros(),
                yc_dot: Vector3::zeros(),
                model: None,
                effectiveness: Vector3::repeat(1.0),
                u_raw: Vector3::zeros(),
                output: AircraftOutput {
                    surfaces: trim.surfaces,
                    throttle: trim.throttle,
                    saturated: [false; 3],
                    fault: false,
                },
                clamped: false,
                faults: 0,
            },
        })
    }

    /// The settings in force.
    pub fn settings(&self) -> &AircraftSettings {
        &self.settings
    }

    /// The nominal model.
    pub fn nominal(&self) -> &Airframe {
        self.nominal.airframe()
    }

    /// The last step's snapshot.
    pub fn status(&self) -> &AircraftStatus {
        &self.status
    }

    /// The core (weights, gains).
    pub fn core(&self) -> &Cfbs<2, 3, 3, NODES> {
        &self.core
    }

    /// Freezes (or releases) both networks' adaptation.
    pub fn set_adaptation_frozen(&mut self, frozen: bool) {
        self.core.set_frozen(frozen);
    }

    /// Applies new settings without resetting the controller's state, except that a
    /// change of the network layout (inputs, centres, widths) rebuilds the core: the
    /// old weights mean nothing on a new basis.
    pub fn set_settings(&mut self, s: AircraftSettings) -> Result<(), ConfigError> {
        // Validate everything first: nothing is half-applied.
        let cfg = core_config(&s)?;
        Prefilter::<3>::new(s.prefilter, SVector::repeat(s.prefilter_tau))?;
        if !(s.aero_scale.is_finite() && s.aero_scale > 0.0) {
            return Err(ConfigError::NonPositive { what: "aero_scale", value: s.aero_scale });
        }
        if let Some(&v) = s.nn1_channel_sigma.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
            return Err(ConfigError::NonPositive { what: "nn1 channel sigma multiplier", value: v });
        }
        check_effectiveness(&s)?;
        let layout_changed = s.nn_input != self.settings.nn_input
            || s.rbf_width != self.settings.rbf_width
            || s.rbf_centre != self.settings.rbf_centre;
        if layout_changed {
            // a freeze (no-nn, a paused adaptation) survives the rebuild
            let frozen = self.core.is_frozen();
            let mut core = Cfbs::new(cfg)?;
            core.set_frozen(frozen);
            core.set_channel_gain(0, Vector3::from(s.nn1_channel_gain))?;
            core.set_channel_gain(1, Vector3::from(s.nn2_channel_gain))?;
            core.set_channel_sigma(0, Vector3::from(s.nn1_channel_sigma))?;
            self.core = core;
            self.initialized = false;
        } else {
            self.core.set_channel_gain(0, Vector3::from(s.nn1_channel_gain))?;
            self.core.set_channel_gain(1, Vector3::from(s.nn2_channel_gain))?;
            self.core.set_channel_sigma(0, Vector3::from(s.nn1_channel_sigma))?;
            self.core.set_k(0, Vector3::from(s.k1))?;
            self.core.set_k(1, Vector3::from(s.k2))?;
            self.core.set_xi_gain(0, SVector::from_column_slice(&s.xi1))?;
            self.core.set_xi_gain(1, SVector::from_column_slice(&s.xi2))?;
            self.core.set_sigma(0, s.sigma1)?;
            self.core.set_sigma(1, s.sigma2)?;
            self.core.set_w_max(0, s.w_max)?;
            self.core.set_w_max(1, s.w_max)?;
            self.core.set_filter(1, s.filter_omega, s.filter_zeta)?;
            self.core.set_filter_limits(
                1,
                SVector::repeat(s.filter_rate_cmd_limit),
                SVector::repeat(s.filter_accel_limit),
            )?;
            self.core.set_update_law(s.update_law);
            self.core.set_saturation_compensation(s.saturation_compensation);
        }
        self.prefilter.set_tau(SVector::repeat(s.prefilter_tau))?;
        self.prefilter.set_kind(s.prefilter);
        if s.aero_scale != self.settings.aero_scale {
            self.nominal.aero_scale_mut().overall = s.aero_scale;
        }
        self.settings = s;
        Ok(())
    }

    /// The setpoint clamped to the envelope; a non-finite channel keeps the last command (a
    /// NaN must never reach the throttle or the surfaces, nor reset the learnt weights).
    fn clamp_setpoint(&self, sp: &Setpoint, vt_mps: f64) -> (Vector3<f64>, f64, bool) {
        let s = &self.settings;
        let last = &self.status.command;
        let keep = |v: f64, old: f64| if v.is_finite() { v } else { old };
        let sp = Setpoint {
            alpha_rad: keep(sp.alpha_rad, last[0]),
            beta_rad: keep(sp.beta_rad, last[1]),
            mu_rad: keep(sp.mu_rad, last[2]),
            airspeed_mps: keep(
                sp.airspeed_mps,
                if self.last_airspeed_cmd.is_finite() { self.last_airspeed_cmd } else { vt_mps },
            ),
        };
        sp.clamped(s.alpha_min, s.alpha_max, s.beta_max, s.mu_max, s.airspeed_min, s.airspeed_max)
    }

    fn nn_inputs(&self, m: &Measurement, x1: &Vector3<f64>, x2: &Vector3<f64>) -> [SVector<f64, 3>; 2] {
        match self.settings.nn_input {
            NnInput::TrackingError => {
                let st = self.core.status();
                if self.initialized {
                    // x̃ of this step: x1 − yc and x2 − x2c (the filter's current output)
                    let mut e1 = x1 - self.prefilter.yc();
                    e1[2] = super::wrap_pi(e1[2]);
                    [e1, x2 - st.xc[1]]
                } else {
                    [SVector::zeros(), SVector::zeros()]
                }
            }
            NnInput::State => {
                let s = &self.settings;
                let mid_a = 0.5 * (s.alpha_min + s.alpha_max);
                let half_a = 0.5 * (s.alpha_max - s.alpha_min);
                let mid_v = 0.5 * (s.airspeed_min + s.airspeed_max);
                let half_v = 0.5 * (s.airspeed_max - s.airspeed_min);
                let z = SVector::<f64, 3>::new(
                    (m.alpha_rad - mid_a) / half_a,
                    m.beta_rad / s.beta_max,
                    (m.vt_mps - mid_v) / half_v,
                );
                [z, z]
            }
        }
    }

    /// The nominal model at a measurement with the surfaces last applied.
    pub fn nominal_model(&self, m: &Measurement) -> StrictFeedback {
        let air = AirState {
            vt_mps: m.vt_mps,
            alpha_rad: m.alpha_rad,
            beta_rad: m.beta_rad,
            phi_rad: m.phi_rad,
            theta_rad: m.theta_rad,
            p_radps: m.omega_b_radps[0],
            q_radps: m.omega_b_radps[1],
            r_radps: m.omega_b_radps[2],
            alt_m: m.alt_m,
            power_pct: self.power_pct,
        };
        self.nominal.strict_feedback(&air, &Surfaces::from_vector(&self.u_applied), self.settings.xcg)
    }

    fn trim_output(&self) -> AircraftOutput {
        AircraftOutput {
            surfaces: self.trim.surfaces,
            throttle: self.trim.throttle,
            saturated: [false; 3],
            fault: true,
        }
    }

    /// Resets the prefilter, command filters and compensators, keeping the learnt
    /// weights and the airspeed integrator (after a time jump or a gap in the state).
    pub fn reset_filters(&mut self) {
        self.core.reset_filters();
        self.indi = None;
        self.initialized = false;
    }

    /// INDI's surfaces from the filtered rate command the core produced this step.
    fn indi_surfaces(
        &mut self,
        (filter_radps, actuator_radps): (f64, f64),
        x2: &Vector3<f64>,
        g2: &nalgebra::Matrix3<f64>,
        dt: f64,
    ) -> Vector3<f64> {
        let st = self.core.status();
        let nu = st.xc_dot[1] + (st.xc[1] - x2).component_mul(self.core.k(1));
        let u = self.u_applied;
        let prev = self.indi.unwrap_or(IndiState { omega_f: *x2, u_act: u, u_f: u });
        let lp = |w: f64| if dt.is_finite() && dt > 0.0 { 1.0 - (-w * dt).exp() } else { 0.0 };
        let (a, b) = (lp(filter_radps), lp(actuator_radps));
        let omega_f = prev.omega_f + (x2 - prev.omega_f) * a;
        let u_act = prev.u_act + (u - prev.u_act) * b;
        let u_f = prev.u_f + (u_act - prev.u_f) * a;
        let omega_dot = if dt > 0.0 && self.indi.is_some() { (omega_f - prev.omega_f) / dt } else { Vector3::zeros() };
        self.indi = Some(IndiState { omega_f, u_act, u_f });
        u_f + inverse_or_nan(g2) * (nu - omega_dot)
    }

    /// Resets filters, compensators, adaptation (θ̂ to 1) and the airspeed integrator.
    pub fn reset(&mut self) {
        self.core.reset();
        self.indi = None;
        self.airspeed_integral = 0.0;
        self.theta = Vector3::repeat(1.0);
        self.last_g2 = None;
        self.initialized = false;
    }

    /// The control-effectiveness estimate θ̂.
    pub fn effectiveness(&self) -> &Vector3<f64> {
        &self.theta
    }

    /// θ̂ over the last interval (Lyapunov redesign of the last block, see [`AircraftSettings`]):
    /// θ̂̇ = Γθ (diag(u) g2nᵀ z2 − σθ (θ̂ − 1)), projected onto [θmin, θmax]; frozen with the networks.
    fn update_effectiveness(&mut self, z2: &Vector3<f64>, dt: f64) {
        let s = &self.settings;
        let Some((g2n, u)) = self.last_g2 else { return };
        if s.effectiveness_gain == 0.0 || self.core.is_frozen() || !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let drive =
            u.component_mul(&(g2n.transpose() * z2)) - (self.theta - Vector3::repeat(1.0)) * s.effectiveness_sigma;
        let next = self.theta + drive * (s.effectiveness_gain * dt);
        if next.iter().all(|v| v.is_finite()) {
            self.theta = next.map(|v| v.clamp(s.effectiveness_min, s.effectiveness_max));
        }
    }

    /// One control step: `dt` is the time since the previous step (ignored on the first).
    pub fn update(&mut self, m: &Measurement, sp: &Setpoint, dt: f64) -> AircraftOutput {
        let (cmd, v_cmd, clamped) = self.clamp_setpoint(sp, m.vt_mps);
        self.last_airspeed_cmd = v_cmd;
        let mu = sim_bridge::airframe::wind::mu(m.alpha_rad, m.beta_rad, m.phi_rad, m.theta_rad);
        let x1 = Vector3::new(m.alpha_rad, m.beta_rad, mu);
        let x2 = m.omega_b_radps;
        let dt_ok = dt.is_finite() && dt > 0.0;

        if !self.initialized {
            self.prefilter.reset(&x1);
        }
        // μ command unwrapped next to the filtered command, so it turns the short way.
        let mut r = cmd;
        let yc_prev = *self.prefilter.yc();
        r[2] = yc_prev[2] + super::wrap_pi(cmd[2] - yc_prev[2]);
        let (yc, yc_dot) = if self.initialized && dt_ok {
            self.prefilter.step(&r, dt)
        } else {
            (*self.prefilter.yc(), Vector3::zeros())
        };

        let model = self.nominal_model(m);
        if self.initialized && dt_ok {
            let z2 = self.core.status().z[1];
            self.update_effectiveness(&z2, dt);
        }
        // the last block flies g2 = g2n·diag(θ̂): u = diag(θ̂)⁻¹ g2n⁻¹ v
        let g2 = model.g2 * nalgebra::Matrix3::from_diagonal(&self.theta);
        let bm = BlockModel { f: [model.f1, model.f2], g: [model.g1, g2], g_inv: [model.g1_inv, inverse_or_nan(&g2)] };
        let input =
            CfbsInput { x: [x1, x2], yc, yc_dot, nn_input: self.nn_inputs(m, &x1, &x2), u_applied: self.u_applied };
        let step_dt = if self.initialized { dt } else { 0.0 };
        let result = self.core.step(step_dt, &bm, &input);

        let result = match (result, self.settings.inner_loop) {
            (Ok(_), InnerLoop::Indi { filter_radps, actuator_radps }) => {
                let u = self.indi_surfaces((filter_radps, actuator_radps), &x2, &g2, step_dt);
                if u.iter().all(|v| v.is_finite()) {
                    Ok(u)
                } else {
                    Err(StepError::NonFinite { what: "INDI surfaces", block: 1 })
                }
            }
            (r, _) => r,
        };
        let out = match result {
            Ok(u) => {
                let lim = &self.settings.surface_limit;
                let mut sat = [false; 3];
                let mut us = u;
                for i in 0..3 {
                    us[i] = u[i].clamp(-lim[i], lim[i]);
                    sat[i] = us[i] != u[i];
                }
                self.u_applied = us;
                self.last_g2 = Some((model.g2, us));
                self.status.u_raw = u;
                // airspeed hold
                let e = v_cmd - m.vt_mps;
                let throttle_p = self.trim.throttle + self.settings.airspeed_kp * e;
                if dt_ok && self.initialized {
                    let next = self.airspeed_integral + self.settings.airspeed_ki * e * dt;
                    // conditional integration: do not wind up against the throttle stops
                    if (0.0..=1.0).contains(&(throttle_p + next)) {
                        self.airspeed_integral = next;
                    }
                }
                let throttle = (throttle_p + self.airspeed_integral).clamp(0.0, 1.0);
                if dt_ok && self.initialized {
                    let e_eng = &self.nominal.airframe().engine;
                    self.power_pct = advance_power(e_eng, self.power_pct, throttle, dt);
                }
                self.initialized = true;
                AircraftOutput { surfaces: Surfaces::from_vector(&us), throttle, saturated: sat, fault: false }
            }
            Err(StepError::InvalidDt { dt }) => {
                tracing::warn!(dt, "invalid controller dt; holding the last output");
                self.status.output
            }
            Err(e) => {
                // The core kept the weights of the last good step; only the filters restart.
                tracing::error!(error = ?e, "non-finite controller output: filters reset, commanding trim");
                self.reset_filters();
                self.u_applied = self.trim.surfaces.to_vector();
                self.trim_output()
            }
        };
        self.status.core = *self.core.status();
        self.status.x1 = x1;
        self.status.x2 = x2;
        self.status.command = cmd;
        self.status.yc = yc;
        self.status.yc_dot = yc_dot;
        self.status.model = Some(model);
        self.status.effectiveness = self.theta;
        self.status.output = out;
        self.status.clamped = clamped;
        self.status.faults = self.core.fault_count();
        out
    }
}

fn check_effectiveness(s: &AircraftSettings) -> Result<(), ConfigError> {
    let ok = |v: f64| v.is_finite() && v >= 0.0;
    for (what, v) in [("effectiveness gain", s.effectiveness_gain), ("effectiveness sigma", s.effectiveness_sigma)] {
        if !ok(v) {
            return Err(ConfigError::NonPositive { what, value: v });
        }
    }
    if !(s.effectiveness_min > 0.0
        && s.effectiveness_min <= 1.0
        && s.effectiveness_max >= 1.0
        && s.effectiveness_max.is_finite())
    {
        return Err(ConfigError::NonPositive {
            what: "effectiveness bounds (need 0 < min <= 1 <= max)",
            value: s.effectiveness_min,
        });
    }
    Ok(())
}

fn inverse_or_nan(g: &nalgebra::Matrix3<f64>) -> nalgebra::Matrix3<f64> {
    g.try_inverse().unwrap_or_else(|| nalgebra::Matrix3::repeat(f64::NAN))
}

fn advance_power(engine: &Engine, power: f64, throttle: f64, dt: f64) -> f64 {
    (power + engine.power_rate(power, engine.gearing_pct(throttle)) * dt).clamp(0.0, 100.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sp(alpha_deg: f64, mu_rad: f64, v: f64) -> Setpoint {
        Setpoint { alpha_rad: alpha_deg.to_radians(), beta_rad: 0.0, mu_rad, airspeed_mps: v }
    }

    #[test]
    fn a_nan_setpoint_channel_keeps_the_last_command_and_never_reaches_the_throttle() {
        let a = Airframe::f16();
        let trim = TrimPoint { surfaces: Surfaces::default(), throttle: 0.14 };
        let mut c = AircraftController::new(AircraftSettings::default(), &a, trim).expect("controller");
        let m = Measurement {
            vt_mps: 238.9,
            alpha_rad: 0.037,
            beta_rad: 0.0,
            phi_rad: 0.0,
            theta_rad: 0.037,
            omega_b_radps: Vector3::zeros(),
            alt_m: 3048.0,
        };
        let first = c.update(&m, &sp(3.0, 0.2, 250.0), 0.005);
        assert!(first.throttle.is_finite());
        let nan = Setpoint { alpha_rad: f64::NAN, beta_rad: 0.0, mu_rad: f64::NAN, airspeed_mps: f64::NAN };
        for _ in 0..10 {
            let out = c.update(&m, &nan, 0.005);
            assert!(!out.fault && out.throttle.is_finite(), "{out:?}");
            assert!(out.surfaces.to_vector().iter().all(|v| v.is_finite()));
        }
        let st = c.status();
        assert!((st.command[0] - 3f64.to_radians()).abs() < 1e-12 && (st.command[2] - 0.2).abs() < 1e-12);
        assert_eq!(c.core().fault_count(), 0);
    }

    #[test]
    fn a_parameter_write_that_rebuilds_the_networks_keeps_the_adaptation_freeze() {
        let trim = TrimPoint { surfaces: Surfaces::default(), throttle: 0.14 };
        let mut c = AircraftController::new(AircraftSettings::default(), &Airframe::f16(), trim).expect("controller");
        c.set_adaptation_frozen(true);
        let mut s = *c.settings();
        s.rbf_width = 2.0; // a layout change: the core is rebuilt
        c.set_settings(s).expect("valid settings");
        assert!(c.core().is_frozen(), "a rebuild re-enabled learning");
        c.set_adaptation_frozen(false);
        s.rbf_width = 3.0;
        c.set_settings(s).expect("valid settings");
        assert!(!c.core().is_frozen());
    }

    #[test]
    fn setpoints_are_clamped_to_the_envelope_and_wrapping_mu_is_not_clamping() {
        let lim = |s: &Setpoint| s.clamped(-5f64.to_radians(), 25f64.to_radians(), 0.2, 1.4, 120.0, 320.0);
        // Inside: nothing clamped, even for μ values that wrapping changes in the last bit.
        for mu_deg in [20.0f64, -20.0, 33.3, -79.9] {
            let (x, v, clamped) = lim(&sp(3.0, mu_deg.to_radians(), 238.9));
            assert!(!clamped, "μ {mu_deg}° flagged as clamped");
            assert!((x[2] - mu_deg.to_radians()).abs() < 1e-15 && v == 238.9);
        }
        // One turn away is the same angle, not a clamp.
        let (x, _, clamped) = lim(&sp(3.0, 20f64.to_radians() + std::f64::consts::TAU, 238.9));
        assert!(!clamped && (x[2] - 20f64.to_radians()).abs() < 1e-12);
        // Outside: clamped to the edge, and said so.
        let (x, v, clamped) = lim(&sp(40.0, 2.0, 400.0));
        assert!(clamped);
        assert_eq!((x[0], x[2], v), (25f64.to_radians(), 1.4, 320.0));
    }
}
