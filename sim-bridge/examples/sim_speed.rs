//! Open-loop simulator speed: `cargo run --release -p sim-bridge --example sim_speed [-- <seconds>]`.
//!
//! Flies `<seconds>` (default 300) of trimmed open-loop flight at the paper's condition with the
//! default settings ([`sim_bridge::bench::open_loop`]), best of three runs, and prints one JSON
//! line: `{"frames_per_s": ..., "ns_per_frame": ..., ...}`.
use std::process::ExitCode;

fn main() -> ExitCode {
    let seconds = match std::env::args().nth(1).map(|s| s.parse::<f64>()) {
        None => 300.0,
        Some(Ok(s)) => s,
        Some(Err(e)) => {
            eprintln!("sim_speed: the argument is the seconds of flight: {e}");
            return ExitCode::from(2);
        }
    };
    let mut best: Option<sim_bridge::bench::OpenLoopReport> = None;
    for _ in 0..3 {
        match sim_bridge::bench::open_loop(seconds) {
            Ok(r) => {
                if best.is_none_or(|b| r.wall_s < b.wall_s) {
                    best = Some(r);
                }
            }
            Err(e) => {
                eprintln!("sim_speed: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    match best.map(|b| serde_json::to_string(&b)) {
        Some(Ok(line)) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        _ => ExitCode::FAILURE,
    }
}
