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

use super::reference::{AirspeedHold, Envelope, Reference, ReferenceOutput, ReferenceSettings};
use super::{
    check_non_negative, check_positive, AdaptationConfig, BlockConfig, BlockModel, Cfbs, CfbsConfig, CfbsInput,
    CfbsStatus, CommandFilterConfig, ConfigError, PrefilterKind, Rbf, StepError, UpdateLaw,
};

/// The low-pass on the aero-scale estimate's residual and regressor, rad/s.
const AERO_SCALE_FILTER_RADPS: f64 = 0.5;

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
    /// Low-pass on the fed-forward ẋ2c of [p, q, r], rad/s (0 = none).
    pub filter_feedforward_lowpass_radps: [f64; 3],
    /// The envelope and the reference prefilter (shared with every baseline).
    pub reference: ReferenceSettings,
    /// Compensate actuator saturation in ξ2 (u_sat − u).
    pub saturation_compensation: bool,
    /// Aerodynamic scale of the nominal model (2 = the paper's 100 % error).
    pub aero_scale: f64,
    /// Surface limits [δa, δe, δr], rad.
    pub surface_limit: [f64; 3],
    /// The airspeed hold (shared with every baseline).
    pub airspeed_hold: AirspeedHold,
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
    /// Adaptive bias of the first block, gain Γb, 1/s²: b̂1 is added to the nominal f1 and
    /// learns ḃ1 = Γb z1 (the constant part of Δ1, without σ1's leak; V₁ += ½ b̃ᵀb̃/Γb), within
    /// ±`bias1_max_radps` (projection); frozen with the networks. 0 = off (the paper).
    pub bias1_gain: f64,
    /// Bound on each channel of b̂1, rad/s.
    pub bias1_max_radps: f64,
    /// The first block's disturbance observer: bandwidth ωd of d̂1 on [α, β, μ], rad/s (0 = off,
    /// the paper).
    /// d̂1 low-passes what the model misses in the measured ẋ1 (filtered differences of
    /// [α, β, μ]): d̂1̇ = ωd (ẋ1 − f1 − g1 x2 − Ŵ1ᵀζ1 − d̂1), and is added to the nominal f1.
    /// Unlike b̂1 (an integral of z1) it sees only the model error and the disturbance, not the
    /// inner loop's lag. A filter, not a learnt estimate: it keeps running while adaptation is
    /// frozen (a pause after a bad state), and the baselines without estimation turn it off.
    pub observer1_bandwidth_radps: [f64; 3],
    /// The order of d̂1's low-pass: 1 (one lag at ωd) or 2 (two lags at ωd in series,
    /// critically damped). The residual is a difference of measured angles, so its noise is
    /// white up to the frame rate; the second lag rolls it off as 1/ω² instead of 1/ω, for
    /// the same lag at the disturbances' frequencies at about twice the bandwidth.
    pub observer1_order: u8,
    /// Bumpless engagement of d̂1 and d̂2: at the first sample after construction or a full
    /// reset the state is taken as steady (ẋ = 0), so each observer starts at the model's
    /// residual there instead of at 0 and the first commands carry no step from the model
    /// error. A filter reset (a gap) keeps the estimates.
    pub observer_warm_start: bool,
    /// Bound on each channel of d̂1, rad/s.
    pub observer1_max_radps: f64,
    /// Online estimate of the nominal model's overall aerodynamic scale (1/s; 0 = off): ŝ
    /// multiplies `aero_scale` and learns from the α channel's residual (the measured α̇ against
    /// f1 + g1 x2 + Ŵ1ᵀζ1 + b̂1), whose sensitivity to ŝ is the lift's, φ = −L/(m V cos β):
    /// ŝ̇ = Γs r φ/(φ² + ε²) (normalised gradient), within [`aero_scale_min`, `aero_scale_max`];
    /// frozen with the networks. The model's forces, moments and control derivatives all take
    /// ŝ, so a mis-scaled aerodynamic model (or dynamic pressure) seen in the lift also fixes g2.
    pub aero_scale_gain: f64,
    /// Lower bound of ŝ (projection).
    pub aero_scale_min: f64,
    /// Upper bound of ŝ (projection).
    pub aero_scale_max: f64,
    /// The second block's disturbance observer: bandwidth of d̂2 on [p, q, r], rad/s (0 = off):
    /// d̂2̇ = ωd2 (ẋ2 − f2 − g2 u − Ŵ2ᵀζ2 − d̂2), with ẋ2 from filtered gyro differences and u
    /// the surfaces the assumed actuators reach; added to the nominal f2. Like d̂1 it keeps
    /// running while adaptation is frozen.
    pub observer2_bandwidth_radps: [f64; 3],
    /// Bound on each channel of d̂2, rad/s².
    pub observer2_max_radps2: f64,
    /// The last block: the paper's backstepping step, or incremental NDI (the `indi` baseline).
    pub inner_loop: InnerLoop,
    /// The surface actuators the controller assumes: first-order bandwidth, rad/s (0 = none:
    /// the surfaces are where they were commanded, the paper). With a model, the surfaces it
    /// predicts drive the nominal f2 and the saturation compensation in ξ2, so the
    /// compensated error z2 discounts the actuators' lag and rate limiting.
    pub actuator_bandwidth_radps: f64,
    /// The assumed actuators' rate limit, deg/s (used with `actuator_bandwidth_radps`).
    pub actuator_rate_degps: f64,
    /// The gain-margin monitor (needs the actuator model): a surface whose command swings both
    /// ways by more than this beyond what the assumed actuator reaches, within
    /// `oscillation_window_s`, is taken as more effective than the nominal model says, and its
    /// θ̂ rises; deg (0 = off).
    pub oscillation_amplitude_deg: f64,
    /// How fast θ̂ rises per unit of excess amplitude (relative to the threshold), 1/s.
    pub oscillation_gain: f64,
    /// The window of the monitor's peak detectors, s.
    pub oscillation_window_s: f64,
    /// The time constant of θ̂'s return to 1 once the oscillation has stopped, s.
    pub oscillation_recovery_s: f64,
    /// The monitor's low-pass on the command-vs-actuator difference before its peak detectors,
    /// rad/s (0 = none): a limit cycle runs at 1–3 Hz, the angle noise the command carries at
    /// the frame rate, and unfiltered that noise alone can swing past the threshold.
    pub oscillation_filter_radps: f64,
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
    /// The command filter that turns the outer loop's virtual control into [p, q, r]
    /// commands (ω, ζ, the limits and the feed-forward low-pass of these settings).
    pub fn command_filter(&self) -> CommandFilterConfig<3> {
        CommandFilterConfig {
            omega: self.filter_omega,
            zeta: self.filter_zeta,
            mag_limit: SVector::repeat(self.filter_rate_cmd_limit),
            rate_limit: SVector::repeat(self.filter_accel_limit),
            feedforward_lowpass: Vector3::from(self.filter_feedforward_lowpass_radps),
        }
    }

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
            filter_feedforward_lowpass_radps: [0.0; 3],
            reference: ReferenceSettings {
                envelope: Envelope::default(),
                prefilter: PrefilterKind::FirstOrder,
                prefilter_tau_s: 0.5,
            },
            saturation_compensation: false,
            aero_scale: 2.0,
            surface_limit: [25f64.to_radians(); 3],
            airspeed_hold: AirspeedHold::default(),
            xcg: 0.35,
            effectiveness_gain: 0.0,
            effectiveness_min: 0.3,
            effectiveness_max: 3.0,
            effectiveness_sigma: 0.0,
            bias1_gain: 0.0,
            bias1_max_radps: 0.5,
            observer1_bandwidth_radps: [0.0; 3],
            observer1_order: 1,
            observer_warm_start: false,
            observer1_max_radps: 0.5,
            observer2_bandwidth_radps: [0.0; 3],
            observer2_max_radps2: 5.0,
            aero_scale_gain: 0.0,
            aero_scale_min: 0.33,
            aero_scale_max: 3.0,
            inner_loop: InnerLoop::Backstepping,
            actuator_bandwidth_radps: 0.0,
            actuator_rate_degps: 60.0,
            oscillation_amplitude_deg: 0.0,
            oscillation_gain: 2.0,
            oscillation_window_s: 0.5,
            oscillation_recovery_s: 10.0,
            oscillation_filter_radps: 0.0,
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
            reference: ReferenceSettings {
                envelope: Envelope::default(),
                prefilter: PrefilterKind::SecondOrder,
                prefilter_tau_s: 0.33,
            },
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
            // `cfbs tune params/campaigns/tuning.toml` (300 runs, 61 evaluations) from the
            // previous defaults (k1 = (5, 3, 4), k2 = (10, 12, 8), ω = 40, Γ1 = 0.3) with the
            // actuator model on: 8 departures → 0 there. A slower outer loop over a faster
            // inner one (the timescale separation backstepping relies on) survives a nominal
            // g2 off by 2× either way, 10 rad/s actuators and 20 ms of delay. k1α then
            // halved by the tune with the estimators below (2.5 → 1.25).
            k1: [1.25, 3.0, 1.682],
            k2: [20.0, 24.0, 8.0],
            // NN1 learns Δ1 as a function of the flight state (α, β, V normalised to the
            // envelope, a 2×2×2 grid): on tracking-error inputs the fast network acted as a
            // high-gain integrator and departed with slow actuators.
            nn_input: NnInput::State,
            nn1_channel_gain: [0.6, 0.15, 0.2523],
            filter_omega: 113.1,
            // the rate-command limits off the paper's 90°/s and 600°/s²: a 100° reversal asks
            // 110°/s of the reference, and at 90°/s the CFBS and INDI alike lag it; 450°/s²
            // keeps a slow aileron from overshooting the stop (README "Rate-command limits and
            // the elevator feed-forward"). The elevator's feed-forward through a 60 rad/s
            // low-pass: ẋ2c of q differentiates d̂1's noise, which jittered the elevator by
            // 2.7° a frame and fired the gain-margin monitor
            filter_rate_cmd_limit: 200f64.to_radians(),
            filter_accel_limit: 450f64.to_radians(),
            filter_feedforward_lowpass_radps: [0.0, 60.0, 0.0],
            // the F-16's actuators (20.2 rad/s, 60°/s) drive f2 and the saturation
            // compensation, so z2 discounts their lag
            actuator_bandwidth_radps: 20.2,
            actuator_rate_degps: 60.0,
            // the gain-margin monitor: a command swinging ±5° beyond what the actuator reaches
            // raises θ̂ of that surface (scales its command down) until the swing stops
            oscillation_amplitude_deg: 5.0,
            // the estimators (README "Observers and the aero-scale estimate"): ŝ finds an
            // overall mis-scaled aerodynamic model from the lift, d̂1 takes the rest of Δ1 on α
            // and μ, d̂2 the moments NN2 learns too slowly; with them the outer loop needs
            // half the gain (k1α 2.5 → 1.25: `cfbs tune` from the hand-picked start, 61
            // evaluations), which keeps the rate-limited corners out of their limit cycle
            aero_scale_gain: 0.55,
            // d̂1 through two lags (the measured angles' noise rolls off as 1/ω², so the
            // bandwidth can triple: 16.8 / 33.6 → 50 / 67.3 rad/s), both observers engaged at
            // the first state's residual (no step from the model error at engagement): the
            // stop-13 lever rows; the tune from there failed validation and was not adopted
            observer1_bandwidth_radps: [50.0, 0.0, 67.3],
            observer1_order: 2,
            observer_warm_start: true,
            observer2_bandwidth_radps: [2.0, 1.61, 2.0],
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
    /// What block 1 adds to the nominal f1 as its estimate of Δ1: the networks' Δ̂1 plus b̂1
    /// and d̂1, rad/s.
    pub delta1_estimate: Vector3<f64>,
    /// The estimate ŝ of the nominal model's aerodynamic scale, relative to `aero_scale`
    /// (1 without one).
    pub aero_scale_estimate: f64,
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
    reference: Reference,
    trim: TrimPoint,
    u_applied: Vector3<f64>,
    /// The surfaces the assumed actuators reach (= `u_applied` without an actuator model), rad.
    u_surface: Vector3<f64>,
    /// The gain-margin monitor's peak detectors of u_applied − u_surface, above and below, rad.
    oscillation_peaks: [Vector3<f64>; 2],
    /// The monitor's low-passed command-vs-actuator difference, rad.
    oscillation_lp: Vector3<f64>,
    /// The exponential step factors of the last dt and settings, so a steady dt costs no `exp`.
    step_factors: StepFactors,
    /// The airspeed hold's integral, throttle.
    airspeed_integral: f64,
    /// The nominal model's engine power (it sees only its own throttle commands), %.
    power_pct: f64,
    /// Control-effectiveness estimate θ̂ per surface (kept across filter resets).
    theta: Vector3<f64>,
    /// The first block's adaptive bias b̂1, rad/s (kept across filter resets).
    bias1: Vector3<f64>,
    /// The first block's disturbance observer d̂1, rad/s.
    observer1: RateObserver,
    /// The second block's disturbance observer d̂2, rad/s².
    observer2: RateObserver,
    /// The estimate ŝ of the nominal model's aerodynamic scale, relative to `aero_scale`.
    aero_scale_estimate: f64,
    /// ŝ's low-passed α residual and lift sensitivity (r̄, φ̄).
    aero_scale_filter: (f64, f64),
    /// The nominal g2 and the surfaces of the last step, for θ̂'s update.
    last_g2: Option<(nalgebra::Matrix3<f64>, Vector3<f64>)>,
    /// INDI: the filtered body rates and surfaces, and the filtered rates of the last step.
    indi: Option<IndiState>,
    initialized: bool,
    status: AircraftStatus,
}

/// The first-order step factors 1 − e^(−ω dt) (and the monitor's decay e^(−dt/T)) of one dt.
#[derive(Debug, Clone, Copy)]
struct StepFactors {
    dt: f64,
    /// The assumed actuators' lag.
    actuator: f64,
    /// The gain-margin monitor's peak decay.
    window: f64,
    /// The gain-margin monitor's low-pass (1 = none).
    oscillation_lp: f64,
    /// d̂1 per channel.
    observer1: Vector3<f64>,
    /// d̂2 per channel.
    observer2: Vector3<f64>,
    /// ŝ's low-pass.
    aero_scale: f64,
}

impl StepFactors {
    fn at(s: &AircraftSettings, dt: f64) -> Self {
        let lag = |w: f64| 1.0 - (-w * dt).exp();
        StepFactors {
            dt,
            actuator: lag(s.actuator_bandwidth_radps),
            window: (-dt / s.oscillation_window_s).exp(),
            oscillation_lp: if s.oscillation_filter_radps > 0.0 { lag(s.oscillation_filter_radps) } else { 1.0 },
            observer1: Vector3::from(s.observer1_bandwidth_radps).map(lag),
            observer2: Vector3::from(s.observer2_bandwidth_radps).map(lag),
            aero_scale: lag(AERO_SCALE_FILTER_RADPS),
        }
    }
}

/// An observer (one lag or two in series) of what a block's model misses in its measured
/// rates: the estimate (kept across filter resets) and the last sample, the state and the model's rate there (None
/// after a reset: the next step only stores).
#[derive(Debug, Clone, Copy, Default)]
struct RateObserver {
    estimate: Vector3<f64>,
    /// The first lag's output when the low-pass is of second order.
    stage: Vector3<f64>,
    last: Option<(Vector3<f64>, Vector3<f64>)>,
    /// Whether the estimate has been set since construction or a full reset (a filter reset
    /// keeps it: it is still the best estimate after a gap).
    started: bool,
}

impl RateObserver {
    /// Keeps the sample (`x`, `model_dot`) and returns the residual over the interval since the
    /// last one (None on the first): the difference of x over `dt` (channel 2 the short way
    /// when `wrap_last`) less the mean of the model's rate at both ends and `added`.
    fn residual(
        &mut self,
        x: &Vector3<f64>,
        model_dot: &Vector3<f64>,
        added: &Vector3<f64>,
        dt: Option<f64>,
        wrap_last: bool,
    ) -> Option<Vector3<f64>> {
        let last = self.last.replace((*x, *model_dot));
        let (dt, (x_prev, m_prev)) = (dt?, last?);
        let mut dx = x - x_prev;
        if wrap_last {
            dx[2] = super::wrap_pi(dx[2]);
        }
        Some(dx / dt - (m_prev + model_dot) * 0.5 - added)
    }

    /// Moves the estimate towards `residual` by `gain` per channel, within ±`max`; a
    /// non-finite step is dropped.
    fn track(&mut self, residual: &Vector3<f64>, gain: &Vector3<f64>, max: f64) {
        let next = self.estimate + (residual - self.estimate).component_mul(gain);
        if next.iter().all(|v| v.is_finite()) {
            self.estimate = next.map(|v| v.clamp(-max, max));
            // a live switch to two lags then starts from where one lag is
            self.stage = self.estimate;
            self.started = true;
        }
    }

    /// Bumpless engagement: on the very first sample the state is taken as steady (ẋ = 0), so
    /// the estimate starts at the residual −(model's rate + `added`) on the channels whose
    /// bandwidth is not 0, weighted by `fade`, within ±`max`; once the estimate has been set
    /// (here or by tracking) later calls do nothing until a full reset.
    fn warm(
        &mut self,
        model_dot: &Vector3<f64>,
        added: &Vector3<f64>,
        bandwidth: &[f64; 3],
        fade: &Vector3<f64>,
        max: f64,
    ) {
        if std::mem::replace(&mut self.started, true) {
            return;
        }
        let on = Vector3::from(*bandwidth).map(|w| f64::from(u8::from(w > 0.0)));
        let start = (-(model_dot + added)).component_mul(&on).component_mul(fade);
        if start.iter().all(|v| v.is_finite()) {
            self.estimate = start.map(|v| v.clamp(-max, max));
            self.stage = self.estimate;
        }
    }

    /// As [`track`](Self::track) through two lags in series: the first towards `residual`,
    /// the estimate towards the first; both within ±`max`.
    fn track2(&mut self, residual: &Vector3<f64>, gain: &Vector3<f64>, max: f64) {
        let stage = self.stage + (residual - self.stage).component_mul(gain);
        let next = self.estimate + (stage - self.estimate).component_mul(gain);
        if stage.iter().chain(next.iter()).all(|v| v.is_finite()) {
            self.stage = stage.map(|v| v.clamp(-max, max));
            self.estimate = next.map(|v| v.clamp(-max, max));
            self.started = true;
        }
    }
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
    let filter = s.command_filter();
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
        check_positive(settings.aero_scale, "aero_scale")?;
        check_effectiveness(&settings)?;
        let mut core = Cfbs::new(core_config(&settings)?)?;
        core.set_channel_gain(0, Vector3::from(settings.nn1_channel_gain))?;
        core.set_channel_sigma(0, Vector3::from(settings.nn1_channel_sigma))?;
        core.set_channel_gain(1, Vector3::from(settings.nn2_channel_gain))?;
        settings.airspeed_hold.validate()?;
        let reference = Reference::new(settings.reference)?;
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
            reference,
            trim,
            u_applied: trim.surfaces.to_vector(),
            u_surface: trim.surfaces.to_vector(),
            oscillation_peaks: [Vector3::zeros(); 2],
            oscillation_lp: Vector3::zeros(),
            step_factors: StepFactors::at(&settings, f64::NAN),
            airspeed_integral: 0.0,
            power_pct,
            theta: Vector3::repeat(1.0),
            bias1: Vector3::zeros(),
            observer1: RateObserver::default(),
            observer2: RateObserver::default(),
            aero_scale_estimate: 1.0,
            aero_scale_filter: (0.0, 0.0),
            last_g2: None,
            indi: None,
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
                delta1_estimate: Vector3::zeros(),
                aero_scale_estimate: 1.0,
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
        s.reference.validate()?;
        s.airspeed_hold.validate()?;
        check_positive(s.aero_scale, "aero_scale")?;
        for &v in &s.nn1_channel_sigma {
            check_non_negative(v, "nn1 channel sigma multiplier")?;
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
            self.core.set_filter_config(1, s.command_filter())?;
            self.core.set_update_law(s.update_law);
            self.core.set_saturation_compensation(s.saturation_compensation);
        }
        self.reference.set_settings(s.reference)?;
        self.step_factors.dt = f64::NAN;
        if s.aero_scale != self.settings.aero_scale {
            self.nominal.aero_scale_mut().overall = s.aero_scale * self.aero_scale_estimate;
        }
        self.settings = s;
        Ok(())
    }

    fn nn_inputs(&self, m: &Measurement, x1: &Vector3<f64>, x2: &Vector3<f64>) -> [SVector<f64, 3>; 2] {
        match self.settings.nn_input {
            NnInput::TrackingError => {
                let st = self.core.status();
                if self.initialized {
                    // x̃ of this step: x1 − yc and x2 − x2c (the filter's current output)
                    let mut e1 = x1 - self.reference.yc();
                    e1[2] = super::wrap_pi(e1[2]);
                    [e1, x2 - st.xc[1]]
                } else {
                    [SVector::zeros(), SVector::zeros()]
                }
            }
            NnInput::State => {
                let z = self.settings.reference.envelope.normalise(m.alpha_rad, m.beta_rad, m.vt_mps);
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
        self.nominal.strict_feedback(&air, &Surfaces::from_vector(&self.u_surface), self.settings.xcg)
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
        self.observer1.last = None;
        self.observer2.last = None;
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
        self.bias1 = Vector3::zeros();
        self.observer1 = RateObserver::default();
        self.observer2 = RateObserver::default();
        self.set_aero_scale_estimate(1.0);
        self.aero_scale_filter = (0.0, 0.0);
        self.oscillation_peaks = [Vector3::zeros(); 2];
        self.oscillation_lp = Vector3::zeros();
        self.last_g2 = None;
        self.initialized = false;
    }

    /// The control-effectiveness estimate θ̂.
    pub fn effectiveness(&self) -> &Vector3<f64> {
        &self.theta
    }

    /// The first block's adaptive bias b̂1, rad/s.
    pub fn bias1(&self) -> &Vector3<f64> {
        &self.bias1
    }

    /// The first block's disturbance observer d̂1, rad/s.
    pub fn observer1(&self) -> &Vector3<f64> {
        &self.observer1.estimate
    }

    /// d̂1 over the last interval [t_{k−1}, t_k]: the measured ẋ1 there is the (μ-wrapped)
    /// difference of x1; the model's is the mean of f1 + g1 x2 at both ends plus what block 1
    /// already adds to it (the networks' Δ̂1 and b̂1 of t_{k−1}). d̂1 moves towards their
    /// difference by 1 − e^(−ωd dt), within ±d_max. `dt` is None on the first step after a
    /// reset (it then only keeps the sample). ŝ learns from the same residual.
    fn update_observer(&mut self, m: &Measurement, x1: &Vector3<f64>, model: &StrictFeedback, dt: Option<f64>) {
        let s = &self.settings;
        if s.observer1_bandwidth_radps == [0.0; 3] && s.aero_scale_gain == 0.0 {
            return;
        }
        let model_dot = model.f1 + model.g1 * m.omega_b_radps;
        let added = self.core.status().delta_hat[0] + self.bias1;
        // μ is undefined at a vertical flight path, and its measured rate jumps there:
        // the μ channel fades out as cos²γ
        let cos_gamma = model.cos_gamma;
        let fade = Vector3::new(1.0, 1.0, cos_gamma * cos_gamma);
        let (Some(residual), Some(dt)) = (self.observer1.residual(x1, &model_dot, &added, dt, true), dt) else {
            if s.observer_warm_start {
                self.observer1.warm(&model_dot, &added, &s.observer1_bandwidth_radps, &fade, s.observer1_max_radps);
            }
            return;
        };
        self.update_aero_scale(residual[0], model, m.vt_mps, dt);
        let a = self.step_factors(dt).observer1.component_mul(&fade);
        let max = self.settings.observer1_max_radps;
        if self.settings.observer1_order == 2 {
            self.observer1.track2(&residual, &a, max);
        } else {
            self.observer1.track(&residual, &a, max);
        }
    }

    /// The second block's disturbance observer d̂2, rad/s².
    pub fn observer2(&self) -> &Vector3<f64> {
        &self.observer2.estimate
    }

    /// d̂2 over the last interval, as d̂1 (without the μ fade): the measured ẋ2 is the
    /// difference of the gyros; the model's the mean of f2 + g2 u at both ends (u the surfaces
    /// the assumed actuators reach) plus the networks' Δ̂2 of t_{k−1}.
    fn update_observer2(&mut self, x2: &Vector3<f64>, model: &StrictFeedback, dt: Option<f64>) {
        if self.settings.observer2_bandwidth_radps == [0.0; 3] {
            return;
        }
        let model_dot = model.f2 + model.g2 * self.u_surface;
        let added = self.core.status().delta_hat[1];
        let (Some(residual), Some(dt)) = (self.observer2.residual(x2, &model_dot, &added, dt, false), dt) else {
            let s = &self.settings;
            if s.observer_warm_start {
                let no_fade = Vector3::repeat(1.0);
                self.observer2.warm(&model_dot, &added, &s.observer2_bandwidth_radps, &no_fade, s.observer2_max_radps2);
            }
            return;
        };
        let a = self.step_factors(dt).observer2;
        self.observer2.track(&residual, &a, self.settings.observer2_max_radps2);
    }

    /// The nominal model's aerodynamic scale estimate ŝ (relative to `aero_scale`).
    pub fn aero_scale_estimate(&self) -> f64 {
        self.aero_scale_estimate
    }

    fn set_aero_scale_estimate(&mut self, s: f64) {
        self.aero_scale_estimate = s;
        self.nominal.aero_scale_mut().overall = self.settings.aero_scale * s;
    }

    /// ŝ over the last interval from the α residual `r` that d̂1 does not already take:
    /// ŝ̇ = Γs r φ/(φ² + ε²), φ = −L/(m V cos β) per unit of ŝ, within its bounds.
    fn update_aero_scale(&mut self, r: f64, model: &StrictFeedback, vt_mps: f64, dt: f64) {
        if self.settings.aero_scale_gain == 0.0 || self.core.is_frozen() {
            return;
        }
        let w = &model.wind;
        let mass = self.nominal.airframe().mass.mass_kg;
        let phi = -w.lift_n / (mass * vt_mps.max(1.0) * model.cos_beta) / self.aero_scale_estimate;
        // both low-passed below the disturbances' band, so ŝ learns the steady lift error
        let a = self.step_factors(dt).aero_scale;
        let (rf, pf) = self.aero_scale_filter;
        let (rf, pf) = (rf + (r - rf) * a, pf + (phi - pf) * a);
        if !(rf.is_finite() && pf.is_finite()) {
            return;
        }
        self.aero_scale_filter = (rf, pf);
        const EPS: f64 = 0.005;
        let s = &self.settings;
        let next = self.aero_scale_estimate + s.aero_scale_gain * dt * rf * pf / (pf * pf + EPS * EPS);
        if next.is_finite() {
            let next = next.clamp(s.aero_scale_min, s.aero_scale_max);
            self.set_aero_scale_estimate(next);
        }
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

    /// b̂1 over the last interval: ḃ1 = Γb z1, each channel within ±b_max; frozen with the networks.
    fn update_bias(&mut self, z1: &Vector3<f64>, dt: f64) {
        let s = &self.settings;
        if s.bias1_gain == 0.0 || self.core.is_frozen() {
            return;
        }
        let next = self.bias1 + z1 * (s.bias1_gain * dt);
        if next.iter().all(|v| v.is_finite()) {
            self.bias1 = next.map(|v| v.clamp(-s.bias1_max_radps, s.bias1_max_radps));
        }
    }

    /// The gain-margin monitor over the last interval (after the actuators): per surface, the
    /// peaks above and below of e = u_applied − u_surface decay over the window; their smaller
    /// one, a, is the amplitude of an oscillation the actuator cannot follow. θ̂ rises while a
    /// exceeds the threshold a₀ and returns to 1 otherwise:
    /// θ̂̇ = Γo θ̂ max(0, a − a₀)/a₀ − (θ̂ − 1)/τr, within [1, θmax]. A
    /// larger θ̂ scales that surface's command down (g2 = g2n diag(θ̂)). Not a Lyapunov law:
    /// a gain-margin heuristic in the spirit of ArduPilot's slew-rate gain limiter (SMAX), which
    /// needs oscillation both ways, so a step that the actuators lag does not count.
    fn monitor_oscillation(&mut self, dt: f64) {
        if self.settings.oscillation_amplitude_deg == 0.0 || self.settings.actuator_bandwidth_radps == 0.0 {
            return;
        }
        let f = self.step_factors(dt);
        let (decay, lp) = (f.window, f.oscillation_lp);
        let s = &self.settings;
        let a0 = s.oscillation_amplitude_deg.to_radians();
        let [up, down] = &mut self.oscillation_peaks;
        for i in 0..3 {
            let raw = self.u_applied[i] - self.u_surface[i];
            let e = if lp < 1.0 { self.oscillation_lp[i] + (raw - self.oscillation_lp[i]) * lp } else { raw };
            if e.is_finite() {
                self.oscillation_lp[i] = e;
            }
            up[i] = (up[i] * decay).max(e);
            down[i] = (down[i] * decay).max(-e);
            let a = up[i].min(down[i]);
            let th = self.theta[i];
            let rate = s.oscillation_gain * th * ((a - a0) / a0).max(0.0) - (th - 1.0) / s.oscillation_recovery_s;
            // never below 1 by its own recovery, never above θmax by its rise (θ̂'s own law, when
            // on, may have put it outside)
            let next = (th + rate * dt).clamp(th.min(1.0), s.effectiveness_max.max(th));
            if next.is_finite() {
                self.theta[i] = next;
            }
        }
    }

    /// The step factors for `dt`, computed when dt changes.
    #[inline]
    fn step_factors(&mut self, dt: f64) -> &StepFactors {
        if self.step_factors.dt != dt {
            self.refresh_step_factors(dt);
        }
        &self.step_factors
    }

    #[cold]
    #[inline(never)]
    fn refresh_step_factors(&mut self, dt: f64) {
        self.step_factors = StepFactors::at(&self.settings, dt);
    }

    /// The assumed actuators over the last interval: first order towards the last command,
    /// at most `actuator_rate`.
    fn advance_actuators(&mut self, dt: f64) {
        if self.settings.actuator_bandwidth_radps == 0.0 {
            return;
        }
        let a = self.step_factors(dt).actuator;
        let max = self.settings.actuator_rate_degps.to_radians() * dt;
        for i in 0..3 {
            let step = ((self.u_applied[i] - self.u_surface[i]) * a).clamp(-max, max);
            self.u_surface[i] += step;
        }
    }

    /// One control step: `dt` is the time since the previous step (ignored on the first).
    pub fn update(&mut self, m: &Measurement, sp: &Setpoint, dt: f64) -> AircraftOutput {
        let advance = (self.initialized && dt.is_finite() && dt > 0.0).then_some(dt);
        if let Some(dt) = advance {
            self.advance_actuators(dt);
            self.monitor_oscillation(dt);
        }
        // the model's wind axes carry μ of the measured (α, β, φ, θ)
        let model = self.nominal_model(m);
        let x1 = Vector3::new(m.alpha_rad, m.beta_rad, model.wind.mu_rad);
        let x2 = m.omega_b_radps;
        let ReferenceOutput { command: cmd, airspeed_mps: v_cmd, clamped, yc, yc_dot } =
            self.reference.step(sp, &x1, m.vt_mps, !self.initialized, advance);

        if let Some(dt) = advance {
            let z = self.core.status().z;
            self.update_effectiveness(&z[1], dt);
            self.update_bias(&z[0], dt);
        }
        self.update_observer(m, &x1, &model, advance);
        self.update_observer2(&x2, &model, advance);
        // the last block flies g2 = g2n·diag(θ̂): u = diag(θ̂)⁻¹ g2n⁻¹ v
        let g2 = model.g2 * nalgebra::Matrix3::from_diagonal(&self.theta);
        let bm = BlockModel {
            f: [model.f1 + self.bias1 + self.observer1.estimate, model.f2 + self.observer2.estimate],
            g: [model.g1, g2],
            g_inv: [model.g1_inv, inverse_or_nan(&g2)],
        };
        let input =
            CfbsInput { x: [x1, x2], yc, yc_dot, nn_input: self.nn_inputs(m, &x1, &x2), u_applied: self.u_surface };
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
                if self.settings.actuator_bandwidth_radps == 0.0 || !self.initialized {
                    self.u_surface = us;
                }
                self.last_g2 = Some((model.g2, us));
                self.status.u_raw = u;
                let (throttle, integral) = self.settings.airspeed_hold.throttle(
                    self.trim.throttle,
                    v_cmd,
                    m.vt_mps,
                    self.airspeed_integral,
                    advance,
                );
                self.airspeed_integral = integral;
                if let Some(dt) = advance {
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
                self.u_surface = self.u_applied;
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
        self.status.delta1_estimate = self.status.core.delta_hat[0] + self.bias1 + self.observer1.estimate;
        self.status.aero_scale_estimate = self.aero_scale_estimate;
        self.status.output = out;
        self.status.clamped = clamped;
        self.status.faults = self.core.fault_count();
        out
    }
}

fn check_effectiveness(s: &AircraftSettings) -> Result<(), ConfigError> {
    check_non_negative(s.effectiveness_gain, "effectiveness gain")?;
    check_non_negative(s.effectiveness_sigma, "effectiveness sigma")?;
    check_non_negative(s.bias1_gain, "first-block bias gain")?;
    check_positive(s.bias1_max_radps, "first-block bias bound")?;
    for w in s.observer1_bandwidth_radps {
        check_non_negative(w, "first-block observer bandwidth")?;
    }
    check_positive(s.observer1_max_radps, "first-block observer bound")?;
    if !matches!(s.observer1_order, 1 | 2) {
        return Err(ConfigError::NonPositive {
            what: "first-block observer order (1 or 2)",
            value: f64::from(s.observer1_order),
        });
    }
    for w in s.observer2_bandwidth_radps {
        check_non_negative(w, "second-block observer bandwidth")?;
    }
    check_positive(s.observer2_max_radps2, "second-block observer bound")?;
    check_non_negative(s.aero_scale_gain, "aero scale estimate gain")?;
    if !(s.aero_scale_min > 0.0 && s.aero_scale_min <= 1.0 && s.aero_scale_max >= 1.0 && s.aero_scale_max.is_finite()) {
        return Err(ConfigError::NonPositive {
            what: "aero scale estimate bounds (need 0 < min <= 1 <= max)",
            value: s.aero_scale_min,
        });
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
    check_non_negative(s.actuator_bandwidth_radps, "actuator model bandwidth")?;
    check_positive(s.actuator_rate_degps, "actuator model rate limit")?;
    check_non_negative(s.oscillation_amplitude_deg, "oscillation amplitude")?;
    check_positive(s.oscillation_gain, "oscillation gain")?;
    check_positive(s.oscillation_window_s, "oscillation window")?;
    check_positive(s.oscillation_recovery_s, "oscillation recovery")?;
    check_non_negative(s.oscillation_filter_radps, "oscillation filter bandwidth")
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
        let (mut c, m) = level();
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
        let env = Envelope { beta_max_rad: 0.2, mu_max_rad: 1.4, ..Envelope::default() };
        let lim = |s: &Setpoint| env.clamp(s);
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

    fn level() -> (AircraftController, Measurement) {
        let a = Airframe::f16();
        let trim = TrimPoint { surfaces: Surfaces::default(), throttle: 0.14 };
        let c = AircraftController::new(AircraftSettings::default(), &a, trim).expect("controller");
        let m = Measurement {
            vt_mps: 238.9,
            alpha_rad: 0.037,
            beta_rad: 0.0,
            phi_rad: 0.0,
            theta_rad: 0.037,
            omega_b_radps: Vector3::zeros(),
            alt_m: 3048.0,
        };
        (c, m)
    }

    /// The level measurement, the airframe and the trim the estimator tests fly.
    fn rig() -> (Measurement, Airframe, TrimPoint) {
        (level().1, Airframe::f16(), TrimPoint { surfaces: Surfaces::default(), throttle: 0.14 })
    }

    #[test]
    fn the_first_block_observer_low_passes_the_model_residual_of_the_measured_rates() {
        let (m, a, trim) = rig();
        let dt = 0.005;
        let settings = |bw: [f64; 3], max: f64| AircraftSettings {
            observer1_bandwidth_radps: bw,
            observer1_max_radps: max,
            // NN1 does not learn, so Δ̂1 stays 0 and d̂1 alone takes the residual; the model
            // keeps its scale
            nn1_channel_gain: [0.0; 3],
            aero_scale_gain: 0.0,
            observer2_bandwidth_radps: [0.0; 3],
            // one lag, from 0 (the second order and the bumpless start have their own tests)
            observer1_order: 1,
            observer_warm_start: false,
            ..AircraftSettings::default()
        };
        let hold = sp(m.alpha_rad.to_degrees(), 0.0, 238.9);

        // the measured x1 does not move (ẋ1 = 0) and x2 = 0, so the residual over each interval is
        // −(f1 before + f1 after)/2: replay d̂1's recursion from the model the controller used
        let bw = [5.0, 0.0, 20.0];
        let mut c = AircraftController::new(settings(bw, 10.0), &a, trim).expect("controller");
        let mut expect = Vector3::zeros();
        let mut last_f1: Option<Vector3<f64>> = None;
        for _ in 0..400 {
            c.update(&m, &hold, dt);
            let model = c.status().model.expect("model");
            if let Some(prev) = last_f1 {
                let cg = model.wind.gamma_rad.cos();
                let gain = Vector3::new(
                    1.0 - (-bw[0] * dt).exp(),
                    1.0 - (-bw[1] * dt).exp(),
                    (1.0 - (-bw[2] * dt).exp()) * cg * cg,
                );
                expect += (-(prev + model.f1) * 0.5 - expect).component_mul(&gain);
            }
            last_f1 = Some(model.f1);
        }
        let d = *c.observer1();
        assert!((d - expect).norm() < 1e-12, "{d} vs {expect}");
        let f1 = c.status().model.expect("model").f1;
        assert!(f1[0].abs() > 1e-3, "the level state is off the nominal trim: f1 = {f1}");
        assert!((d[0] + f1[0]).abs() < 0.01 * f1[0].abs(), "2 s at 5 rad/s converge: {d} vs −{f1}");
        assert_eq!(d[1], 0.0, "a channel at bandwidth 0 stays off");

        // a filter, not a learnt estimate: it runs on while adaptation is frozen, and ŝ (learnt)
        // does not; bounded by the projection
        let mut c = AircraftController::new(settings(bw, 10.0), &a, trim).expect("controller");
        c.set_adaptation_frozen(true);
        for _ in 0..400 {
            c.update(&m, &hold, dt);
        }
        assert!((*c.observer1() - d).norm() < 1e-3 * d.norm(), "{} vs {d}", c.observer1());
        let learnt = AircraftSettings { aero_scale_gain: 1.0, ..settings(bw, 10.0) };
        let mut c = AircraftController::new(learnt, &a, trim).expect("controller");
        c.set_adaptation_frozen(true);
        for _ in 0..50 {
            c.update(&m, &hold, dt);
        }
        assert_eq!(c.aero_scale_estimate(), 1.0, "ŝ frozen with the networks");
        c.set_adaptation_frozen(false);
        for _ in 0..50 {
            c.update(&m, &hold, dt);
        }
        assert!(c.aero_scale_estimate() != 1.0, "and learning once they are not");
        let mut c = AircraftController::new(settings(bw, 1e-3), &a, trim).expect("controller");
        for _ in 0..400 {
            c.update(&m, &hold, dt);
        }
        assert_eq!(c.observer1()[0].abs(), 1e-3);

        // after a filter reset the first step only keeps the sample: a time gap is no rate
        let before = *c.observer1();
        c.reset_filters();
        let mut moved = m;
        moved.alpha_rad += 0.05;
        c.update(&moved, &hold, dt);
        assert_eq!(*c.observer1(), before);

        // μ through ±180° is a small step, not a 2π jump
        let mut c = AircraftController::new(settings([0.0, 0.0, 5.0], 0.5), &a, trim).expect("controller");
        let level_alpha = Measurement { theta_rad: 0.0, alpha_rad: 0.0, ..m };
        let at = |phi: f64| Measurement { phi_rad: phi, ..level_alpha };
        c.update(&at(std::f64::consts::PI - 0.001), &hold, dt);
        c.update(&at(-std::f64::consts::PI + 0.001), &hold, dt);
        assert!(c.observer1()[2].abs() < 0.05, "{}", c.observer1());

        for bad in [settings([-1.0, 0.0, 0.0], 0.5), settings([1.0, 0.0, 0.0], 0.0)] {
            assert!(AircraftController::new(bad, &a, trim).is_err());
        }
    }

    #[test]
    fn a_bumpless_start_puts_both_observers_at_the_first_states_residual_and_a_gap_keeps_them() {
        let (m, a, trim) = rig();
        let dt = 0.005;
        let settings = |warm: bool| AircraftSettings {
            observer1_bandwidth_radps: [5.0, 0.0, 20.0],
            observer2_bandwidth_radps: [2.0, 2.0, 2.0],
            observer1_max_radps: 10.0,
            observer2_max_radps2: 100.0,
            observer_warm_start: warm,
            nn1_channel_gain: [0.0; 3],
            nn2_channel_gain: [0.0; 3],
            aero_scale_gain: 0.0,
            ..AircraftSettings::default()
        };
        let hold = sp(m.alpha_rad.to_degrees(), 0.0, 238.9);

        let mut c = AircraftController::new(settings(true), &a, trim).expect("controller");
        c.update(&m, &hold, dt);
        let model = c.status().model.expect("model");
        // the state taken as steady: d̂1 = −(f1 + g1 x2) on the channels that are on (γ = 0 here,
        // so μ's fade is 1), d̂2 = −(f2 + g2 u) with u the trim surfaces (0 in this rig)
        let r1 = -(model.f1 + model.g1 * m.omega_b_radps);
        assert!(r1[0].abs() > 1e-3, "the level state is off the nominal trim: {r1}");
        let d1 = *c.observer1();
        assert!((d1[0] - r1[0]).abs() < 1e-12 && (d1[2] - r1[2]).abs() < 1e-12, "{d1} vs {r1}");
        assert_eq!(d1[1], 0.0, "β's observer is off");
        let r2 = -model.f2;
        assert!(r2.norm() > 1e-3, "the nominal moments are not 0 off trim: {r2}");
        assert!((*c.observer2() - r2).norm() < 1e-12, "{} vs {r2}", c.observer2());
        // without it both start at 0
        let mut cold = AircraftController::new(settings(false), &a, trim).expect("controller");
        cold.update(&m, &hold, dt);
        assert_eq!((*cold.observer1(), *cold.observer2()), (Vector3::zeros(), Vector3::zeros()));

        // a gap (filter reset) keeps the estimates: the next sample only restarts the differences
        for _ in 0..20 {
            c.update(&m, &hold, dt);
        }
        let kept = (*c.observer1(), *c.observer2());
        c.reset_filters();
        let mut moved = m;
        moved.alpha_rad += 0.05;
        c.update(&moved, &hold, dt);
        assert_eq!((*c.observer1(), *c.observer2()), kept);
        // turning the bumpless start on in flight does not make a later gap overwrite them
        for _ in 0..20 {
            cold.update(&m, &hold, dt);
        }
        cold.set_settings(settings(true)).expect("live");
        let kept = (*cold.observer1(), *cold.observer2());
        cold.reset_filters();
        cold.update(&moved, &hold, dt);
        assert_eq!((*cold.observer1(), *cold.observer2()), kept);
        // a full reset engages again from the state it sees then
        c.reset();
        c.update(&moved, &hold, dt);
        let model = c.status().model.expect("model");
        let r1 = -(model.f1 + model.g1 * moved.omega_b_radps);
        assert!((c.observer1()[0] - r1[0]).abs() < 1e-12, "{} vs {r1}", c.observer1());
    }

    #[test]
    fn the_second_order_first_block_observer_is_two_lags_in_series_and_rolls_off_noise() {
        let (m, a, trim) = rig();
        let dt = 0.005;
        let settings = |order: u8, bw: f64| AircraftSettings {
            observer1_bandwidth_radps: [bw, 0.0, 0.0],
            observer1_order: order,
            observer1_max_radps: 10.0,
            nn1_channel_gain: [0.0; 3],
            aero_scale_gain: 0.0,
            observer2_bandwidth_radps: [0.0; 3],
            observer_warm_start: false,
            ..AircraftSettings::default()
        };
        let hold = sp(m.alpha_rad.to_degrees(), 0.0, 238.9);

        // replay: the first lag towards the residual −(f1 before + f1 after)/2, d̂1 towards it
        let bw: f64 = 20.0;
        let gain = 1.0 - (-bw * dt).exp();
        let mut c = AircraftController::new(settings(2, bw), &a, trim).expect("controller");
        let (mut stage, mut expect) = (0.0, 0.0);
        let mut last_f1: Option<f64> = None;
        for _ in 0..400 {
            c.update(&m, &hold, dt);
            let f1 = c.status().model.expect("model").f1[0];
            if let Some(prev) = last_f1 {
                stage += (-(prev + f1) * 0.5 - stage) * gain;
                expect += (stage - expect) * gain;
            }
            last_f1 = Some(f1);
        }
        assert!((c.observer1()[0] - expect).abs() < 1e-12, "{} vs {expect}", c.observer1()[0]);
        assert!(expect.abs() > 1e-3, "the level state is off the nominal trim");

        // α jittering by ±0.02° every frame (white at the frame rate): at the same bandwidth
        // the second order passes far less of it into d̂1 than the first
        let jitter = |order: u8| {
            let mut c = AircraftController::new(settings(order, bw), &a, trim).expect("controller");
            let mut d = Vec::new();
            for k in 0..800 {
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                let noisy = Measurement { alpha_rad: m.alpha_rad + sign * 0.02f64.to_radians(), ..m };
                c.update(&noisy, &hold, dt);
                if k >= 400 {
                    d.push(c.observer1()[0]);
                }
            }
            d.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0.0, f64::max)
        };
        let (first, second) = (jitter(1), jitter(2));
        assert!(second < 0.2 * first, "frame-to-frame swing of d̂1: order 2 {second} vs order 1 {first}");

        // a live switch from one lag to two starts from where one lag is: no bump
        let mut c = AircraftController::new(settings(1, bw), &a, trim).expect("controller");
        for _ in 0..400 {
            c.update(&m, &hold, dt);
        }
        let before = c.observer1()[0];
        c.set_settings(settings(2, bw)).expect("live switch");
        c.update(&m, &hold, dt);
        let after = c.observer1()[0];
        assert!((after - before).abs() < 0.01 * before.abs(), "{before} → {after}");

        let bad = AircraftSettings { observer1_order: 3, ..settings(2, bw) };
        assert!(AircraftController::new(bad, &a, trim).is_err());
    }

    #[test]
    fn the_second_block_observer_low_passes_the_model_residual_of_the_gyros() {
        let (m, a, trim) = rig();
        let dt = 0.005;
        let bw = [2.0, 5.0, 0.0];
        // no actuator model (the surfaces are where they were commanded) and NN2 off, so the
        // model's ẋ2 over an interval is f2 + g2 u with u the command of the step before
        let s = AircraftSettings {
            observer2_bandwidth_radps: bw,
            observer2_max_radps2: 50.0,
            nn2_channel_gain: [0.0; 3],
            actuator_bandwidth_radps: 0.0,
            oscillation_amplitude_deg: 0.0,
            aero_scale_gain: 0.0,
            observer1_bandwidth_radps: [0.0; 3],
            observer_warm_start: false,
            ..AircraftSettings::default()
        };
        let mut c = AircraftController::new(s, &a, trim).expect("controller");
        let hold = sp(m.alpha_rad.to_degrees(), 0.0, 238.9);
        let mut expect = Vector3::zeros();
        let mut u = trim.surfaces.to_vector();
        let mut last: Option<Vector3<f64>> = None;
        for _ in 0..400 {
            c.update(&m, &hold, dt);
            let model = c.status().model.expect("model");
            let m2 = model.f2 + model.g2 * u;
            if let Some(prev) = last {
                let gain = Vector3::from(bw).map(|w| 1.0 - (-w * dt).exp());
                expect += (-(prev + m2) * 0.5 - expect).component_mul(&gain);
            }
            last = Some(m2);
            u = c.status().output.surfaces.to_vector();
        }
        let d = *c.observer2();
        assert!((d - expect).norm() < 1e-12, "{d} vs {expect}");
        assert!(d[1].abs() > 1e-3, "the held state needs a pitching moment the model does not give: {d}");
        assert_eq!(d[2], 0.0, "a channel at bandwidth 0 stays off");
        // it runs on while adaptation is frozen: a 0.1 rad/s jump of q in one step is a rate
        c.set_adaptation_frozen(true);
        let mut moved = m;
        moved.omega_b_radps = Vector3::new(0.0, 0.1, 0.0);
        c.update(&moved, &hold, dt);
        let jump = c.observer2()[1] - d[1];
        let expect_jump = (1.0 - (-bw[1] * dt).exp()) * (0.1 / dt);
        assert!((jump - expect_jump).abs() < 0.05 * expect_jump, "{jump} vs {expect_jump}");
        let bad = AircraftSettings { observer2_max_radps2: 0.0, ..s };
        assert!(AircraftController::new(bad, &a, trim).is_err());
    }

    #[test]
    fn the_first_block_bias_integrates_z1_within_its_bound_and_freezes_with_the_networks() {
        let (m, a, trim) = rig();
        let fly = |gain: f64, frozen: bool, steps: usize| {
            let s = AircraftSettings { bias1_gain: gain, bias1_max_radps: 0.05, ..AircraftSettings::default() };
            let mut c = AircraftController::new(s, &a, trim).expect("controller");
            c.set_adaptation_frozen(frozen);
            // α held 1° below a command of 3.12°: x̃1α = α − yc < 0, so z1α < 0 after the first step
            let sp = sp(0.037f64.to_degrees() + 1.0, 0.0, 238.9);
            let mut z_sum = 0.0;
            for _ in 0..steps {
                c.update(&m, &sp, 0.005);
                z_sum += c.status().core.z[0][0] * 0.005;
            }
            (*c.bias1(), z_sum)
        };
        assert_eq!(fly(0.0, false, 20).0, Vector3::zeros(), "off by default");
        assert_eq!(fly(2.0, true, 20).0, Vector3::zeros(), "frozen with the networks");
        // ḃ = Γb z1, each interval with the z1 of the step before it (the last step's z1 is not
        // integrated yet): 0 > b̂ ≥ 2 Σ z1 dt
        let (b, z_sum) = fly(2.0, false, 4);
        assert!(b[0] < 0.0 && b[0] >= 2.0 * z_sum, "{b} vs 2 × {z_sum}");
        // bounded by the projection
        assert_eq!(fly(2.0, false, 2000).0[0], -0.05);
        let bad = AircraftSettings { bias1_gain: -1.0, ..AircraftSettings::default() };
        assert!(AircraftController::new(bad, &a, trim).is_err());
    }

    #[test]
    fn the_actuator_model_lags_and_rate_limits_the_commands() {
        let (mut c, _) = level();
        c.u_applied = Vector3::new(20f64.to_radians(), -0.01, 0.0);
        for _ in 0..20 {
            c.advance_actuators(0.005);
        }
        // 0.1 s at 60°/s: 6°, the rate limit, not the 20.2 rad/s lag's 17.3°
        assert!((c.u_surface[0].to_degrees() - 6.0).abs() < 1e-9, "{}", c.u_surface[0].to_degrees());
        // a small step follows the first-order lag: 1 − e^(−20.2 · 0.1) of it
        let lag = 1.0 - (-20.2f64 * 0.005).exp();
        let expect = -0.01 * (1.0 - (1.0 - lag).powi(20));
        assert!((c.u_surface[1] - expect).abs() < 1e-12);
        let off = AircraftSettings { actuator_bandwidth_radps: -1.0, ..AircraftSettings::default() };
        assert!(AircraftController::new(off, &Airframe::f16(), TrimPoint::default()).is_err());
    }

    #[test]
    fn the_elevator_feedforward_low_pass_takes_the_angle_noise_out_of_the_elevator() {
        let (m, a, trim) = rig();
        let dt = 0.005;
        let hold = sp(m.alpha_rad.to_degrees(), 0.0, 238.9);
        // α with deterministic pseudo-random noise, uniform ±0.08° a frame (0.046° RMS, near
        // the campaigns' worst 0.05°): d̂1 differences it, and the q command's derivative
        // carries it times ω into the elevator
        let fly = |ff_q: f64| {
            let s =
                AircraftSettings { filter_feedforward_lowpass_radps: [0.0, ff_q, 0.0], ..AircraftSettings::default() };
            let mut c = AircraftController::new(s, &a, trim).expect("controller");
            let mut seed = 0x2545_f491_4f6c_dd1d_u64;
            let (mut swing, mut last) = (Vec::new(), None);
            for _ in 0..1200 {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                let n = (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                let noisy = Measurement { alpha_rad: m.alpha_rad + n * 0.16f64.to_radians(), ..m };
                let e = c.update(&noisy, &hold, dt).surfaces.elevator_rad;
                if let Some(prev) = last {
                    swing.push((e - prev) * (e - prev));
                }
                last = Some(e);
            }
            let rms = (swing[400..].iter().sum::<f64>() / (swing.len() - 400) as f64).sqrt();
            (rms.to_degrees(), c.effectiveness()[1])
        };
        let ((bare, theta_bare), (smooth, theta_smooth)) = (fly(0.0), fly(60.0));
        assert!(smooth < 0.6 * bare, "elevator swing a frame: {smooth}° with the low-pass, {bare}° without");
        // without the low-pass the jitter alone swings past the gain-margin monitor's 5°
        assert!(theta_bare > 1.2 && theta_smooth < 1.05, "θ̂ elevator {theta_smooth} with, {theta_bare} without");
        assert_eq!(AircraftSettings::default().filter_feedforward_lowpass_radps, [0.0, 60.0, 0.0]);
        let bad =
            AircraftSettings { filter_feedforward_lowpass_radps: [0.0, -1.0, 0.0], ..AircraftSettings::default() };
        assert!(AircraftController::new(bad, &a, trim).is_err());
    }

    #[test]
    fn the_gain_margin_monitor_needs_an_oscillation_and_recovers_after_it() {
        let (mut c, _) = level();
        let dt = 0.005;
        let fly = |c: &mut AircraftController, cmd: &dyn Fn(usize) -> f64, steps: usize| {
            for k in 0..steps {
                c.u_applied = Vector3::new(0.0, cmd(k), 0.0);
                c.advance_actuators(dt);
                c.monitor_oscillation(dt);
            }
        };
        // one large step that the actuator lags: no oscillation, θ̂ stays 1
        fly(&mut c, &|_| 20f64.to_radians(), 400);
        assert_eq!(c.effectiveness()[1], 1.0);
        // ±20° at 2.5 Hz: the rate-limited actuator falls 10°+ behind both ways, θ̂ rises
        fly(&mut c, &|k| if (k / 40) % 2 == 0 { 20f64.to_radians() } else { -20f64.to_radians() }, 400);
        let raised = c.effectiveness()[1];
        assert!(raised > 1.5 && raised <= c.settings().effectiveness_max, "{raised}");
        assert_eq!((c.effectiveness()[0], c.effectiveness()[2]), (1.0, 1.0));
        // still: back towards 1 with the 10 s time constant
        fly(&mut c, &|_| 0.0, 2000);
        let back = c.effectiveness()[1];
        assert!(back < raised && (back - 1.0) < (raised - 1.0) * (-8.0f64 / 10.0).exp() * 1.2, "{raised} → {back}");
        // off: nothing moves
        let (mut off, _) = level();
        off.settings.oscillation_amplitude_deg = 0.0;
        fly(&mut off, &|k| if (k / 40) % 2 == 0 { 0.35 } else { -0.35 }, 400);
        assert_eq!(off.effectiveness()[1], 1.0);

        // frame-rate alternation of ±8° (what angle noise does to a command) reads as an
        // oscillation to the bare monitor; behind its 10 rad/s low-pass it is 0.2°, while the
        // 2.5 Hz limit cycle still passes
        let noise = |k: usize| if k % 2 == 0 { 8f64.to_radians() } else { -8f64.to_radians() };
        let (mut bare, _) = level();
        fly(&mut bare, &noise, 400);
        assert!(bare.effectiveness()[1] > 1.2, "{}", bare.effectiveness()[1]);
        let (mut lp, _) = level();
        lp.set_settings(AircraftSettings { oscillation_filter_radps: 10.0, ..*lp.settings() }).expect("valid");
        fly(&mut lp, &noise, 400);
        assert_eq!(lp.effectiveness()[1], 1.0);
        fly(&mut lp, &|k| if (k / 40) % 2 == 0 { 20f64.to_radians() } else { -20f64.to_radians() }, 400);
        assert!(lp.effectiveness()[1] > 1.3, "{}", lp.effectiveness()[1]);
        let bad = AircraftSettings { oscillation_filter_radps: -1.0, ..AircraftSettings::default() };
        assert!(AircraftController::new(bad, &Airframe::f16(), TrimPoint::default()).is_err());
    }
}
