//! The daemon flying sim-bridge over real UDP on 127.0.0.1 (port 0): lockstep parity with the
//! in-process runner, real-time pacing, a simulator killed and restarted mid-flight, the
//! `cfbs run` binary under SIGTERM, the tlog read back by pymavlink's mavlogdump.py, and
//! `cfbs ping` (the containers' health check) against `cfbs run`.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use cfbs::daemon::vehicle::VehicleCore;
use cfbs::daemon::{run_vehicle_link, LinkConfig, NoObserver};
use cfbs::link::TlogWriter;
use cfbs::scenario::demo;
use cfbs::scenario::runner::{self, Baseline, Metrics, RunOptions};
use cfbs::scenario::Scenario;
use sim_bridge::airframe::Airframe;
use sim_bridge::hil::{self, HilConfig, Pacing};
use sim_bridge::sim::Command as SimCommand;
use tokio::net::UdpSocket;
use tokio::sync::Notify;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn paper() -> Scenario {
    Scenario::load(&root().join("params/scenarios/paper.toml")).expect("paper scenario")
}

/// The paper's plant and a core with the defaults ready to fly it.
fn paper_core() -> (sim_bridge::sim::Simulator, VehicleCore) {
    let (scenario, airframe) = (paper(), Airframe::f16());
    let (sim, trim_point) = runner::plant_for(&scenario, &airframe).expect("plant");
    (sim, runner::core_for(&scenario, &airframe, &defaults(), trim_point).expect("core"))
}

fn defaults() -> RunOptions {
    RunOptions { settings: Default::default(), pid: Default::default(), baseline: Baseline::None }
}

/// The venv's python (made by ./scripts/test.sh, which exports CFBS_PYTHON).
fn python() -> PathBuf {
    let p = std::env::var_os("CFBS_PYTHON").map_or_else(|| root().join(".venv/bin/python"), PathBuf::from);
    assert!(p.exists(), "{} missing: run the tests with ./scripts/test.sh, which creates the venv", p.display());
    p
}

fn assert_same(a: &Metrics, b: &Metrics) {
    let pairs = [
        (a.rms_deg.alpha, b.rms_deg.alpha),
        (a.rms_deg.beta, b.rms_deg.beta),
        (a.rms_deg.mu, b.rms_deg.mu),
        (a.max_abs_deg.alpha, b.max_abs_deg.alpha),
        (a.max_abs_deg.beta, b.max_abs_deg.beta),
        (a.max_abs_deg.mu, b.max_abs_deg.mu),
        (a.saturation_fraction, b.saturation_fraction),
        (a.delta1_nrmse, b.delta1_nrmse),
        (a.delta1_nrmse_channels.alpha, b.delta1_nrmse_channels.alpha),
        (a.delta1_nrmse_channels.beta, b.delta1_nrmse_channels.beta),
        (a.delta1_nrmse_channels.mu, b.delta1_nrmse_channels.mu),
    ];
    for (i, (x, y)) in pairs.iter().enumerate() {
        assert!((x - y).abs() <= 1e-6 * x.abs().max(y.abs()), "figure {i}: {x} vs {y}\n{a:?}\n{b:?}");
    }
    assert_eq!(a.diverged, b.diverged);
}

/// Message counts of a tlog, by type, as pymavlink's mavlogdump.py reads it.
fn mavlogdump_counts(tlog: &Path, types: &[&str]) -> Vec<usize> {
    let py = python();
    let script = py.parent().expect("venv bin").join("mavlogdump.py");
    let out = Command::new(&py)
        .arg(&script)
        .arg("--types")
        .arg(types.join(","))
        .arg(tlog)
        .env("MAVLINK20", "1")
        .output()
        .expect("run mavlogdump.py");
    assert!(out.status.success(), "mavlogdump.py failed: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    types.iter().map(|t| text.lines().filter(|l| l.contains(&format!(" {t} {{"))).count()).collect()
}

#[tokio::test(flavor = "current_thread")]
async fn a_lockstep_udp_flight_equals_the_in_process_run_and_its_tlog_reads_back() {
    let scenario = paper();
    let airframe = Airframe::f16();
    let in_process = runner::run(&scenario, &airframe, &defaults()).expect("in-process run");
    let dir = tempfile::tempdir().expect("tempdir");
    let tlog_path = dir.path().join("flight.tlog");
    let mut tlog = TlogWriter::create(&tlog_path).expect("tlog");
    let mut last = 0;
    let udp = demo::fly(&scenario, &airframe, &defaults(), false, Some(&mut tlog), &mut |k, _| last = k)
        .await
        .expect("udp flight");
    assert_eq!(udp.frames, 4000);
    assert_eq!(last, 4000);
    assert_eq!(udp.trace.rows.len(), in_process.trace.rows.len());
    assert_same(&udp.metrics, &in_process.metrics);
    assert!(!udp.metrics.diverged);
    assert_eq!(udp.link.core.time_resets, 0);
    assert_eq!(udp.sim.resends, 0, "{:?}", udp.sim);

    // Every packet in and out: per frame one state, one sensor, one truth in, one answer out,
    // plus a heartbeat per wall second.
    let [states, sensors, answers, heartbeats] =
        mavlogdump_counts(&tlog_path, &["HIL_STATE_QUATERNION", "HIL_SENSOR", "HIL_ACTUATOR_CONTROLS", "HEARTBEAT"])
            .try_into()
            .expect("four counts");
    assert_eq!((states, sensors, answers), (4000, 4000, 4000));
    assert!(heartbeats >= 1);
    assert_eq!(udp.link.tlog_records, 4 * 4000 + heartbeats as u64);
}

#[tokio::test(flavor = "current_thread")]
async fn a_real_time_flight_holds_its_frame_rate() {
    let mut scenario = paper();
    scenario.duration_s = 3.0;
    let airframe = Airframe::f16();
    let r = demo::fly(&scenario, &airframe, &defaults(), true, None, &mut |_, _| {}).await.expect("flight");
    assert_eq!(r.frames, 600);
    // 600 frames at 200 Hz on absolute deadlines: 3 s of wall time.
    assert!((r.wall_s - 3.0).abs() < 0.15, "wall {} s", r.wall_s);
    assert!(r.sim.lateness_us_p50 < 1000.0, "{:?}", r.sim);
    // The daemon answered nearly every frame in time (the host may steal a core now and then).
    assert!(r.link.answers >= 590, "{:?}", r.link);
    assert!(r.sim.trim_fallbacks == 0, "{:?}", r.sim);
    assert!(!r.metrics.diverged);
    // flown, not just timed: the robust defaults track the paper case to RMS α 1.30° over
    // 20 s (README, "The paper's experiment"); 3 s of it stay under 2°
    assert!(r.metrics.rms_deg.alpha < 2.0, "{:?}", r.metrics);
}

/// A daemon on its own socket; returns its address, and its stats when `stop` is notified.
async fn serve(socket: &UdpSocket, core: &mut VehicleCore, stop: &Notify) -> cfbs::daemon::LinkStats {
    run_vehicle_link(
        socket,
        core,
        &LinkConfig { program: Some(paper()), ..LinkConfig::default() },
        None,
        &mut NoObserver,
        stop.notified(),
    )
    .await
    .expect("vehicle link")
}

#[tokio::test(flavor = "current_thread")]
async fn a_simulator_killed_and_restarted_mid_flight_is_survived() {
    let (scenario, airframe) = (paper(), Airframe::f16());
    let (_, mut core) = paper_core();
    let socket = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let addr = socket.local_addr().expect("addr");
    let stop = Notify::new();
    let sims = async {
        let mut flights = Vec::new();
        // Flight 0 is killed after 300 frames (its future dropped mid-flight, its socket closed)
        // and the next starts 300 ms later: the link is lost, then back. Flight 1 is killed the
        // same way, flight 2 starts 20 ms later from t = 0 again: time jumps backwards.
        for (i, frames, pause_ms) in [(0, None, 300), (1, None, 20), (2, Some(800), 0)] {
            let (mut sim, trim) = scenario.plant_sim(&airframe).expect("sim");
            let sock = UdpSocket::bind("127.0.0.1:0").await.expect("bind sim");
            let config = HilConfig { frames, ..HilConfig::for_sim(addr, Pacing::Lockstep, &sim) };
            let kill = Notify::new();
            let mut on_frame = |k: u64, _t: f64| {
                if i < 2 && k == 300 {
                    kill.notify_one();
                }
            };
            let r = hil::run(&sock, &mut sim, trim, &config, kill.notified(), &mut on_frame).await.expect("sim");
            drop(sock);
            flights.push((r, sim.observe()));
            tokio::time::sleep(Duration::from_millis(pause_ms)).await;
        }
        stop.notify_one();
        flights
    };
    let (flights, stats) = tokio::join!(sims, serve(&socket, &mut core, &stop));
    assert_eq!((flights[0].0.frames, flights[1].0.frames, flights[2].0.frames), (300, 300, 800));
    // Flight 1 comes after a link loss (300 ms), from an older time: taken, a reset. Flight 2
    // comes from a new port only 20 ms after flight 1 died: the link is locked to flight 1's
    // port, so flight 2's first states are ignored (foreign) until the link times out; then it
    // takes over — again from an older time, a reset.
    assert_eq!(stats.core.link_losses, 2, "{stats:?}");
    assert_eq!(stats.core.time_resets, 2, "{stats:?}");
    assert!(stats.core.foreign >= 1, "{stats:?}");
    assert_eq!(stats.core.stale, 0, "{stats:?}");
    // Each kill may land with one more state in flight.
    assert!((1400..=1402).contains(&stats.answers), "{stats:?}");
    assert_eq!(stats.core.bad_states, 0, "{stats:?}");
    // The last flight still flies the paper's program: at 4 s, α on its 3° command and μ well
    // on its way to 20° (commanded from 2 s).
    let w = flights[2].1.wind;
    assert!((w.alpha_rad.to_degrees() - 3.0).abs() < 1.0, "α {}°", w.alpha_rad.to_degrees());
    assert!(w.mu_rad.to_degrees() > 10.0, "μ {}°", w.mu_rad.to_degrees());
    // The pause after the reset (1 s) is over.
    assert!(!core.adaptation_paused());
}

#[test]
fn cfbs_run_answers_states_flushes_its_tlog_on_sighup_and_exits_cleanly_on_sigterm() {
    let dir = tempfile::tempdir().expect("tempdir");
    let tlog = dir.path().join("run.tlog");
    let mut child = Command::new(env!("CARGO_BIN_EXE_cfbs"))
        .args(["run", "--vehicle", "127.0.0.1:0", "--tlog"])
        .arg(&tlog)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn cfbs run");
    let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
    let first = lines.next().expect("a first line").expect("utf-8");
    let addr: std::net::SocketAddr =
        first.rsplit(' ').next().expect("address").parse().unwrap_or_else(|e| panic!("{first:?}: {e}"));
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
    let stats = rt.block_on(async {
        let scenario = paper();
        let (mut sim, trim): (_, SimCommand) = scenario.plant_sim(&Airframe::f16()).expect("sim");
        let sock = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let config = HilConfig { frames: Some(200), ..HilConfig::for_sim(addr, Pacing::Lockstep, &sim) };
        hil::run(&sock, &mut sim, trim, &config, std::future::pending(), &mut |_, _| {}).await.expect("flight")
    });
    assert_eq!(stats.frames, 200);
    // SIGHUP: logged, the tlog flushed to disk, still flying.
    let status = Command::new("kill").args(["-HUP", &child.id().to_string()]).status().expect("kill -HUP");
    assert!(status.success());
    std::thread::sleep(Duration::from_millis(300));
    assert!(child.try_wait().expect("try_wait").is_none(), "SIGHUP must not stop the daemon");
    let [states, answers] =
        mavlogdump_counts(&tlog, &["HIL_STATE_QUATERNION", "HIL_ACTUATOR_CONTROLS"]).try_into().expect("two counts");
    assert_eq!((states, answers), (200, 200), "the tlog is on disk after SIGHUP");
    let status = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().expect("kill");
    assert!(status.success());
    let exit = child.wait().expect("wait");
    assert!(exit.success(), "exit {exit:?}");
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    assert!(rest.iter().any(|l| l.contains("200 states answered")), "{rest:?}");
    let [states, answers] =
        mavlogdump_counts(&tlog, &["HIL_STATE_QUATERNION", "HIL_ACTUATOR_CONTROLS"]).try_into().expect("two counts");
    assert_eq!((states, answers), (200, 200));
}

#[tokio::test(flavor = "current_thread")]
async fn tighter_surface_limits_fly_the_same_over_udp_as_in_process() {
    // The wire's full scale is fixed (±30°): a 10° SURF_LIM clamps the command to 10° and the
    // simulator applies 10°, not its own 25° limit.
    let scenario = paper();
    let airframe = Airframe::f16();
    let mut opts = defaults();
    for a in ["SURF_LIM_AIL=10", "SURF_LIM_ELE=10", "SURF_LIM_RUD=10"] {
        cfbs::params::assign(&mut opts.settings, a).expect("valid");
    }
    let in_process = runner::run(&scenario, &airframe, &opts).expect("in-process run");
    let udp = demo::fly(&scenario, &airframe, &opts, false, None, &mut |_, _| {}).await.expect("udp flight");
    assert!(!udp.metrics.diverged && !in_process.metrics.diverged, "{:?}", udp.metrics);
    assert_same(&udp.metrics, &in_process.metrics);
    let applied = udp.trace.rows.iter().map(|r| r.surfaces[1].abs()).fold(0.0, f64::max);
    assert!(applied <= 10f64.to_radians() + 1e-6, "elevator applied {}°", applied.to_degrees());
}

#[tokio::test(flavor = "current_thread")]
async fn a_pinned_vehicle_peer_is_the_only_sender_answered() {
    use sim_bridge::wire::dialect::{MavHeader, MavMessage};
    use sim_bridge::wire::{encode, hil_state_quaternion, GeoOrigin, MAX_FRAME_LEN};
    let (sim, mut core) = paper_core();
    let daemon = UdpSocket::bind("127.0.0.1:0").await.expect("daemon");
    let to = daemon.local_addr().expect("addr");
    let (stranger, pinned) =
        (UdpSocket::bind("127.0.0.1:0").await.expect("a"), UdpSocket::bind("127.0.0.1:0").await.expect("b"));
    let config = LinkConfig { peer: Some(pinned.local_addr().expect("addr")), ..LinkConfig::default() };
    let stop = Notify::new();
    let mut observer = NoObserver;
    let o = sim.observe();
    let state = |k: u64| {
        let mut buf = [0u8; MAX_FRAME_LEN];
        let msg = MavMessage::HIL_STATE_QUATERNION(hil_state_quaternion(&o, 5_000 * k, &GeoOrigin::default()));
        let n = encode(&MavHeader { system_id: 1, component_id: 25, sequence: k as u8 }, &msg, &mut buf);
        buf[..n].to_vec()
    };
    let driver = async {
        let mut buf = [0u8; 512];
        // the stranger speaks first and long: never answered, never locked to
        for k in 1..=5 {
            stranger.send_to(&state(k), to).await.expect("send");
        }
        let answer = tokio::time::timeout(Duration::from_millis(300), stranger.recv(&mut buf)).await;
        assert!(answer.is_err(), "the stranger was answered");
        pinned.send_to(&state(6), to).await.expect("send");
        let n =
            tokio::time::timeout(Duration::from_secs(2), pinned.recv(&mut buf)).await.expect("answer").expect("recv");
        assert!(n > 0);
        stop.notify_one();
    };
    let (stats, ()) =
        tokio::join!(run_vehicle_link(&daemon, &mut core, &config, None, &mut observer, stop.notified()), driver);
    let stats = stats.expect("link");
    assert_eq!((stats.core.foreign, stats.answers), (5, 1), "{stats:?}");
}

/// The `time_usec` of the next `n` HIL_ACTUATOR_CONTROLS `peer` receives (2 s each at most).
async fn answer_times(peer: &UdpSocket, n: usize) -> Vec<u64> {
    use sim_bridge::wire::dialect::MavMessage;
    let mut buf = [0u8; 512];
    let mut times = Vec::new();
    for _ in 0..n {
        let got = tokio::time::timeout(Duration::from_secs(2), peer.recv(&mut buf)).await;
        let len = got.expect("an answer in time").expect("recv");
        let mut stats = sim_bridge::wire::CodecStats::default();
        sim_bridge::wire::decode_datagram(
            &buf[..len],
            &mut |_, m, _| {
                if let MavMessage::HIL_ACTUATOR_CONTROLS(a) = m {
                    times.push(a.time_usec);
                }
            },
            &mut stats,
        );
    }
    times
}

#[tokio::test(flavor = "current_thread")]
async fn lockstep_resends_and_strays_queued_behind_a_state_are_still_read() {
    // sim-bridge's lockstep sends its next frame only after the answer, so the daemon does not
    // read its queue empty after answering a fresh state: what was queued behind it must still
    // be read when the next datagram comes, in order, and a state behind a resend answered.
    use sim_bridge::wire::dialect::{MavHeader, MavMessage};
    use sim_bridge::wire::{encode, hil_state_quaternion, sim_truth, GeoOrigin, MAX_FRAME_LEN};
    let (sim, mut core) = paper_core();
    let daemon = UdpSocket::bind("127.0.0.1:0").await.expect("daemon");
    let to = daemon.local_addr().expect("addr");
    let peer = UdpSocket::bind("127.0.0.1:0").await.expect("peer");
    let config = LinkConfig::default();
    let stop = Notify::new();
    let mut observer = NoObserver;
    let o = sim.observe();
    let datagram = |msgs: &[MavMessage]| {
        let mut out = Vec::new();
        for (i, m) in msgs.iter().enumerate() {
            let mut buf = [0u8; MAX_FRAME_LEN];
            let n = encode(&MavHeader { system_id: 1, component_id: 25, sequence: i as u8 }, m, &mut buf);
            out.extend_from_slice(&buf[..n]);
        }
        out
    };
    let state = |k: u64| {
        let t = 5_000 * k;
        datagram(&[
            MavMessage::HIL_STATE_QUATERNION(hil_state_quaternion(&o, t, &GeoOrigin::default())),
            MavMessage::CFBS_SIM_TRUTH(sim_truth(&o, t, &o, t, true)),
        ])
    };
    let stray = datagram(&[cfbs::link::probe::gcs_heartbeat()]);
    let driver = async {
        let mut answers = Vec::new();
        peer.send_to(&state(1), to).await.expect("send");
        answers.extend(answer_times(&peer, 1).await);
        // a resend of state 1 with state 2 right behind it, both queued before the daemon runs
        peer.send_to(&state(1), to).await.expect("send");
        peer.send_to(&state(2), to).await.expect("send");
        answers.extend(answer_times(&peer, 2).await);
        // a stray behind state 3: read when state 4 comes, before it
        peer.send_to(&state(3), to).await.expect("send");
        peer.send_to(&stray, to).await.expect("send");
        answers.extend(answer_times(&peer, 1).await);
        peer.send_to(&state(4), to).await.expect("send");
        answers.extend(answer_times(&peer, 1).await);
        stop.notify_one();
        answers
    };
    let (stats, answers) =
        tokio::join!(run_vehicle_link(&daemon, &mut core, &config, None, &mut observer, stop.notified()), driver);
    let stats = stats.expect("link");
    assert_eq!(answers, vec![5_000, 5_000, 10_000, 15_000, 20_000]);
    assert_eq!((stats.datagrams, stats.states, stats.answers, stats.core.repeats), (6, 5, 5, 1), "{stats:?}");
}

fn ping(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_cfbs")).arg("ping").args(args).output().expect("cfbs ping");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.success(), text)
}

#[test]
fn cfbs_ping_reports_the_daemons_status_and_fails_without_one() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_cfbs"))
        .args(["run", "--vehicle", "127.0.0.1:0", "--gcs", "udpin:127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn cfbs run");
    let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
    let mut addr_on = |what: &str| -> std::net::SocketAddr {
        let line = lines.next().expect("a line").expect("utf-8");
        assert!(line.contains(what), "{line:?}");
        line.rsplit(' ').next().expect("address").parse().unwrap_or_else(|e| panic!("{line:?}: {e}"))
    };
    let vehicle = addr_on("vehicle link");
    let gcs = addr_on("ground station").to_string();

    // engaged, no simulator yet: CRITICAL, which --active refuses
    let (ok, text) = ping(&[&gcs]);
    assert!(ok && text.contains("system_status CRITICAL, engaged"), "{text}");
    let (ok, text) = ping(&[&gcs, "--active"]);
    assert!(!ok && text.contains("not ACTIVE"), "{text}");

    // a simulator flying in real time: ACTIVE
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
    let (flown, active) = rt.block_on(async {
        let (mut sim, trim): (_, SimCommand) = paper().plant_sim(&Airframe::f16()).expect("sim");
        let sock = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let config = HilConfig::for_sim(vehicle, Pacing::Realtime, &sim);
        let stop = Notify::new();
        let mut on_frame = |_, _| {};
        let flight = hil::run(&sock, &mut sim, trim, &config, stop.notified(), &mut on_frame);
        let probe = async {
            tokio::time::sleep(Duration::from_millis(300)).await;
            let gcs = gcs.clone();
            let r = tokio::task::spawn_blocking(move || ping(&[&gcs, "--active"])).await.expect("ping");
            stop.notify_one();
            r
        };
        let (stats, active) = tokio::join!(flight, probe);
        (stats.expect("flight").frames, active)
    });
    assert!(flown > 0);
    assert!(active.0 && active.1.contains("system_status ACTIVE"), "{}", active.1);

    // the simulator gone: CRITICAL again once the daemon declares the link lost (200 ms)
    std::thread::sleep(Duration::from_millis(400));
    let (ok, text) = ping(&[&gcs, "--active"]);
    assert!(!ok && text.contains("CRITICAL"), "{text}");

    let status = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().expect("kill");
    assert!(status.success());
    assert!(child.wait().expect("wait").success());

    // nobody there: a timeout, exit 1
    let (ok, text) = ping(&[&gcs, "--timeout-ms", "300"]);
    assert!(!ok && text.contains("no HEARTBEAT"), "{text}");
}
