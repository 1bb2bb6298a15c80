//! The vehicle link under faults: a UDP fault proxy (loss, duplication, reordering, delay,
//! one corrupted frame, one state with absurd rates, a rogue second sender) between sim-bridge's
//! HIL endpoint and the daemon, each on its own real socket on 127.0.0.1 (port 0), flying the
//! paper scenario. The figures are printed (run with `-- --nocapture`) and asserted against the
//! issue's targets, relative to the clean in-process run of the same scenario (which a clean
//! lockstep UDP flight equals to the last bit, see tests/daemon.rs).

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

use cfbs::daemon::{run_vehicle_link, LinkConfig, LinkStats};
use cfbs::scenario::demo::TraceRecorder;
use cfbs::scenario::runner::{self, Baseline, Metrics, RunOptions};
use cfbs::scenario::Scenario;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use sim_bridge::airframe::Airframe;
use sim_bridge::hil::{self, HilConfig, HilStats, Pacing};
use sim_bridge::wire::dialect::{MavMessage, HIL_STATE_QUATERNION_DATA};
use sim_bridge::wire::{decode_frames, encode, CodecStats, Frame, MAX_FRAME_LEN};
use tokio::net::UdpSocket;
use tokio::sync::Notify;

fn paper(duration_s: f64) -> Scenario {
    let mut s = Scenario::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/scenarios/paper.toml"))
        .expect("paper scenario");
    s.duration_s = duration_s;
    s
}

fn defaults() -> RunOptions {
    RunOptions { settings: Default::default(), pid: Default::default(), baseline: Baseline::None }
}

/// What the proxy does to the traffic. Probabilities per datagram.
#[derive(Debug, Clone, Copy, Default)]
struct Faults {
    /// sim → daemon: dropped.
    loss_up: f64,
    /// sim → daemon: sent twice.
    dup_up: f64,
    /// sim → daemon: held back and sent after the next datagram.
    reorder_up: f64,
    /// sim → daemon: delayed by 10–50 ms.
    delay_up: f64,
    /// daemon → sim: dropped.
    loss_down: f64,
    /// The first state at or after this sim time gets body rates of 1000 rad/s (valid CRC).
    absurd_rates_at_usec: Option<u64>,
    /// The first datagram at or after this sim time has one byte flipped (bad CRC).
    flip_byte_at_usec: Option<u64>,
    /// A second sender on the daemon's port: a copy of the first state (stale time) at this
    /// rate, Hz.
    rogue_hz: Option<f64>,
}

#[derive(Debug, Default)]
struct ProxyStats {
    up: u64,
    lost_up: u64,
    duplicated: u64,
    reordered: u64,
    delayed: u64,
    lost_down: u64,
    corrupted: u64,
    rogue: u64,
}

fn state_time(datagram: &[u8]) -> Option<u64> {
    let mut t = None;
    decode_frames(
        datagram,
        &mut |f| {
            if let Frame::Message { msg: MavMessage::HIL_STATE_QUATERNION(s), .. } = f {
                t = Some(s.time_usec);
            }
        },
        &mut CodecStats::default(),
    );
    t
}

/// The datagram with every frame re-encoded and the state's rates replaced by 1000 rad/s.
fn with_absurd_rates(datagram: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    decode_frames(
        datagram,
        &mut |f| {
            if let Frame::Message { header, mut msg, .. } = f {
                if let MavMessage::HIL_STATE_QUATERNION(s) = &mut msg {
                    *s = HIL_STATE_QUATERNION_DATA { rollspeed: 1000.0, pitchspeed: -1000.0, yawspeed: 1000.0, ..*s };
                }
                let mut buf = [0u8; MAX_FRAME_LEN];
                let n = encode(&header, &msg, &mut buf);
                out.extend_from_slice(&buf[..n]);
            }
        },
        &mut CodecStats::default(),
    );
    out
}

/// Forwards between the simulator (which sends to `to_sim`'s address) and the daemon at
/// `daemon`, applying `faults`, until `stop` is notified.
async fn proxy(faults: Faults, to_sim: UdpSocket, daemon: SocketAddr, stop: &Notify, seed: u64) -> ProxyStats {
    let to_daemon = UdpSocket::bind("127.0.0.1:0").await.expect("proxy socket");
    let rogue = UdpSocket::bind("127.0.0.1:0").await.expect("rogue socket");
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut stats = ProxyStats::default();
    let mut sim: Option<SocketAddr> = None;
    let (mut up_buf, mut down_buf) = (vec![0u8; 65_536], vec![0u8; 65_536]);
    let mut held: Option<Vec<u8>> = None;
    let mut delayed: VecDeque<(Instant, Vec<u8>)> = VecDeque::new();
    let mut first_state: Option<Vec<u8>> = None;
    let (mut rates_done, mut flip_done) = (false, false);
    let rogue_period = faults.rogue_hz.map(|hz| Duration::from_secs_f64(1.0 / hz));
    let mut next_rogue = Instant::now() + rogue_period.unwrap_or(Duration::from_secs(3600));
    let stopped = stop.notified();
    tokio::pin!(stopped);
    loop {
        let next_delayed = delayed.iter().map(|(t, _)| *t).min();
        tokio::select! {
            biased;
            () = &mut stopped => return stats,
            r = to_sim.recv_from(&mut up_buf) => {
                let Ok((n, from)) = r else { continue };
                sim = Some(from);
                stats.up += 1;
                let mut d = up_buf[..n].to_vec();
                let t = state_time(&d);
                if first_state.is_none() && t.is_some() {
                    first_state = Some(d.clone());
                }
                if let (Some(at), Some(t)) = (faults.absurd_rates_at_usec, t) {
                    if !rates_done && t >= at {
                        rates_done = true;
                        stats.corrupted += 1;
                        d = with_absurd_rates(&d);
                    }
                }
                if let (Some(at), Some(t)) = (faults.flip_byte_at_usec, t) {
                    if !flip_done && t >= at {
                        // sent as it is, never lost: the daemon must see it
                        flip_done = true;
                        stats.corrupted += 1;
                        d[20] ^= 0x5A;
                        let _ = to_daemon.send_to(&d, daemon).await;
                        continue;
                    }
                }
                if rng.random_bool(faults.loss_up) {
                    stats.lost_up += 1;
                    continue;
                }
                if rng.random_bool(faults.delay_up) {
                    stats.delayed += 1;
                    delayed.push_back((Instant::now() + Duration::from_millis(rng.random_range(10..=50)), d));
                    continue;
                }
                if held.is_none() && rng.random_bool(faults.reorder_up) {
                    stats.reordered += 1;
                    held = Some(d);
                    continue;
                }
                let _ = to_daemon.send_to(&d, daemon).await;
                if rng.random_bool(faults.dup_up) {
                    stats.duplicated += 1;
                    let _ = to_daemon.send_to(&d, daemon).await;
                }
                if let Some(h) = held.take() {
                    let _ = to_daemon.send_to(&h, daemon).await;
                }
            }
            r = to_daemon.recv_from(&mut down_buf) => {
                let Ok((n, _)) = r else { continue };
                if rng.random_bool(faults.loss_down) {
                    stats.lost_down += 1;
                    continue;
                }
                if let Some(s) = sim {
                    let _ = to_sim.send_to(&down_buf[..n], s).await;
                }
            }
            () = async {
                match next_delayed {
                    Some(t) => tokio::time::sleep_until(t.into()).await,
                    None => std::future::pending().await,
                }
            } => {
                let now = Instant::now();
                while let Some(i) = delayed.iter().position(|(t, _)| *t <= now) {
                    if let Some((_, d)) = delayed.remove(i) {
                        let _ = to_daemon.send_to(&d, daemon).await;
                    }
                }
            }
            () = tokio::time::sleep_until(next_rogue.into()), if rogue_period.is_some() => {
                next_rogue += rogue_period.unwrap_or_default();
                if let Some(d) = &first_state {
                    stats.rogue += 1;
                    let _ = rogue.send_to(d, daemon).await;
                }
            }
        }
    }
}

struct Flight {
    metrics: Metrics,
    link: LinkStats,
    sim: HilStats,
    proxy: ProxyStats,
}

/// Flies `scenario` (lockstep unless `realtime`) through the fault proxy.
async fn fly(scenario: &Scenario, realtime: bool, faults: Faults, link_timeout: Duration, seed: u64) -> Flight {
    let airframe = Airframe::f16();
    let (mut sim, trim_point) = runner::plant_for(scenario, &airframe).expect("plant");
    let mut core = runner::core_for(scenario, &airframe, &defaults(), trim_point).expect("core");
    let limits = core.flier().surface_limit();
    let daemon_socket = UdpSocket::bind("127.0.0.1:0").await.expect("daemon socket");
    let daemon_addr = daemon_socket.local_addr().expect("addr");
    let proxy_socket = UdpSocket::bind("127.0.0.1:0").await.expect("proxy socket");
    let proxy_addr = proxy_socket.local_addr().expect("addr");
    let sim_socket = UdpSocket::bind("127.0.0.1:0").await.expect("sim socket");
    let frames = (scenario.duration_s / scenario.plant.sample_time_s).round() as u64;
    let pacing = if realtime { Pacing::Realtime } else { Pacing::Lockstep };
    let config = HilConfig {
        frames: Some(frames),
        resend_after: Duration::from_millis(5),
        ..HilConfig::for_sim(proxy_addr, pacing, &sim)
    };
    let link_config = LinkConfig { program: Some(scenario.clone()), link_timeout, ..LinkConfig::default() };
    let (stop_sim, stop_rest, stop_proxy) = (Notify::new(), Notify::new(), Notify::new());
    let mut recorder = TraceRecorder::new(scenario, limits, &stop_sim);
    let trim = sim_bridge::sim::Command { throttle: trim_point.throttle, surfaces: trim_point.surfaces };
    let sim_side = async {
        let r = hil::run(&sim_socket, &mut sim, trim, &config, stop_sim.notified(), &mut |_, _| {}).await;
        tokio::time::sleep(Duration::from_millis(60)).await;
        stop_rest.notify_one();
        stop_proxy.notify_one();
        r.expect("simulator")
    };
    let daemon_side =
        run_vehicle_link(&daemon_socket, &mut core, &link_config, None, &mut recorder, stop_rest.notified());
    let (sim_stats, link, proxy) =
        tokio::join!(sim_side, daemon_side, proxy(faults, proxy_socket, daemon_addr, &stop_proxy, seed));
    Flight { metrics: recorder.metrics(), link: link.expect("vehicle link"), sim: sim_stats, proxy }
}

/// Flies the paper scenario cut to `duration_s` through the proxy, prints the figures next to
/// the clean in-process run's, and returns both.
async fn case(
    name: &str,
    duration_s: f64,
    realtime: bool,
    faults: Faults,
    link_timeout: Duration,
    seed: u64,
) -> (Flight, Metrics) {
    let scenario = paper(duration_s);
    let f = fly(&scenario, realtime, faults, link_timeout, seed).await;
    let c = runner::run(&scenario, &Airframe::f16(), &defaults()).expect("in-process run").metrics;
    show(name, &c, &f);
    (f, c)
}

fn show(name: &str, clean: &Metrics, f: &Flight) {
    let (m, c) = (&f.metrics, clean);
    println!(
        "{name}: RMS α {:.4}° β {:.4}° μ {:.4}° (clean {:.4} / {:.4} / {:.4}; ratio α {:.2} μ {:.2}), diverged {}",
        m.rms_deg.alpha,
        m.rms_deg.beta,
        m.rms_deg.mu,
        c.rms_deg.alpha,
        c.rms_deg.beta,
        c.rms_deg.mu,
        m.rms_deg.alpha / c.rms_deg.alpha,
        m.rms_deg.mu / c.rms_deg.mu,
        m.diverged
    );
    println!("  daemon {:?}", f.link.core);
    println!(
        "  proxy {:?}; sim frames {} resends {} stale {}",
        f.proxy, f.sim.frames, f.sim.resends, f.sim.stale_commands
    );
}

#[tokio::test(flavor = "current_thread")]
async fn real_time_with_loss_duplication_reordering_delay_and_a_corrupted_frame_flies_on() {
    let faults = Faults {
        loss_up: 0.20,
        dup_up: 0.05,
        reorder_up: 0.05,
        delay_up: 0.05,
        flip_byte_at_usec: Some(3_000_000),
        ..Faults::default()
    };
    let (f, c) = case(
        "real time, 20 % loss + 5 % dup + 5 % reorder + 5 % delayed 10-50 ms",
        20.0,
        true,
        faults,
        Duration::from_millis(200),
        1,
    )
    .await;
    assert!(!f.metrics.diverged);
    assert!(f.proxy.lost_up > 500 && f.proxy.reordered > 100 && f.proxy.delayed > 100, "{:?}", f.proxy);
    assert!(f.link.core.stale > 50, "late states are dropped: {:?}", f.link.core);
    assert!(f.link.core.repeats > 50, "duplicates are answered without a step: {:?}", f.link.core);
    assert_eq!(f.link.core.time_resets, 0, "{:?}", f.link.core);
    assert!(f.link.codec.bad_crc >= 1, "the flipped byte: {:?}", f.link.codec);
    assert!(f.metrics.rms_deg.alpha <= 1.5 * c.rms_deg.alpha, "{:?}", f.metrics);
    assert!(f.metrics.rms_deg.mu <= 1.5 * c.rms_deg.mu, "{:?}", f.metrics);
}

#[tokio::test(flavor = "current_thread")]
async fn lockstep_with_ten_percent_loss_both_ways_equals_the_clean_run() {
    let faults = Faults { loss_up: 0.10, loss_down: 0.10, ..Faults::default() };
    // A link timeout shorter than the simulator's resend interval: every lost datagram is a
    // link loss on the wall clock, which must change nothing (sim time decides).
    let (f, c) = case("lockstep, 10 % loss both ways", 20.0, false, faults, Duration::from_millis(2), 2).await;
    assert!(f.proxy.lost_up > 200 && f.proxy.lost_down > 200, "{:?}", f.proxy);
    assert!(f.link.core.link_losses > 100, "{:?}", f.link.core);
    assert!(f.link.core.repeats > 100, "{:?}", f.link.core);
    assert_eq!(f.link.core.time_resets, 0, "{:?}", f.link.core);
    assert_eq!(f.sim.frames, 4000);
    // (Debug: NaN figures compare equal as text.)
    assert_eq!(format!("{:?}", f.metrics), format!("{c:?}"), "lockstep under loss is deterministic");
}

#[tokio::test(flavor = "current_thread")]
async fn one_state_with_rates_of_1000_rad_s_is_refused_and_the_flight_goes_on() {
    let faults = Faults { absurd_rates_at_usec: Some(5_000_000), ..Faults::default() };
    let (f, c) =
        case("lockstep, one state with 1000 rad/s rates at 5 s", 20.0, false, faults, Duration::from_millis(200), 3)
            .await;
    assert_eq!(f.proxy.corrupted, 1);
    assert!(!f.metrics.diverged);
    assert_eq!((f.link.core.implausible, f.link.core.held, f.link.core.trimmed), (1, 1, 0), "{:?}", f.link.core);
    assert_eq!(f.link.core.time_resets, 0, "{:?}", f.link.core);
    assert!(f.metrics.rms_deg.alpha <= 1.3 * c.rms_deg.alpha, "{:?}", f.metrics);
}

#[tokio::test(flavor = "current_thread")]
async fn a_rogue_second_sender_of_stale_states_is_ignored() {
    let faults = Faults { rogue_hz: Some(5.0), ..Faults::default() };
    let (f, c) =
        case("real time, a rogue 5 Hz sender of stale states", 10.0, true, faults, Duration::from_millis(200), 4).await;
    assert!(!f.metrics.diverged);
    assert!(f.proxy.rogue >= 40, "{:?}", f.proxy);
    // (the last rogue datagram may still be in flight when the daemon stops)
    assert!(f.link.core.foreign + 1 >= f.proxy.rogue, "{:?}", f.link.core);
    assert_eq!((f.link.core.time_resets, f.link.core.stale), (0, 0), "{:?}", f.link.core);
    for (got, want) in [
        (f.metrics.rms_deg.alpha, c.rms_deg.alpha),
        (f.metrics.rms_deg.beta, c.rms_deg.beta),
        (f.metrics.rms_deg.mu, c.rms_deg.mu),
    ] {
        assert!(got <= 1.2 * want, "{got} vs clean {want}: {:?}", f.metrics);
    }
}
