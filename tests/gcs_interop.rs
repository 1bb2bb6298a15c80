//! Ground-station interop with real clients: the `cfbs run` binary and a real-time simulator
//! (sim-bridge's HIL endpoint, in a thread), driven by real pymavlink scripts from the test
//! venv (tests/interop/pymavlink_client.py; `./scripts/test.sh` makes the venv and the pymavlink
//! cfbs dialect).

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use sim_bridge::airframe::Airframe;
use sim_bridge::hil::{self, HilConfig, Pacing};
use sim_bridge::scenario::Scenario;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn python() -> PathBuf {
    let p = std::env::var_os("CFBS_PYTHON").map_or_else(|| root().join(".venv/bin/python"), PathBuf::from);
    assert!(p.exists(), "{} missing: run the tests with ./scripts/test.sh, which creates the venv", p.display());
    p
}

/// A running `cfbs run` (killed if the test ends without [`Daemon::stop`]).
struct Daemon {
    child: Child,
    vehicle: SocketAddr,
    gcs_port: u16,
    stdout: Option<std::io::Lines<BufReader<ChildStdout>>>,
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

impl Daemon {
    fn start(args: &[&str]) -> Daemon {
        let mut child = Command::new(env!("CARGO_BIN_EXE_cfbs"))
            .args(["run", "--vehicle", "127.0.0.1:0", "--gcs", "udpin:127.0.0.1:0"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn cfbs run");
        let mut stdout = BufReader::new(child.stdout.take().expect("stdout")).lines();
        let mut vehicle = None;
        let mut gcs_port = None;
        while vehicle.is_none() || gcs_port.is_none() {
            let line = stdout.next().expect("cfbs run printed its addresses").expect("utf-8");
            let addr = || line.rsplit(' ').next().and_then(|a| a.parse::<SocketAddr>().ok());
            if line.starts_with("cfbs: vehicle link on") {
                vehicle = addr();
            } else if line.starts_with("cfbs: ground station udpin:") {
                gcs_port = addr().map(|a| a.port());
            }
        }
        Daemon { child, vehicle: vehicle.expect("vehicle"), gcs_port: gcs_port.expect("gcs"), stdout: Some(stdout) }
    }

    /// SIGTERM; returns the exit status and the rest of stdout.
    fn stop(mut self) -> (std::process::ExitStatus, Vec<String>) {
        let ok = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status().expect("kill");
        assert!(ok.success());
        let status = self.child.wait().expect("wait");
        let rest = self.stdout.take().map(|l| l.map_while(Result::ok).collect()).unwrap_or_default();
        (status, rest)
    }
}

/// A real-time simulator flying against `target` until dropped.
struct Sim {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<u64>>,
}

impl Sim {
    fn start(target: SocketAddr) -> Sim {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
            rt.block_on(async move {
                let scenario = Scenario::load(&root().join("params/scenarios/paper.toml")).expect("scenario");
                let (mut sim, trim) = scenario.plant_sim(&Airframe::f16()).expect("sim");
                let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await.expect("bind");
                let config = HilConfig::for_sim(target, Pacing::Realtime, &sim);
                let stopped = async {
                    while !flag.load(Ordering::Relaxed) {
                        tokio::time::sleep(Duration::from_millis(10)).await;
                    }
                };
                hil::run(&sock, &mut sim, trim, &config, stopped, &mut |_, _| {}).await.expect("sim").frames
            })
        });
        Sim { stop, thread: Some(thread) }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn client(args: &[&str]) -> String {
    let out = Command::new(python())
        .arg(root().join("tests/interop/pymavlink_client.py"))
        .args(args)
        .output()
        .expect("run the pymavlink client");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success() && text.contains("\nOK"), "pymavlink client {args:?} failed:\n{text}");
    text
}

fn params_list_json(params: &Path, out: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_cfbs"))
        .args(["params", "list", "--json", "--params"])
        .arg(params)
        .output()
        .expect("cfbs params list");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::write(out, &o.stdout).expect("write list");
}

#[test]
fn pymavlink_sees_a_fixed_wing_tunes_it_flies_setpoints_and_the_tuning_survives_a_restart() {
    let dir = tempfile::tempdir().expect("tempdir");
    let params = dir.path().join("tuned.toml");
    std::fs::copy(root().join("params/default.toml"), &params).expect("copy defaults");
    let before = std::fs::read_to_string(&params).expect("read");
    let expected = dir.path().join("list.json");
    params_list_json(&params, &expected);

    let daemon = Daemon::start(&["--params", params.to_str().expect("utf-8 path")]);
    let sim = Sim::start(daemon.vehicle);
    let port = daemon.gcs_port.to_string();
    let out = client(&["basic", &port, expected.to_str().expect("utf-8")]);
    println!("{out}");
    drop(sim);
    let (status, rest) = daemon.stop();
    assert!(status.success(), "{status:?} {rest:?}");
    assert!(rest.iter().any(|l| l.contains("parameter writes")), "{rest:?}");

    // Persisted: the file has the new value, its comments kept, and it loads.
    let after = std::fs::read_to_string(&params).expect("read");
    assert_ne!(before, after);
    let s = cfbs::params::load(&params).expect("the persisted file loads");
    assert_eq!(s.k1[0], 12.5);
    let comments = |t: &str| t.lines().filter(|l| l.trim_start().starts_with('#')).count();
    assert_eq!(comments(&before), comments(&after), "comments kept");

    let daemon = Daemon::start(&["--params", params.to_str().expect("utf-8 path")]);
    let out = client(&["read", &daemon.gcs_port.to_string(), "CFBS_K1_A", "12.5"]);
    println!("{out}");
    let (status, _) = daemon.stop();
    assert!(status.success());
}

#[test]
fn two_ground_stations_at_once_both_get_telemetry() {
    let daemon = Daemon::start(&[]);
    let sim = Sim::start(daemon.vehicle);
    println!("{}", client(&["two-clients", &daemon.gcs_port.to_string()]));
    drop(sim);
    assert!(daemon.stop().0.success());
}

#[test]
fn with_a_signing_key_signed_clients_write_and_unsigned_ones_cannot() {
    let dir = tempfile::tempdir().expect("tempdir");
    let key_hex = "0f1e2d3c4b5a69788796a5b4c3d2e1f00f1e2d3c4b5a69788796a5b4c3d2e1f0";
    let key = dir.path().join("key");
    std::fs::write(&key, format!("{key_hex}\n")).expect("key");
    let daemon = Daemon::start(&["--signing-key", key.to_str().expect("utf-8")]);
    println!("{}", client(&["signing", &daemon.gcs_port.to_string(), key_hex]));
    let (status, rest) = daemon.stop();
    assert!(status.success());
    let refused: u64 = rest
        .iter()
        .find_map(|l| l.split(", ").find_map(|p| p.strip_suffix(" unsigned refused")?.parse().ok()))
        .unwrap_or_else(|| panic!("no unsigned count in {rest:?}"));
    assert!(refused >= 1, "{rest:?}");
}

#[test]
fn the_daemon_does_not_start_on_a_bad_parameter_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (text, line, why) in [
        ("CFBS_K1_A = 10.0\nCFBS_K1_AA = 3.0\n", 2, "did you mean"),
        ("CFBS_K1_A = 10.0\nCFBS_SIGMA1 = \"big\"\n", 2, "CFBS_SIGMA1"),
        ("# gains\n\nCFBS_K2_P = 1e9\n", 3, "outside its range"),
    ] {
        let f = dir.path().join("bad.toml");
        std::fs::write(&f, text).expect("write");
        let o = Command::new(env!("CARGO_BIN_EXE_cfbs"))
            .args(["run", "--vehicle", "127.0.0.1:0", "--gcs", "udpin:127.0.0.1:0", "--params"])
            .arg(&f)
            .output()
            .expect("cfbs run");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains(&format!("bad.toml:{line}")) && err.contains(why), "{err}");
        assert!(!String::from_utf8_lossy(&o.stdout).contains("vehicle link on"), "it started");
    }
}

/// A running `mavproxy.py` (MAVProxy 1.8 from the test venv) on the daemon's udpin port, its
/// console read line by line with the time each line arrived.
struct MavProxy {
    child: Child,
    stdin: Option<std::process::ChildStdin>,
    lines: std::sync::mpsc::Receiver<(Instant, String)>,
    console: Vec<String>,
}

impl MavProxy {
    fn start(port: u16, state: &Path, args: &[&str]) -> MavProxy {
        std::fs::create_dir_all(state).expect("state dir");
        let mavproxy = python().parent().expect("venv bin").join("mavproxy.py");
        let mut child = Command::new(python())
            .arg(&mavproxy)
            .arg(format!("--master=udpout:127.0.0.1:{port}"))
            .arg(format!("--state-basedir={}", state.display()))
            .args(args)
            .env("PYTHONUNBUFFERED", "1")
            .current_dir(state)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn mavproxy.py");
        let stdin = child.stdin.take();
        let (tx, rx) = std::sync::mpsc::channel();
        let stdout = child.stdout.take().expect("stdout");
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send((Instant::now(), line)).is_err() {
                    break;
                }
            }
        });
        MavProxy { child, stdin, lines: rx, console: Vec::new() }
    }

    /// Waits for a console line containing `text`; its arrival time.
    fn wait_for(&mut self, text: &str, timeout: Duration) -> Option<Instant> {
        let deadline = Instant::now() + timeout;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok((t, l)) => {
                    let hit = l.contains(text);
                    self.console.push(l);
                    if hit {
                        return Some(t);
                    }
                }
                Err(_) => return None,
            }
        }
        None
    }

    /// Reads the console for `d`.
    fn read_for(&mut self, d: Duration) {
        let _ = self.wait_for("\u{0}never", d);
    }

    fn send(&mut self, command: &str) {
        use std::io::Write;
        self.console.push(format!(">>> {command}"));
        writeln!(self.stdin.as_mut().expect("stdin"), "{command}").expect("write to mavproxy");
    }

    /// `exit`, then the whole console.
    fn exit(mut self) -> Vec<String> {
        // End of input ends MAVProxy (its input loop exits on EOF); a typed `exit` is an
        // unknown command unless `requireexit` is set, and would print as one.
        drop(self.stdin.take());
        let exited = self.child.wait_timeout_or_kill(Duration::from_secs(10));
        while let Ok((_, l)) = self.lines.recv_timeout(Duration::from_millis(200)) {
            self.console.push(l);
        }
        assert!(exited.is_some(), "mavproxy.py did not exit:\n{}", self.console.join("\n"));
        std::mem::take(&mut self.console)
    }
}

impl Drop for MavProxy {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn shown(console: &[String]) -> String {
    console.iter().filter(|l| !l.starts_with("Unloading module")).cloned().collect::<Vec<_>>().join("\n")
}

fn tlog_answered(tlog: &Path) -> String {
    client(&["tlog", tlog.to_str().expect("utf-8")])
}

#[test]
fn mavproxy_fetches_every_parameter_over_the_list_sets_one_and_lists_the_empty_mission() {
    let dir = tempfile::tempdir().expect("tempdir");
    let params = dir.path().join("tuned.toml");
    std::fs::copy(root().join("params/default.toml"), &params).expect("copy defaults");
    let daemon = Daemon::start(&["--params", params.to_str().expect("utf-8 path")]);
    let state = dir.path().join("mavproxy");
    let mut mp = MavProxy::start(daemon.gcs_port, &state, &["--cmd=set param_ftp false"]);
    let n = table_len();
    // MAVProxy fetches the whole list on connect and saves it as mav.parm.
    let fetched = mp.wait_for(&format!("Saved {n} parameters"), Duration::from_secs(30));
    assert!(fetched.is_some(), "MAVProxy did not fetch {n} parameters:\n{}", shown(&mp.console));
    assert!(mp.console.iter().any(|l| l.contains(&format!("Received {n} parameters")) && !l.contains("ftp")));
    let parm_path = saved_in(&state, &mp.console, &format!("Saved {n} parameters to "));
    let parm = std::fs::read_to_string(&parm_path).unwrap_or_else(|e| panic!("{parm_path}: {e}"));
    assert_eq!(parm.lines().filter(|l| !l.trim().is_empty()).count(), n);
    // Then console commands: param set (retried by MAVProxy until the echo matches), wp list.
    mp.send("param set CFBS_K1_B 11");
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut written = false;
    while Instant::now() < deadline && !written {
        written = cfbs::params::load(&params).is_ok_and(|s| s.k1[1] == 11.0);
        mp.read_for(Duration::from_millis(100));
    }
    mp.send("wp list");
    let listed = mp.wait_for("Requesting 0 waypoints", Duration::from_secs(5));
    let console = mp.exit();
    assert!(written, "CFBS_K1_B not written by MAVProxy:\n{}", shown(&console));
    assert!(listed.is_some(), "wp list not answered:\n{}", shown(&console));
    assert!(daemon.stop().0.success());
}

#[test]
fn mavproxy_fetches_every_parameter_over_ftp_at_the_first_try_about_a_second_after_the_first_heartbeat() {
    let dir = tempfile::tempdir().expect("tempdir");
    let params = dir.path().join("tuned.toml");
    std::fs::write(&params, "CFBS_K1_A = 12.5\n").expect("params");
    let daemon = Daemon::start(&["--params", params.to_str().expect("utf-8 path")]);
    let state = dir.path().join("mavproxy");
    let mut mp = MavProxy::start(daemon.gcs_port, &state, &[]);
    let n = table_len();
    let heartbeat = mp.wait_for("Detected vehicle 1:1", Duration::from_secs(30));
    let fetched = mp.wait_for(&format!("Received {n} parameters (ftp)"), Duration::from_secs(10));
    // mav.parm, then (param.pck?withdefaults=1) defaults.parm.
    let saved = mp.wait_for(&format!("Saved {n} defaults"), Duration::from_secs(5));
    let console = mp.exit();
    let (Some(heartbeat), Some(fetched), Some(_)) = (heartbeat, fetched, saved) else {
        panic!("no FTP parameter download:\n{}", shown(&console));
    };
    let took = fetched - heartbeat;
    println!("MAVProxy: first heartbeat to {n} parameters over FTP: {:.3} s", took.as_secs_f64());
    // MAVProxy 1.8's param module asks 1 s after the vehicle's first packet (its
    // `periodic_event(1)`), at the first try: no FTP timeout, no list fallback.
    assert!(took < Duration::from_millis(1500), "{took:?}:\n{}", shown(&console));
    assert!(!console.iter().any(|l| l.contains("timed out")), "{}", shown(&console));
    // The values came through the packed file: MAVProxy's parameter file has every parameter,
    // the tuned one too. Its name follows the target MAVProxy held when its 1 s fetch timer
    // fired: mav.parm for 1:1, mav_0_1.parm when that timer beat the first heartbeat's
    // target selection (MAVProxy's own race, seen on a loaded CI machine), so the test reads
    // the path MAVProxy printed.
    let parm_path = saved_in(&state, &console, &format!("Saved {n} parameters to "));
    let parm = std::fs::read_to_string(&parm_path).unwrap_or_else(|e| panic!("{parm_path}: {e}"));
    let values: std::collections::HashMap<&str, f64> = parm
        .lines()
        .filter_map(|l| {
            let mut w = l.split_whitespace();
            Some((w.next()?, w.next()?.parse().ok()?))
        })
        .collect();
    assert_eq!(values.len(), n);
    assert_eq!(values["CFBS_K1_A"], 12.5);
    // The defaults too (param.pck?withdefaults=1): defaults.parm holds the table's defaults.
    let defaults_path = saved_in(&state, &console, &format!("Saved {n} defaults to "));
    let defaults = std::fs::read_to_string(&defaults_path).unwrap_or_else(|e| panic!("{defaults_path}: {e}"));
    let default_k1 = cfbs::params::find("CFBS_K1_A").expect("K1_A").1.default_value();
    let read = |text: &str, name: &str| {
        text.lines().find_map(|l| l.strip_prefix(name)?.trim().parse::<f64>().ok()).unwrap_or(f64::NAN)
    };
    assert_eq!(read(&defaults, "CFBS_K1_A"), default_k1, "{defaults}");
    assert_ne!(default_k1, 12.5);
    assert!(daemon.stop().0.success());
}

/// The path MAVProxy printed after `prefix` on its console ("Saved 68 parameters to …").
fn saved_path(console: &[String], prefix: &str) -> String {
    console
        .iter()
        .find_map(|l| Some(l.split_once(prefix)?.1.trim().to_string()))
        .unwrap_or_else(|| panic!("no \"{prefix}\" line:\n{}", shown(console)))
}

/// [`saved_path`], checked to lie in MAVProxy's state directory.
fn saved_in(state: &Path, console: &[String], prefix: &str) -> String {
    let path = saved_path(console, prefix);
    assert!(Path::new(&path).starts_with(state), "{path} is not in {}", state.display());
    path
}

/// The MAVProxy console lines that would alarm a user (issue 14).
const ALARMS: [&str; 6] = ["fence breach", "timed out", "failed", "unknown", "error", "bad"];

#[test]
fn a_mavproxy_console_against_a_flying_simulator_shows_only_true_lines() {
    let seconds: u64 = std::env::var("CFBS_CONSOLE_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20);
    let dir = tempfile::tempdir().expect("tempdir");
    let params = dir.path().join("tuned.toml");
    std::fs::copy(root().join("params/default.toml"), &params).expect("copy defaults");
    let tlog = dir.path().join("session.tlog");
    let scenario = root().join("params/scenarios/paper.toml");
    let daemon = Daemon::start(&[
        "--params",
        params.to_str().expect("utf-8"),
        "--scenario",
        scenario.to_str().expect("utf-8"),
        "--tlog",
        tlog.to_str().expect("utf-8"),
    ]);
    let sim = Sim::start(daemon.vehicle);
    let state = dir.path().join("mavproxy");
    let start = Instant::now();
    let mut mp = MavProxy::start(daemon.gcs_port, &state, &[]);
    let n = table_len();
    assert!(mp.wait_for(&format!("Saved {n} parameters"), Duration::from_secs(15)).is_some(), "{}", shown(&mp.console));
    mp.send("param set CFBS_K1_B 11");
    mp.read_for(Duration::from_secs(2));
    mp.send("param show CFBS_K1_B");
    let set = mp.wait_for("CFBS_K1_B        11.0", Duration::from_secs(5));
    mp.send("wp list");
    let wp = mp.wait_for("Requesting 0 waypoints", Duration::from_secs(5));
    mp.send("disarm");
    let disarmed = mp.wait_for("DISARMED", Duration::from_secs(5));
    mp.send("arm throttle");
    let armed = mp.wait_for("ARMED", Duration::from_secs(5));
    mp.read_for(Duration::from_secs(seconds).saturating_sub(start.elapsed()));
    let console = mp.exit();
    drop(sim);
    assert!(daemon.stop().0.success());
    let text = shown(&console);
    println!("MAVProxy console, {seconds} s:\n{text}");
    assert!(set.is_some(), "param set not echoed");
    assert!(wp.is_some(), "wp list not answered");
    assert!(disarmed.is_some() && armed.is_some(), "disarm / arm throttle not answered");
    assert_eq!(console.iter().filter(|l| l.contains("Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")).count(), 2);
    for l in &console {
        let lower = l.to_lowercase();
        assert!(!ALARMS.iter().any(|a| lower.contains(a)), "alarm on the console: {l:?}\n{text}");
    }
    let answered = tlog_answered(&tlog);
    println!("{answered}");
}

#[test]
fn qgc_connect_sequence_replayed_is_answered_at_the_first_try_with_valid_metadata() {
    let dir = tempfile::tempdir().expect("tempdir");
    let tlog = dir.path().join("qgc.tlog");
    let expected = dir.path().join("list.json");
    params_list_json(&root().join("params/default.toml"), &expected);
    let daemon = Daemon::start(&["--tlog", tlog.to_str().expect("utf-8")]);
    let sim = Sim::start(daemon.vehicle);
    let schemas = root().join("tests/interop/schemas");
    let out = client(&[
        "qgc",
        &daemon.gcs_port.to_string(),
        expected.to_str().expect("utf-8"),
        schemas.to_str().expect("utf-8"),
    ]);
    println!("{out}");
    let took: f64 = out
        .lines()
        .find_map(|l| {
            l.strip_prefix("QGC connect: heartbeat to parameters and plan loaded in ")?.split(' ').next()?.parse().ok()
        })
        .expect("timing line");
    assert!(took < 2.0, "{took} s");
    drop(sim);
    assert!(daemon.stop().0.success());
    println!("{}", tlog_answered(&tlog));
}

fn table_len() -> usize {
    cfbs::params::table().len()
}

trait WaitTimeout {
    fn wait_timeout_or_kill(&mut self, d: Duration) -> Option<std::process::ExitStatus>;
}

impl WaitTimeout for Child {
    fn wait_timeout_or_kill(&mut self, d: Duration) -> Option<std::process::ExitStatus> {
        let deadline = std::time::Instant::now() + d;
        while std::time::Instant::now() < deadline {
            if let Ok(Some(s)) = self.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.kill();
        let _ = self.wait();
        None
    }
}
