//! The simulator's open-loop frame rate, and JSBSim's F-16 at the same condition and frame.

use std::path::Path;
use std::process::{Command as Process, Stdio};

use serde::Serialize;

use super::BenchError;

/// The JSBSim anchor (flies JSBSim's F-16 through its Python module; see the script).
const JSBSIM_ANCHOR: &str = include_str!("../../scripts/jsbsim_anchor.py");

/// The simulator against JSBSim.
#[derive(Debug, Clone, Serialize)]
pub struct SimFigures {
    /// Frames/s of trimmed open-loop flight at the default integrator and frame (the best of the
    /// same number of runs as JSBSim's, taken in turns with them).
    pub frames_per_s: f64,
    /// The frame, s.
    pub frame_s: f64,
    /// JSBSim's F-16 frames/s at the same condition and frame (`None`: not importable).
    pub jsbsim_frames_per_s: Option<f64>,
    /// JSBSim's version.
    pub jsbsim_version: Option<String>,
    /// `frames_per_s / jsbsim_frames_per_s`.
    pub ratio: Option<f64>,
    /// Why JSBSim's figure is absent, when it is.
    pub jsbsim_note: Option<String>,
}

/// Frames/s of `seconds` of trimmed open-loop flight at the paper's condition (sim-bridge's
/// own benchmark: default settings, the trim command, every frame a full `Simulator::step`),
/// and the frame, s.
fn open_loop(seconds: f64) -> Result<(f64, f64), BenchError> {
    let r = sim_bridge::bench::open_loop(seconds).map_err(|e| BenchError::Setup(e.to_string()))?;
    Ok((r.frames_per_s, r.frame_s))
}

fn default_python() -> std::path::PathBuf {
    let venv = Path::new(".venv/bin/python");
    if venv.exists() {
        venv.to_path_buf()
    } else {
        "python3".into()
    }
}

/// JSBSim's frames/s and version, or why not.
fn jsbsim(python: &Path, seconds: f64, frame_s: f64, repeats: u32) -> Result<(f64, String), String> {
    let frames = ((seconds / frame_s).round() as u64).max(1);
    if (frame_s - 0.005).abs() > 1e-12 {
        return Err(format!("the anchor flies 5 ms frames; the simulator's are {frame_s} s"));
    }
    let out = Process::new(python)
        .args(["-c", JSBSIM_ANCHOR, "--frames", &frames.to_string(), "--repeats", &repeats.to_string()])
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().unwrap_or("");
    let v: serde_json::Value =
        serde_json::from_str(line).map_err(|_| format!("{} printed no JSON: {}", python.display(), text.trim()))?;
    if let Some(e) = v.get("error").and_then(|e| e.as_str()) {
        return Err(e.to_string());
    }
    let fps = v.get("frames_per_s").and_then(serde_json::Value::as_f64).ok_or("no frames_per_s in its output")?;
    let version = v.get("jsbsim_version").and_then(|e| e.as_str()).unwrap_or("?").to_string();
    Ok((fps, version))
}

/// Both figures; `python` may import `jsbsim` (default: `.venv/bin/python`, else `python3`).
/// `seconds` of flight each, the best of `repeats` runs each, taken in turns (ours, JSBSim's,
/// ours, ...) so that a phase of a shared machine at half speed falls on both alike.
pub fn measure(seconds: f64, repeats: u32, python: Option<&Path>) -> Result<SimFigures, BenchError> {
    let python = python.map_or_else(default_python, Path::to_path_buf);
    let (mut frames_per_s, mut frame_s) = (0.0f64, 0.0);
    let mut best: Option<(f64, String)> = None;
    let mut why_not: Option<String> = None;
    for _ in 0..repeats.max(1) {
        let (f, dt) = open_loop(seconds)?;
        (frames_per_s, frame_s) = (frames_per_s.max(f), dt);
        // once it cannot run, JSBSim is not asked again
        if why_not.is_none() {
            match jsbsim(&python, seconds, frame_s, 1) {
                Ok((f, v)) if best.as_ref().is_none_or(|(b, _)| f > *b) => best = Some((f, v)),
                Ok(_) => {}
                Err(e) => why_not = Some(e),
            }
        }
    }
    let (jsbsim_frames_per_s, jsbsim_version, jsbsim_note) = match best {
        Some((f, v)) => (Some(f), Some(v), None),
        None => (None, None, why_not),
    };
    Ok(SimFigures {
        frames_per_s,
        frame_s,
        jsbsim_frames_per_s,
        jsbsim_version,
        ratio: jsbsim_frames_per_s.map(|j| frames_per_s / j),
        jsbsim_note,
    })
}
