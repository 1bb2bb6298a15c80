//! What the vehicle core flies, for the daemon and the scenario runner alike: the controller a
//! run selects ([`Baseline`], [`RunOptions`]), the plant's trim ([`plant_for`]), the core built
//! for a scenario ([`core_for`]) and the scenario's setpoint program by sim time
//! ([`setpoint_at`]).

use sim_bridge::airframe::Airframe;
use sim_bridge::scenario::{PlantError, Scenario};
use sim_bridge::sim::Simulator;
use sim_bridge::wire::WireError;

use super::vehicle::{CoreConfig, Flier, VehicleCore};
use crate::control::aircraft::{AircraftController, AircraftSettings, Setpoint, TrimPoint};
use crate::control::pid::{PidController, PidSettings};
use crate::control::ConfigError;

/// Which controller flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Baseline {
    /// The controller under test, as configured.
    None,
    /// The same, adaptation and the estimators off (no network, no ŝ, d̂1, d̂2).
    NoNn,
    /// The same gains on the exact model (aero scale 1), no network, no estimator.
    ExactModel,
    /// The PX4-style PID cascade.
    Pid,
    /// The same CFBS with integral action on z1 instead of the networks (and θ̂ off).
    NoNnIntegral,
    /// Incremental NDI on the rates with the same outer loop and its model estimators ŝ, d̂1
    /// (networks, θ̂ and the gain-margin monitor off).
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

/// The simulator and trim for a scenario's plant and initial condition.
pub fn plant_for(scenario: &Scenario, airframe: &Airframe) -> Result<(Simulator, TrimPoint), RunError> {
    let (sim, cmd) = scenario.plant_sim(airframe)?;
    Ok((sim, TrimPoint { surfaces: cmd.surfaces, throttle: cmd.throttle }))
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
    if matches!(opts.baseline, Baseline::NoNn | Baseline::ExactModel | Baseline::NoNnIntegral) {
        // no estimator of Δ but the networks (frozen below, or an integrator in no-nn-integral)
        settings.observer1_bandwidth_radps = [0.0; 3];
        settings.observer2_bandwidth_radps = [0.0; 3];
        settings.aero_scale_gain = 0.0;
    }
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
                // the integrator stands in for every estimate of Δ1 (the observers and ŝ are
                // off above)
                settings.bias1_gain = 0.0;
            }
            if b == Baseline::Indi {
                settings.inner_loop = crate::control::aircraft::InnerLoop::Indi {
                    filter_radps: INDI_FILTER_RADPS,
                    actuator_radps: sim_bridge::sim::ActuatorConfig::default().lag_bandwidth_radps.unwrap_or(20.2),
                };
                settings.saturation_compensation = false;
                settings.effectiveness_gain = 0.0;
                // the gain-margin monitor scales the CFBS's inversion; it made INDI depart
                // more on the robustness campaign (27 → 35 of 500), so INDI flies without it
                settings.oscillation_amplitude_deg = 0.0;
                // INDI is not adaptive: no networks. It keeps the CFBS's outer loop with its
                // model estimators (ŝ and d̂1; d̂2 feeds f2, which INDI's increments replace),
                // the stronger peer: without them it departed 24 times in 1200 tuning runs,
                // with them 7
                settings.nn1_channel_gain = [0.0; 3];
                settings.nn2_channel_gain = [0.0; 3];
                settings.bias1_gain = 0.0;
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
    if matches!(opts.baseline, Baseline::NoNn | Baseline::ExactModel) {
        core.set_adaptation_frozen(true);
    }
    Ok(core)
}

/// The scenario's setpoint at sim time `time_usec`.
pub fn setpoint_at(scenario: &Scenario, time_usec: u64) -> Setpoint {
    let sp = scenario.setpoint_at(time_usec as f64 / 1e6);
    Setpoint { alpha_rad: sp.alpha_rad, beta_rad: sp.beta_rad, mu_rad: sp.mu_rad, airspeed_mps: sp.airspeed_mps }
}
