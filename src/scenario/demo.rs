//! `cfbs demo`: the daemon's vehicle link and sim-bridge's HIL endpoint in one process, talking
//! real MAVLink over loopback UDP (lockstep by default), flying a scenario.
//!
//! Both run on one current-thread tokio runtime, so a lockstep pair stays on one core (a
//! loopback wake-up that crosses cores costs ~70 µs instead of ~4 µs). The daemon records a
//! trace row per step from the truth message the simulator sends beside each state — the
//! same [`record::row`] the in-process runner uses — so a lockstep demo's metrics equal
//! `cfbs scenario run`'s on the same file.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use sim_bridge::airframe::Airframe;
use sim_bridge::hil::{self, HilConfig, HilError, HilStats, Pacing};
use sim_bridge::scenario::Scenario;
use sim_bridge::sim::Command;
use sim_bridge::wire::dialect::CFBS_SIM_TRUTH_DATA;
use sim_bridge::wire::GeoOrigin;
use tokio::net::UdpSocket;
use tokio::sync::Notify;

use super::record;
use super::runner::{self, core_for, plant_for, Metrics, RunError, RunOptions};
use super::trace::Trace;
use crate::daemon::vehicle::VehicleCore;
use crate::daemon::{run_vehicle_link, LinkConfig, LinkError, LinkStats, StepObserver};
use crate::link::TlogWriter;

/// Why a demo flight failed.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The scenario's plant or controller could not be built.
    #[error(transparent)]
    Run(#[from] RunError),
    /// A loopback socket could not be bound.
    #[error("loopback socket: {0}")]
    Socket(#[from] std::io::Error),
    /// The simulator endpoint failed.
    #[error("simulator: {0}")]
    Sim(#[from] HilError),
    /// The vehicle link failed.
    #[error("vehicle link: {0}")]
    Link(#[from] LinkError),
}

/// A demo flight's results.
#[derive(Debug, Clone)]
pub struct DemoResult {
    /// Figures, as `cfbs scenario run` computes them.
    pub metrics: Metrics,
    /// Time series.
    pub trace: Trace,
    /// Frames the simulator flew.
    pub frames: u64,
    /// Wall-clock time of the flight, s.
    pub wall_s: f64,
    /// The daemon's side.
    pub link: LinkStats,
    /// The simulator's side.
    pub sim: HilStats,
}

/// Records a trace row per step (from the simulator's truth message beside each state) and
/// notifies `stop` when the aircraft leaves the envelope: the observer of a demo flight, public
/// so tests can fly the daemon through their own links.
#[derive(Debug)]
pub struct TraceRecorder<'a> {
    /// The rows so far.
    pub trace: Trace,
    /// The aircraft left the envelope (recording stopped there).
    pub diverged: bool,
    stop: &'a Notify,
    scenario: &'a Scenario,
    scorer: record::Scorer,
}

impl<'a> TraceRecorder<'a> {
    /// An empty recorder for `scenario` (room for all its frames), notifying `stop` on departure.
    pub fn new(scenario: &'a Scenario, surface_limit: [f64; 3], stop: &'a Notify) -> Self {
        let frames = (scenario.duration_s / scenario.plant.sample_time_s).round() as usize;
        TraceRecorder {
            trace: Trace { name: scenario.name.clone(), surface_limit, rows: Vec::with_capacity(frames) },
            diverged: false,
            stop,
            scenario,
            scorer: record::Scorer::for_plant(&scenario.plant),
        }
    }

    /// The figures of the recorded flight (departures included).
    pub fn metrics(&self) -> Metrics {
        runner::metrics(&self.trace, self.diverged)
    }
}

impl StepObserver for TraceRecorder<'_> {
    fn on_step(&mut self, truth: Option<&CFBS_SIM_TRUTH_DATA>, core: &VehicleCore) {
        let Some(truth) = truth else { return };
        if self.diverged {
            return;
        }
        if record::diverged(truth) {
            self.diverged = true;
            self.stop.notify_one();
            return;
        }
        let mut row = record::row(truth, core);
        let sp = runner::setpoint_at(self.scenario, truth.time_usec);
        self.scorer.score(&mut row, [sp.alpha_rad, sp.beta_rad, sp.mu_rad]);
        self.trace.rows.push(row);
    }
}

/// Flies `scenario` with the controller `opts` selects: the daemon on one loopback socket,
/// sim-bridge's HIL endpoint on another. `on_frame(frame, t_s)` is called per simulator frame
/// (progress). Lockstep unless `realtime`.
pub async fn fly(
    scenario: &Scenario,
    airframe: &Airframe,
    opts: &RunOptions,
    realtime: bool,
    tlog: Option<&mut TlogWriter>,
    on_frame: &mut dyn FnMut(u64, f64),
) -> Result<DemoResult, DemoError> {
    let (mut sim, trim_point) = plant_for(scenario, airframe)?;
    let mut core = core_for(scenario, airframe, opts, trim_point)?;
    let limits = core.flier().surface_limit();
    let daemon_socket = UdpSocket::bind("127.0.0.1:0").await?;
    let sim_socket = UdpSocket::bind("127.0.0.1:0").await?;
    let daemon_addr: SocketAddr = daemon_socket.local_addr()?;
    let frames = (scenario.duration_s / scenario.plant.sample_time_s).round() as u64;
    let pacing = if realtime { Pacing::Realtime } else { Pacing::Lockstep };
    let config = HilConfig {
        frames: Some(frames),
        origin: GeoOrigin::default(),
        ..HilConfig::for_sim(daemon_addr, pacing, &sim)
    };
    let link_config = LinkConfig { program: Some(scenario.clone()), ..LinkConfig::default() };
    let stop_sim = Notify::new();
    let stop_daemon = Notify::new();
    let mut recorder = TraceRecorder::new(scenario, limits, &stop_sim);
    let trim = Command { throttle: trim_point.throttle, surfaces: trim_point.surfaces };
    let started = Instant::now();
    let sim_side = async {
        let r = hil::run(&sim_socket, &mut sim, trim, &config, stop_sim.notified(), on_frame).await;
        // Let the daemon answer anything in flight, then stop it.
        tokio::time::sleep(Duration::from_millis(1)).await;
        stop_daemon.notify_one();
        r
    };
    let daemon_side =
        run_vehicle_link(&daemon_socket, &mut core, &link_config, tlog, &mut recorder, stop_daemon.notified());
    let (sim_stats, link_stats) = tokio::join!(sim_side, daemon_side);
    let wall_s = started.elapsed().as_secs_f64();
    let sim_stats = sim_stats?;
    let link_stats = link_stats?;
    Ok(DemoResult {
        metrics: recorder.metrics(),
        frames: sim_stats.frames,
        trace: recorder.trace,
        wall_s,
        link: link_stats,
        sim: sim_stats,
    })
}

/// `runs/<UTC timestamp>/` for a run started at `unix_s`.
pub fn default_out_dir(unix_s: u64) -> PathBuf {
    let days = (unix_s / 86_400) as i64;
    let secs = unix_s % 86_400;
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    PathBuf::from("runs").join(format!(
        "{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_folders_are_named_by_utc_time() {
        assert_eq!(default_out_dir(0), PathBuf::from("runs/19700101-000000"));
        // 2026-12-16 07:20:05 UTC
        assert_eq!(default_out_dir(1_797_405_605), PathBuf::from("runs/20261216-072005"));
        // 2000-02-29 23:59:59 UTC (leap day)
        assert_eq!(default_out_dir(951_868_799), PathBuf::from("runs/20000229-235959"));
    }
}
