//! Scenarios: setpoint programs from files, the deterministic in-process runner,
//! metrics, baselines, and reports (CSV and plots).

/// Scenario files: the format lives in sim-bridge (the simulator reads the plant from it).
pub use sim_bridge::scenario as file;
pub mod demo;
pub mod record;
pub mod report;
pub mod runner;
pub mod trace;

pub use file::{Scenario, ScenarioError};
pub use runner::{run, Baseline, Metrics, RunOptions, RunResult};
pub use trace::{Trace, TraceRow};
