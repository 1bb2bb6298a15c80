//! The `cfbs` command line (the binary is a thin wrapper over [`run`]).

use std::io::Write;
use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};

use crate::control::aircraft::AircraftSettings;
use crate::params::{self, ParamError};
use crate::scenario::report::{self, ReportError};
use crate::scenario::runner::{self, Baseline, Metrics, RunError, RunOptions};
use crate::scenario::{Scenario, ScenarioError};

/// Command-line arguments.
#[derive(Debug, Parser)]
#[command(name = "cfbs", version, about = "Adaptive command-filtered block backstepping flight control")]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Cmd,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Cmd {
    /// Scenarios: fly a setpoint program in process.
    #[command(subcommand)]
    Scenario(ScenarioCmd),
    /// The parameter table and parameter files.
    #[command(subcommand)]
    Params(ParamsCmd),
}

/// `cfbs scenario ...`
#[derive(Debug, Subcommand)]
pub enum ScenarioCmd {
    /// Fly a scenario file on the bundled simulator, in process, deterministic.
    Run {
        /// Scenario file (params/scenarios/*.toml).
        file: PathBuf,
        /// Parameter file (default: the built-in defaults, as in params/default.toml).
        #[arg(long)]
        params: Option<PathBuf>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Write the time series (CSV) and plots (PNG) here.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override one parameter, NAME=VALUE in the table's units (repeatable).
        #[arg(long = "set", value_name = "NAME=VALUE")]
        set: Vec<String>,
        /// Also fly a baseline on the same plant.
        #[arg(long, value_enum, default_value_t = BaselineArg::None)]
        baseline: BaselineArg,
    },
}

/// `cfbs params ...`
#[derive(Debug, Subcommand)]
pub enum ParamsCmd {
    /// Every parameter: name, value, default, min, max, unit, doc.
    List {
        /// Show the values of this parameter file (default: the defaults).
        #[arg(long)]
        params: Option<PathBuf>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Check a parameter file: exit 1 with file:line errors if it is invalid.
    Check {
        /// The file.
        file: PathBuf,
    },
    /// Print a complete parameter file for a preset (how params/*.toml are made).
    Preset {
        /// Which preset.
        #[arg(value_enum)]
        preset: Preset,
    },
}

/// Built-in parameter sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Preset {
    /// Our tuned defaults (params/default.toml).
    Default,
    /// The paper's exact settings (params/paper.toml).
    Paper,
}

/// `--baseline` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BaselineArg {
    /// No baseline.
    None,
    /// Adaptation off.
    NoNn,
    /// Aero scale 1, no network, same gains.
    ExactModel,
    /// The PX4-style PID cascade.
    Pid,
    /// All three.
    All,
}

impl BaselineArg {
    fn list(self) -> Vec<Baseline> {
        match self {
            BaselineArg::None => vec![],
            BaselineArg::NoNn => vec![Baseline::NoNn],
            BaselineArg::ExactModel => vec![Baseline::ExactModel],
            BaselineArg::Pid => vec![Baseline::Pid],
            BaselineArg::All => Baseline::ALL.to_vec(),
        }
    }
}

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// Bad parameters.
    #[error(transparent)]
    Params(#[from] ParamError),
    /// The run could not start.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The report could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// Output failed.
    #[error("cannot write output: {0}")]
    Output(#[from] std::io::Error),
    /// JSON encoding failed.
    #[error("cannot encode JSON: {0}")]
    Json(#[from] serde_json::Error),
}

fn settings_from(params: &Option<PathBuf>, set: &[String]) -> Result<AircraftSettings, ParamError> {
    let mut s = match params {
        Some(p) => params::load(p)?,
        None => AircraftSettings::default(),
    };
    for a in set {
        params::assign(&mut s, a)?;
    }
    Ok(s)
}

fn metrics_json(m: &Metrics) -> serde_json::Value {
    serde_json::json!({
        "rms_deg": m.rms_deg,
        "max_abs_deg": m.max_abs_deg,
        "saturation_fraction": m.saturation_fraction,
        "delta1_nrmse": m.delta1_nrmse,
        "delta1_nrmse_channels": m.delta1_nrmse_channels,
        "diverged": m.diverged,
    })
}

fn summary_line(name: &str, m: &Metrics) -> String {
    format!(
        "{name:<12} RMS α {:.3}° β {:.4}° μ {:.3}° | max α {:.2}° β {:.3}° μ {:.2}° | saturation {:.1} % | Δ1 NRMSE {:.2} (α {:.2} β {:.2} μ {:.2}){}",
        m.rms_deg.alpha,
        m.rms_deg.beta,
        m.rms_deg.mu,
        m.max_abs_deg.alpha,
        m.max_abs_deg.beta,
        m.max_abs_deg.mu,
        100.0 * m.saturation_fraction,
        m.delta1_nrmse,
        m.delta1_nrmse_channels.alpha,
        m.delta1_nrmse_channels.beta,
        m.delta1_nrmse_channels.mu,
        if m.diverged { " | DIVERGED" } else { "" }
    )
}

/// Runs one command, writing its output to `out`.
pub fn run(cli: Cli, out: &mut impl Write) -> Result<(), CliError> {
    match cli.command {
        Cmd::Scenario(ScenarioCmd::Run { file, params, json, out: dir, set, baseline }) => {
            let scenario = Scenario::load(&file)?;
            let settings = settings_from(&params, &set)?;
            let airframe = sim_bridge::airframe::Airframe::f16();
            let opts = RunOptions { settings, pid: Default::default(), baseline: Baseline::None };
            let main = runner::run(&scenario, &airframe, &opts)?;
            let mut baselines = Vec::new();
            for b in baseline.list() {
                let r = runner::run(&scenario, &airframe, &RunOptions { baseline: b, ..opts })?;
                baselines.push((b, r));
            }
            let mut written = Vec::new();
            if let Some(dir) = &dir {
                written.extend(report::write_report(&main.trace, dir)?);
                for (b, r) in &baselines {
                    written.extend(report::write_report(&r.trace, &dir.join(b.name()))?);
                }
            }
            if json {
                let mut obj = metrics_json(&main.metrics);
                obj["scenario"] = scenario.name.clone().into();
                obj["duration_s"] = scenario.duration_s.into();
                let mut bl = serde_json::Map::new();
                for (b, r) in &baselines {
                    bl.insert(b.name().into(), metrics_json(&r.metrics));
                }
                obj["baselines"] = bl.into();
                writeln!(out, "{}", serde_json::to_string(&obj)?)?;
            } else {
                writeln!(out, "scenario {} ({} s, {} control steps)", scenario.name, scenario.duration_s, main.steps)?;
                writeln!(out, "{}", summary_line("cfbs", &main.metrics))?;
                for (b, r) in &baselines {
                    writeln!(out, "{}", summary_line(b.name(), &r.metrics))?;
                }
                for p in &written {
                    writeln!(out, "wrote {}", p.display())?;
                }
            }
        }
        Cmd::Params(ParamsCmd::List { params, json }) => {
            let s = settings_from(&params, &[])?;
            if json {
                let rows: Vec<_> = params::table()
                    .iter()
                    .map(|d| {
                        serde_json::json!({
                            "name": d.name, "value": d.get(&s), "default": d.default_value(),
                            "min": d.min, "max": d.max, "unit": d.unit, "doc": d.doc,
                        })
                    })
                    .collect();
                writeln!(out, "{}", serde_json::to_string(&rows)?)?;
            } else {
                writeln!(
                    out,
                    "{:<16} {:>12} {:>12} {:>10} {:>10}  {:<8} doc",
                    "name", "value", "default", "min", "max", "unit"
                )?;
                for d in params::table() {
                    writeln!(
                        out,
                        "{:<16} {:>12.6} {:>12.6} {:>10} {:>10}  {:<8} {}",
                        d.name,
                        d.get(&s),
                        d.default_value(),
                        d.min,
                        d.max,
                        d.unit,
                        d.doc
                    )?;
                }
            }
        }
        Cmd::Params(ParamsCmd::Preset { preset }) => {
            let text = match preset {
                Preset::Default => params::render(
                    &AircraftSettings::default(),
                    "cfbs controller parameters: our tuned defaults (the built-in defaults).\n\
                     Measured on params/scenarios/paper.toml: README.md, \"Tuning\".\n\
                     Made with `cfbs params preset default`.",
                ),
                Preset::Paper => params::render(
                    &AircraftSettings::paper(),
                    "cfbs controller parameters: the paper's exact settings.\n\
                     k1 = 8, k2 = 6, Xi1 = 0.5 I8, Xi2 = diag(1e-2, 1e-2, 1e-2, 1e-2, 1e-1, 1e-2, 1e-1, 1e-1),\n\
                     8 centres on the diagonal of (-0.5, 0.5)^3, width 1, e = x~ (eq. 8), first-order prefilter.\n\
                     Not given by the paper, chosen here: sigma, Wm, the command filter, the prefilter's 0.5 s.\n\
                     Made with `cfbs params preset paper`.",
                ),
            };
            write!(out, "{text}")?;
        }
        Cmd::Params(ParamsCmd::Check { file }) => {
            params::load(&file)?;
            writeln!(out, "{}: ok", file.display())?;
        }
    }
    Ok(())
}
