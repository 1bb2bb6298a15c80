//! Scenarios: setpoint programs from files, the deterministic in-process runner,
//! metrics, baselines, and reports (CSV and plots).

pub mod file;
pub mod report;
pub mod runner;
pub mod trace;

pub use file::{Scenario, ScenarioError};
pub use runner::{run, Baseline, Metrics, RunOptions, RunResult};
pub use trace::{Trace, TraceRow};
