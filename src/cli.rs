//! The `cfbs` command line (the binary is a thin wrapper over [`run`]).

use std::io::Write;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use clap::{Parser, Subcommand, ValueEnum};

use crate::campaign::{self, Campaign, CampaignError, CampaignOptions, Shard};
use crate::control::aircraft::AircraftSettings;
use crate::control::pid::PidSettings;
use crate::daemon::gcs::{Gcs, GcsConfig};
use crate::daemon::{Daemon, GroundStations, LinkConfig, LinkError};
use crate::link::{probe, signing, EndpointSpec, GcsLink, TlogError, TlogWriter};
use crate::params::{self, ParamError};
use crate::scenario::demo::{self, DemoError};
use crate::scenario::report::{self, ReportError};
use crate::scenario::runner::{self, Baseline, Metrics, RunError, RunOptions};
use crate::scenario::{Scenario, ScenarioError};

/// The bundled paper scenario (`cfbs demo`'s default, so it runs from any folder).
pub const PAPER_SCENARIO: &str = include_str!("../params/scenarios/paper.toml");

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
    /// The daemon: serve the vehicle link (HIL_STATE_QUATERNION in, HIL_ACTUATOR_CONTROLS out)
    /// until SIGINT/SIGTERM (graceful: counters printed, tlog flushed). SIGHUP and SIGUSR1
    /// reload nothing: they are logged, the tlog is flushed to disk, and the daemon flies on.
    Run {
        /// Controller parameter file (default: the built-in defaults = params/default.toml).
        #[arg(long)]
        params: Option<PathBuf>,
        /// Vehicle (simulator) link: the UDP address to bind.
        #[arg(long, default_value = "0.0.0.0:14560")]
        vehicle: SocketAddr,
        /// Answer only the simulator at this address (default: lock to the first sender; another
        /// may take over after the link timeout).
        #[arg(long, value_name = "ADDR")]
        vehicle_peer: Option<SocketAddr>,
        /// Write every packet in and out to this .tlog.
        #[arg(long)]
        tlog: Option<PathBuf>,
        /// Feed setpoints from this scenario's program, by the vehicle's sim time (its initial
        /// condition also sets the trim the controller falls back to).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Override one parameter (repeatable).
        #[arg(long = "set", value_name = "NAME=VALUE")]
        set: Vec<String>,
        /// Ground-station endpoint, repeatable: udpout:<host:port> (we send there) or
        /// udpin:<addr:port> (we listen; every sender becomes a peer).
        /// Default: udpout:127.0.0.1:14550 and udpin:0.0.0.0:14551.
        #[arg(long = "gcs", value_name = "ENDPOINT")]
        gcs: Vec<EndpointSpec>,
        /// MAVLink 2 signing key file (64 hex digits, or a passphrase hashed with SHA-256):
        /// outgoing frames are signed; unsigned parameter writes, setpoints and commands refused.
        #[arg(long)]
        signing_key: Option<PathBuf>,
        /// With signing on, still answer unsigned reads (parameter lists and reads).
        #[arg(long)]
        allow_unsigned_reads: bool,
    },
    /// Fly a scenario with the daemon and sim-bridge in one process over loopback UDP.
    Demo {
        /// Scenario file (default: the bundled params/scenarios/paper.toml).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Controller parameter file (default: the built-in defaults).
        #[arg(long)]
        params: Option<PathBuf>,
        /// Override one parameter (repeatable).
        #[arg(long = "set", value_name = "NAME=VALUE")]
        set: Vec<String>,
        /// Real time instead of lockstep.
        #[arg(long)]
        realtime: bool,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Folder for the tlog, CSV and plots (default: `runs/<UTC time>/`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Scenarios: fly a setpoint program in process.
    #[command(subcommand)]
    Scenario(ScenarioCmd),
    /// The parameter table and parameter files.
    #[command(subcommand)]
    Params(ParamsCmd),
    /// Campaigns: grids and Monte Carlo draws of scenario runs, on all cores, sharded, merged.
    #[command(subcommand)]
    Campaign(CampaignCmd),
    /// Tune one controller's parameters on a campaign: coordinate search in log space.
    ///
    /// Each round tries every parameter at x f and / f (f = 2, then 2^(1/2), 2^(1/4), ...), clamped
    /// to its table range, and keeps the better only if the cost drops. Budget: at most
    /// 1 + 2 x rounds x parameters campaign evaluations, or --budget N. Cost, over the campaign's
    /// runs flown by the tuned controller only (--cost min-max, the default): 100 x departed/runs +
    /// mean over alpha, beta, mu and over median, p95 and max of the RMS error against the fixed
    /// reference, each / the same at the start (--cost typical: median + p95 only, as the first
    /// tunes); runs that could not start count as departed, so the start costs 100 x d0/n + 1.
    /// Deterministic.
    /// Tune on params/campaigns/tuning.toml, never on the campaign you report.
    Tune {
        /// Campaign file (params/campaigns/tuning.toml).
        file: PathBuf,
        /// Start point: a parameter file (controller parameters and PID_* gains; default: the
        /// built-in defaults).
        #[arg(long)]
        params: Option<PathBuf>,
        /// Which controller to tune (no other is flown). indi tunes the INDI baseline in the
        /// controller's parameter names (its outer loop, rate gains and command filter are
        /// k1, k2 and ω): its file flies with --baseline indi, not as the CFBS's defaults.
        #[arg(long, value_enum, default_value_t = TuneController::Cfbs)]
        controller: TuneController,
        /// A parameter to tune, repeatable, in search order (default: cfbs CFBS_K1_A/B/M,
        /// CFBS_K2_P/Q/R, CFBS_CF_OMEGA; pid PID_ANG_P_A/B/M, PID_RATE_P_P/Q/R, PID_RATE_FF_P/Q/R).
        #[arg(long = "tune", value_name = "NAME")]
        tune: Vec<String>,
        /// Rounds of the search (factor 2^(1/2^(r-1)) in round r).
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// Worker threads per campaign evaluation (default: every core).
        #[arg(long)]
        jobs: Option<usize>,
        /// At most N campaign evaluations, the start included (default: 1 + 2 x rounds x
        /// parameters); the search stops when they are spent. Give both controllers the same N.
        #[arg(long, value_name = "N")]
        budget: Option<usize>,
        /// What the cost weighs: the typical run, the tail and the worst run (min-max), or the
        /// typical run and the tail only (typical).
        #[arg(long, value_enum, default_value_t = TuneCost::MinMax)]
        cost: TuneCost,
        /// The tuned parameter file (loads with --params).
        #[arg(long, default_value = "tuned.toml")]
        out: PathBuf,
        /// Print one JSON object (start and final cost, values, evaluations, summaries).
        #[arg(long)]
        json: bool,
    },
    /// Probe a running daemon's ground-station endpoint (udpin) like a ground station: exit 0
    /// when its HEARTBEAT answers (container health checks), 1 otherwise.
    Ping {
        /// The daemon's udpin ground-station endpoint, host:port.
        #[arg(default_value = "127.0.0.1:14551")]
        target: String,
        /// Give up after this long.
        #[arg(long, default_value_t = 3000)]
        timeout_ms: u64,
        /// Also require system_status ACTIVE: controller engaged and states arriving from the
        /// simulator (STANDBY or CRITICAL fail).
        #[arg(long)]
        active: bool,
        /// MAVLink 2 signing key file, for a daemon run with `--signing-key`.
        #[arg(long)]
        signing_key: Option<PathBuf>,
    },
    /// Measure every performance figure with its anchor in one run (simulator vs JSBSim,
    /// controller step, in process, lockstep vs UDP ping-pong, real time at 200 Hz and 1 kHz,
    /// daemon RSS) and check issue 13's targets. About 2 minutes; `--quick` about 20 s.
    Bench {
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Short runs (for tests; the figures are not the quoted ones).
        #[arg(long)]
        quick: bool,
        /// Only these sections (repeatable).
        #[arg(long, value_enum)]
        only: Vec<crate::bench::Section>,
        /// A Python that can `import jsbsim` (default: .venv/bin/python when present, else python3).
        #[arg(long)]
        python: Option<PathBuf>,
    },
}

/// `cfbs campaign ...`
#[derive(Debug, Subcommand)]
pub enum CampaignCmd {
    /// Fly every run of a campaign (or of one shard) in process and summarise it.
    Run {
        /// Campaign file (params/campaigns/*.toml).
        file: PathBuf,
        /// Parameter file of the controller under test (default: the built-in defaults).
        #[arg(long)]
        params: Option<PathBuf>,
        /// Override one parameter, NAME=VALUE (repeatable).
        #[arg(long = "set", value_name = "NAME=VALUE")]
        set: Vec<String>,
        /// Worker threads (default: every core).
        #[arg(long)]
        jobs: Option<usize>,
        /// Fly only the runs with K mod N = I (default: from SLURM_ARRAY_TASK_* or
        /// JOB_COMPLETION_INDEX with --shard-count, else every run).
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// Number of shards when the index comes from JOB_COMPLETION_INDEX (Kubernetes).
        #[arg(long)]
        shard_count: Option<usize>,
        /// Output folder (default: runs/campaign-<name>-<UTC time>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print summary.json's object.
        #[arg(long)]
        json: bool,
        /// Skip the runs already recorded in <out>/runs.jsonl.
        #[arg(long)]
        resume: bool,
    },
    /// Print run K as a scenario file that `cfbs scenario run` flies to the same figures.
    Show {
        /// Campaign file.
        file: PathBuf,
        /// Run index K.
        #[arg(long)]
        run: usize,
    },
    /// Join shard folders into one: the outputs a single process writes.
    Merge {
        /// Shard output folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Print summary.json's object.
        #[arg(long)]
        json: bool,
    },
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
    /// Print the parameters as a ground-station file: QGroundControl `.params` or
    /// MAVProxy/ArduPilot `.parm`.
    Export {
        /// File format.
        #[arg(long, value_enum)]
        format: ExportFormat,
        /// Parameter file to export (default: the built-in defaults).
        #[arg(long)]
        params: Option<PathBuf>,
    },
    /// Read a QGroundControl `.params`, MAVProxy `param save` or ArduPilot `.parm` file (format
    /// detected): with `--into`, write its values into that TOML parameter file (atomically,
    /// comments kept); without, print a complete TOML parameter file.
    Import {
        /// The ground-station file.
        file: PathBuf,
        /// TOML parameter file to update (its other values are the base).
        #[arg(long)]
        into: Option<PathBuf>,
    },
}

/// `cfbs tune --controller` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TuneController {
    /// The controller under test (parameter-table names).
    Cfbs,
    /// The PID baseline (PID_* gains).
    Pid,
    /// The INDI baseline (parameter-table names: its k1, k2 and ω; the file it writes flies
    /// with --baseline indi).
    Indi,
}

/// `cfbs tune --cost` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TuneCost {
    /// Median, p95 and max of every channel, each relative to the start.
    MinMax,
    /// Median + p95 of every channel, relative to the start.
    Typical,
}

/// Ground-station parameter file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExportFormat {
    /// QGroundControl `.params` (tab-separated, REAL32).
    Qgc,
    /// MAVProxy `param save` / ArduPilot `.parm`.
    Mavproxy,
}

/// Built-in parameter sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Preset {
    /// Our tuned defaults (params/default.toml).
    Default,
    /// The paper's exact settings (params/paper.toml).
    Paper,
    /// The previous defaults, tuned on the paper's one case (params/paper-tuned.toml).
    PaperTuned,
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
    /// The same CFBS with integral action on z1 instead of the networks.
    NoNnIntegral,
    /// Incremental NDI on the rates, the same outer loop.
    Indi,
    /// All of them.
    All,
}

impl BaselineArg {
    fn list(self) -> Vec<Baseline> {
        match self {
            BaselineArg::None => vec![],
            BaselineArg::NoNn => vec![Baseline::NoNn],
            BaselineArg::ExactModel => vec![Baseline::ExactModel],
            BaselineArg::Pid => vec![Baseline::Pid],
            BaselineArg::NoNnIntegral => vec![Baseline::NoNnIntegral],
            BaselineArg::Indi => vec![Baseline::Indi],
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
    #[error(transparent)]
    Demo(#[from] DemoError),
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error(transparent)]
    Tlog(#[from] TlogError),
    #[error(transparent)]
    SigningKey(#[from] signing::SigningKeyError),
    #[error("cannot encode JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// The benchmark failed.
    #[error(transparent)]
    Bench(#[from] crate::bench::BenchError),
    #[error(transparent)]
    Campaign(#[from] CampaignError),
    #[error(transparent)]
    Tune(#[from] crate::campaign::tune::TuneError),
    #[error("{0}")]
    Usage(String),
    /// `cfbs ping` got no (or not the wanted) answer.
    #[error("ping: {0}")]
    Ping(String),
}

fn settings_from(params: &Option<PathBuf>, set: &[String]) -> Result<AircraftSettings, ParamError> {
    settings_with_pid(params, set).map(|(s, _)| s)
}

/// The controller's settings and the PID gains of `--params` and `--set`.
fn settings_with_pid(params: &Option<PathBuf>, set: &[String]) -> Result<(AircraftSettings, PidSettings), ParamError> {
    let (mut s, mut pid) = match params {
        Some(p) => params::load_with_pid(p)?,
        None => (AircraftSettings::default(), PidSettings::default()),
    };
    for a in set {
        params::assign_with_pid(&mut s, &mut pid, a)?;
    }
    Ok((s, pid))
}

fn metrics_json(m: &Metrics) -> serde_json::Value {
    serde_json::json!({
        "rms_deg": m.rms_deg,
        "rms_ref_deg": m.rms_ref_deg,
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
        Cmd::Run { params, vehicle, vehicle_peer, tlog, scenario, set, gcs, signing_key, allow_unsigned_reads } => {
            let settings = settings_from(&params, &set)?;
            let scenario = scenario.as_deref().map(Scenario::load).transpose()?;
            let key = signing_key.as_deref().map(signing::load_key).transpose()?;
            let gcs = if gcs.is_empty() {
                [EndpointSpec::DEFAULT_OUT, EndpointSpec::DEFAULT_IN].iter().filter_map(|s| s.parse().ok()).collect()
            } else {
                gcs
            };
            let run = RunArgs { settings, params_file: params, vehicle, vehicle_peer, gcs, key, allow_unsigned_reads };
            cmd_run(run, tlog.as_deref(), scenario, out)?;
        }
        Cmd::Demo { scenario, params, set, realtime, json, out: dir } => {
            let scenario = match &scenario {
                Some(p) => Scenario::load(p)?,
                None => Scenario::parse(PAPER_SCENARIO, "params/scenarios/paper.toml (bundled)")?,
            };
            let settings = settings_from(&params, &set)?;
            cmd_demo(&scenario, settings, realtime, json, dir, out)?;
        }
        Cmd::Scenario(ScenarioCmd::Run { file, params, json, out: dir, set, baseline }) => {
            let scenario = Scenario::load(&file)?;
            let (settings, pid) = settings_with_pid(&params, &set)?;
            let airframe = sim_bridge::airframe::Airframe::f16();
            let opts = RunOptions { settings, pid, baseline: Baseline::None };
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
                    "cfbs controller parameters: our defaults (the built-in defaults), tuned on\n\
                     params/campaigns/tuning.toml, reported on robustness.toml: README.md, \"Robust defaults\".\n\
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
                Preset::PaperTuned => params::render(
                    &AircraftSettings::paper_tuned(),
                    "cfbs controller parameters: the previous defaults, tuned on the paper's one case\n\
                     (params/scenarios/paper.toml, nominal aero x2). Best there, but they depart in most of\n\
                     params/campaigns/robustness.toml: README.md, \"Robust defaults\".\n\
                     Made with `cfbs params preset paper-tuned`.",
                ),
            };
            write!(out, "{text}")?;
        }
        Cmd::Params(ParamsCmd::Export { format, params }) => {
            let s = settings_from(&params, &[])?;
            let text = match format {
                ExportFormat::Qgc => params::export_qgc(&s, 1, 1),
                ExportFormat::Mavproxy => params::export_parm(&s),
            };
            write!(out, "{text}")?;
        }
        Cmd::Params(ParamsCmd::Import { file, into }) => {
            let text = std::fs::read_to_string(&file)
                .map_err(|source| ParamError::Io { path: file.display().to_string(), source })?;
            let base = settings_from(&into.clone().filter(|p| p.exists()), &[])?;
            let s = params::import(&text, &file.display().to_string(), &base)?;
            match into {
                Some(path) => {
                    let updates: Vec<(&str, f64)> = params::table().iter().map(|d| (d.name, d.get(&s))).collect();
                    params::persist(&path, &updates)?;
                    writeln!(out, "{}: {} parameters written from {}", path.display(), updates.len(), file.display())?;
                }
                None => write!(
                    out,
                    "{}",
                    params::render(&s, &format!("cfbs controller parameters, imported from {}", file.display()))
                )?,
            }
        }
        Cmd::Campaign(CampaignCmd::Run { file, params, set, jobs, shard, shard_count, out: dir, json, resume }) => {
            let c = Campaign::load(&file).map_err(CampaignError::from)?;
            let (settings, pid) = settings_with_pid(&params, &set)?;
            let explicit = shard.as_deref().map(Shard::parse).transpose()?;
            let shard = Shard::resolve(explicit, shard_count, |k| std::env::var(k).ok())?;
            let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            if jobs == 0 {
                return Err(CliError::Usage("--jobs must be at least 1".into()));
            }
            let dir = dir.unwrap_or_else(|| {
                let stamp =
                    demo::default_out_dir(SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs()));
                let stamp = stamp.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
                PathBuf::from("runs").join(format!("campaign-{}-{stamp}", c.name))
            });
            let opts = CampaignOptions { settings, pid, jobs, shard, out: dir.clone(), resume, progress: !json };
            let started = std::time::Instant::now();
            let (summary, written) = campaign::run_campaign(&c, &opts)?;
            if json {
                writeln!(out, "{}", serde_json::to_string(&summary)?)?;
            } else {
                let records = campaign::read_records(&dir.join("runs.jsonl"), false)?;
                write!(out, "{}", summary.markdown(&records))?;
                writeln!(
                    out,
                    "\n{} runs (shard {}/{}) in {:.1} s on {jobs} threads",
                    summary.runs,
                    shard.index,
                    shard.count,
                    started.elapsed().as_secs_f64()
                )?;
                for p in &written {
                    writeln!(out, "wrote {}", p.display())?;
                }
            }
        }
        Cmd::Tune { file, params, controller, tune, rounds, jobs, budget, cost, out: path, json } => {
            cmd_tune(TuneArgs { file, params, controller, tune, rounds, jobs, budget, cost, path, json }, out)?;
        }
        Cmd::Campaign(CampaignCmd::Show { file, run }) => {
            let c = Campaign::load(&file).map_err(CampaignError::from)?;
            let spec = c.run(run).ok_or_else(|| {
                CliError::Usage(format!(
                    "{}: run {run} does not exist (the campaign has {} runs)",
                    file.display(),
                    c.runs()
                ))
            })?;
            write!(out, "{}", spec.text)?;
        }
        Cmd::Campaign(CampaignCmd::Merge { dirs, out: dir, json }) => {
            let (summary, written) = campaign::merge(&dirs, &dir)?;
            if json {
                writeln!(out, "{}", serde_json::to_string(&summary)?)?;
            } else {
                let records = campaign::read_records(&dir.join("runs.jsonl"), false)?;
                write!(out, "{}", summary.markdown(&records))?;
                for p in &written {
                    writeln!(out, "wrote {}", p.display())?;
                }
            }
        }
        Cmd::Params(ParamsCmd::Check { file }) => {
            params::load(&file)?;
            writeln!(out, "{}: ok", file.display())?;
        }
        Cmd::Ping { target, timeout_ms, active, signing_key } => {
            cmd_ping(&target, Duration::from_millis(timeout_ms), active, signing_key.as_deref(), out)?;
        }
        Cmd::Bench { json, quick, only, python } => {
            let report = crate::bench::run(&crate::bench::BenchOptions { quick, only, python, daemon_exe: None })?;
            if json {
                writeln!(out, "{}", serde_json::to_string(&report)?)?;
            } else {
                crate::bench::write_text(&report, out)?;
            }
        }
    }
    Ok(())
}

/// What `cfbs tune` was given.
struct TuneArgs {
    file: PathBuf,
    params: Option<PathBuf>,
    controller: TuneController,
    tune: Vec<String>,
    rounds: usize,
    jobs: Option<usize>,
    budget: Option<usize>,
    cost: TuneCost,
    path: PathBuf,
    json: bool,
}

/// Refuses an output path whose folder is missing or not writable, before any flight.
fn check_writable(path: &Path) -> Result<PathBuf, CliError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        return Err(CliError::Usage(format!("--out {}: the folder {} does not exist", path.display(), dir.display())));
    }
    let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".tmp");
    let tmp = dir.join(name);
    std::fs::write(&tmp, b"")
        .and_then(|()| std::fs::remove_file(&tmp))
        .map_err(|e| CliError::Usage(format!("--out {}: cannot write in {}: {e}", path.display(), dir.display())))?;
    Ok(tmp)
}

fn cmd_tune(a: TuneArgs, out: &mut impl Write) -> Result<(), CliError> {
    use crate::campaign::tune::{self, Controller, Point, TuneOptions};
    let controller = match a.controller {
        TuneController::Cfbs => Controller::Cfbs,
        TuneController::Pid => Controller::Pid,
        TuneController::Indi => Controller::Indi,
    };
    if a.rounds == 0 {
        return Err(CliError::Usage("--rounds must be at least 1".into()));
    }
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        return Err(CliError::Usage("--jobs must be at least 1".into()));
    }
    if a.budget == Some(0) {
        return Err(CliError::Usage("--budget must be at least 1 (the start)".into()));
    }
    let c = Campaign::load(&a.file).map_err(CampaignError::from)?;
    let (settings, pid) = settings_with_pid(&a.params, &[])?;
    let start = Point { settings, pid };
    let tunables = tune::resolve(controller, &a.tune, &start)?;
    let tmp = check_writable(&a.path)?;
    let cost = match a.cost {
        TuneCost::MinMax => tune::Cost::MinMax,
        TuneCost::Typical => tune::Cost::Typical,
    };
    let opts = TuneOptions { controller, tunables, rounds: a.rounds, jobs, budget: a.budget, cost };
    eprintln!(
        "cfbs tune: {} on `{}` ({} runs), {} parameters, {} rounds, budget {} evaluations, {jobs} threads",
        controller.label(),
        c.name,
        c.runs(),
        opts.tunables.len(),
        opts.rounds,
        opts.budget()
    );
    let started = std::time::Instant::now();
    let mut on_step = |s: &tune::Step| {
        let at = if s.param.is_empty() { "start".to_string() } else { format!("{} = {}", s.param, s.value) };
        eprintln!(
            "eval {:>3} round {} {at:<32} cost {:.6} ({} departed) best {:.6} [{:.1} s]",
            s.evaluation,
            s.round,
            s.cost,
            s.departed,
            s.best,
            started.elapsed().as_secs_f64()
        );
    };
    let r = tune::tune(&c, start, &opts, &mut on_step)?;
    let wall = started.elapsed().as_secs_f64();
    let text = tune::render(&c, &opts, &r);
    std::fs::write(&tmp, text.as_bytes())
        .map_err(|e| CliError::Usage(format!("--out {}: cannot write {}: {e}", a.path.display(), tmp.display())))?;
    // never leave a file that would not load back, or loads to other values
    match params::load_with_pid(&tmp) {
        Ok((s, p)) if s == r.best.settings && p == r.best.pid => {}
        other => {
            let _ = std::fs::remove_file(&tmp);
            return Err(CliError::Usage(format!(
                "--out {}: the tuned file does not load back to the chosen values ({:?}); not written",
                a.path.display(),
                other.err()
            )));
        }
    }
    std::fs::rename(&tmp, &a.path).map_err(|e| CliError::Usage(format!("--out {}: {e}", a.path.display())))?;
    eprintln!(
        "cfbs tune: {} evaluations (budget {}, {} at a bound not flown) in {wall:.1} s ({:.2} s each); cost {:.6} -> {:.6}",
        r.evaluations,
        r.budget,
        r.skipped,
        wall / r.evaluations as f64,
        r.start_cost,
        r.best_cost
    );
    if a.json {
        let summary = |e: &tune::Evaluation| {
            let ch = |s: Option<crate::campaign::summary::Stats>| {
                s.map(|s| serde_json::json!({"median": s.median, "p95": s.p95, "max": s.max}))
            };
            let rr = &e.summary.rms_ref_deg;
            serde_json::json!({
                "runs": e.runs, "departed": e.departed, "diverged": e.summary.diverged, "errors": e.summary.errors,
                "rms_ref_deg": {"alpha": ch(rr.alpha), "beta": ch(rr.beta), "mu": ch(rr.mu)},
            })
        };
        let values: serde_json::Map<String, serde_json::Value> = r
            .changes
            .iter()
            .map(|ch| (ch.name.to_string(), serde_json::json!({"start": ch.start, "final": ch.last})))
            .collect();
        let obj = serde_json::json!({
            "campaign": c.name,
            "controller": controller.label(),
            "cost": opts.cost,
            "cost_formula": opts.cost.formula(),
            "start_cost": r.start_cost,
            "final_cost": r.best_cost,
            "values": values,
            "evaluations": r.evaluations,
            "budget": r.budget,
            "rounds": opts.rounds,
            "start": summary(&r.start_eval),
            "final": summary(&r.best_eval),
            "out": a.path.display().to_string(),
        });
        writeln!(out, "{}", serde_json::to_string(&obj)?)?;
    } else {
        writeln!(
            out,
            "tuned {} on `{}`: cost {:.6} ({} of {} departed) -> {:.6} ({} departed), {} evaluations",
            controller.label(),
            c.name,
            r.start_cost,
            r.start_eval.departed,
            r.start_eval.runs,
            r.best_cost,
            r.best_eval.departed,
            r.evaluations
        )?;
        for ch in &r.changes {
            writeln!(out, "  {:<16} {} -> {}", ch.name, ch.start, ch.last)?;
        }
        writeln!(out, "wrote {}", a.path.display())?;
    }
    Ok(())
}

fn cmd_ping(
    target: &str,
    timeout: Duration,
    active: bool,
    signing_key: Option<&Path>,
    out: &mut impl Write,
) -> Result<(), CliError> {
    use std::net::ToSocketAddrs;
    let addr = target
        .to_socket_addrs()
        .map_err(|e| CliError::Ping(format!("{target}: {e} (expected host:port)")))?
        .next()
        .ok_or_else(|| CliError::Ping(format!("{target}: resolves to nothing")))?;
    let signing = signing_key.map(signing::load_key).transpose()?.map(signing::signing_data);
    let reply =
        runtime()?.block_on(probe::ping(addr, timeout, signing.as_ref())).map_err(|e| CliError::Ping(e.to_string()))?;
    let status = format!("{:?}", reply.system_status);
    let status = status.trim_start_matches("MAV_STATE_");
    let line = format!(
        "cfbs at {}: HEARTBEAT in {} ms, system_status {status}, {}",
        reply.from,
        reply.elapsed.as_millis(),
        if reply.armed { "engaged" } else { "disengaged" }
    );
    if active && reply.system_status != sim_bridge::wire::dialect::MavState::MAV_STATE_ACTIVE {
        return Err(CliError::Ping(format!("{line}: not ACTIVE")));
    }
    writeln!(out, "{line}")?;
    Ok(())
}

fn runtime() -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread().enable_all().build()
}

/// Resolves on SIGINT or SIGTERM. SIGHUP and SIGUSR1 are logged and notify `flush` (the tlog is
/// synced to disk), the daemon flies on: nothing is reloaded.
async fn shutdown_signal(flush: &tokio::sync::Notify) {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let (term, hup, usr1) =
            (signal(SignalKind::terminate()), signal(SignalKind::hangup()), signal(SignalKind::user_defined1()));
        if let (Ok(mut term), Ok(mut hup), Ok(mut usr1)) = (term, hup, usr1) {
            loop {
                let name = tokio::select! {
                    _ = tokio::signal::ctrl_c() => return,
                    _ = term.recv() => return,
                    _ = hup.recv() => "SIGHUP",
                    _ = usr1.recv() => "SIGUSR1",
                };
                tracing::warn!("{name}: nothing to reload; tlog flushed, flying on (SIGINT/SIGTERM stop)");
                flush.notify_one();
            }
        }
    }
    let _ = tokio::signal::ctrl_c().await;
}

/// What `cfbs run` was given.
struct RunArgs {
    settings: AircraftSettings,
    params_file: Option<PathBuf>,
    vehicle: SocketAddr,
    vehicle_peer: Option<SocketAddr>,
    gcs: Vec<EndpointSpec>,
    key: Option<[u8; 32]>,
    allow_unsigned_reads: bool,
}

fn cmd_run(
    args: RunArgs,
    tlog: Option<&Path>,
    scenario: Option<Scenario>,
    out: &mut impl Write,
) -> Result<(), CliError> {
    let airframe = sim_bridge::airframe::Airframe::f16();
    // The trim the controller falls back to, at the scenario's initial condition (or the paper's).
    let plan = match &scenario {
        Some(s) => s.clone(),
        None => {
            // only its initial condition: the model error is the user's CFBS_AERO_SCALE
            let mut p = Scenario::parse(PAPER_SCENARIO, "params/scenarios/paper.toml (bundled)")?;
            p.plant.controller_aero_scale = args.settings.aero_scale;
            p
        }
    };
    let (_, trim_point) = runner::plant_for(&plan, &airframe)?;
    let opts = RunOptions { settings: args.settings, pid: Default::default(), baseline: Baseline::None };
    let mut core = runner::core_for(&plan, &airframe, &opts, trim_point)?;
    let mut tlog = tlog.map(TlogWriter::create).transpose()?;
    let config = LinkConfig { program: scenario, peer: args.vehicle_peer, ..LinkConfig::default() };
    let rt = runtime()?;
    let stats = rt.block_on(async {
        let socket = tokio::net::UdpSocket::bind(args.vehicle)
            .await
            .map_err(|e| std::io::Error::new(e.kind(), format!("vehicle link: cannot bind {}: {e}", args.vehicle)))?;
        writeln!(out, "cfbs: vehicle link on {}", socket.local_addr()?)?;
        let now = std::time::Instant::now();
        let mut link = GcsLink::bind(&args.gcs, now).await?;
        for (spec, addr) in link.local_addrs() {
            writeln!(out, "cfbs: ground station {spec} on {}", addr?)?;
        }
        out.flush()?;
        let mut service = Gcs::new(
            GcsConfig {
                params_file: args.params_file.clone(),
                signing: args.key.is_some(),
                allow_unsigned_reads: args.allow_unsigned_reads || args.key.is_none(),
                ..GcsConfig::default()
            },
            now,
        );
        let gcs =
            GroundStations { link: &mut link, service: &mut service, signing: args.key.map(signing::signing_data) };
        let flush = tokio::sync::Notify::new();
        let mut daemon = Daemon::new(&socket, &mut core, &config).with_ground_stations(gcs).with_flush_requests(&flush);
        if let Some(t) = tlog.as_mut() {
            daemon = daemon.with_tlog(t);
        }
        let stats = daemon.run(shutdown_signal(&flush)).await?;
        Ok::<_, CliError>((stats, *service.stats()))
    })?;
    let (stats, gcs) = stats;
    writeln!(
        out,
        "cfbs: {} states answered, {} time resets, {} bad states, {} link losses; answer latency p50 {:.0} µs p99 {:.0} µs",
        stats.answers, stats.core.time_resets, stats.core.bad_states, stats.core.link_losses, stats.latency_us_p50, stats.latency_us_p99
    )?;
    let c = &stats.core;
    writeln!(
        out,
        "cfbs: link guard: {} stale dropped, {} repeats, {} implausible, {} held, {} trimmed, {} foreign datagrams; ground stations: {} rate-limited, {} bad signatures",
        c.stale, c.repeats, c.implausible, c.held, c.trimmed, c.foreign, stats.gcs_rate_limited, stats.gcs_bad_signatures
    )?;
    writeln!(
        out,
        "cfbs: ground stations: {} messages, {} parameter writes ({} refused), {} setpoints, {} commands, {} unsigned refused",
        gcs.messages, gcs.param_writes, gcs.param_refused, gcs.setpoints, gcs.commands, gcs.unsigned_refused
    )?;
    if let Some(t) = &tlog {
        writeln!(out, "tlog {} ({} records)", t.path().display(), t.records())?;
    }
    Ok(())
}

fn cmd_demo(
    scenario: &Scenario,
    settings: AircraftSettings,
    realtime: bool,
    json: bool,
    dir: Option<PathBuf>,
    out: &mut impl Write,
) -> Result<(), CliError> {
    let airframe = sim_bridge::airframe::Airframe::f16();
    let dir = dir.unwrap_or_else(|| {
        demo::default_out_dir(SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs()))
    });
    let tlog_path = dir.join("flight.tlog");
    let mut tlog = TlogWriter::create(&tlog_path)?;
    let opts = RunOptions { settings, pid: Default::default(), baseline: Baseline::None };
    let frames = (scenario.duration_s / scenario.plant.sample_time_s).round() as u64;
    let bar = if json { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(frames) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {msg} ({per_sec})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("{} {}", scenario.name, if realtime { "real time" } else { "lockstep" }));
    let mut on_frame = |k: u64, t_s: f64| {
        if k % 20 == 0 {
            bar.set_position(k);
            bar.set_message(format!("t {t_s:5.2} / {} s", scenario.duration_s));
        }
    };
    let r = runtime()?.block_on(demo::fly(scenario, &airframe, &opts, realtime, Some(&mut tlog), &mut on_frame))?;
    bar.finish_and_clear();
    let written = report::write_report(&r.trace, &dir)?;
    let fps = r.frames as f64 / r.wall_s.max(1e-9);
    if json {
        let mut obj = metrics_json(&r.metrics);
        obj["scenario"] = scenario.name.clone().into();
        obj["duration_s"] = scenario.duration_s.into();
        obj["baselines"] = serde_json::Map::new().into();
        obj["frames"] = r.frames.into();
        obj["wall_s"] = r.wall_s.into();
        obj["frames_per_s"] = fps.into();
        obj["mode"] = if realtime { "realtime" } else { "lockstep" }.into();
        obj["tlog"] = tlog_path.display().to_string().into();
        obj["answer_latency_us"] = serde_json::json!({
            "p50": r.link.latency_us_p50, "p99": r.link.latency_us_p99, "max": r.link.latency_us_max,
        });
        obj["link"] = serde_json::to_value(&r.link)?;
        writeln!(out, "{}", serde_json::to_string(&obj)?)?;
    } else {
        writeln!(
            out,
            "scenario {} ({} s) over UDP, {}: {} frames in {:.2} s ({:.0} frames/s)",
            scenario.name,
            scenario.duration_s,
            if realtime { "real time" } else { "lockstep" },
            r.frames,
            r.wall_s,
            fps
        )?;
        writeln!(out, "{}", summary_line("cfbs", &r.metrics))?;
        writeln!(
            out,
            "daemon answer latency p50 {:.0} µs, p99 {:.0} µs, max {} µs; {} time resets, {} bad states",
            r.link.latency_us_p50,
            r.link.latency_us_p99,
            r.link.latency_us_max,
            r.link.core.time_resets,
            r.link.core.bad_states
        )?;
        writeln!(out, "tlog {} ({} records)", tlog_path.display(), r.link.tlog_records)?;
        for p in &written {
            writeln!(out, "wrote {}", p.display())?;
        }
    }
    Ok(())
}
