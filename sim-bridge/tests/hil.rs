//! The HIL endpoint over real loopback UDP sockets, with a test peer playing the controller.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use tokio::net::UdpSocket;
use tokio::sync::oneshot;

use sim_bridge::airframe::{Airframe, Surfaces};
use sim_bridge::cli::DEFAULT_SCENARIO;
use sim_bridge::hil::{self, HilConfig, HilStats, Pacing};
use sim_bridge::scenario::Scenario;
use sim_bridge::sim::{Command, Simulator};
use sim_bridge::wire::dialect::*;
use sim_bridge::wire::MAX_FRAME_LEN;
use sim_bridge::wire::{decode_datagram, encode, hil_actuator_controls, surfaces_from_actuator_controls, CodecStats};

/// The endpoint's default normalisation of the controls: ±25°.
fn limits() -> [f64; 3] {
    sim_bridge::wire::SURFACE_SCALE_RAD
}

fn plant() -> (Simulator, Command) {
    Scenario::parse(DEFAULT_SCENARIO, "test").expect("scenario").plant_sim(&Airframe::f16()).expect("plant")
}

async fn udp() -> UdpSocket {
    UdpSocket::bind("127.0.0.1:0").await.expect("bind")
}

fn addr(s: &UdpSocket) -> SocketAddr {
    s.local_addr().expect("local addr")
}

fn frame(msg: &MavMessage, sequence: u8) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode(&MavHeader { system_id: 1, component_id: 1, sequence }, msg, &mut buf);
    buf[..n].to_vec()
}

/// The peer's answer to the state stamped `time_usec`: the trim plus a small aileron wiggle, so
/// that the flight is not trivially the trim.
fn answer(trim: &Command, time_usec: u64, lockstep: bool) -> HIL_ACTUATOR_CONTROLS_DATA {
    let s = Surfaces {
        aileron_rad: trim.surfaces.aileron_rad + 0.01 * (time_usec as f64 * 1e-6 * 7.0).sin(),
        ..trim.surfaces
    };
    hil_actuator_controls(time_usec, &s, limits(), trim.throttle, lockstep, 0)
}

/// What the peer saw, one entry per datagram.
#[derive(Debug, Default)]
struct Seen {
    /// Message ids and sequence numbers of each datagram, in order.
    layout: Vec<Vec<(u32, u8)>>,
    states: Vec<HIL_STATE_QUATERNION_DATA>,
    truths: Vec<CFBS_SIM_TRUTH_DATA>,
    arrivals: Vec<Instant>,
    heartbeats: usize,
}

/// A controller stand-in: for every datagram holding a HIL_STATE_QUATERNION, `reply(index,
/// time_usec)` gives the datagrams to send back to the sender. Runs until `stop`.
async fn peer(
    sock: UdpSocket,
    mut reply: impl FnMut(usize, u64) -> Vec<Vec<u8>>,
    mut stop: oneshot::Receiver<()>,
) -> Seen {
    let mut seen = Seen::default();
    let mut buf = vec![0u8; 65_536];
    loop {
        let (n, from) = tokio::select! {
            _ = &mut stop => return seen,
            r = sock.recv_from(&mut buf) => match r { Ok(x) => x, Err(_) => continue },
        };
        let mut layout = Vec::new();
        let mut state = None;
        let mut stats = CodecStats::default();
        decode_datagram(
            &buf[..n],
            &mut |h, m, _| {
                layout.push((m.message_id(), h.sequence));
                match m {
                    MavMessage::HIL_STATE_QUATERNION(s) => state = Some(s),
                    MavMessage::CFBS_SIM_TRUTH(t) => seen.truths.push(t),
                    MavMessage::HEARTBEAT(_) => seen.heartbeats += 1,
                    _ => {}
                }
            },
            &mut stats,
        );
        assert_eq!(stats.garbage_bytes, 0, "the endpoint sends clean datagrams");
        seen.layout.push(layout);
        if let Some(s) = state {
            let t = s.time_usec;
            let i = seen.states.len();
            seen.states.push(s);
            seen.arrivals.push(Instant::now());
            for d in reply(i, t) {
                let _ = sock.send_to(&d, from).await;
            }
        }
    }
}

/// Runs the endpoint against `peer_fn` on one runtime; the peer stops when the endpoint returns.
async fn fly(
    sim: &mut Simulator,
    trim: Command,
    config_of: impl FnOnce(SocketAddr) -> HilConfig,
    reply: impl FnMut(usize, u64) -> Vec<Vec<u8>>,
    shutdown_after: Option<Duration>,
) -> (HilStats, Seen) {
    let endpoint = udp().await;
    let controller = udp().await;
    let config = config_of(addr(&controller));
    let (stop_tx, stop_rx) = oneshot::channel();
    let run = async {
        let shutdown = async {
            match shutdown_after {
                Some(d) => tokio::time::sleep(d).await,
                None => std::future::pending().await,
            }
        };
        let r = hil::run(&endpoint, sim, trim, &config, shutdown, &mut |_, _| {}).await;
        let _ = stop_tx.send(());
        r
    };
    let (stats, seen) = tokio::join!(run, peer(controller, reply, stop_rx));
    (stats.expect("run"), seen)
}

fn lockstep_config(target: SocketAddr, frames: u64) -> HilConfig {
    HilConfig { frames: Some(frames), ..HilConfig::new(target, Pacing::Lockstep) }
}

#[tokio::test]
async fn lockstep_flight_equals_an_offline_simulator_bit_for_bit() {
    const N: u64 = 200;
    let (sim0, trim) = plant();
    let mut flights = Vec::new();
    for _ in 0..2 {
        let mut sim = sim0.clone();
        let (stats, seen) = fly(
            &mut sim,
            trim,
            |t| lockstep_config(t, N),
            |_, t| vec![frame(&MavMessage::HIL_ACTUATOR_CONTROLS(answer(&trim, t, true)), 0)],
            None,
        )
        .await;
        assert_eq!((stats.frames, stats.sent, stats.commands), (N, N, N), "{stats:?}");
        assert_eq!(stats.stale_commands, stats.resends, "only duplicate answers to resends can be stale");
        assert_eq!(sim.frame(), N);
        flights.push((sim, stats, seen));
    }

    // offline: the same answers, decoded as the endpoint decodes them
    let mut offline = sim0.clone();
    for k in 0..N {
        let t = k * 5000;
        let (surfaces, throttle) = surfaces_from_actuator_controls(&answer(&trim, t, true), limits()).expect("finite");
        offline.step(&Command { throttle, surfaces });
    }
    for (sim, _, _) in &flights {
        assert_eq!(sim.observe(), offline.observe(), "bit-identical to the offline flight");
    }
    assert_eq!(flights[0].0.observe(), flights[1].0.observe());

    let (_, stats, seen) = &flights[0];
    eprintln!("lockstep: {N} frames in {:.4} s wall ({:.0} frames/s)", stats.wall_s, N as f64 / stats.wall_s);
    // time_usec strictly increasing by the frame (resends, if any, repeat a time)
    let mut times: Vec<u64> = seen.states.iter().map(|s| s.time_usec).collect();
    times.dedup();
    assert_eq!(times.len() as u64, N);
    assert_eq!(times[0], 0);
    assert!(times.windows(2).all(|w| w[1] == w[0] + 5000), "{:?}", &times[..5]);
    // the truth message: lockstep flag, frame time, and the 5 ms delayed state's time
    assert!(seen.truths.iter().all(|t| t.lockstep == 1));
    for (s, t) in seen.states.iter().zip(&seen.truths) {
        assert_eq!(t.time_usec, s.time_usec);
        assert_eq!(t.state_time_usec, s.time_usec.saturating_sub(5000));
    }
    // datagram layout: state, sensor, truth (+ heartbeat on the first), sequence +1 per frame
    let first = &seen.layout[0];
    let ids: Vec<u32> = first.iter().map(|x| x.0).collect();
    assert_eq!(
        ids,
        vec![HIL_STATE_QUATERNION_DATA::ID, HIL_SENSOR_DATA::ID, CFBS_SIM_TRUTH_DATA::ID, HEARTBEAT_DATA::ID]
    );
    let seqs: Vec<u8> = seen.layout.iter().flatten().map(|x| x.1).collect();
    if stats.resends == 0 {
        assert!(seqs.windows(2).all(|w| w[1] == w[0].wrapping_add(1)));
    }
    assert!(seen.heartbeats >= 1 && stats.heartbeats >= 1);
    assert!(stats.lateness_us_p50.is_nan(), "no lateness in lockstep");
}

#[tokio::test]
async fn duplicate_answers_left_queued_are_read_later_as_stale() {
    // Each frame answered twice: the endpoint flies on the first and does not read the queue
    // empty before its next frame; the duplicate is read (and counted stale) when the next
    // answer arrives, so every duplicate but the last frame's is counted.
    const N: u64 = 50;
    let (mut sim, trim) = plant();
    let (stats, _) = fly(
        &mut sim,
        trim,
        |t| lockstep_config(t, N),
        |_, t| {
            let a = frame(&MavMessage::HIL_ACTUATOR_CONTROLS(answer(&trim, t, true)), 0);
            vec![a.clone(), a]
        },
        None,
    )
    .await;
    assert_eq!((stats.frames, stats.commands), (N, N), "{stats:?}");
    assert_eq!(stats.stale_commands, N - 1 + 2 * stats.resends, "{stats:?}");
}

#[tokio::test]
async fn a_lost_answer_is_recovered_by_a_resend() {
    let (mut sim, trim) = plant();
    let (stats, seen) = fly(
        &mut sim,
        trim,
        |t| lockstep_config(t, 20),
        |i, t| if i == 0 { vec![] } else { vec![frame(&MavMessage::HIL_ACTUATOR_CONTROLS(answer(&trim, t, true)), 0)] },
        None,
    )
    .await;
    assert_eq!(stats.frames, 20, "{stats:?}");
    assert!(stats.resends >= 1);
    assert_eq!((seen.states[0].time_usec, seen.states[1].time_usec), (0, 0), "the same frame again");
    let gap = seen.arrivals[1] - seen.arrivals[0];
    assert!(gap >= Duration::from_millis(90) && gap < Duration::from_millis(1000), "resent after {gap:?}");
    assert_eq!(sim.frame(), 20);
}

#[tokio::test]
async fn garbage_stale_and_refused_answers_are_counted_not_fatal() {
    let (mut sim, trim) = plant();
    let (stats, _) = fly(
        &mut sim,
        trim,
        |t| lockstep_config(t, 30),
        |i, t| {
            let mut out = vec![vec![0x00, 0xFD, 0x13, 0x37, 0xFE, 0xFF, 0x42]];
            if i == 3 {
                let mut nan = answer(&trim, t, true);
                nan.controls[1] = f32::NAN;
                out.push(frame(&MavMessage::HIL_ACTUATOR_CONTROLS(nan), 0));
            }
            if i == 5 {
                out.push(frame(&MavMessage::HIL_ACTUATOR_CONTROLS(answer(&trim, t + 1, true)), 0));
            }
            // a bad CRC
            let mut bad = frame(&MavMessage::HIL_ACTUATOR_CONTROLS(answer(&trim, t, true)), 0);
            bad[12] ^= 0x55;
            out.push(bad);
            out.push(frame(&MavMessage::HIL_ACTUATOR_CONTROLS(answer(&trim, t, true)), 0));
            out
        },
        None,
    )
    .await;
    assert_eq!(stats.frames, 30, "{stats:?}");
    assert!(stats.codec.garbage_bytes >= 30 * 7, "{:?}", stats.codec);
    assert!(stats.codec.bad_crc >= 30);
    assert_eq!(stats.refused_commands, 1);
    assert!(stats.stale_commands >= 1);
    assert_eq!(stats.commands, 30);
}

#[tokio::test]
async fn a_controller_that_moves_is_followed_by_name() {
    // The endpoint starts at a silent address (the controller's old address after a container
    // restart); its name, here `localhost:<port>`, now leads to a live controller.
    const N: u64 = 20;
    let (mut sim, trim) = plant();
    let endpoint = udp().await;
    let old = udp().await;
    let controller = udp().await;
    let config = lockstep_config(addr(&old), N);
    let name = format!("localhost:{}", addr(&controller).port());
    let (stop_tx, stop_rx) = oneshot::channel();
    let run = async {
        let r = hil::run_named(&endpoint, &mut sim, trim, &config, &name, std::future::pending(), &mut |_, _| {}).await;
        let _ = stop_tx.send(());
        r
    };
    let reply = |_, t| vec![frame(&MavMessage::HIL_ACTUATOR_CONTROLS(answer(&trim, t, true)), 0)];
    let (stats, _seen) = tokio::join!(run, peer(controller, reply, stop_rx));
    let stats = stats.expect("run");
    assert_eq!((stats.frames, stats.retargets), (N, 1), "{stats:?}");
    // resent every 100 ms while the old address was silent, for about RENAME_AFTER
    assert!(stats.resends >= 8, "{stats:?}");
    let mut buf = [0u8; 2048];
    assert!(old.try_recv_from(&mut buf).is_ok(), "the first frames went to the old address");

    // an IP literal given to `run` is never looked up: the frames stay at the silent address
    let (mut sim, trim) = plant();
    let config = lockstep_config(addr(&old), N);
    let stats =
        hil::run(&endpoint, &mut sim, trim, &config, tokio::time::sleep(Duration::from_millis(1500)), &mut |_, _| {})
            .await
            .expect("run");
    assert_eq!((stats.frames, stats.retargets), (0, 0), "{stats:?}");
}

#[tokio::test]
async fn nobody_listening_is_not_fatal() {
    let (mut sim, trim) = plant();
    let endpoint = udp().await;
    // a port with nobody behind it: connect so that ICMP "port unreachable" is reported
    let dead = {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
        s.local_addr().expect("addr")
    };
    endpoint.connect(dead).await.expect("connect");
    let config = HilConfig { resend_after: Duration::from_millis(30), ..HilConfig::new(dead, Pacing::Lockstep) };
    let stats =
        hil::run(&endpoint, &mut sim, trim, &config, tokio::time::sleep(Duration::from_millis(300)), &mut |_, _| {})
            .await
            .expect("survives");
    assert_eq!(stats.frames, 0);
    assert!(stats.resends >= 3, "{stats:?}");
    assert!(stats.socket_errors >= 1, "ICMP errors are counted: {stats:?}");
}

#[tokio::test]
async fn realtime_200_hz_keeps_its_deadlines() {
    let (mut sim, trim) = plant();
    let (stats, seen) = fly(
        &mut sim,
        trim,
        |t| HilConfig::new(t, Pacing::Realtime),
        |_, t| vec![frame(&MavMessage::HIL_ACTUATOR_CONTROLS(answer(&trim, t, false)), 0)],
        Some(Duration::from_millis(1000)),
    )
    .await;
    eprintln!(
        "realtime 200 Hz: {} frames in {:.3} s, lateness p50 {:.2} us, p99 {:.2} us, max {:.1} us",
        stats.frames, stats.wall_s, stats.lateness_us_p50, stats.lateness_us_p99, stats.lateness_us_max
    );
    let expected = stats.wall_s * 200.0;
    assert!((stats.sent as f64 - expected).abs() <= 0.03 * expected + 2.0, "{stats:?}");
    assert!((stats.sent as f64 - 200.0).abs() <= 10.0, "{stats:?}");
    assert!(stats.lateness_us_p50 < 200.0, "p50 lateness {} us", stats.lateness_us_p50);
    assert!(stats.lateness_us_p99 < 20_000.0, "p99 lateness {} us", stats.lateness_us_p99);
    assert!(stats.commands * 10 >= stats.frames * 9, "the peer's answers are taken: {stats:?}");
    assert_eq!(stats.trim_fallbacks, 0);
    assert!(seen.truths.iter().all(|t| t.lockstep == 0));
    let times: Vec<u64> = seen.states.iter().map(|s| s.time_usec).collect();
    assert!(times.windows(2).all(|w| w[1] == w[0] + 5000));
    // the sim flew the peer's latest command, not the trim
    assert_ne!(sim.command(), trim);
}

#[tokio::test]
async fn realtime_without_commands_flies_the_trim() {
    let (mut sim, trim) = plant();
    let mut shifted = answer(&trim, 0, false);
    shifted.controls[0] = 0.2;
    let (stats, _) = fly(
        &mut sim,
        trim,
        |t| HilConfig { command_timeout: Duration::from_millis(100), ..HilConfig::new(t, Pacing::Realtime) },
        |i, t| {
            // answers for the first 20 frames (0.1 s), then silence
            if i < 20 {
                vec![frame(
                    &MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA { time_usec: t, ..shifted.clone() }),
                    0,
                )]
            } else {
                vec![]
            }
        },
        Some(Duration::from_millis(500)),
    )
    .await;
    assert_eq!(stats.trim_fallbacks, 1, "one episode: {stats:?}");
    assert!(stats.commands >= 1 && stats.commands <= 20, "{stats:?}");
    assert!(stats.frames >= 80, "it keeps flying: {stats:?}");
    assert_eq!(sim.command(), trim, "the trim is in force");
    let o = sim.observe();
    assert!(o.body.vt_mps().is_finite() && (o.body.vt_mps() - 238.9).abs() < 5.0);
}

#[tokio::test]
async fn realtime_garbage_is_counted() {
    let (mut sim, trim) = plant();
    let (stats, _) = fly(
        &mut sim,
        trim,
        |t| HilConfig { frames: Some(40), ..HilConfig::new(t, Pacing::Realtime) },
        |_, t| vec![vec![0xAB; 100], frame(&MavMessage::HIL_ACTUATOR_CONTROLS(answer(&trim, t, false)), 0)],
        None,
    )
    .await;
    assert_eq!(stats.frames, 40);
    assert!(stats.codec.garbage_bytes >= 100 * 30, "{:?}", stats.codec);
}

#[test]
fn cli_refuses_a_bad_address() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_sim-bridge"))
        .args(["run", "--cfbs", "not an address", "--seconds", "1"])
        .output()
        .expect("run sim-bridge");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--cfbs") && err.contains("not an address"), "{err}");

    let out = std::process::Command::new(env!("CARGO_BIN_EXE_sim-bridge"))
        .args(["run", "--cfbs", "127.0.0.1:14560", "--rate", "300"])
        .output()
        .expect("run sim-bridge");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--rate"));
}

#[test]
fn cli_flies_a_lockstep_flight_against_a_peer() {
    let (_, trim) = plant();
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    sock.set_read_timeout(Some(Duration::from_secs(20))).expect("timeout");
    let port = sock.local_addr().expect("addr").port();
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_sim-bridge"))
        .args(["run", "--cfbs", &format!("127.0.0.1:{port}"), "--seconds", "0.1", "--rate", "100", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    let peer = std::thread::spawn(move || {
        let mut buf = vec![0u8; 65_536];
        let mut answered = 0;
        while let Ok((n, from)) = sock.recv_from(&mut buf) {
            let mut t = None;
            decode_datagram(
                &buf[..n],
                &mut |_, m, _| {
                    if let MavMessage::HIL_STATE_QUATERNION(s) = m {
                        t = Some(s.time_usec);
                    }
                },
                &mut CodecStats::default(),
            );
            if let Some(t) = t {
                let _ = sock.send_to(&frame(&MavMessage::HIL_ACTUATOR_CONTROLS(answer(&trim, t, true)), 0), from);
                answered += 1;
                if answered == 10 {
                    return answered;
                }
            }
        }
        answered
    });
    let out = child.wait_with_output().expect("wait");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(peer.join().expect("peer"), 10);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["frames"], 10, "{v}");
    assert_eq!(v["pacing"], "lockstep");
    assert_eq!(v["commands"], 10);
}
