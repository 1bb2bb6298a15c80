//! The loopback sections: lockstep against a bare UDP ping-pong, real time at 200 Hz and
//! 1 kHz, and the resident memory of a `cfbs run` process with two ground stations.

use std::net::{SocketAddr, UdpSocket as StdUdpSocket};
use std::path::Path;
use std::process::{Command as Process, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::Serialize;
use sim_bridge::airframe::Airframe;
use sim_bridge::hil::{self, HilConfig, Pacing};
use sim_bridge::scenario::Scenario;
use sim_bridge::sim::Command;
use sim_bridge::wire::dialect::{MavHeader, MavMessage, PARAM_REQUEST_LIST_DATA};
use sim_bridge::wire::{
    encode, hil_actuator_controls, hil_sensor, hil_state_quaternion, sim_time_usec, sim_truth, GeoOrigin,
    MAX_FRAME_LEN, SURFACE_SCALE_RAD,
};
use tokio::net::UdpSocket;

use super::{default_run_options, median, BenchError};
use crate::scenario::demo;
use crate::scenario::runner::plant_for;

/// Lockstep over loopback UDP against the bare ping-pong.
#[derive(Debug, Clone, Serialize)]
pub struct LockstepFigures {
    /// Frames/s of the paper scenario flown by the daemon and sim-bridge in lockstep (median
    /// of the repeats).
    pub frames_per_s: f64,
    /// Round trips/s of a bare UDP ping-pong with the same datagram sizes and socket calls
    /// (`send_to`/`recv_from`, unconnected) on the same single-thread runtime (no encoding, no
    /// simulator, no controller).
    pub ping_pong_per_s: f64,
    /// `frames_per_s / ping_pong_per_s`.
    pub ratio: f64,
    /// Bytes of the simulator's datagram per frame (HIL_STATE_QUATERNION, HIL_SENSOR,
    /// CFBS_SIM_TRUTH).
    pub datagram_bytes: usize,
    /// Bytes of the daemon's answer (HIL_ACTUATOR_CONTROLS).
    pub answer_bytes: usize,
}

/// p50, p99 and max of a figure, µs.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Quantiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

/// One real-time flight.
#[derive(Debug, Clone, Serialize)]
pub struct RealtimeFigures {
    /// Frame length, s.
    pub frame_s: f64,
    /// Frames flown.
    pub frames: u64,
    /// The simulator's send lateness (send instant − the frame's deadline on the absolute
    /// schedule), µs.
    pub lateness_us: Quantiles,
    /// The daemon's answer latency (state datagram received → answer sent), µs.
    pub answer_us: Quantiles,
    /// The last frame's send lateness less the first's, µs: how far the frame clock slipped
    /// against the wall clock over the flight (the deadlines are absolute, so one late frame
    /// does not push the next ones).
    pub drift_us: f64,
    /// Frames flown on the trim for want of a command.
    pub trim_fallbacks: u64,
}

fn runtime() -> Result<tokio::runtime::Runtime, BenchError> {
    Ok(tokio::runtime::Builder::new_current_thread().enable_all().build()?)
}

/// The datagram sizes of a lockstep frame: (simulator's datagram, daemon's answer).
fn datagram_sizes(scenario: &Scenario, airframe: &Airframe) -> Result<(usize, usize), BenchError> {
    let (sim, trim) = plant_for(scenario, airframe).map_err(|e| BenchError::Setup(e.to_string()))?;
    let o = sim.observe();
    let t = sim_time_usec(o.t_s);
    let h = MavHeader { system_id: 1, component_id: 25, sequence: 0 };
    let mut buf = [0u8; MAX_FRAME_LEN];
    let out = [
        MavMessage::HIL_STATE_QUATERNION(hil_state_quaternion(&o, t, &GeoOrigin::default())),
        MavMessage::HIL_SENSOR(hil_sensor(&o, t)),
        MavMessage::CFBS_SIM_TRUTH(sim_truth(&o, t, &o, t, true)),
    ]
    .iter()
    .map(|m| encode(&h, m, &mut buf))
    .sum();
    let answer = MavMessage::HIL_ACTUATOR_CONTROLS(hil_actuator_controls(
        t,
        &trim.surfaces,
        SURFACE_SCALE_RAD,
        trim.throttle,
        true,
        0,
    ));
    Ok((out, encode(&h, &answer, &mut buf)))
}

/// Round trips/s of `n` bare exchanges of `out`-byte datagrams and `back`-byte answers, with the
/// link's own socket calls: unconnected sockets, `send_to` and `recv_from`, the answer sent to
/// the sender's address (connected sockets would be ~8 % faster here, a transport the link does
/// not use). tokio's `recv_from` reads until a read would block: per round trip 2 `sendto`,
/// 4 `recvfrom` (2 of them empty) and 2 `epoll_wait`; the lockstep link skips the empty reads
/// ([`hil::assume_drained`]), 2 `recvfrom` a frame. This anchor is left as the plain tokio
/// exchange; with the same skip it would be faster.
async fn ping_pong(n: u64, out: usize, back: usize) -> Result<f64, BenchError> {
    let a = UdpSocket::bind("127.0.0.1:0").await?;
    let b = UdpSocket::bind("127.0.0.1:0").await?;
    let to_b = b.local_addr()?;
    let ping = vec![0x5au8; out];
    let pong = vec![0xa5u8; back];
    let start = Instant::now();
    let side_a = async {
        let mut rx = vec![0u8; 65_536];
        for _ in 0..n {
            a.send_to(&ping, to_b).await?;
            a.recv_from(&mut rx).await?;
        }
        Ok::<(), std::io::Error>(())
    };
    let side_b = async {
        let mut rx = vec![0u8; 65_536];
        for _ in 0..n {
            let (_, from) = b.recv_from(&mut rx).await?;
            b.send_to(&pong, from).await?;
        }
        Ok::<(), std::io::Error>(())
    };
    let (ra, rb) = tokio::join!(side_a, side_b);
    ra?;
    rb?;
    Ok(n as f64 / start.elapsed().as_secs_f64())
}

/// Lockstep frames/s of the paper scenario (`repeats` flights) and the ping-pong's rate.
pub fn lockstep(scenario: &Scenario, airframe: &Airframe, repeats: usize) -> Result<LockstepFigures, BenchError> {
    let (datagram_bytes, answer_bytes) = datagram_sizes(scenario, airframe)?;
    let rt = runtime()?;
    let opts = default_run_options();
    let mut rates = Vec::with_capacity(repeats);
    let mut pongs = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let r = rt
            .block_on(demo::fly(scenario, airframe, &opts, false, None, &mut |_, _| {}))
            .map_err(|e| BenchError::Flight(e.to_string()))?;
        rates.push(r.frames as f64 / r.wall_s);
        pongs.push(rt.block_on(ping_pong(r.frames, datagram_bytes, answer_bytes))?);
    }
    let frames_per_s = median(&mut rates);
    let ping_pong_per_s = median(&mut pongs);
    Ok(LockstepFigures {
        frames_per_s,
        ping_pong_per_s,
        ratio: frames_per_s / ping_pong_per_s,
        datagram_bytes,
        answer_bytes,
    })
}

/// The paper scenario flown in real time for `seconds` at `frame_s` frames.
pub fn realtime(
    scenario: &Scenario,
    airframe: &Airframe,
    frame_s: f64,
    seconds: f64,
) -> Result<RealtimeFigures, BenchError> {
    let mut s = scenario.clone();
    s.plant.sample_time_s = frame_s;
    s.duration_s = seconds;
    let rt = runtime()?;
    let r = rt
        .block_on(demo::fly(&s, airframe, &default_run_options(), true, None, &mut |_, _| {}))
        .map_err(|e| BenchError::Flight(e.to_string()))?;
    let frames = r.sim.frames;
    Ok(RealtimeFigures {
        frame_s,
        frames,
        lateness_us: Quantiles { p50: r.sim.lateness_us_p50, p99: r.sim.lateness_us_p99, max: r.sim.lateness_us_max },
        answer_us: Quantiles {
            p50: r.link.latency_us_p50,
            p99: r.link.latency_us_p99,
            max: r.link.latency_us_max as f64,
        },
        drift_us: r.sim.drift_us,
        trim_fallbacks: r.sim.trim_fallbacks,
    })
}

fn free_port() -> Result<u16, BenchError> {
    Ok(StdUdpSocket::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// A ground station on its own thread: HEARTBEAT every second, one PARAM_REQUEST_LIST,
/// everything the daemon sends read and counted (bytes) into `received`.
fn ground_station(
    daemon: SocketAddr,
    system_id: u8,
    stop: Arc<AtomicBool>,
    received: Arc<AtomicU64>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    let socket = StdUdpSocket::bind("127.0.0.1:0")?;
    socket.set_read_timeout(Some(Duration::from_millis(50)))?;
    std::thread::Builder::new().name(format!("bench-gcs-{system_id}")).spawn(move || {
        let header = |seq: u8| MavHeader { system_id: u32::from(system_id), component_id: 190, sequence: seq };
        let heartbeat = crate::link::probe::gcs_heartbeat();
        let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA { target_system: 1, target_component: 1 });
        let mut buf = [0u8; MAX_FRAME_LEN];
        let mut rx = vec![0u8; 65_536];
        let mut seq = 0u8;
        let mut last_beat: Option<Instant> = None;
        let mut asked = false;
        while !stop.load(Ordering::Relaxed) {
            if last_beat.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                let n = encode(&header(seq), &heartbeat, &mut buf);
                let _ = socket.send_to(&buf[..n], daemon);
                seq = seq.wrapping_add(1);
                last_beat = Some(Instant::now());
                if !asked {
                    let n = encode(&header(seq), &list, &mut buf);
                    let _ = socket.send_to(&buf[..n], daemon);
                    seq = seq.wrapping_add(1);
                    asked = true;
                }
            }
            if let Ok((n, _)) = socket.recv_from(&mut rx) {
                received.fetch_add(n as u64, Ordering::Relaxed);
            }
        }
    })
}

/// VmRSS of process `pid`, MB (MiB).
fn rss_mb(pid: u32) -> Result<f64, BenchError> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    let kb: f64 = s
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .ok_or_else(|| BenchError::Setup(format!("no VmRSS in /proc/{pid}/status")))?;
    Ok(kb / 1024.0)
}

/// Starts `exe run` on loopback, flies it in real time (200 Hz) for `seconds` with two ground
/// stations attached, and returns its resident memory then.
pub fn daemon_rss_mb(exe: &Path, airframe: &Airframe, seconds: f64) -> Result<f64, BenchError> {
    let vehicle = SocketAddr::from(([127, 0, 0, 1], free_port()?));
    let gcs = SocketAddr::from(([127, 0, 0, 1], free_port()?));
    let mut child = Process::new(exe)
        .args(["run", "--vehicle", &vehicle.to_string(), "--gcs", &format!("udpin:{gcs}")])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| BenchError::Setup(format!("cannot start {} run: {e}", exe.display())))?;
    let result = (|| {
        let stop = Arc::new(AtomicBool::new(false));
        let counts = [Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0))];
        let threads = [
            ground_station(gcs, 255, stop.clone(), counts[0].clone())?,
            ground_station(gcs, 254, stop.clone(), counts[1].clone())?,
        ];
        let scenario = super::paper()?;
        let (mut sim, trim) = plant_for(&scenario, airframe).map_err(|e| BenchError::Setup(e.to_string()))?;
        let rt = runtime()?;
        let flown = rt.block_on(async {
            let socket = UdpSocket::bind("127.0.0.1:0").await?;
            let config = HilConfig {
                frames: Some((seconds / sim.config().frame_s).round() as u64),
                ..HilConfig::new(vehicle, Pacing::Realtime)
            };
            let trim = Command { throttle: trim.throttle, surfaces: trim.surfaces };
            hil::run(&socket, &mut sim, trim, &config, std::future::pending(), &mut |_, _| {})
                .await
                .map_err(|e| BenchError::Flight(e.to_string()))
        })?;
        let rss = rss_mb(child.id())?;
        stop.store(true, Ordering::Relaxed);
        for t in threads {
            let _ = t.join();
        }
        if flown.commands == 0 {
            return Err(BenchError::Flight(format!("the daemon at {vehicle} answered no state")));
        }
        if let Some(i) = counts.iter().position(|c| c.load(Ordering::Relaxed) == 0) {
            return Err(BenchError::Flight(format!("ground station {} got nothing from {gcs}", i + 1)));
        }
        Ok(rss)
    })();
    let _ = child.kill();
    let _ = child.wait();
    result
}
