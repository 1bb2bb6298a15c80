//! Open-loop frame-rate benchmark: how many simulator frames per second this machine flies.
//!
//! [`open_loop`] trims at the paper's condition (238.9 m/s, 3048 m, c.g. 0.35, wings level —
//! what `sim-bridge fly` flies), builds a [`Simulator`] with the default [`SimConfig`] (5 ms
//! frames, one RK4 step each, actuator lag on, no disturbance, no delay) and times
//! `seconds_of_flight / frame_s` calls of [`Simulator::step`] with the trim command, each
//! one the full frame a HIL or campaign run pays for (integration and the truth
//! [`Observation`](crate::sim::Observation)). The trim and the set-up are not timed.
//!
//! `cargo run --release -p sim-bridge --example sim_speed [-- <seconds>]` prints the report
//! as one JSON line; `scripts/jsbsim_anchor.py` measures JSBSim's F-16 the same way.

use std::time::Instant;

use serde::Serialize;

use crate::airframe::Airframe;
use crate::cli::paper_trim;
use crate::sim::{SimConfig, SimConfigError, Simulator};
use crate::trim::TrimError;

/// What one timed open-loop flight measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OpenLoopReport {
    /// Frames flown.
    pub frames: u64,
    /// Frame length, s.
    pub frame_s: f64,
    /// Wall-clock time of the frames, s.
    pub wall_s: f64,
    /// Frames per wall-clock second.
    pub frames_per_s: f64,
    /// Wall-clock time per frame, ns.
    pub ns_per_frame: f64,
    /// Simulated time per wall-clock time.
    pub real_time_factor: f64,
}

/// Why a benchmark could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BenchError {
    /// The flight time is not a positive finite number of seconds (or over an hour).
    #[error("seconds of flight must be in (0, 3600], got {0}")]
    Seconds(f64),
    /// The trim at the paper's condition failed.
    #[error(transparent)]
    Trim(#[from] TrimError),
    /// The default settings were refused.
    #[error(transparent)]
    Sim(#[from] SimConfigError),
}

/// Flies `seconds_of_flight` of simulated time trimmed, open loop, at the paper's condition
/// with the default [`SimConfig`] and reports the wall-clock frame rate (at least one frame).
pub fn open_loop(seconds_of_flight: f64) -> Result<OpenLoopReport, BenchError> {
    if !(seconds_of_flight.is_finite() && seconds_of_flight > 0.0 && seconds_of_flight <= 3600.0) {
        return Err(BenchError::Seconds(seconds_of_flight));
    }
    let airframe = Airframe::f16();
    let trim = paper_trim(&airframe)?;
    let config = SimConfig::default();
    let mut sim = Simulator::new(airframe, config, trim.body_state(), trim.command())?;
    let frames = ((seconds_of_flight / config.frame_s).round() as u64).max(1);
    let command = trim.command();
    let start = Instant::now();
    for _ in 0..frames {
        std::hint::black_box(sim.step(std::hint::black_box(&command)));
    }
    let wall_s = start.elapsed().as_secs_f64().max(1e-12);
    Ok(OpenLoopReport {
        frames,
        frame_s: config.frame_s,
        wall_s,
        frames_per_s: frames as f64 / wall_s,
        ns_per_frame: wall_s * 1e9 / frames as f64,
        real_time_factor: frames as f64 * config.frame_s / wall_s,
    })
}

/// [`open_loop`]'s frames per second: what `cfbs bench` reports for the simulator.
pub fn open_loop_frames_per_s(seconds_of_flight: f64) -> Result<f64, BenchError> {
    open_loop(seconds_of_flight).map(|r| r.frames_per_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_flight_reports_a_consistent_positive_rate_and_bad_durations_are_refused() {
        let r = open_loop(0.5).expect("bench");
        assert_eq!(r.frames, 100);
        assert!(r.frames_per_s > 0.0 && r.frames_per_s.is_finite());
        assert!((r.ns_per_frame * r.frames_per_s - 1e9).abs() < 1e-3 * 1e9);
        assert!((r.real_time_factor - r.frames_per_s * 0.005).abs() < 1e-9 * r.real_time_factor);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 3601.0] {
            assert!(matches!(open_loop_frames_per_s(bad), Err(BenchError::Seconds(_))), "{bad}");
        }
    }
}
