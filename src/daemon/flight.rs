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
    settings.aero_scale = scenario.plant.controller_aero_scale;
    let flier = match opts.baseline {
        Baseline::Pid => Flier::Pid(Box::new(PidController::new(opts.pid, trim_point)?)),
        b => {
            if b == Baseline::ExactModel {
                settings.aero_scale = 1.0;
            }
            Flier::Cfbs(Box::new(AircraftController::new(settings, airframe, trim_point)?))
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
