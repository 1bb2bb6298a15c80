//! The `sim-bridge` command line: trim, state derivatives, open-loop flight and the HIL
//! endpoint (`run`).
//! Everything is SI except the surface deflections of the JSON interfaces, which
//! say `_deg` in their names.

use std::io::Write;
use std::path::PathBuf;

use clap::{Parser, Subcommand};
use serde::{Deserialize, Serialize};

use crate::airframe::{Airframe, AirframeError, Surfaces};
use crate::dynamics::{self, BookState, ChannelDisturbance, Physics};
use crate::hil::{self, HilConfig, HilError, HilStats, Pacing};
use crate::scenario::{PlantError, Scenario, ScenarioError};
use crate::sim::{SimConfig, SimConfigError, Simulator};
use crate::trim::{trim, trim_unconstrained, Manoeuvre, TrimError, TrimRequest};

/// The paper's initial condition: 238.9 m/s at 10 000 ft.
pub const PAPER_SPEED_MPS: f64 = 238.9;
/// The paper's initial altitude, m (10 000 ft).
pub const PAPER_ALTITUDE_M: f64 = 3048.0;

/// The level trim at the paper's condition (238.9 m/s, 3048 m, c.g. 0.35) that `fly` and
/// [`crate::bench`] start from.
pub fn paper_trim(airframe: &Airframe) -> Result<crate::trim::Trim, TrimError> {
    trim(
        airframe,
        &TrimRequest {
            speed_mps: PAPER_SPEED_MPS,
            altitude_m: PAPER_ALTITUDE_M,
            xcg_chord: 0.35,
            manoeuvre: Manoeuvre::Level,
        },
    )
}

/// Command-line arguments.
#[derive(Debug, Parser)]
#[command(name = "sim-bridge", version, about = "Nonlinear 6-DOF F-16 simulator (Stevens & Lewis)")]
pub struct Cli {
    /// Airframe file (default: the bundled params/airframes/f16.toml).
    #[arg(long, global = true)]
    pub airframe: Option<PathBuf>,
    /// What to do.
    #[command(subcommand)]
    pub command: Cmd,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Cmd {
    /// Trim for steady flight: wings level, a coordinated turn or a pull-up.
    #[command(allow_negative_numbers = true)]
    Trim {
        /// True airspeed, m/s.
        #[arg(long)]
        speed: f64,
        /// Altitude, m.
        #[arg(long)]
        altitude: f64,
        /// Centre of gravity, fraction of the chord.
        #[arg(long, default_value_t = 0.35)]
        xcg: f64,
        /// Heading rate of a coordinated level turn, rad/s.
        #[arg(long, conflicts_with = "pull_up_rate")]
        turn_rate: Option<f64>,
        /// Pitch rate of a wings-level pull-up, rad/s.
        #[arg(long)]
        pull_up_rate: Option<f64>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Evaluate the 13 state derivatives of the book's state for given controls.
    Derivatives {
        /// JSON file with the state, controls and c.g. (see README).
        #[arg(long)]
        input: PathBuf,
    },
    /// Fly trimmed, open loop, from the paper's initial condition.
    #[command(allow_negative_numbers = true)]
    Fly {
        /// Duration, s.
        #[arg(long)]
        seconds: f64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Be the aircraft of a HIL link: send HIL_STATE_QUATERNION, HIL_SENSOR and CFBS_SIM_TRUTH
    /// to cfbs, fly its HIL_ACTUATOR_CONTROLS.
    #[command(allow_negative_numbers = true)]
    Run {
        /// The controller's vehicle port, host:port (cfbs listens on 14560 by default).
        #[arg(long)]
        cfbs: String,
        /// Lockstep: the next frame only after the answer to this one (the default).
        #[arg(long, conflicts_with = "realtime")]
        lockstep: bool,
        /// Real time: frames on the wall clock, the latest command held, trim without commands.
        #[arg(long)]
        realtime: bool,
        /// Frame rate, Hz (the frame must be a whole number of milliseconds); default: the
        /// scenario's sample time (200 Hz).
        #[arg(long)]
        rate: Option<f64>,
        /// Scenario file for the plant and the initial condition (default: the paper's).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Flight time, s (sim time); default: the scenario's duration with --scenario, else
        /// until Ctrl-C / SIGTERM.
        #[arg(long)]
        seconds: Option<f64>,
        /// Local address to send from (default 0.0.0.0:0; port 0 of the IPv6 any address for an IPv6 target).
        #[arg(long)]
        bind: Option<String>,
        /// Trim fallback after this long without a valid command (real time), ms.
        #[arg(long, default_value_t = 500)]
        command_timeout_ms: u64,
        /// Print the statistics as one JSON object.
        #[arg(long)]
        json: bool,
    },
}

/// The plant `sim-bridge run` flies without `--scenario`: the paper's defaults.
pub const DEFAULT_SCENARIO: &str = "name = \"default\"\nduration_s = 3600.0\n[[command]]\nt = 0.0\nalpha_deg = 0.5\n";

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad airframe file.
    #[error(transparent)]
    Airframe(#[from] AirframeError),
    /// Trim failed.
    #[error(transparent)]
    Trim(#[from] TrimError),
    /// Bad simulator setting.
    #[error(transparent)]
    Sim(#[from] SimConfigError),
    /// Bad input file.
    #[error("{path}: {reason}")]
    Input {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// A bad argument value.
    #[error("{0}")]
    Argument(String),
    /// Bad scenario file.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The scenario's plant could not be built.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// The HIL endpoint failed.
    #[error(transparent)]
    Hil(#[from] HilError),
    /// Writing the output failed.
    #[error("cannot write output: {0}")]
    Output(#[from] std::io::Error),
    /// `trim` found the equilibrium, printed it, and the aircraft cannot fly it.
    #[error("trim infeasible: it needs throttle {throttle:.4}, outside 0..1")]
    InfeasibleTrim {
        /// The throttle the equilibrium needs.
        throttle: f64,
    },
}

impl CliError {
    /// The process exit code for this error: 3 for an infeasible trim (its solution was
    /// printed), 1 otherwise (clap's usage errors exit 2 before any of this).
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::InfeasibleTrim { .. } => 3,
            _ => 1,
        }
    }
}

/// Input of `sim-bridge derivatives`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct DerivativesInput {
    pub vt_mps: f64,
    pub alpha_rad: f64,
    pub beta_rad: f64,
    pub phi_rad: f64,
    pub theta_rad: f64,
    pub psi_rad: f64,
    pub p_radps: f64,
    pub q_radps: f64,
    pub r_radps: f64,
    pub north_m: f64,
    pub east_m: f64,
    pub alt_m: f64,
    pub power_pct: f64,
    pub throttle: f64,
    pub elevator_deg: f64,
    pub aileron_deg: f64,
    pub rudder_deg: f64,
    pub xcg: f64,
}

/// Output of `sim-bridge derivatives`: the book's 13 state derivatives, SI per second.
#[derive(Debug, Clone, Copy, Serialize)]
#[allow(missing_docs)]
pub struct DerivativesOutput {
    pub vt_mps_dot: f64,
    pub alpha_rad_dot: f64,
    pub beta_rad_dot: f64,
    pub phi_rad_dot: f64,
    pub theta_rad_dot: f64,
    pub psi_rad_dot: f64,
    pub p_radps_dot: f64,
    pub q_radps_dot: f64,
    pub r_radps_dot: f64,
    pub north_m_dot: f64,
    pub east_m_dot: f64,
    pub alt_m_dot: f64,
    pub power_pct_dot: f64,
}

/// The 13 book-state derivatives at `input` (surfaces at the given deflections,
/// no actuator dynamics, no disturbance).
pub fn derivatives(airframe: &Airframe, input: &DerivativesInput) -> DerivativesOutput {
    let book = BookState {
        vt_mps: input.vt_mps,
        alpha_rad: input.alpha_rad,
        beta_rad: input.beta_rad,
        phi_rad: input.phi_rad,
        theta_rad: input.theta_rad,
        psi_rad: input.psi_rad,
        p_radps: input.p_radps,
        q_radps: input.q_radps,
        r_radps: input.r_radps,
        north_m: input.north_m,
        east_m: input.east_m,
        alt_m: input.alt_m,
        power_pct: input.power_pct,
    };
    let u = Surfaces {
        aileron_rad: input.aileron_deg.to_radians(),
        elevator_rad: input.elevator_deg.to_radians(),
        rudder_rad: input.rudder_deg.to_radians(),
    };
    let body = book.to_body();
    let d = dynamics::derivative(
        airframe,
        &Physics::default(),
        input.xcg,
        &body,
        &u,
        input.throttle,
        &ChannelDisturbance::default(),
    );
    let (r, _) = BookState::rates(&body, &d);
    DerivativesOutput {
        vt_mps_dot: r.vt_mps,
        alpha_rad_dot: r.alpha_rad,
        beta_rad_dot: r.beta_rad,
        phi_rad_dot: r.phi_rad,
        theta_rad_dot: r.theta_rad,
        psi_rad_dot: r.psi_rad,
        p_radps_dot: r.p_radps,
        q_radps_dot: r.q_radps,
        r_radps_dot: r.r_radps,
        north_m_dot: r.north_m,
        east_m_dot: r.east_m,
        alt_m_dot: r.alt_m,
        power_pct_dot: r.power_pct,
    }
}

fn check_input(i: &DerivativesInput, path: &str) -> Result<(), CliError> {
    let named = [
        ("vt_mps", i.vt_mps),
        ("alpha_rad", i.alpha_rad),
        ("beta_rad", i.beta_rad),
        ("phi_rad", i.phi_rad),
        ("theta_rad", i.theta_rad),
        ("psi_rad", i.psi_rad),
        ("p_radps", i.p_radps),
        ("q_radps", i.q_radps),
        ("r_radps", i.r_radps),
        ("north_m", i.north_m),
        ("east_m", i.east_m),
        ("alt_m", i.alt_m),
        ("power_pct", i.power_pct),
        ("throttle", i.throttle),
        ("elevator_deg", i.elevator_deg),
        ("aileron_deg", i.aileron_deg),
        ("rudder_deg", i.rudder_deg),
        ("xcg", i.xcg),
    ];
    let fail = |reason: String| Err(CliError::Input { path: path.to_string(), reason });
    if let Some((k, v)) = named.iter().find(|(_, v)| !v.is_finite()) {
        return fail(format!("{k} must be a finite number, got {v}"));
    }
    if i.vt_mps <= 0.0 {
        return fail(format!("vt_mps must be > 0, got {}", i.vt_mps));
    }
    if i.beta_rad.abs() >= std::f64::consts::FRAC_PI_2 || i.theta_rad.abs() >= std::f64::consts::FRAC_PI_2 {
        return fail("|beta_rad| and |theta_rad| must be below pi/2 (the equations are singular there)".into());
    }
    if !(0.0..=1.0).contains(&i.throttle) || !(0.0..=100.0).contains(&i.power_pct) {
        return fail("throttle must be in 0..1 and power_pct in 0..100".into());
    }
    Ok(())
}

/// Runs one command, writing its output to `out`.
pub fn run(cli: Cli, out: &mut impl Write) -> Result<(), CliError> {
    let airframe = match &cli.airframe {
        Some(p) => Airframe::load(p)?,
        None => Airframe::f16(),
    };
    match cli.command {
        Cmd::Trim { speed, altitude, xcg, turn_rate, pull_up_rate, json } => {
            let manoeuvre = match (turn_rate, pull_up_rate) {
                (Some(w), _) => Manoeuvre::Turn { rate_radps: w },
                (None, Some(q)) => Manoeuvre::PullUp { rate_radps: q },
                (None, None) => Manoeuvre::Level,
            };
            // The equilibrium is printed even when it needs a throttle outside 0..1 (marked
            // "feasible": false, exit code 3); the simulator and the daemon use trim(), which
            // refuses it.
            let t = trim_unconstrained(
                &airframe,
                &TrimRequest { speed_mps: speed, altitude_m: altitude, xcg_chord: xcg, manoeuvre },
            )?;
            if json {
                writeln!(out, "{}", serde_json::to_string(&t).map_err(|e| CliError::Argument(e.to_string()))?)?;
            } else {
                writeln!(out, "trim at {speed} m/s, {altitude} m, xcg {xcg} ({manoeuvre:?})")?;
                if !t.feasible {
                    writeln!(out, "  INFEASIBLE: throttle {:.4} outside 0..1", t.throttle)?;
                }
                writeln!(out, "  throttle   {:10.6}   (power {:.3} %)", t.throttle, t.power_pct)?;
                writeln!(out, "  elevator   {:10.6} deg", t.elevator_deg)?;
                writeln!(out, "  aileron    {:10.6} deg", t.aileron_deg)?;
                writeln!(out, "  rudder     {:10.6} deg", t.rudder_deg)?;
                writeln!(out, "  alpha      {:10.6} rad ({:.4} deg)", t.alpha_rad, t.alpha_rad.to_degrees())?;
                writeln!(out, "  beta       {:10.6} rad", t.beta_rad)?;
                writeln!(out, "  phi, theta {:10.6}, {:.6} rad", t.phi_rad, t.theta_rad)?;
                writeln!(out, "  p, q, r    {:10.6}, {:.6}, {:.6} rad/s", t.p_radps, t.q_radps, t.r_radps)?;
                writeln!(out, "  residual   {:10.3e}", t.residual)?;
                writeln!(out, "  feasible   {}", t.feasible)?;
            }
            if !t.feasible {
                return Err(CliError::InfeasibleTrim { throttle: t.throttle });
            }
        }
        Cmd::Derivatives { input } => {
            let shown = input.display().to_string();
            let text = std::fs::read_to_string(&input)
                .map_err(|e| CliError::Input { path: shown.clone(), reason: format!("cannot read: {e}") })?;
            let i: DerivativesInput = serde_json::from_str(&text).map_err(|e| CliError::Input {
                path: shown.clone(),
                reason: format!("line {}, column {}: {e}", e.line(), e.column()),
            })?;
            check_input(&i, &shown)?;
            let d = derivatives(&airframe, &i);
            writeln!(out, "{}", serde_json::to_string_pretty(&d).map_err(|e| CliError::Argument(e.to_string()))?)?;
        }
        Cmd::Fly { seconds, json } => {
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
                return Err(CliError::Argument(format!("--seconds must be in (0, 3600], got {seconds}")));
            }
            let t = paper_trim(&airframe)?;
            let config = SimConfig::default();
            let mut sim = Simulator::new(airframe, config, t.body_state(), t.command())?;
            let frames = (seconds / config.frame_s).round() as u64;
            for _ in 0..frames {
                sim.step(&t.command());
            }
            let o = sim.observe();
            if json {
                #[derive(Serialize)]
                struct Flight {
                    t_s: f64,
                    state: BookState,
                    mu_rad: f64,
                    gamma_rad: f64,
                    throttle: f64,
                    elevator_deg: f64,
                    aileron_deg: f64,
                    rudder_deg: f64,
                }
                let f = Flight {
                    t_s: o.t_s,
                    state: o.book,
                    mu_rad: o.wind.mu_rad,
                    gamma_rad: o.wind.gamma_rad,
                    throttle: o.throttle,
                    elevator_deg: o.surfaces.elevator_rad.to_degrees(),
                    aileron_deg: o.surfaces.aileron_rad.to_degrees(),
                    rudder_deg: o.surfaces.rudder_rad.to_degrees(),
                };
                writeln!(out, "{}", serde_json::to_string(&f).map_err(|e| CliError::Argument(e.to_string()))?)?;
            } else {
                let b = &o.book;
                writeln!(out, "open-loop trimmed flight, {:.3} s from 238.9 m/s at 3048 m", o.t_s)?;
                writeln!(out, "  speed    {:10.4} m/s", b.vt_mps)?;
                writeln!(out, "  altitude {:10.4} m", b.alt_m)?;
                writeln!(
                    out,
                    "  alpha    {:10.5} deg (trim {:.5})",
                    b.alpha_rad.to_degrees(),
                    t.alpha_rad.to_degrees()
                )?;
                writeln!(out, "  beta     {:10.5} deg", b.beta_rad.to_degrees())?;
                writeln!(out, "  mu       {:10.5} deg", o.wind.mu_rad.to_degrees())?;
                writeln!(out, "  theta    {:10.5} deg", b.theta_rad.to_degrees())?;
                writeln!(out, "  p, q, r  {:.6}, {:.6}, {:.6} rad/s", b.p_radps, b.q_radps, b.r_radps)?;
                writeln!(out, "  north, east {:.2}, {:.2} m", b.north_m, b.east_m)?;
            }
        }
        Cmd::Run { cfbs, lockstep: _, realtime, rate, scenario, seconds, bind, command_timeout_ms, json } => {
            let args = RunArgs { cfbs, realtime, rate, scenario, seconds, bind, command_timeout_ms, json };
            run_hil(&airframe, &args, out)?;
        }
    }
    Ok(())
}

/// Arguments of `sim-bridge run`, after clap.
#[derive(Debug, Clone)]
pub struct RunArgs {
    /// host:port of the controller.
    pub cfbs: String,
    /// Real time instead of lockstep.
    pub realtime: bool,
    /// Frame rate override, Hz.
    pub rate: Option<f64>,
    /// Scenario file.
    pub scenario: Option<PathBuf>,
    /// Flight time, s.
    pub seconds: Option<f64>,
    /// Local address.
    pub bind: Option<String>,
    /// Real-time trim fallback timeout, ms.
    pub command_timeout_ms: u64,
    /// JSON output.
    pub json: bool,
}

fn resolve(what: &str, addr: &str) -> Result<std::net::SocketAddr, CliError> {
    use std::net::ToSocketAddrs;
    let bad = |reason: String| CliError::Argument(format!("{what} '{addr}': {reason} (expected host:port)"));
    let mut all = addr.to_socket_addrs().map_err(|e| bad(e.to_string()))?;
    all.next().ok_or_else(|| bad("no address found".into()))
}

/// `sim-bridge run`: builds the plant, binds the socket and flies on a current-thread tokio
/// runtime until the flight time is over or Ctrl-C / SIGTERM; then prints the statistics.
pub fn run_hil(airframe: &Airframe, args: &RunArgs, out: &mut impl Write) -> Result<HilStats, CliError> {
    let target = resolve("--cfbs", &args.cfbs)?;
    let bind: std::net::SocketAddr = match &args.bind {
        Some(b) => b.parse().map_err(|e| CliError::Argument(format!("--bind '{b}': {e} (expected ip:port)")))?,
        None if target.is_ipv6() => "[::]:0".parse().map_err(|e| CliError::Argument(format!("{e}")))?,
        None => std::net::SocketAddr::from(([0, 0, 0, 0], 0)),
    };
    let mut scenario = match &args.scenario {
        Some(p) => Scenario::load(p)?,
        None => Scenario::parse(DEFAULT_SCENARIO, "built-in scenario")?,
    };
    if let Some(rate) = args.rate {
        let ms = 1000.0 / rate;
        if !(rate.is_finite() && rate > 0.0 && (ms - ms.round()).abs() < 1e-9 && (1.0..=1000.0).contains(&ms.round())) {
            return Err(CliError::Argument(format!(
                "--rate {rate}: the frame must be a whole number of milliseconds, 1 to 1000 (1000, 500, 250, 200, 100, ... Hz)"
            )));
        }
        scenario.plant.sample_time_s = ms.round() / 1000.0;
    }
    let seconds = match (args.seconds, &args.scenario) {
        (Some(s), _) => Some(s),
        (None, Some(_)) => Some(scenario.duration_s),
        (None, None) => None,
    };
    if let Some(s) = seconds {
        if !(s.is_finite() && s > 0.0) {
            return Err(CliError::Argument(format!("--seconds must be a positive number, got {s}")));
        }
    }
    let (mut sim, trim) = scenario.plant_sim(airframe)?;
    let pacing = if args.realtime { Pacing::Realtime } else { Pacing::Lockstep };
    let mut config = HilConfig::for_sim(target, pacing, &sim);
    config.frames = seconds.map(|s| (s / sim.config().frame_s).round().max(1.0) as u64);
    config.command_timeout = std::time::Duration::from_millis(args.command_timeout_ms);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let stats = rt.block_on(async {
        let socket = tokio::net::UdpSocket::bind(bind).await?;
        tracing::info!(
            local = %socket.local_addr()?, %target, ?pacing, frame_s = sim.config().frame_s, frames = ?config.frames,
            "sim-bridge HIL endpoint up"
        );
        // A name (a container's service name) is followed to a new address; an IP literal is not.
        let named = args.cfbs.parse::<std::net::SocketAddr>().is_err();
        let stats = if named {
            hil::run_named(&socket, &mut sim, trim, &config, &args.cfbs, shutdown_signal(), &mut |_, _| {}).await?
        } else {
            hil::run(&socket, &mut sim, trim, &config, shutdown_signal(), &mut |_, _| {}).await?
        };
        Ok::<_, CliError>(stats)
    })?;
    let s = &stats;
    if args.json {
        writeln!(out, "{}", serde_json::to_string(s).map_err(|e| CliError::Argument(e.to_string()))?)?;
    } else {
        writeln!(
            out,
            "{:?} HIL flight to {target}: {} frames in {:.3} s wall, {:.3} s sim",
            pacing,
            s.frames,
            s.wall_s,
            sim.time_s()
        )?;
        writeln!(out, "  sent       {} frames, {} resends, {} heartbeats", s.sent, s.resends, s.heartbeats)?;
        writeln!(
            out,
            "  commands   {} taken, {} stale, {} refused; {} trim fallbacks",
            s.commands, s.stale_commands, s.refused_commands, s.trim_fallbacks
        )?;
        writeln!(
            out,
            "  received   {} frames, {} garbage bytes, {} bad CRC; {} socket errors",
            s.codec.frames, s.codec.garbage_bytes, s.codec.bad_crc, s.socket_errors
        )?;
        if pacing == Pacing::Realtime {
            writeln!(
                out,
                "  lateness   p50 {:.1} us, p99 {:.1} us, max {:.1} us; drift {:.1} us",
                s.lateness_us_p50, s.lateness_us_p99, s.lateness_us_max, s.drift_us
            )?;
        }
    }
    Ok(stats)
}

/// Resolves on Ctrl-C or (Unix) SIGTERM.
async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(e) => {
                tracing::warn!(error = %e, "cannot watch SIGTERM; Ctrl-C only");
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}
