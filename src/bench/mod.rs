//! `cfbs bench`: every performance figure the README quotes, each measured in the same run
//! as its anchor, with the ratios and the targets (issue 13).
//!
//! Sections, in the order they run:
//! - `sim`: frames/s of open-loop flight at the default integrator and frame, and JSBSim's F-16
//!   at the same condition and frame through its Python module when it is importable;
//! - `controller`: ns per step of the defaults with the nominal model, per part, allocations;
//! - `in_process`: the paper scenario flown in process, scenario-seconds per CPU-second;
//! - `lockstep`: the daemon and sim-bridge over loopback UDP, frames/s, against a bare UDP
//!   ping-pong of the same datagram sizes on the same runtime;
//! - `realtime`: 20 s real time at 200 Hz and at 1 kHz: the simulator's send lateness and the
//!   daemon's answer latency;
//! - `rss`: the resident memory of a `cfbs run` process after 60 s of real-time flight with
//!   two ground stations.
//!
//! `--quick` shortens every section (for tests); its figures are not the quoted ones.

pub mod alloc;
mod controller;
mod link;
mod sim;

use std::path::PathBuf;

use serde::Serialize;
use sim_bridge::airframe::Airframe;
use sim_bridge::scenario::Scenario;

pub use alloc::CountingAlloc;
pub use controller::{ControllerFigures, Parts};
pub use link::{LockstepFigures, Quantiles, RealtimeFigures};
pub use sim::SimFigures;

/// Why the bench could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A flight or controller could not be set up.
    #[error("bench set-up: {0}")]
    Setup(String),
    /// A loopback flight failed.
    #[error("bench flight: {0}")]
    Flight(String),
    /// A socket or process could not be used.
    #[error("bench I/O: {0}")]
    Io(#[from] std::io::Error),
}

/// The sections `--only` can pick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Section {
    /// Simulator frames/s and JSBSim's.
    Sim,
    /// The controller step.
    Controller,
    /// Closed loop in process.
    InProcess,
    /// Lockstep over loopback UDP and the ping-pong.
    Lockstep,
    /// Real time at 200 Hz and 1 kHz.
    Realtime,
    /// The daemon's resident memory.
    Rss,
}

/// What to run.
#[derive(Debug, Clone, Default)]
pub struct BenchOptions {
    /// Short runs (tests): the figures are not the quoted ones.
    pub quick: bool,
    /// Only these sections (empty: all).
    pub only: Vec<Section>,
    /// The Python that may import `jsbsim` (default: `.venv/bin/python` when present, else
    /// `python3`).
    pub python: Option<PathBuf>,
    /// The `cfbs` binary whose `run` is measured for `rss` (default: this process's).
    pub daemon_exe: Option<PathBuf>,
}

impl BenchOptions {
    fn runs(&self, s: Section) -> bool {
        self.only.is_empty() || self.only.contains(&s)
    }
}

/// The machine the figures were measured on.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// Logical CPUs available to the process.
    pub cpus: usize,
    /// `model name` of /proc/cpuinfo.
    pub cpu: Option<String>,
    /// Kernel release.
    pub kernel: Option<String>,
    /// 1-minute load average when the bench started.
    pub load_avg_1m: Option<f64>,
    /// Whether this is an optimised build (figures of a debug build mean nothing).
    pub release_build: bool,
    /// cfbs version.
    pub cfbs: &'static str,
    /// `--quick`.
    pub quick: bool,
}

/// The closed loop in process.
#[derive(Debug, Clone, Serialize)]
pub struct InProcessFigures {
    /// Scenario seconds flown per CPU second (the paper scenario, defaults).
    pub sim_s_per_cpu_s: f64,
    /// Frames flown.
    pub frames: u64,
}

/// One target and whether it was met.
#[derive(Debug, Clone, Serialize)]
pub struct Target {
    /// What is compared.
    pub name: &'static str,
    /// The measured value.
    pub value: Option<f64>,
    /// The bound.
    pub bound: f64,
    /// `value <= bound` (`"max"`) or `value >= bound` (`"min"`).
    pub kind: &'static str,
    /// Met; `None` when the figure (or its anchor) is absent.
    pub met: Option<bool>,
}

/// Real time at both rates.
#[derive(Debug, Clone, Serialize)]
pub struct Realtime {
    /// 200 Hz (5 ms frames).
    #[serde(rename = "200")]
    pub hz200: RealtimeFigures,
    /// 1 kHz (1 ms frames).
    #[serde(rename = "1000")]
    pub hz1000: RealtimeFigures,
}

/// Everything `cfbs bench --json` prints (null where a section did not run or an anchor is absent).
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// The machine.
    pub machine: Machine,
    /// The simulator and JSBSim.
    pub sim: Option<SimFigures>,
    /// The controller step.
    pub controller: Option<ControllerFigures>,
    /// Closed loop in process.
    pub in_process: Option<InProcessFigures>,
    /// Lockstep over loopback UDP.
    pub lockstep: Option<LockstepFigures>,
    /// Real time.
    pub realtime: Option<Realtime>,
    /// Resident memory of `cfbs run` after the real-time flight with two ground stations, MB.
    pub rss_mb: Option<f64>,
    /// Issue 13's targets.
    pub targets: Vec<Target>,
}

/// The median of `v` (NaN when empty); sorts `v`.
pub fn median(v: &mut [f64]) -> f64 {
    quantile(v, 0.5)
}

/// The `q` quantile (nearest rank) of `v` (NaN when empty); sorts `v`.
pub fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[i]
}

/// CPU time this thread has run, s (Linux: /proc/thread-self/schedstat; `None` elsewhere).
pub fn thread_cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns / 1e9)
}

fn machine(quick: bool) -> Machine {
    let read = |p: &str| std::fs::read_to_string(p).ok();
    Machine {
        cpus: std::thread::available_parallelism().map_or(1, usize::from),
        cpu: read("/proc/cpuinfo").and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        }),
        kernel: read("/proc/sys/kernel/osrelease").map(|s| s.trim().to_string()),
        load_avg_1m: read("/proc/loadavg").and_then(|s| s.split_whitespace().next()?.parse().ok()),
        release_build: !cfg!(debug_assertions),
        cfbs: env!("CARGO_PKG_VERSION"),
        quick,
    }
}

/// The bundled paper scenario.
fn paper() -> Result<Scenario, BenchError> {
    Scenario::parse(crate::cli::PAPER_SCENARIO, "params/scenarios/paper.toml (bundled)")
        .map_err(|e| BenchError::Setup(e.to_string()))
}

/// The defaults, no baseline.
fn default_run_options() -> crate::scenario::runner::RunOptions {
    crate::scenario::runner::RunOptions {
        settings: crate::control::aircraft::AircraftSettings::default(),
        pid: crate::control::pid::PidSettings::default(),
        baseline: crate::scenario::runner::Baseline::None,
    }
}

/// The paper scenario flown in process at least `repeats` times and for at least `min_wall_s`:
/// the thread's CPU clock (schedstat) ticks in 10 ms steps on some kernels, so five 12 ms
/// flights read as 60 ms or 70 ms; two seconds of flying make that step 0.5 %.
fn in_process(
    scenario: &Scenario,
    airframe: &Airframe,
    repeats: usize,
    min_wall_s: f64,
) -> Result<InProcessFigures, BenchError> {
    let opts = default_run_options();
    let t0 = thread_cpu_s();
    let wall = std::time::Instant::now();
    let (mut frames, mut runs) = (0, 0);
    while runs < repeats || wall.elapsed().as_secs_f64() < min_wall_s {
        let r =
            crate::scenario::runner::run(scenario, airframe, &opts).map_err(|e| BenchError::Flight(e.to_string()))?;
        frames += r.steps;
        runs += 1;
    }
    let cpu = match (t0, thread_cpu_s()) {
        // a kernel without schedstats reads 0 throughout: the wall clock then
        (Some(a), Some(b)) if b > a => b - a,
        _ => wall.elapsed().as_secs_f64(),
    };
    Ok(InProcessFigures { sim_s_per_cpu_s: frames as f64 * scenario.plant.sample_time_s / cpu, frames })
}

fn targets(r: &BenchReport) -> Vec<Target> {
    let t = |name, value: Option<f64>, bound, kind: &'static str| Target {
        name,
        value,
        bound,
        kind,
        met: value.map(|v| if kind == "max" { v <= bound } else { v >= bound }),
    };
    let rt = r.realtime.as_ref().map(|rt| &rt.hz1000);
    vec![
        t("sim frames/s ÷ JSBSim's", r.sim.as_ref().and_then(|s| s.ratio), 10.0, "min"),
        t("controller step, ns", r.controller.as_ref().map(|c| c.step_ns), 1000.0, "max"),
        t("controller allocations per step", r.controller.as_ref().and_then(|c| c.allocations_per_step), 0.0, "max"),
        t("lockstep frames/s ÷ ping-pong", r.lockstep.as_ref().map(|l| l.ratio), 0.5, "min"),
        t("1 kHz lateness p50, µs", rt.map(|x| x.lateness_us.p50), 20.0, "max"),
        t("1 kHz lateness p99, µs", rt.map(|x| x.lateness_us.p99), 100.0, "max"),
        t("daemon RSS, MB", r.rss_mb, 20.0, "max"),
    ]
}

/// Runs the sections `opts` selects, showing progress on stderr.
pub fn run(opts: &BenchOptions) -> Result<BenchReport, BenchError> {
    let airframe = Airframe::f16();
    let scenario = paper()?;
    let q = opts.quick;
    let note = |s: &str| eprintln!("bench: {s}");
    let mut r = BenchReport {
        machine: machine(q),
        sim: None,
        controller: None,
        in_process: None,
        lockstep: None,
        realtime: None,
        rss_mb: None,
        targets: Vec::new(),
    };
    if opts.runs(Section::Sim) {
        note("simulator and JSBSim");
        r.sim = Some(sim::measure(if q { 20.0 } else { 100.0 }, if q { 1 } else { 5 }, opts.python.as_deref())?);
    }
    if opts.runs(Section::Controller) {
        note("controller step");
        r.controller = Some(controller::measure_controller(&scenario, &airframe, if q { 5 } else { 100 })?);
    }
    if opts.runs(Section::InProcess) {
        note("closed loop in process");
        r.in_process = Some(in_process(&scenario, &airframe, if q { 1 } else { 5 }, if q { 0.0 } else { 2.0 })?);
    }
    if opts.runs(Section::Lockstep) {
        note("lockstep over loopback UDP, and the ping-pong");
        r.lockstep = Some(link::lockstep(&scenario, &airframe, if q { 1 } else { 5 })?);
    }
    if opts.runs(Section::Realtime) {
        let secs = if q { 2.0 } else { 20.0 };
        note(&format!("real time at 200 Hz for {secs} s"));
        let hz200 = link::realtime(&scenario, &airframe, 0.005, secs)?;
        note(&format!("real time at 1 kHz for {secs} s"));
        let hz1000 = link::realtime(&scenario, &airframe, 0.001, secs)?;
        r.realtime = Some(Realtime { hz200, hz1000 });
    }
    if opts.runs(Section::Rss) {
        let secs = if q { 4.0 } else { 60.0 };
        note(&format!("daemon RSS after {secs} s of real time with two ground stations"));
        let exe = match &opts.daemon_exe {
            Some(p) => p.clone(),
            None => std::env::current_exe()?,
        };
        r.rss_mb = Some(link::daemon_rss_mb(&exe, &airframe, secs)?);
    }
    r.targets = targets(&r);
    Ok(r)
}

fn fmt(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| "—".to_string(), |v| format!("{v:.prec$}"))
}

/// The report as text.
pub fn write_text(r: &BenchReport, out: &mut impl std::io::Write) -> std::io::Result<()> {
    let m = &r.machine;
    writeln!(
        out,
        "machine: {} CPUs, {}, kernel {}, load {}{}{}",
        m.cpus,
        m.cpu.as_deref().unwrap_or("?"),
        m.kernel.as_deref().unwrap_or("?"),
        fmt(m.load_avg_1m, 2),
        if m.release_build { "" } else { ", DEBUG BUILD (figures meaningless)" },
        if m.quick { ", --quick (figures not the quoted ones)" } else { "" },
    )?;
    if let Some(s) = &r.sim {
        writeln!(
            out,
            "sim         {:>12} frames/s ({:.2} µs/frame)   JSBSim F-16 {} frames/s{}   ratio {}",
            format!("{:.0}", s.frames_per_s),
            1e6 / s.frames_per_s,
            fmt(s.jsbsim_frames_per_s, 0),
            s.jsbsim_version.as_ref().map_or_else(String::new, |v| format!(" ({v})")),
            fmt(s.ratio, 2),
        )?;
        if let Some(n) = &s.jsbsim_note {
            writeln!(out, "            JSBSim: {n}")?;
        }
    }
    if let Some(c) = &r.controller {
        let p = &c.parts_ns;
        writeln!(
            out,
            "controller  {:.0} ns/step (fastest round {:.0}), {} allocations/step; model {:.0}, networks {:.0}, filters {:.0}, rest {:.0} ns",
            c.step_ns,
            c.step_ns_best,
            fmt(c.allocations_per_step, 3),
            p.model,
            p.networks,
            p.filters,
            p.rest
        )?;
    }
    if let Some(i) = &r.in_process {
        writeln!(out, "in process  {:.0} scenario-s per CPU-s ({} frames)", i.sim_s_per_cpu_s, i.frames)?;
    }
    if let Some(l) = &r.lockstep {
        writeln!(
            out,
            "lockstep    {:.0} frames/s; bare UDP ping-pong ({} B out, {} B back) {:.0}/s; ratio {:.2}",
            l.frames_per_s, l.datagram_bytes, l.answer_bytes, l.ping_pong_per_s, l.ratio
        )?;
    }
    if let Some(rt) = &r.realtime {
        for (hz, f) in [("200 Hz", &rt.hz200), ("1 kHz", &rt.hz1000)] {
            writeln!(
                out,
                "real time   {hz:>6}: lateness p50/p99/max {:.0}/{:.0}/{:.0} µs, answer p50/p99/max {:.0}/{:.0}/{:.0} µs, drift {:.0} µs over {} frames",
                f.lateness_us.p50,
                f.lateness_us.p99,
                f.lateness_us.max,
                f.answer_us.p50,
                f.answer_us.p99,
                f.answer_us.max,
                f.drift_us,
                f.frames
            )?;
        }
    }
    if let Some(rss) = r.rss_mb {
        writeln!(out, "daemon RSS  {rss:.1} MB")?;
    }
    writeln!(out, "targets:")?;
    for t in &r.targets {
        let verdict = match t.met {
            Some(true) => "met",
            Some(false) => "NOT MET",
            None => "not measured",
        };
        let op = if t.kind == "max" { "≤" } else { "≥" };
        writeln!(out, "  {:<34} {:>10}  {op} {:<8} {verdict}", t.name, fmt(t.value, 2), t.bound)?;
    }
    Ok(())
}
